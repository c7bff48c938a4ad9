"""``navsvc bench fromlog``: a log flown live (``sim --from``) against the same log replayed.

For each log (the shared ULogs with GPS, played as a PX4, and two ArduPilot ``.BIN``, played
as an ArduPilot), as a user would run them:

- **replay**: ``navsvc replay LOG`` (in this process, its MCAP to a temporary folder);
- **live**: ``navsvc run --source udpin:127.0.0.1:PORT --log live.mcap`` started as its own
  process, then ``navsvc sim --from LOG --autopilot KIND --out udpout:127.0.0.1:PORT`` as
  another, in real time (``--speed``); navsvc learns the vehicle's settings from its
  parameters over MAVLink, as it would from a real one. The run is stopped (SIGTERM) once the
  vehicle has played the log. ``--set`` overrides go to both runs.

Both runs' ``/navsvc/solution`` (aided and prediction) are scored the same way, with
:func:`navsvc.analysis.compare.side_by_side`, against what the log holds: its simulator's
truth where it has one, else the autopilot's estimate (EKF2, EKF3); and live against replay
directly (the difference of the two tracks), which a log without either still has; beside
them, against the truth, the autopilot's own estimate. A row's ratio is live / replay of the horizontal RMS against the reference (the target: at most
1.2). The live track is on the vehicle's boot clock (a ULog's UNIX time less what
``sim --from`` took off it, :attr:`sitl.fromlog.LogFlight.time_shift_us`); it is put back on
the log's clock first.

Wall-clock pacing on a shared machine: a live run loses what a loaded machine drops; its
input counts (``frames``) and the messages the live run received (``in``) are beside the row.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..analysis.compare import Track, compare, side_by_side, track_of
from ..errors import LinkError
from ..io.mcapread import LogReader
from ..types import NavMode
from .table import print_table, write_json

# (file in the data folder, autopilot it is played as); the ULogs without GPS are left out
LOGS = (("px4-sitl/sample_px4_events.ulg", "px4"), ("px4-sitl/sample_log_small.ulg", "px4"),
        ("ardupilot-sitl/00000004.BIN", "ardupilot"), ("ardupilot-sitl/00000006.BIN", "ardupilot"))
QUICK = (LOGS[0],)
TARGET = 1.2
_NAVIGATED = (int(NavMode.AIDED), int(NavMode.PREDICTION))
_START_S = 60.0  # the live run's longest wait to be listening (a loaded machine imports slowly)



def stop_service(proc: subprocess.Popen, timeout_s: float) -> str:
    """Stop a ``navsvc run`` child as Ctrl-C would (SIGTERM: it ends cleanly, writing its summary
    and log) and return what it printed; killed where it has not ended in ``timeout_s``."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.communicate(timeout=timeout_s)[0]
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()[0]

def solution_track(path: Path, shift_us: int = 0) -> Track:
    """The ``/navsvc/solution`` of an MCAP log while navigating, ``shift_us`` added to its times."""
    rows = [(d["time_us"] + shift_us, d["lat_rad"], d["lon_rad"], d["alt_m"])
            for _, _, d in LogReader(path).messages(["/navsvc/solution"]) if d["mode"] in _NAVIGATED]
    if not rows:
        return Track(np.zeros(0, np.int64), np.zeros((0, 3)))
    a = np.array(rows, dtype=float)
    t = np.array([r[0] for r in rows], np.int64)
    keep = np.concatenate(([True], np.diff(t) > 0))
    return Track(t[keep], a[keep, 1:])


def references(path: Path) -> tuple[dict[str, Track], Track | None]:
    """The log's references by source and its truth (what ``replay`` compares with)."""
    from ..replay import open_imported
    from ..types import TruthSample
    log = open_imported(path)
    refs: dict[str, list] = {}
    for r in log.references():
        refs.setdefault(r.source, []).append(r)
    truth = [s for s in log.samples() if isinstance(s, TruthSample)]
    return {k: track_of(v) for k, v in refs.items()}, (track_of(truth) if truth else None)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bound(port: int) -> bool:
    """Whether some process has a UDP socket bound to ``port`` (Linux's /proc/net/udp)."""
    hexport = f":{port:04X}"
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return True  # no way to tell: the start wait below is the only guard
    return any(ln.split()[1].endswith(hexport) for ln in lines if len(ln.split()) > 1)


def _navsvc(*argv: str) -> list[str]:
    return [sys.executable, "-m", "navsvc", *argv]


def fly_live(path: Path, autopilot: str, folder: Path, speed: float = 1.0, overrides=()) -> dict:
    """``navsvc run`` on the log played by ``navsvc sim --from`` over loopback UDP; the live log's
    path, the run's summary lines and the wall time."""
    port = _free_port()
    log = folder / "live.mcap"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    sets = [a for o in overrides for a in ("--set", o)]
    run = subprocess.Popen(_navsvc("run", "--source", f"udpin:127.0.0.1:{port}", "--log", str(log), "--quiet", *sets),
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    sim = played = None
    try:
        t0 = time.monotonic()
        while not _bound(port):
            if run.poll() is not None or time.monotonic() - t0 > _START_S:
                break
            time.sleep(0.1)
        else:
            t_play = time.monotonic()
            sim = subprocess.run(_navsvc("sim", "--from", str(path), "--autopilot", autopilot, "--speed",
                                         f"{speed:g}", "--out", f"udpout:127.0.0.1:{port}"),
                                 capture_output=True, text=True, env=env)
            played = time.monotonic() - t_play
            time.sleep(1.0)  # the last datagrams in
    finally:
        out = stop_service(run, 60.0)
    if sim is None:
        raise LinkError(f"navsvc run did not start listening on udpin:127.0.0.1:{port}: "
                        + " | ".join(out.strip().splitlines()[-3:]))
    if sim.returncode:
        raise LinkError(f"sim --from {path.name} failed: " + " | ".join(sim.stderr.strip().splitlines()[-3:]))
    return {"log": log, "run": out.strip().splitlines(), "sim": sim.stderr.strip().splitlines(),
            "played_s": round(played, 1)}


def _h(c: dict | None) -> float | None:
    return None if not c or not c.get("n") else c["h_rms_m"]


def run_log(path: Path, autopilot: str, folder: Path, speed: float = 1.0, overrides=()) -> dict:
    """One row: the log replayed and flown live, each against the log's reference, and live against replay."""
    from sitl.fromlog import load_flight

    from ..replay import replay
    folder.mkdir(parents=True, exist_ok=True)
    replayed = folder / "replay.mcap"
    t0 = time.perf_counter()
    summary = replay(path, output=replayed, quiet=True, overrides=list(overrides))
    replay_s = time.perf_counter() - t0
    live = fly_live(path, autopilot, folder, speed, overrides)
    refs, truth = references(path)
    against = "truth" if truth is not None else next(iter(refs), None)
    shift = load_flight(path).time_shift_us
    rep_track, live_track = solution_track(replayed), solution_track(live["log"], shift)
    rep = side_by_side(rep_track, refs, truth)
    liv = side_by_side(live_track, refs, truth)
    key = f"navsvc-{against}" if against else None
    r_rms, l_rms = _h(rep.get(key)), _h(liv.get(key))
    between = compare(live_track, rep_track) if len(live_track) and len(rep_track) > 1 else {}
    peer = next((k for k in refs if truth is not None), None)
    return {"log": path.name, "autopilot": autopilot, "reference": against,
            "replay_h_rms_m": r_rms, "live_h_rms_m": l_rms,
            "ratio": (l_rms / r_rms) if r_rms and l_rms is not None else None,
            "peer_h_rms_m": _h(rep.get(f"{peer}-truth")) if peer else None, "peer": peer,
            "live_vs_replay_h_rms_m": _h(between), "live_vs_replay_h_max_m": between.get("h_max_m"),
            "n_replay": len(rep_track), "n_live": len(live_track),
            "replay_in": summary.get("samples"), "replay_s": round(replay_s, 1), "live_played_s": live["played_s"],
            "live_summary": live["run"][:6], "replay_comparison": rep, "live_comparison": liv}


def run(args) -> int:
    from .real import data_folder
    data = Path(args.data) if args.data else data_folder()
    chosen = QUICK if args.quick else LOGS
    if args.only:
        chosen = tuple(e for e in LOGS if any(o in e[0] for o in args.only))
    rows = []
    with tempfile.TemporaryDirectory(prefix="navsvc-fromlog-") as tmp:
        for k, (rel, autopilot) in enumerate(chosen):
            path = data / rel
            if not path.exists():
                print(f"{rel}: not in {data}, left out", file=sys.stderr)
                continue
            rows.append(run_log(path, autopilot, Path(tmp) / str(k), getattr(args, "speed", None) or 1.0, args.set))
    print_table(["log", "as", "reference", "replay h RMS", "live h RMS", "live/replay", "autopilot's",
                 "live-replay RMS", "live-replay max", "n replay/live"],
                [[r["log"], r["autopilot"], r["reference"] or "-", _na(r["replay_h_rms_m"]), _na(r["live_h_rms_m"]),
                  _na(r["ratio"]), f"{r['peer']} {r['peer_h_rms_m']:.3g}" if r["peer_h_rms_m"] is not None else "-",
                  _na(r["live_vs_replay_h_rms_m"]), _na(r["live_vs_replay_h_max_m"]),
                  f"{r['n_replay']}/{r['n_live']}"] for r in rows])
    for r in rows:
        print(f"  {r['log']} live: {' | '.join(r['live_summary'][:3])}")
    scored = [r for r in rows if r["ratio"] is not None]
    met = bool(scored) and all(r["ratio"] <= TARGET for r in scored)
    print(f"live within {TARGET}x of replay on every log with a reference: {'met' if met else 'NOT met'} "
          f"({', '.join(_said(r) for r in scored)})")
    write_json(args.json, {"bench": "fromlog", "target": TARGET, "met": met, "rows": rows})
    return 0 if met else 1


def _said(r: dict) -> str:
    return f"{r['log']} {r['ratio']:.2f}"


def _na(v):
    return "-" if v is None else v
