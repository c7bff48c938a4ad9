"""``navsvc bench simreal``: does the emitter, calibrated, give the filter what the real data gives it?

Each real dataset with a reference is flown twice through bench real's live path
(:func:`navsvc.bench.real.stream` and :func:`~navsvc.bench.real.score`, the same
settings, the same outage windows): once as recorded, and once as the emitter
makes it, flying the dataset's own trajectory (its reference, with the
simulator's attitude where the log has one: ``trajectory.kind = "recorded"``)
with the sensors of its calibrated profile (``sitl/scenarios/calibrated-*.toml``,
written by ``navsvc calibrate``). The simulation is put on the real data's clock
and scored on the real reference's epochs, against the emitter's truth.

What the simulation takes from the real dataset besides the trajectory: the filter
settings its vehicle tells (ArduPilot's parameters), whether its IMU has a
magnetometer (where it has, the field is the real one, rotated into NED by the
simulator's attitude) and, for the car, wheel speeds at the CAN epochs (the
truth's speed: the odometer's own errors are not modelled).

A row per dataset and pass (all GPS; outages withheld) gives, real and simulated,
the aided horizontal RMS, the outage-end median and the GPS NIS per degree of
freedom (the simulation's: the mean over its seeds; its outage ends pooled over seeds), and their
ratio sim / real. A profile agrees where every ratio is inside
[1/1.5, 1.5]; one below says the simulation is kinder than the real sensors (an
error the profile lacks), one above that it is harsher.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from ..analysis.compare import Track
from ..errors import NavsvcError
from ..types import GnssFix, ImuSample, TruthSample
from .table import print_table, write_json
from .real import Dataset, data_folder, outage_windows, registry, score, stream

PROFILE_OF = {  # real dataset -> its calibrated profile (datasets whose reference is truth or RTK or a pose)
    "ardupilot-00000001": "calibrated-multirotor", "ardupilot-00000002": "calibrated-multirotor",
    "ardupilot-00000004": "calibrated-multirotor", "ardupilot-00000021": "calibrated-multirotor",
    "rtklib-walk": "calibrated-pedestrian", "comma2k19": "calibrated-car",
}
QUICK = ("ardupilot-00000004", "comma2k19")
AGREE = 1.5
METRICS = (("h_rms_aided_m", "aided RMS"), ("outage_end_median_m", "outage end"), ("nis_mean_per_dof", "NIS/dof"))


def reference_file(ds: Dataset, truth, folder: Path) -> Path:
    """The dataset's reference as a ``trajectory.file`` (sitl.recorded), with the simulator's attitude."""
    from sitl.recorded import write_reference

    from ..analysis.calibrate import REFERENCE_NOISE_M, reference_arrays, truth_arrays

    att_t, quat, vel = truth_arrays(truth)
    noise = next((v for k, v in REFERENCE_NOISE_M.items() if ds.reference_name.startswith(k)), 0.05)
    path = folder / f"{ds.name}.npz"
    write_reference(path, reference_arrays(ds.reference, att_t, quat, noise, vel))
    return path


def _mag_field_n(ds: Dataset, truth) -> tuple[float, float, float] | None:
    """The real magnetometer's field in NED (its readings rotated by the simulator's attitude, averaged)."""
    from ..rotation import quat_to_dcm

    # any sample's, not the first's: on ArduPilot 00000002 and 00000021 the first IMU rows come before
    # the compass's first, and a simulation without the magnetometer the real flight has aligns its
    # heading on nothing (ideal sensors on 00000002: 13 resets, NIS 2,500)
    rows = [s for s in ds.imu if s.mag_b is not None]
    if not rows or not truth:
        return None
    tt = np.array([s.time_us for s in truth], np.int64)
    rows = [s for s in rows if s.sensor_id == rows[0].sensor_id][::10]
    out = []
    for s in rows:
        k = int(np.clip(np.searchsorted(tt, s.time_us), 0, len(tt) - 1))
        out.append(quat_to_dcm(np.asarray(truth[k].quat_nb)) @ np.asarray(s.mag_b))
    return tuple(float(x) for x in np.mean(out, axis=0))


def simulate(ds: Dataset, truth, profile: str, seed: int, folder: Path) -> Dataset:
    """The emitter's version of ``ds`` (see the module docstring), on its clock."""
    from sitl.emitter import START_US, Emitter
    from sitl.scenario import load_scenario

    ref = ds.reference
    span = (ref.time_us[-1] - ref.time_us[0]) * 1e-6
    shift = int(ref.time_us[0]) - START_US  # emitter time + shift = the real data's time
    # a drift ramp of the profile runs on the real clock (SITL's, since boot)
    over = {"trajectory": {"kind": "recorded", "file": str(reference_file(ds, truth, folder)), "duration_s": span},
            "imu.gyro_drift_start_s": max(shift, 0) * 1e-6}
    field_n = _mag_field_n(ds, truth)
    if field_n is not None:
        over["imu.mag_field_n_gauss"] = list(field_n)
    em = Emitter(load_scenario(profile, over), seed=seed)
    has_mag = field_n is not None
    imu, gnss, tt, pos, speed = [], [], [], [], []
    for s in em.samples():
        if isinstance(s, ImuSample):
            imu.append(dataclasses.replace(s, time_us=s.time_us + shift, mag_b=s.mag_b if has_mag else None))
        elif isinstance(s, GnssFix):
            gnss.append(dataclasses.replace(s, time_us=s.time_us + shift))
        elif isinstance(s, TruthSample):
            tt.append(s.time_us + shift)
            pos.append((s.lat_rad, s.lon_rad, s.alt_m, math.hypot(s.vel_n[0], s.vel_n[1])))
    tt, pos = np.array(tt, np.int64), np.array(pos)
    inside = (ref.time_us >= tt[0]) & (ref.time_us <= tt[-1])
    epochs = ref.time_us[inside]
    reference = Track(epochs, np.stack([np.interp(epochs, tt, pos[:, k]) for k in range(3)], axis=1))
    for s in ds.speed:
        if tt[0] <= s.time_us <= tt[-1]:
            speed.append(dataclasses.replace(s, speed_m_s=float(np.interp(s.time_us, tt, pos[:, 3]))))
    return Dataset(f"{ds.name} (sim)", ds.vehicle, imu, gnss, reference, f"emitter truth ({profile}, seed {seed})",
                   settings=dict(ds.settings), speed=speed)


def compare(ds: Dataset, sims: list[Dataset]) -> list[dict]:
    """One row per pass (all GPS, outages): real and simulated (mean over seeds) and their ratio."""
    rows = []
    for windows_s in ([], outage_windows(ds.duration_s)):
        w_us = [(ds.start_us + int(a * 1e6), ds.start_us + int(b * 1e6)) for a, b in windows_s]
        real = score(ds, stream(ds, w_us), w_us)
        sim = [score(s, stream(s, w_us), w_us) for s in sims]
        row = {"dataset": ds.name, "outage_s": real["outage_s"], "profile": sims[0].reference_name,
               "seeds": len(sims), "real": {}, "sim": {}, "ratio": {}, "sim_each": {}}
        for key, _ in METRICS:
            r = real.get(key)
            vals = [x.get(key) for x in sim]
            vals = [v for v in vals if v is not None and math.isfinite(v)]
            m = float(np.mean(vals)) if vals else None
            if key == "outage_end_median_m" and vals:  # the median of every seed's ends, not of their medians
                m = float(np.median([math.hypot(d["err_n_m"], d["err_e_m"]) for x in sim for d in x["outage_ends"]]))
            row["real"][key], row["sim"][key], row["sim_each"][key] = r, m, vals
            row["ratio"][key] = m / r if (m is not None and r and math.isfinite(r) and r > 0) else None
        for key in ("end_inside_3sigma_frac", "resets", "good_fixes_rejected_frac"):
            row["real"][key] = real.get(key)
            vals = [x.get(key) for x in sim if x.get(key) is not None]
            row["sim"][key] = float(np.mean(vals)) if vals else None
        judged = {k: v for k, v in row["ratio"].items() if v is not None}
        low = [k for k, v in judged.items() if v < 1 / AGREE]
        high = [k for k, v in judged.items() if v > AGREE]
        row["agree"] = not low and not high if judged else None
        row["verdict"] = ("agrees" if row["agree"] else "nothing to compare" if row["agree"] is None else
                          "; ".join(([f"sim kinder on {', '.join(low)}"] if low else [])
                                    + ([f"sim harsher on {', '.join(high)}"] if high else [])))
        rows.append(row)
    return rows


HEADERS = ["dataset", "outage s", "RMS real", "RMS sim", "x", "end real", "end sim", "x", "NIS real", "NIS sim", "x",
           "agree"]


def _cell(v):
    return "-" if v is None else v


def run(args) -> int:
    from ..analysis.calibrate import load_with_truth

    data = data_folder()
    seeds = args.seeds or (1 if args.quick else 3)
    names = QUICK if args.quick else tuple(PROFILE_OF)
    rows, not_run = [], []
    t0 = time.perf_counter()
    entries = {e.name: e for e in registry()}
    with tempfile.TemporaryDirectory(prefix="simreal-") as tmp:
        for name in names:
            e = entries.get(name)
            p = data / e.path if e else None
            if e is None or e.load is None or not p.exists():
                not_run.append(f"{name}: not in {data}")
                continue
            try:
                ds, truth = load_with_truth(e, p)
                sims = [simulate(ds, truth, PROFILE_OF[name], seed, Path(tmp)) for seed in range(1, seeds + 1)]
            except NavsvcError as exc:
                not_run.append(f"{name}: {exc}")
                continue
            rows.extend(compare(ds, sims))
    table = []
    for r in rows:
        cells = [r["dataset"], r["outage_s"]]
        for key, _ in METRICS:
            cells += [_cell(r["real"][key]), _cell(r["sim"][key]), _cell(r["ratio"][key])]
        table.append(cells + [r["verdict"]])
    print(f"navsvc bench simreal: {seeds} seed(s) per dataset, agreement within {AGREE}x (sim / real)")
    print_table(HEADERS, table)
    for n in not_run:
        print(f"not run: {n}")
    judged = [r for r in rows if r["agree"] is not None]
    met = bool(judged) and all(r["agree"] for r in judged)
    print(f"target (issue 28): sim-to-real within {AGREE}x on every dataset with a reference: "
          f"{'MET' if met else 'NOT MET'} ({sum(bool(r['agree']) for r in judged)}/{len(judged)} rows)")
    total = time.perf_counter() - t0
    print(f"{total:.1f} s")
    write_json(getattr(args, "json", None), {"benchmark": "simreal", "seeds": seeds, "agree_within": AGREE,
                                             "rows": rows, "not_run": not_run, "target_met": met,
                                             "wall_s": round(total, 1)})
    return 0
