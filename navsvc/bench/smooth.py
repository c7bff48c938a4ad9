"""``navsvc bench smooth``: what ``replay --smooth`` costs on a long flight, against the replay.

The emitter's `survey` with its IMU at 400 Hz (one hour; ``--quick``: three minutes; ``--hours``
sets it) is written to an MCAP as ``navsvc sim --fast`` writes it, then replayed twice, each in a
fresh process: ``navsvc replay FLIGHT.mcap`` and ``navsvc replay FLIGHT.mcap --smooth``. Per run:
the wall and CPU time, the peak resident memory (the process's, from the kernel), and for the
smoothed run the checkpoints it wrote to disk and the epochs it smoothed.

Issue 29's targets: with the smoother the process stays under 500 MB for an hour at 400 Hz, and
takes at most twice the time of the replay alone (the ratio of CPU times: wall times on a shared
machine include other processes' time; both are reported). ``--repeats N`` runs N pairs in turn
(replay, replay --smooth, then replay --smooth, replay, ...) and compares the sums, so that a
load on the machine that changes over the runs weighs on both kinds alike.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .table import print_table, write_json

IMU_HZ = 400
TARGET_MB = 500.0
TARGET_RATIO = 2.0


def make_flight(path: Path, seconds: float) -> float:
    """The survey at ``IMU_HZ`` for ``seconds`` into ``path`` (``navsvc sim --fast``); its wall time."""
    t0 = time.perf_counter()
    _navsvc("sim", "--scenario", "survey", "--set", f"imu.rate_hz={IMU_HZ}", "--set", "truth.rate_hz=10",
            "--duration", f"{seconds:g}", "--fast", "--quiet", "--out", str(path))
    return time.perf_counter() - t0


def time_replay(flight: Path, out: Path, smooth: bool) -> dict:
    """One ``navsvc replay`` of ``flight`` in its own process: wall and CPU time, peak memory."""
    args = ["replay", str(flight), "-o", str(out), "--quiet"] + (["--smooth"] if smooth else [])
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "navsvc", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=_env())
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    out_text, err_text = proc.communicate()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"navsvc {' '.join(args)} failed: {err_text.decode(errors='replace').strip()[-400:]}")
    row = {"run": "replay --smooth" if smooth else "replay", "wall_s": round(wall, 2),
           "cpu_s": round(usage.ru_utime + usage.ru_stime, 2), "max_rss_mb": round(usage.ru_maxrss / 1024.0, 1)}
    if smooth:
        from ..io.mcapread import LogReader
        summary = next(m for _t, _topic, m in LogReader(out).messages(["/navsvc/summary"]))
        row.update(epochs=summary["smoother"]["epochs"], segments=summary["smoother"]["segments"],
                   checkpoint_mb=summary["smoother"]["checkpoint_mb"])
    return row


def _navsvc(*args: str) -> None:
    done = subprocess.run([sys.executable, "-m", "navsvc", *args], capture_output=True, env=_env())
    if done.returncode != 0:
        raise RuntimeError(f"navsvc {' '.join(args)} failed: {done.stderr.decode(errors='replace').strip()[-400:]}")


def _env() -> dict:
    """This process's environment, with this checkout first on the path of the children."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def run(args) -> int:
    hours = args.hours if args.hours is not None else (0.05 if args.quick else 1.0)
    seconds = hours * 3600.0
    pairs = max(1, getattr(args, "repeats", None) or 1)
    runs: dict[bool, list[dict]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as d:
        flight = Path(d) / "survey.mcap"
        made_s = make_flight(flight, seconds)
        # pairs in turn, replay first then last (ABBA...): a load on the machine that grows or
        # shrinks over the runs weighs on both alike
        for k in range(pairs):
            for smooth in ((False, True) if k % 2 == 0 else (True, False)):
                runs[smooth].append(time_replay(flight, Path(d) / f"{k}-{smooth}.mcap", smooth=smooth))
    plain, smoothed = (_total(runs[False]), _total(runs[True]))
    ratio_cpu = smoothed["cpu_s"] / plain["cpu_s"]
    ratio_wall = smoothed["wall_s"] / plain["wall_s"]
    mem_ok = smoothed["max_rss_mb"] < TARGET_MB
    time_ok = ratio_cpu <= TARGET_RATIO
    print(f"bench smooth: survey {seconds / 60:g} min at {IMU_HZ} Hz ({seconds * IMU_HZ:,.0f} IMU samples; "
          f"made in {made_s:.0f} s), each run in its own process, {pairs} pair(s) in turn")
    print_table(["run", "wall s", "CPU s", "peak MB", "epochs", "checkpoints MB"],
                [[r["run"], r["wall_s"], r["cpu_s"], r["max_rss_mb"], r.get("epochs", ""), r.get("checkpoint_mb", "")]
                 for r in runs[False] + runs[True]])
    print(f"target: peak memory < {TARGET_MB:g} MB: {smoothed['max_rss_mb']:.0f} MB: {'met' if mem_ok else 'MISSED'}; "
          f"time <= {TARGET_RATIO:g}x the replay: {ratio_cpu:.2f}x CPU ({ratio_wall:.2f}x wall): "
          f"{'met' if time_ok else 'MISSED'}")
    write_json(args.json, {"benchmark": "smooth", "hours": hours, "imu_hz": IMU_HZ, "cpu_count": os.cpu_count(),
                           "target_mb": TARGET_MB, "target_ratio": TARGET_RATIO, "pairs": pairs,
                           "runs": runs[False] + runs[True],
                           "ratio_cpu": round(ratio_cpu, 3), "ratio_wall": round(ratio_wall, 3),
                           "memory_met": mem_ok, "time_met": time_ok})
    return 0


def _total(rows: list[dict]) -> dict:
    """The runs of one kind together: times summed, the peak memory the largest."""
    return {"wall_s": sum(r["wall_s"] for r in rows), "cpu_s": sum(r["cpu_s"] for r in rows),
            "max_rss_mb": max(r["max_rss_mb"] for r in rows)}
