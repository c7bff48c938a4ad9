"""``navsvc bench speed``: replay throughput, against the pipeline a user would write, and memory.

1. A `survey` log from the emitter (IMU 200 Hz, GPS 5 Hz; 10 minutes, or 2 with ``--quick``)
   is written as raw MAVLink frames to MCAP (not timed).
2. navsvc replays it end to end: MCAP read, decode, filter, solution at 50 Hz written to MCAP
   (with the rest of a replay's log: Foxglove topics and the filter's inside at 10 Hz, status,
   GNSS and fix reports), and again with no log written, for the stage breakdown.
3. The straightforward pipeline runs on the same log: mcap's reader with its defaults,
   pymavlink ``parse_buffer`` per message, a 15-state filterpy ``KalmanFilter`` predict on every
   IMU sample and update on every fix, a numpy strapdown, the solution at 50 Hz written with
   ``json.dumps`` to an mcap ``Writer``.
4. Peak memory of a replay of a long 400 Hz log, in a child process (streaming: it must not grow
   with the log).

Both throughputs come from the same run, so their ratio is what to compare across machines.
With ``--baseline DIR`` the same log is replayed too by the navsvc of another checkout (DIR: a
``git worktree`` or ``git archive`` of the commit to compare with) and by this one, each in a
child process of its own, in turn: ``baseline_ratio`` is this one's throughput over the
baseline's, both measured the same way in one run.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .table import print_table, write_json
from ..errors import NavsvcError
from ..io.framing import frame_msgid
from ..io.mcaplog import McapLogger


REPEAT = 3
_CHECKOUT = Path(__file__).resolve().parents[2]  # this navsvc's (for --baseline's child processes)


def make_log(path: Path, minutes: float, imu_hz: float | None = None, seed: int = 1) -> int:
    """Write the emitter's `survey` frames to ``path``; returns the number of IMU frames.

    Truth (SIM_STATE) at 10 Hz: a vehicle's log has none, and at the IMU rate it would double
    the messages both pipelines parse.
    """
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    overrides = {"duration_s": minutes * 60.0, "truth": {"rate_hz": 10.0}}
    if imu_hz:
        overrides["imu"] = {"rate_hz": imu_hz}
    em = Emitter(load_scenario("survey", overrides), seed=seed)
    n_imu = 0
    with McapLogger(path, {"navsvc": {"bench": "speed", "scenario": "survey"}}) as log:
        for t, frame in em.frames():
            log.raw(t, frame, "in")
            if frame_msgid(frame) in (26, 27, 105):  # RAW_IMU, SCALED_IMU, HIGHRES_IMU
                n_imu += 1
    return n_imu


def time_navsvc(log: Path, out: Path) -> tuple[float, dict]:
    from ..replay import replay
    t0 = time.perf_counter()
    summary = replay(log, output=out, quiet=True)
    return time.perf_counter() - t0, summary


_BASELINE = """import sys, time
from pathlib import Path
from navsvc.replay import replay
for _ in range(2):  # the first loads (or compiles) its kernels, as the in-process run's first does
    t0 = time.perf_counter()
    replay(Path(sys.argv[1]), output=Path(sys.argv[2]), quiet=True)
print(time.perf_counter() - t0)
"""


def time_child(tree: Path, log: Path, out: Path) -> float:
    """Seconds of a replay of ``log`` by the navsvc at ``tree``, in a child process (its second)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    res = subprocess.run([sys.executable, "-c", _BASELINE, str(log), str(out)], env=env, capture_output=True,
                         text=True, cwd=tree)
    if res.returncode:
        last = (res.stderr.strip().splitlines() or ["no output"])[-1]
        raise NavsvcError(f"--baseline {tree}: its replay failed: {last}")
    return float(res.stdout.split()[-1])


def _baseline(args) -> Path | None:
    """``--baseline``'s checkout, checked before anything is timed."""
    if not getattr(args, "baseline", None):
        return None
    tree = Path(args.baseline).resolve()
    if not (tree / "navsvc" / "replay.py").is_file():
        raise NavsvcError(f"--baseline {tree}: no navsvc checkout there (navsvc/replay.py)")
    return tree


def time_stages(log: Path) -> dict[str, float]:
    """Seconds for the stages, cumulatively: read the log; + decode, filter and outputs (the
    replay's pipeline with no log written)."""
    from ..io.mcapread import LogReader
    from ..replay import _replay_frames
    from ..service import Pipeline, file_frames, load_config
    t0 = time.perf_counter()
    for _ in LogReader(log).raw_frames():
        pass
    t_read = time.perf_counter() - t0
    pipe = Pipeline(load_config(overrides=["output.log_raw=false", "output.log_decoded=false"]), None)
    t0 = time.perf_counter()
    _replay_frames(pipe, file_frames(str(log)), None)
    t_pipe = time.perf_counter() - t0
    return {"read": t_read, "read+pipeline": t_pipe}


def time_straightforward(log: Path, out: Path) -> float:
    """The pipeline a user would write with the same libraries (see the module docstring)."""
    from filterpy.kalman import KalmanFilter
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from pymavlink.dialects.v20 import common as mavlink2

    from ..earth import gravity, lla_to_ned
    from ..rotation import quat_mul, quat_normalize, quat_to_dcm, rotvec_to_quat

    t0 = time.perf_counter()
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    kf = KalmanFilter(dim_x=15, dim_z=6)
    kf.P *= 10.0
    kf.R = np.diag([1.0, 1.0, 4.0, 0.01, 0.01, 0.04])
    kf.H = np.hstack([np.eye(6), np.zeros((6, 9))])
    q = np.array([1.0, 0, 0, 0])
    vel = np.zeros(3)
    pos = np.zeros(3)
    origin = None
    last_t = None
    next_sol = 0
    with open(log, "rb") as fin, open(out, "wb") as fout:
        writer = Writer(fout)
        writer.start()
        sid = writer.register_schema("solution", "jsonschema", b"{}")
        cid = writer.register_channel("/solution", "json", sid)
        for _schema, _channel, message in make_reader(fin).iter_messages():
            for m in mav.parse_buffer(message.data) or []:
                name = m.get_type()
                if name == "RAW_IMU":
                    t = m.time_usec
                    dt = 0.005 if last_t is None else (t - last_t) * 1e-6
                    last_t = t
                    w = np.array([m.xgyro, m.ygyro, m.zgyro]) * 1e-3
                    f = np.array([m.xacc, m.yacc, m.zacc]) * 9.80665e-3
                    q = quat_normalize(quat_mul(q, rotvec_to_quat(w * dt)))
                    acc = quat_to_dcm(q) @ f + np.array([0.0, 0.0, gravity(0.78, 100.0)])
                    vel = vel + acc * dt
                    pos = pos + vel * dt
                    F = np.eye(15)
                    F[0:3, 3:6] = np.eye(3) * dt
                    kf.F = F
                    kf.Q = np.eye(15) * 1e-6
                    kf.predict()
                    if t >= next_sol:
                        next_sol = t + 20_000
                        sol = {"t": t, "pos": (pos - kf.x[:3, 0]).tolist(), "vel": (vel - kf.x[3:6, 0]).tolist()}
                        writer.add_message(cid, t * 1000, json.dumps(sol).encode(), t * 1000)
                elif name == "GPS_RAW_INT" and m.fix_type >= 3:
                    lat, lon, alt = math.radians(m.lat * 1e-7), math.radians(m.lon * 1e-7), m.alt * 1e-3
                    if origin is None:
                        origin = (lat, lon, alt)
                    p = lla_to_ned(lat, lon, alt, origin)
                    cog = math.radians(m.cog * 1e-2)
                    v = m.vel * 1e-2
                    z = np.array([*(pos - p), vel[0] - v * math.cos(cog), vel[1] - v * math.sin(cog), 0.0])
                    kf.update(z)
        writer.finish()
    return time.perf_counter() - t0


def peak_memory_mb(minutes: float, imu_hz: float) -> tuple[float, int]:
    """Peak RSS (MB) of a child process that replays a ``minutes`` long log at ``imu_hz``."""
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "long.mcap"
        n_imu = make_log(log, minutes, imu_hz)
        # VmHWM, not ru_maxrss: the latter keeps the forking parent's peak across exec
        code = ("from pathlib import Path\nfrom navsvc.replay import replay\n"
                f"replay({str(log)!r}, output={str(Path(d) / 'out.mcap')!r}, quiet=True)\n"
                "print([l.split()[1] for l in Path('/proc/self/status').read_text().splitlines()"
                " if l.startswith('VmHWM')][0])")
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        return int(res.stdout.split()[-1]) / 1024.0, n_imu


def _need_filterpy() -> None:
    """The straightforward pipeline is built on filterpy, which navsvc itself does not need."""
    try:
        import filterpy  # noqa: F401
    except ImportError:
        raise NavsvcError("bench speed compares with a filterpy pipeline: "
                          "pip install 'navsvc[bench]' (or pip install filterpy)") from None


def run(args) -> int:
    _need_filterpy()
    baseline = _baseline(args)
    minutes = 2.0 if args.quick else 10.0
    mem_minutes = 5.0 if args.quick else 60.0
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "survey.mcap"
        n_imu = make_log(log, minutes)
        # best of REPEAT, the two pipelines interleaved: the machines are shared, and the
        # fastest run is the one least disturbed by others
        t_nav = t_ref = t_base = t_own = math.inf
        for _ in range(REPEAT):
            t, summary = time_navsvc(log, Path(d) / "navsvc-out.mcap")
            t_nav = min(t_nav, t)
            t_ref = min(t_ref, time_straightforward(log, Path(d) / "ref-out.mcap"))
            if baseline is not None:
                t_own = min(t_own, time_child(_CHECKOUT, log, Path(d) / "own-out.mcap"))
                t_base = min(t_base, time_child(baseline, log, Path(d) / "baseline-out.mcap"))
        runs = [time_stages(log) for _ in range(REPEAT)]
        stages = {k: min(r[k] for r in runs) for k in runs[0]}
    mem_mb, mem_imu = peak_memory_mb(mem_minutes, 400.0)
    nav_rate = n_imu / t_nav
    ref_rate = n_imu / t_ref
    rows = [
        ["navsvc replay", n_imu, t_nav, nav_rate, nav_rate / ref_rate],
        ["straightforward", n_imu, t_ref, ref_rate, 1.0],
    ]
    base_rate = n_imu / t_base if baseline is not None else None
    if base_rate is not None:
        rows.insert(1, [f"baseline replay ({baseline.name})", n_imu, t_base, base_rate, base_rate / ref_rate])
    print(f"bench speed: survey {minutes:g} min, IMU 200 Hz, GPS 5 Hz, truth 10 Hz, solution 50 Hz to MCAP "
          f"(1 core, best of {REPEAT})")
    print_table(["pipeline", "imu msgs", "seconds", "imu msg/s", "ratio"], rows)
    print("where navsvc's time goes (us per IMU message):")
    per = {k: v / n_imu * 1e6 for k, v in stages.items()}
    total = t_nav / n_imu * 1e6
    print_table(["read MCAP", "decode + filter + outputs", "MCAP logging", "total"],
                [[per["read"], per["read+pipeline"] - per["read"], total - per["read+pipeline"], total]])
    print(f"peak memory, replay of a {mem_minutes:g}-minute 400 Hz log ({mem_imu} IMU msgs): {mem_mb:.0f} MB")
    if base_rate is not None:
        print(f"navsvc replay against the baseline's, each in a child process: {t_base / t_own:.2f}x "
              f"({t_own:.2f} s against {t_base:.2f} s)")
    print("targets: >= 100,000 IMU msg/s, >= 5x the straightforward pipeline, < 300 MB for 1 h at 400 Hz")
    write_json(args.json, {
        "benchmark": "speed", "log_minutes": minutes, "imu_messages": n_imu,
        "navsvc_s": t_nav, "navsvc_imu_msgs_per_s": nav_rate,
        "straightforward_s": t_ref, "straightforward_imu_msgs_per_s": ref_rate,
        "ratio": nav_rate / ref_rate,
        "stage_us_per_imu": {k: v / n_imu * 1e6 for k, v in stages.items()},
        "memory_log_minutes": mem_minutes, "memory_imu_hz": 400, "memory_imu_messages": mem_imu,
        "peak_rss_mb": mem_mb, "cpu_count": os.cpu_count(),
        "navsvc_horiz_rms_m": (summary.get("vs_truth") or {}).get("horiz_rms_m"),
        **({"baseline": str(baseline), "baseline_s": t_base, "baseline_imu_msgs_per_s": base_rate,
            "child_s": t_own, "baseline_ratio": t_base / t_own} if base_rate is not None else {}),
    })
    return 0
