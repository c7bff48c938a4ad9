"""``navsvc bench paper``: Table 1 of the seed paper, side by side, for both error models.

Each row is a scenario of the emitter (``paper-<error>-<hz>hz``: the
reconstructed 25.8 s flight, ideal IMU but for the tabulated sensor error,
DGPS 0.5 m / 0.1 m/s present 6.4 s and absent 3.2 s). The INS starts at the
truth, as in the paper. Columns:

* INS: the strapdown INS alone (no GPS), RMS over the whole run per axis;
* INS/GPS ``paper``: the paper's system, its error model (1)-(5) in its cascade
  scheme; ``full``: the 15-state model in the feedback scheme (the default).

RMS is over the whole run (prediction mode included), x = north, y = east,
then the mean over the seeds.
"""

from __future__ import annotations

import numpy as np

from ..analysis import metrics
from ..filter import FilterConfig
from ..strapdown import Strapdown
from ..types import ImuSample, TruthSample
from ..truth import minus_truth
from .table import print_table, write_json
from .scenarios import fly

# Table 1 of the paper: (sensor error, f_GPS) -> INS x, y; INS/GPS x, y (m, RMS)
PAPER_TABLE = {
    ("acc_x", 1): ((34.27, 18.82), (1.96, 4.65)),
    ("acc_x", 5): ((34.27, 18.82), (1.6, 2.89)),
    ("acc_y", 1): ((18.34, 32.96), (1.62, 1.78)),
    ("acc_y", 5): ((18.34, 32.96), (1.70, 1.11)),
    ("gyro_z", 1): ((49.38, 35.89), (6.07, 15.13)),
    ("gyro_z", 5): ((49.38, 35.89), (5.08, 11.73)),
}
SCENARIO = {"acc_x": "accx", "acc_y": "accy", "gyro_z": "gyroz"}

# What the paper's setting tells the filter: sensors pre-corrected from prior tests
# except for the one error under test, which may be as large as the table's
# (1 m/s^2, 0.01 rad/s), white DGPS at exact epochs. The IMU is otherwise ideal; the small white
# noise terms only keep Q from being zero.
# The paper's model has no heading error: once a gyro_z bias has turned the heading, its
# predictions disagree with DGPS beyond any gate, and a gated filter would coast on a wrong
# model for the whole run. The paper's system takes DGPS as its primary source, so its rows
# re-anchor to DGPS after 1 s of rejections (the full model keeps the 20 s default).
MODEL_CONFIG = {
    "paper": {"model": "paper", "scheme": "cascade", "gate": {"reset_after_s": 1.0}},
    "full": {"model": "full", "scheme": "feedback"},
}
COMMON = {
    "imu": {"accel_noise": 2e-3, "gyro_noise": 2e-5, "accel_bias_init_sigma": 1.0, "gyro_bias_init_sigma": 0.02,
            "accel_bias_sigma": 1e-3, "accel_bias_tau_s": 1e5, "gyro_bias_sigma": 1e-5, "gyro_bias_tau_s": 1e5,
            "accel_scale_sigma": 0.0, "gyro_scale_sigma": 0.0},
    "gps": {"pos_gm_h_m": 0.0, "pos_gm_v_m": 0.0, "timeout_s": 1.5, "time_sigma_s": 0.0},
    "paper": {"drift_beta": 1e-3, "drift_sigma": 0.02},
    "align": {"init_pos_sigma_m": 0.1, "init_vel_sigma_m_s": 0.05, "init_att_sigma_rad": 1e-3},
}


def config(model: str) -> FilterConfig:
    m = {k: dict(v) for k, v in COMMON.items()}
    m.update(MODEL_CONFIG[model])
    return FilterConfig.from_mapping(m, source="bench paper")


def ins_only_rms(emitter) -> np.ndarray:
    """(x, y) RMS of the free INS started at the truth."""
    t0 = emitter.initial_truth()
    ins = Strapdown(t0.time_us, t0.lat_rad, t0.lon_rad, t0.alt_m, t0.vel_n, t0.quat_nb)
    t_us, est, true = [], [], []
    for s in emitter.samples():
        if isinstance(s, ImuSample):
            ins.step(s.time_us, s.gyro_b, s.accel_b)
        elif isinstance(s, TruthSample) and s.time_us == ins.time_us:
            t_us.append(s.time_us)
            est.append((ins.lat, ins.lon, ins.alt))
            true.append((s.lat_rad, s.lon_rad, s.alt_m))
    return metrics.rms(minus_truth(t_us, est, t_us, true).pos_ned[:, :2])


def row(sensor_error: str, gps_hz: int, seeds: int) -> list[dict]:
    from sitl.emitter import Emitter

    name = f"paper-{SCENARIO[sensor_error]}-{gps_hz}hz"
    ins, fused = [], {m: [] for m in MODEL_CONFIG}
    for seed in range(1, seeds + 1):
        em = Emitter(name, seed=seed)
        ins.append(ins_only_rms(em))
        for model in MODEL_CONFIG:
            fl = fly(em, config(model), start_at_truth=True)
            fused[model].append(metrics.rms(fl.pos_err[:, :2]))
    paper_ins, paper_fused = PAPER_TABLE[(sensor_error, gps_hz)]
    return [{"sensor_error": sensor_error, "gps_hz": gps_hz, "model": model,
             "ins_rms_m": [float(v) for v in np.mean(ins, axis=0)],
             "ins_gps_rms_m": [float(v) for v in np.mean(fused[model], axis=0)],
             "paper_ins_rms_m": list(paper_ins), "paper_ins_gps_rms_m": list(paper_fused)}
            for model in MODEL_CONFIG]


def run(args) -> int:
    seeds = args.seeds or (2 if args.quick else 20)
    rows = [r for (err, hz) in PAPER_TABLE for r in row(err, hz, seeds)]
    print(f"navsvc bench paper: Table 1, {seeds} seed(s); x = north, y = east, RMS m over the whole run")
    print("  paper = error model (1)-(5), cascade scheme; full = 15-state model, feedback scheme")
    headers = ["error", "GPS Hz", "model", "INS x/y", "paper INS x/y", "INS/GPS x/y", "paper INS/GPS x/y",
               "ratio x/y"]
    table = []
    for r in rows:
        ratio = [a / b for a, b in zip(r["ins_gps_rms_m"], r["paper_ins_gps_rms_m"])]
        table.append([r["sensor_error"], r["gps_hz"], r["model"], r["ins_rms_m"], r["paper_ins_rms_m"],
                      r["ins_gps_rms_m"], r["paper_ins_gps_rms_m"], ratio])
    print_table(headers, table)
    write_json(args.json, {"benchmark": "paper", "seeds": seeds, "rows": rows})
    return 0
