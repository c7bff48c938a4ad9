"""``navsvc bench soak``: a long survey at full speed, memory sampled, NEES watched for drift.

The emitter streams the run in pieces (sitl.emitter.PIECE_S) and the navigator keeps a
fixed state, so neither should grow with the run: the resident memory is sampled
every ``window`` of simulated time, and the 6-dof NEES (position and velocity,
every second after the first 30 s) and the horizontal error are averaged per
window. Targets (issue 14): memory flat within 10 % after the first window, and no
NEES drift (the last quarter's mean NEES against the first's).

``--hours H`` sets the survey's length (default 24), ``--quick`` makes it 15 min.

``--live``: the real loop instead, :func:`live_soak`: ``navsvc run`` with its log, fed by
``navsvc sim`` over loopback UDP in real time (``--hours``, default 4; ``--quick`` 3 min),
its memory, CPU and log size sampled every 10 min of wall time; the memory's growth is
the slope after the first sample (target, issue 27: under 5 MB per hour over 4 h).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..analysis import metrics
from ..navigator import Navigator
from ..truth import error_at
from ..types import EventKind, GnssFix, ImuSample, TruthSample
from .table import print_table, write_json
from .scenarios import NEES_EVERY_US, SETTLE_US, operator_config

WINDOW_US = 600_000_000  # one row per 10 min of flight
# a reset the data called for: the INS reset to the first fix after an IMU gap too long to bridge
# (the filter's reason says so, as bench real counts it)
JUMP_RESET = "after a time jump"


def rss_mb() -> float:
    """Resident memory of this process now, MB (Linux /proc; nan elsewhere)."""
    return _proc_sample("self")[0]


def soak(hours: float, seed: int = 1, window_us: int = WINDOW_US, scenario: str = "survey") -> dict:
    from sitl.emitter import START_US, Emitter
    from sitl.scenario import load_scenario

    sc = load_scenario(scenario, {"duration_s": hours * 3600.0, "truth.rate_hz": 10.0})
    em = Emitter(sc, seed=seed)
    nav = Navigator(operator_config(sc))
    rows, sol = [], None
    t0 = time.monotonic()
    w_end = None
    nees, h2, n_imu = [], [], 0
    next_nees = None
    for s in em.samples():
        if isinstance(s, ImuSample):
            sol = nav.add_imu(s)
            n_imu += 1
        elif isinstance(s, GnssFix):
            nav.add_gnss(s)
        elif isinstance(s, TruthSample) and sol is not None and sol.time_us == s.time_us:
            if w_end is None:
                w_end = s.time_us + window_us
                next_nees = s.time_us + SETTLE_US
            if s.time_us >= next_nees:
                next_nees += NEES_EVERY_US
                e, _ = error_at(sol.time_us, (sol.lat_rad, sol.lon_rad, sol.alt_m), [s.time_us],
                                [(s.lat_rad, s.lon_rad, s.alt_m)], [s.vel_n])
                err6 = np.concatenate([e, np.subtract(sol.vel_n, s.vel_n)])
                nees.append(float(metrics.nees(err6[None, :], nav.covariance_pos_vel()[None])[0]))
                h2.append(e[0] ** 2 + e[1] ** 2)
            if s.time_us >= w_end:
                rows.append({"t_h": (s.time_us - START_US) / 3.6e9, "rss_mb": rss_mb(),
                             "nees6_mean": float(np.mean(nees)) if nees else math.nan,
                             "h_rms_m": float(math.sqrt(np.mean(h2))) if h2 else math.nan,
                             "wall_s": time.monotonic() - t0, "imu_per_s": n_imu / max(time.monotonic() - t0, 1e-9)})
                nees, h2 = [], []
                w_end += window_us
    if nees:
        rows.append({"t_h": hours, "rss_mb": rss_mb(), "nees6_mean": float(np.mean(nees)),
                     "h_rms_m": float(math.sqrt(np.mean(h2))), "wall_s": time.monotonic() - t0,
                     "imu_per_s": n_imu / max(time.monotonic() - t0, 1e-9)})
    rss = np.array([r["rss_mb"] for r in rows])
    nv = np.array([r["nees6_mean"] for r in rows])
    q = max(1, len(rows) // 4)
    return {"hours": hours, "seed": seed, "scenario": scenario, "windows": rows,
            "rss_first_mb": float(rss[0]) if rss.size else math.nan,
            "rss_max_mb": float(rss.max()) if rss.size else math.nan,
            "rss_growth_pct": float(100 * (rss.max() - rss[0]) / rss[0]) if rss.size else math.nan,
            "nees_first_quarter": float(np.mean(nv[:q])) if nv.size else math.nan,
            "nees_last_quarter": float(np.mean(nv[-q:])) if nv.size else math.nan,
            "wall_s": time.monotonic() - t0, "resets": nav.resets}


def run(args) -> int:
    if args.live:
        return run_live(args)
    hours = args.hours if args.hours is not None else (0.25 if args.quick else 24.0)
    r = soak(hours, window_us=WINDOW_US if hours >= 1 else 60_000_000)
    print(f"navsvc bench soak: {hours:g} h of {r['scenario']} (seed {r['seed']}) in {r['wall_s']:.0f} s; "
          f"memory {r['rss_first_mb']:.0f} MB after the first window, {r['rss_max_mb']:.0f} MB at most "
          f"(+{r['rss_growth_pct']:.1f} %; target <= 10 %); NEES6 {r['nees_first_quarter']:.2f} in the first "
          f"quarter, {r['nees_last_quarter']:.2f} in the last; {r['resets']} resets")
    cols = [("t_h", "t h"), ("rss_mb", "RSS MB"), ("nees6_mean", "NEES6"), ("h_rms_m", "h rms m"),
            ("wall_s", "wall s"), ("imu_per_s", "IMU/s")]
    print_table([h for _, h in cols], [[w[k] for k, _ in cols] for w in r["windows"]])
    write_json(args.json, {"benchmark": "soak", **r})
    return 0


def _proc_sample(pid: int | str) -> tuple[float, float]:
    """(resident MB, CPU seconds so far) of process ``pid`` ("self": this one; Linux /proc, nan
    elsewhere)."""
    import os
    try:
        with open(f"/proc/{pid}/statm") as f:
            rss = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return math.nan, math.nan
    return rss, cpu


def _sample_live(nav, log, seconds: float, window_s: float, rows: list) -> float:
    """From now (the service started, :func:`_await_log`: its start is not soaked), its resident
    memory, CPU and log size every ``window_s`` of wall time for ``seconds``, appended to ``rows``
    as they come, with the machine's load average; the wall time the soak started at."""
    import os
    t0 = time.monotonic()
    next_at = t0 + min(window_s, seconds)
    while time.monotonic() - t0 < seconds and nav.poll() is None:
        time.sleep(max(0.0, min(next_at, t0 + seconds) - time.monotonic()))
        rss, cpu = _proc_sample(nav.pid)
        wall = time.monotonic() - t0
        size = sum(f.stat().st_size for f in log.parent.glob("soak*.mcap"))
        rows.append({"t_h": wall / 3600.0, "rss_mb": rss, "cpu_pct": 100.0 * cpu / wall if wall > 0 else math.nan,
                     "log_mb": size / 1e6, "load": os.getloadavg()[0]})
        next_at += window_s
    return t0


def _await_log(nav, log, limit_s: float) -> None:
    """Until ``nav`` has opened its ``log`` (which it does once its link listens and its kernels
    are compiled: a cold numba cache takes a minute or two on a loaded machine), at most
    ``limit_s``. The emitter starts after it: started beside it, its first minutes went to a
    port nobody read, and the service aligned in flight."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end and nav.poll() is None and not (log.exists() and log.stat().st_size > 0):
        time.sleep(0.2)


def _read_back(log) -> tuple[dict, list[dict], int]:
    """From the soaked service's log: its summary, each reset (time and reason) and how many
    times the vehicle client said the IMU had gone silent (2 s or more of wall time)."""
    from ..io.mcapread import LogReader

    summary, resets, stalls = {}, [], 0
    if not log.exists():
        return summary, resets, stalls
    for topic, t, m in LogReader(log).messages(["/navsvc/summary", "/navsvc/event", "/log"]):
        if topic == "/navsvc/summary":
            summary = m
        elif topic == "/navsvc/event" and m.get("kind") == EventKind.RESET.value:
            resets.append({"t_s": t * 1e-6, "why": m.get("text", "")})
        elif topic == "/log" and str(m.get("message", "")).startswith("no IMU data for"):
            stalls += 1
    return summary, resets, stalls


def live_soak(hours: float, window_s: float = 600.0, scenario: str = "survey", folder: str | None = None) -> dict:
    """``navsvc run`` with its log, fed over loopback UDP by ``navsvc sim`` in real time, for
    ``hours`` from its first log bytes: its resident memory, CPU and log size sampled every
    ``window_s`` of wall time;
    at the end it is stopped (SIGTERM) and its summary read from its log (accuracy against
    the emitter's truth, the share of it inside 3 sigma)."""
    import os
    import signal
    import socket
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    def port() -> int:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    tmp = tempfile.TemporaryDirectory(prefix="navsvc-soak-") if folder is None else None
    where = Path(folder or tmp.name)
    log = where / "soak.mcap"
    p_in = port()
    seconds = hours * 3600.0
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    nav = subprocess.Popen([sys.executable, "-m", "navsvc", "run", "--source", f"udpin:127.0.0.1:{p_in}", "--log",
                            str(log), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    _await_log(nav, log, 300.0)
    sim = subprocess.Popen([sys.executable, "-m", "navsvc", "sim", "--scenario", scenario, "--duration",
                            str(seconds + 130.0), "--out", f"udpout:127.0.0.1:{p_in}", "--quiet"], **quiet)
    rows = []
    t0 = time.monotonic()
    try:
        t0 = _sample_live(nav, log, seconds, window_s, rows)
    finally:
        sim.terminate()
        nav.send_signal(signal.SIGTERM)
        out = nav.communicate(timeout=120)[0]
        sim.wait(30)
    summary, resets, stalls = _read_back(log)
    if tmp is not None:
        tmp.cleanup()
    slope, first_mb, last_mb = _rss_trend(rows)
    acc = summary.get("vs_truth", {})
    rejected = summary.get("rejected", {})
    return {"hours": hours, "scenario": scenario, "windows": rows, "rss_slope_mb_per_h": slope,
            "rss_first_mb": first_mb, "rss_last_mb": last_mb,
            "horiz_rms_m": acc.get("horiz_rms_m", math.nan), "inside_3sigma": acc.get("inside_3sigma", math.nan),
            "resets": summary.get("fixes", {}).get("reset", 0), "reset_events": resets,
            "resets_unexplained": sum(JUMP_RESET not in r["why"] for r in resets),
            "socket_drops": rejected.get("link:socket_drops", 0), "imu_time_jumps": rejected.get("filter:imu: time jump", 0),
            "imu_silences": stalls,
            "exit": nav.returncode,
            "wall_s": time.monotonic() - t0, "stdout_tail": out.strip().splitlines()[-3:] if out else []}


def _rss_trend(rows: list[dict]) -> tuple[float, float, float]:
    """(MB per hour after the first sample, by least squares; the first and the last sample's MB)
    of memory samples ``rows`` (``t_h``, ``rss_mb``); NaN where there are too few."""
    t = np.array([r["t_h"] for r in rows])
    rss = np.array([r["rss_mb"] for r in rows])
    later = t > t[0] if t.size else t
    slope = float(np.polyfit(t[later], rss[later], 1)[0]) if later.sum() >= 2 else math.nan
    return slope, float(rss[0]) if rss.size else math.nan, float(rss[-1]) if rss.size else math.nan


class DataClock:
    """A monotonic clock in seconds that the fed frames move (the live loop's wall clock)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


class _FedLink:
    """The emitter's frames as a vehicle's datagrams, each due at its own time on ``clock``: what is
    due comes at once (64 a call), and a wait moves the clock to the next frame, as a socket's
    would. Every ``every_us`` of data, ``on_mark(hours of data)`` (the memory samples)."""

    datagrams = True
    name = "udp"

    def __init__(self, frames, clock: DataClock, every_us: int, on_mark):
        self._frames = iter(frames)
        self._next = next(self._frames, None)
        self._clock = clock
        self._t0 = None if self._next is None else self._next[0]
        self._every = every_us
        self._mark = every_us
        self._on_mark = on_mark

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        clock, nxt = self._clock, self._next
        if nxt is None:
            clock.now += timeout_s
            return []
        due = (nxt[0] - self._t0) * 1e-6
        if due > clock.now:
            clock.now = min(due, clock.now + timeout_s)
        out = []
        while nxt is not None and (nxt[0] - self._t0) * 1e-6 <= clock.now and len(out) < 64:
            out.append(nxt[1])
            if nxt[0] - self._t0 >= self._mark:
                self._on_mark(self._mark / 3.6e9)
                self._mark += self._every
            nxt = next(self._frames, None)
        self._next = nxt
        return out

    def send(self, data: bytes) -> None:
        pass  # the emitter asks and answers nothing

    @property
    def eof(self) -> bool:
        return self._next is None

    def close(self) -> None:
        pass


def fast_live_soak(hours: float, every_h: float = 0.5, scenario: str = "survey", folder: str | None = None,
                   seed: int = 1, trace: bool = False) -> dict:
    """The live loop of ``navsvc run`` (:func:`navsvc.service.run` on a link: the vehicle client,
    the naps, the log) on ``hours`` of the emitter's ``scenario`` as datagrams, on a clock that
    follows the data instead of the wall's, as fast as it goes, in this process: its resident
    memory every ``every_h`` hours of data, and with ``trace`` the Python heap's (tracemalloc,
    which slows the run two to three times) and the ten sources that grew most from the first
    sample to the last (``grew``: file:line and MB)."""
    import tempfile
    import tracemalloc
    from pathlib import Path

    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario

    from ..service import load_config, run

    tmp = tempfile.TemporaryDirectory(prefix="navsvc-soak-fast-") if folder is None else None
    log = Path(folder or tmp.name) / "soak.mcap"
    rows: list[dict] = []
    t0, c0 = time.monotonic(), time.process_time()
    snaps = []

    def mark(data_h: float) -> None:
        heap = math.nan
        if trace:
            heap = tracemalloc.get_traced_memory()[0] / 1e6
            snaps[1:] = [tracemalloc.take_snapshot()]
        rows.append({"t_h": data_h, "rss_mb": rss_mb(), "heap_mb": heap,
                     "log_mb": sum(f.stat().st_size for f in log.parent.glob("soak*.mcap")) / 1e6,
                     "wall_s": time.monotonic() - t0, "cpu_s": time.process_time() - c0})

    frames = Emitter(load_scenario(scenario, {"duration_s": hours * 3600.0 + 1.0}), seed=seed).frames()
    clock = DataClock()
    link = _FedLink(frames, clock, round(every_h * 3.6e9), mark)
    if trace:
        tracemalloc.start()
        snaps.append(tracemalloc.take_snapshot())
    try:
        summary = run(load_config(), in_link=link, out_links=[], log=str(log), quiet=True, fast=True,
                      clock=clock, sleep=clock.sleep)
    finally:
        if trace:
            tracemalloc.stop()
    grew = _grew(snaps)
    log_mb = sum(f.stat().st_size for f in log.parent.glob("soak*.mcap")) / 1e6
    if tmp is not None:
        tmp.cleanup()
    slope, first_mb, last_mb = _rss_trend(rows)
    acc = summary.get("vs_truth", {})
    return {"hours": hours, "scenario": scenario, "windows": rows, "rss_slope_mb_per_data_h": slope,
            "rss_first_mb": first_mb, "rss_last_mb": last_mb, "log_mb": log_mb,
            "horiz_rms_m": acc.get("horiz_rms_m", math.nan), "inside_3sigma": acc.get("inside_3sigma", math.nan),
            "resets": summary.get("fixes", {}).get("reset", 0), "wall_s": time.monotonic() - t0,
            "cpu_s": time.process_time() - c0, "grew": grew}


def _grew(snaps: list) -> list[dict]:
    """The ten sources whose traced memory grew most from the first snapshot to the last."""
    if len(snaps) < 2:
        return []
    return [{"where": f"{d.traceback[0].filename}:{d.traceback[0].lineno}", "mb": d.size_diff / 1e6}
            for d in snaps[-1].compare_to(snaps[0], "lineno")[:10]]


def run_fast_live(args, hours: float) -> int:
    r = fast_live_soak(hours, every_h=0.5 if hours >= 2 else max(hours / 8, 1 / 60))
    print(f"navsvc bench soak --live --fast: the live loop with its log on {hours:g} h of the emitter's survey on a "
          f"clock that follows the data, in {r['wall_s']:.0f} s ({r['cpu_s']:.0f} s of CPU): memory "
          f"{r['rss_first_mb']:.0f} MB at the first sample, {r['rss_last_mb']:.0f} MB at the last, growth "
          f"{r['rss_slope_mb_per_data_h']:.1f} MB per hour of data after the first (target < 5 MB/h over 4 h); "
          f"log {r['log_mb']:.0f} MB; horizontal RMS {r['horiz_rms_m']:.2f} m, {r['inside_3sigma']:.0%} inside "
          f"3 sigma, {r['resets']} resets")
    cols = [("t_h", "data h"), ("rss_mb", "RSS MB"), ("log_mb", "log MB"), ("wall_s", "wall s"), ("cpu_s", "CPU s")]
    print_table([h for _, h in cols], [[w[k] for k, _ in cols] for w in r["windows"]])
    write_json(args.json, {"benchmark": "soak-live-fast", **r})
    return 0


def run_live(args) -> int:
    hours = args.hours if args.hours is not None else (0.05 if args.quick else 4.0)
    if getattr(args, "fast", False):
        return run_fast_live(args, hours)
    window = 600.0 if hours >= 2 else max(30.0, hours * 3600.0 / 18)
    r = live_soak(hours, window_s=window)
    print(f"navsvc bench soak --live: navsvc run with its log on the emitter over UDP for {hours:g} h "
          f"({r['wall_s']:.0f} s): memory {r['rss_first_mb']:.0f} MB at the first sample, {r['rss_last_mb']:.0f} MB "
          f"at the last, growth {r['rss_slope_mb_per_h']:.1f} MB/h after the first (target < 5 MB/h over 4 h); "
          f"horizontal RMS {r['horiz_rms_m']:.2f} m, {r['inside_3sigma']:.0%} inside 3 sigma, {r['resets']} resets "
          f"({r['resets'] - r['resets_unexplained']} after an IMU time jump: {r['imu_time_jumps']} time jumps, "
          f"{r['socket_drops']} datagrams dropped by the socket, {r['imu_silences']} IMU silences of 2 s or more)")
    for e in r["reset_events"]:
        if JUMP_RESET not in e["why"]:
            print(f"  reset at {e['t_s']:.1f} s: {e['why']}")
    cols = [("t_h", "t h"), ("rss_mb", "RSS MB"), ("cpu_pct", "CPU %"), ("log_mb", "log MB"), ("load", "load")]
    print_table([h for _, h in cols], [[w[k] for k, _ in cols] for w in r["windows"]])
    write_json(args.json, {"benchmark": "soak-live", **r})
    return 0
