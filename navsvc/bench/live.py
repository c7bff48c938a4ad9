"""``navsvc bench live``: navsvc as a live MAVLink component on loopback UDP.

``navsvc run`` is started as its own process, as a user starts it (its MCAP log on,
to a temporary folder), with ``codec.local_position_hz = 0`` (a LOCAL_POSITION_NED
for every IMU sample), and the vehicle link's requests and parameter wait off
(``codec.request_streams``/``read_params``: nobody here answers them). This process
plays a still vehicle to it: RAW_IMU (with a magnetometer, so it aligns), GPS_RAW_INT
at 5 Hz and HEARTBEAT, paced by the wall clock. Measured:

- **latency**: from sending a RAW_IMU to receiving the LOCAL_POSITION_NED it caused
  (matched by its ``time_boot_ms``; a receiving thread stamps each datagram as it comes),
  at 400 Hz, over the aligned samples, with navsvc's log on (as a user runs it) and
  off (``--no-log``: what the log costs); beside it,
  in the same run, a bare pymavlink echo process (mavutil ``udpin`` receiving, sending a
  LOCAL_POSITION_NED for each RAW_IMU) measured the same way: p50 / p99 / max;
- **requests**: a MAV_CMD_REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN) every second during the
  latency run, to its COMMAND_ACK: p50 / max;
- **CPU**: the navsvc process's user + system time at 400 Hz, per cent of one core, with
  the default outputs (LOCAL_POSITION_NED at 50 Hz) and in the latency run (one per sample);
- **rate**: the highest IMU rate of 1, 2, 5, 10, 20 kHz (in that order, stopping at the
  first that loses) held for 20 s with no message lost, with the default outputs, log on
  and off: every frame sent counted in by navsvc (its own summary), none rejected.

- **repeats**: the latency run with the log on again, ``--repeats`` times (default 5,
  ``--quick`` 2), each beside an echo run of its own: p50 / p99 / max, p99 over that echo's,
  the five worst samples with the second of the run they were sent in (a stall at
  alignment, one every second, or one at random tell their causes apart), and the longest
  log chunk close, garbage collection and loop turn navsvc reported (the turn's CPU beside
  its wall time: far less, and the machine held it); the worst repeat's p99 ratio and max.

``--only`` runs some of the sections (``latency``, ``repeats``, ``default``, ``rates``), and
``--set`` is given to every ``navsvc run``; with ``--set codec.realtime_priority=N`` the echo
and this process's vehicle (its sending and receiving threads) run under SCHED_FIFO at that
priority too, so that the instrument and the reference are scheduled as what they measure.
Each repeat gives the machine's load average (1 min) at its end.

Wall-clock figures on a shared machine include other processes' time; run it on a
quiet machine, once (it takes 8-11 minutes; ``--quick``: about two, fewer samples).
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from ..errors import UsageError
from .table import print_table, write_json

IMU_HZ = 400
_MIN_SLEEP_S = 0.0005
RATES_HZ = (1000, 2000, 5000, 10000, 20000)
_ECHO = """
import os, sys
if int(sys.argv[3]):  # navsvc's codec.realtime_priority: the echo scheduled as navsvc is
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[3])))
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as m2
conn = mavutil.mavlink_connection(sys.argv[1], dialect="common", source_system=1, source_component=197)
out = mavutil.mavlink_connection(sys.argv[2], dialect="common", source_system=1, source_component=197)
while True:
    m = conn.recv_match(type="RAW_IMU", blocking=True)
    out.mav.local_position_ned_send(m.time_usec // 1000, 0, 0, 0, 0, 0, 0)
"""


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class _Vehicle:
    """A still vehicle's frames, paced by the wall clock, and the replies' receive times."""

    def __init__(self, rx_port: int):
        from pymavlink.dialects.v20 import common as m2

        self.m2 = m2
        self.mav = m2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        self.rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.rx.bind(("127.0.0.1", rx_port))
        self.parser = m2.MAVLink(None)
        self.parser.robust_parsing = True
        self.priority = 0  # SCHED_FIFO priority of play() (:meth:`played`); 0: the normal policy

    def pack(self, msg) -> bytes:
        f = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return f

    def imu(self, t_us: int) -> bytes:
        return self.pack(self.m2.MAVLink_raw_imu_message(t_us, 0, 0, -1000, 0, 0, 0, 200, 0, 400, 0, 0))

    def gps(self, t_us: int) -> bytes:
        return self.pack(self.m2.MAVLink_gps_raw_int_message(t_us, 3, 448_000_000, 204_000_000, 100_000, 100, 150,
                                                             0, 0, 12, 100_000, 800, 1500, 100))

    def heartbeat(self) -> bytes:
        return self.pack(self.m2.MAVLink_heartbeat_message(2, self.m2.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3))

    def origin_request(self) -> bytes:
        return self.pack(self.m2.MAVLink_command_long_message(1, 197, self.m2.MAV_CMD_REQUEST_MESSAGE, 0, 49.0,
                                                              0, 0, 0, 0, 0, 0))

    def _receive(self, got: list, stop: threading.Event) -> None:
        """A thread of its own, blocked on the socket: each datagram stamped as it arrives."""
        self.rx.settimeout(0.05)
        while not stop.is_set():
            try:
                data = self.rx.recv(65535)
            except (socket.timeout, BlockingIOError):
                continue
            except OSError:
                return
            got.append((time.perf_counter(), data))

    def play(self, dest: tuple, rate_hz: float, seconds: float, *, requests: bool = False) -> dict:
        """Frames at ``rate_hz`` for ``seconds``; returns the sent count and the replies' timings."""
        sent_at: dict[int, float] = {}  # IMU time_boot_ms -> send time
        req_sent: list[float] = []
        got: list = []
        stop = threading.Event()
        rx = threading.Thread(target=self._receive, args=(got, stop), daemon=True)
        rx.start()
        step_us = int(round(1e6 / rate_hz))
        # every frame made before the clock starts: packing them as they go cost this process
        # 5 us each, and its pacing must leave the cores to the process measured
        plan = []  # per IMU sample: (its time_boot_ms, -1 for a request, None for others; frame)
        t_us = 10_000_000
        next_gps = next_hb = next_req = t_us
        for _ in range(int(seconds * rate_hz)):
            group = [((t_us // 1000) & 0xFFFFFFFF, self.imu(t_us))]
            if t_us >= next_gps:
                group.append((None, self.gps(t_us)))
                next_gps += 200_000
            if t_us >= next_hb:
                group.append((None, self.heartbeat()))
                next_hb += 1_000_000
            if requests and t_us >= next_req and t_us > 15_000_000:
                next_req = t_us + 1_000_000
                group.append((-1, self.origin_request()))
            plan.append(group)
            t_us += step_us
        sent = 0
        clock, send = time.perf_counter, self.tx.sendto
        t0 = clock()
        k = 0
        while k < len(plan):
            # asleep until the next IMU frame is due (at least _MIN_SLEEP_S: above 2 kHz the
            # frames go a few at a time, as a router batches them; spinning for exact spacing
            # took a whole core from the process measured), then every frame due by now
            ahead = t0 + k * step_us / 1e6 - clock()
            if ahead > 0:
                time.sleep(max(ahead, _MIN_SLEEP_S))
            now = clock()
            while k < len(plan) and t0 + k * step_us / 1e6 <= now:
                for key, frame in plan[k]:
                    if key is not None:
                        if key < 0:
                            req_sent.append(clock())
                        else:
                            sent_at[key] = clock()
                    send(frame, dest)
                    sent += 1
                k += 1
        time.sleep(1.0)
        stop.set()
        rx.join()
        lat, req, at = [], [], []
        for now, data in got:
            for m in self.parser.parse_buffer(data) or []:
                t = m.get_type()
                if t == "LOCAL_POSITION_NED":
                    s = sent_at.get(m.time_boot_ms)
                    if s is not None:
                        lat.append(now - s)
                        at.append(s - t0)
                elif t == "COMMAND_ACK" and m.command == self.m2.MAV_CMD_REQUEST_MESSAGE and req_sent:
                    req.append(now - req_sent.pop(0))
        return {"sent": sent, "latency_s": np.array(lat), "request_s": np.array(req), "sent_at_s": np.array(at)}

    def played(self, *args, **kw) -> dict:
        """:meth:`play`, its sending and receiving threads under SCHED_FIFO at ``self.priority``
        where that is set (the instrument scheduled as what it measures), as before afterwards."""
        if not self.priority:
            return self.play(*args, **kw)
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
        try:
            return self.play(*args, **kw)  # (its receiving thread, started there, inherits the policy)
        finally:
            os.sched_setscheduler(0, *before)

    def close(self):
        self.tx.close()
        self.rx.close()


def _navsvc(src_port: int, out_port: int, logdir: str | None, every_sample: bool, overrides=()):
    cmd = [sys.executable, "-m", "navsvc", "run", "--source", f"udpin:127.0.0.1:{src_port}",
           "--out", f"udpout:127.0.0.1:{out_port}", "--quiet",
           "--set", "codec.request_streams=false", "--set", "codec.read_params=false"]
    cmd += ["--log", logdir] if logdir is not None else ["--no-log"]
    if every_sample:  # a LOCAL_POSITION_NED for every IMU sample: the latency of each
        cmd += ["--set", "codec.local_position_hz=0"]
    for o in overrides:  # bench live --set: the same run with a setting changed
        cmd += ["--set", o]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_ready(proc, seconds: float = 60.0) -> None:
    """Until the process has its port open (warm-up done): its socket shows in /proc."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"navsvc run ended: {proc.stderr.read()}")
        if any(_link(proc, fd).startswith("socket:") for fd in os.listdir(f"/proc/{proc.pid}/fd")):
            time.sleep(0.3)
            return
        time.sleep(0.1)
    raise RuntimeError("navsvc run did not open its link")


def _link(proc, fd) -> str:
    """What a file descriptor of ``proc`` is ("" for one closed since it was listed)."""
    try:
        return os.readlink(f"/proc/{proc.pid}/fd/{fd}")
    except OSError:
        return ""


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stop(proc) -> str:
    proc.send_signal(signal.SIGINT)
    try:
        out, _err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _err = proc.communicate()
    return out


def _messages_in(summary: str) -> tuple[int, str]:
    m = re.search(r"(\d+) messages in", summary)
    rej = re.search(r"^rejected: (.*)$", summary, re.M)
    return (int(m.group(1)) if m else -1), (rej.group(1) if rej else "?")


def _naps(summary: str) -> int:
    m = re.search(r"read in batches between outputs: (\d+) naps", summary)
    return int(m.group(1)) if m else 0


def _pcts(a: np.ndarray) -> tuple[float, float, float]:
    if len(a) == 0:
        return (float("nan"),) * 3
    return float(np.percentile(a, 50) * 1e3), float(np.percentile(a, 99) * 1e3), float(a.max() * 1e3)


def _chunk_close_ms(summary: str) -> float:
    m = re.search(r"longest chunk close ([\d.]+) ms", summary)
    return float(m.group(1)) if m else float("nan")


def _gc_max_ms(summary: str) -> float:
    m = re.search(r"^garbage collections: .* the longest ([\d.]+) ms", summary, re.M)
    return float(m.group(1)) if m else float("nan")


def _slowest_turn_ms(summary: str) -> tuple[float, float]:
    """navsvc's slowest loop turn: its wall and CPU ms (CPU far below wall: the machine held it)."""
    m = re.search(r"^slowest loop turns \(wall / CPU ms at s of data\): ([\d.]+)/([\d.]+)@", summary, re.M)
    return (float(m.group(1)), float(m.group(2))) if m else (float("nan"), float("nan"))


def _priority(overrides) -> int:
    """The ``codec.realtime_priority`` among ``overrides`` (0: none)."""
    given = [o.split("=", 1)[1] for o in overrides if o.replace(" ", "").startswith("codec.realtime_priority=")]
    return int(given[-1]) if given else 0


def _echo(veh: "_Vehicle", src_port: int, out_port: int, seconds: float, overrides=()) -> dict:
    """The bare pymavlink echo, measured as navsvc is (and scheduled as navsvc is: under
    SCHED_FIFO where ``overrides`` set ``codec.realtime_priority``)."""
    echo = subprocess.Popen([sys.executable, "-c", _ECHO, f"udpin:127.0.0.1:{src_port}",
                             f"udpout:127.0.0.1:{out_port}", str(_priority(overrides))],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    time.sleep(1.5)
    e = veh.played(("127.0.0.1", src_port), IMU_HZ, seconds)
    echo.kill()
    echo.wait()
    return e


WORST_SHOWN = 5  # the latencies of a repeat located in it: when the stalls came


def _repeats(veh: "_Vehicle", src_port: int, out_port: int, logdir: str, seconds: float, n: int,
             overrides=()) -> list[dict]:
    """The latency run with the log on, ``n`` times, each beside an echo run of its own: its
    figures, its ratio to that echo, where its worst samples fell (seconds into the run: a
    stall at alignment, or one every second, tells its cause apart), the longest log chunk
    close navsvc saw, and the machine's load average (1 min) at its end."""
    out = []
    for _ in range(n):
        e50, e99, emax = _pcts(_echo(veh, src_port, out_port, seconds / 2, overrides)["latency_s"])
        proc = _navsvc(src_port, out_port, logdir, True, overrides)
        _wait_ready(proc)
        r = veh.played(("127.0.0.1", src_port), IMU_HZ, seconds)
        load = os.getloadavg()[0]
        summary = _stop(proc)
        l50, l99, lmax = _pcts(r["latency_s"])
        worst = np.argsort(r["latency_s"])[::-1][:WORST_SHOWN]
        out.append({"p50_ms": l50, "p99_ms": l99, "max_ms": lmax, "samples": len(r["latency_s"]),
                    "echo_p99_ms": e99, "echo_max_ms": emax, "p99_over_echo": l99 / e99,
                    "worst_ms_at_s": [[float(r["latency_s"][i] * 1e3), float(r["sent_at_s"][i])] for i in worst],
                    "chunk_close_max_ms": _chunk_close_ms(summary), "gc_max_ms": _gc_max_ms(summary),
                    "slowest_turn_ms": _slowest_turn_ms(summary), "load_1min": load})
    return out


SECTIONS = ("latency", "repeats", "default", "rates")  # bench live --only NAME: those alone


def measure(quick: bool = False, repeats: int | None = None, only=(), overrides=()) -> dict:
    """The sections of :data:`SECTIONS` (``only``: those named), navsvc run with ``overrides``
    (``--set``) in each."""
    seconds = 8.0 if quick else 35.0  # the first ~8 s align; 35 s give >= 10,000 aligned samples at 400 Hz
    repeats = repeats or (2 if quick else 5)
    out_port, src_port = _free_port(), _free_port()
    veh = _Vehicle(out_port)
    veh.priority = _priority(overrides)
    result: dict = {"sections": [s for s in SECTIONS if not only or s in only], "overrides": list(overrides)}
    with tempfile.TemporaryDirectory() as logdir:
        if "latency" in result["sections"]:
            result.update(_latency(veh, src_port, out_port, logdir, seconds, overrides))
        if "repeats" in result["sections"]:
            reps = result["repeats"] = _repeats(veh, src_port, out_port, logdir, seconds, repeats, overrides)
            result.update(worst_repeat_p99_over_echo=max(r["p99_over_echo"] for r in reps),
                          worst_repeat_max_ms=max(r["max_ms"] for r in reps))
        if "default" in result["sections"]:
            result.update(_default_outputs(veh, src_port, out_port, logdir, seconds / 2, overrides))
        if "rates" in result["sections"]:
            result.update(_rates(veh, src_port, out_port, logdir, 3.0 if quick else 20.0, overrides))
    veh.close()
    return result


def _latency(veh: "_Vehicle", src_port: int, out_port: int, logdir: str, seconds: float, overrides) -> dict:
    """The echo, then navsvc with its log and without, one LOCAL_POSITION_NED per sample, with
    the origin requests: latency, requests, CPU, frames lost."""
    result: dict = {}
    e = _echo(veh, src_port, out_port, seconds / 2, overrides)  # the echo, measured the same way in the same run
    e50, e99, emax = _pcts(e["latency_s"])
    for log in (logdir, None):  # as a user runs it (its log on), and without the log
        proc = _navsvc(src_port, out_port, log, True, overrides)
        _wait_ready(proc)
        c0, w0 = _cpu_s(proc.pid), time.monotonic()
        r = veh.played(("127.0.0.1", src_port), IMU_HZ, seconds, requests=True)
        cpu_every = (_cpu_s(proc.pid) - c0) / (time.monotonic() - w0) * 100.0
        n_in, rejected = _messages_in(_stop(proc))
        l50, l99, lmax = _pcts(r["latency_s"])
        q50, _q99, qmax = _pcts(r["request_s"])
        key = "" if log else "nolog_"
        result.update({f"latency_{key}p50_ms": l50, f"latency_{key}p99_ms": l99, f"latency_{key}max_ms": lmax,
                       f"latency_{key}samples": len(r["latency_s"]), f"request_{key}p50_ms": q50,
                       f"request_{key}max_ms": qmax, f"requests_{key}n": len(r["request_s"]),
                       f"cpu_pct_400hz_every_sample_{key}".rstrip("_"): cpu_every,
                       f"lost_400hz_{key}".rstrip("_"): r["sent"] - n_in})
    result.update(echo_p50_ms=e50, echo_p99_ms=e99, echo_max_ms=emax, echo_samples=len(e["latency_s"]),
                  latency_load_1min=os.getloadavg()[0])
    return result


def _default_outputs(veh: "_Vehicle", src_port: int, out_port: int, logdir: str, seconds: float, overrides) -> dict:
    """The default outputs (LOCAL_POSITION_NED at 50 Hz): CPU, and that a frame's output is not
    held back by the naps between them."""
    proc = _navsvc(src_port, out_port, logdir, False, overrides)
    _wait_ready(proc)
    c0, w0 = _cpu_s(proc.pid), time.monotonic()
    r = veh.played(("127.0.0.1", src_port), IMU_HZ, seconds)
    cpu = (_cpu_s(proc.pid) - c0) / (time.monotonic() - w0) * 100.0
    d50, d99, dmax = _pcts(r["latency_s"])
    return {"cpu_pct_400hz": cpu, "latency_default_p50_ms": d50, "latency_default_p99_ms": d99,
            "latency_default_max_ms": dmax, "latency_default_samples": len(r["latency_s"]),
            "naps_400hz": _naps(_stop(proc))}


def _rates(veh: "_Vehicle", src_port: int, out_port: int, logdir: str, rate_s: float, overrides) -> dict:
    """The highest IMU rate of :data:`RATES_HZ` held with no frame lost, log on and off."""
    result: dict = {"rate_seconds": rate_s}
    for log in (logdir, None):
        held = 0
        tried = []
        for rate in RATES_HZ:
            proc = _navsvc(src_port, out_port, log, False, overrides)
            _wait_ready(proc)
            p = veh.played(("127.0.0.1", src_port), rate, rate_s)
            n_in, rejected = _messages_in(_stop(proc))
            lost = p["sent"] - n_in
            tried.append({"rate_hz": rate, "sent": p["sent"], "received": n_in, "lost": lost, "rejected": rejected})
            if lost != 0 or rejected != "none":
                break
            held = rate
        key = "" if log else "_nolog"
        result.update({f"max_rate_hz{key}": held, f"rate_runs{key}": tried})
    return result


def run(args) -> int:
    unknown = [n for n in args.only if n not in SECTIONS]
    if unknown:
        raise UsageError(f"bench live --only {unknown[0]}: expected one of {', '.join(SECTIONS)}")
    r = measure(quick=args.quick, repeats=getattr(args, "repeats", None), only=args.only, overrides=args.set)
    if r["overrides"]:
        print("navsvc run with --set " + " --set ".join(r["overrides"]))
    if "latency" in r["sections"]:
        _print_latency(r)
    if "rates" in r["sections"]:
        for key, what in (("", "with its log"), ("_nolog", "without its log")):
            for t in r["rate_runs" + key]:
                print(f"{what}: {t['rate_hz']:>6} Hz for {r['rate_seconds']:.0f} s: sent {t['sent']}, "
                      f"received {t['received']}, lost {t['lost']}, rejected {t['rejected']}")
            print(f"{what}: highest rate held with no loss: {r['max_rate_hz' + key]} Hz")
    if "default" in r["sections"]:
        print(f"default outputs at {IMU_HZ} Hz ({r['naps_400hz']} naps): p50 / p99 / max "
              f"{r['latency_default_p50_ms']:.2f} / {r['latency_default_p99_ms']:.2f} / "
              f"{r['latency_default_max_ms']:.2f} ms, CPU {r['cpu_pct_400hz']:.1f} % of one core")
    if "repeats" in r["sections"]:
        _print_repeats(r)
    write_json(args.json, r)
    return 0


def _print_latency(r: dict) -> None:
    print_table(["", "p50 ms", "p99 ms", "max ms", "samples"], [
        ["navsvc RAW_IMU -> LOCAL_POSITION_NED", r["latency_p50_ms"], r["latency_p99_ms"], r["latency_max_ms"],
         r["latency_samples"]],
        ["the same, navsvc without its log", r["latency_nolog_p50_ms"], r["latency_nolog_p99_ms"],
         r["latency_nolog_max_ms"], r["latency_nolog_samples"]],
        ["pymavlink echo", r["echo_p50_ms"], r["echo_p99_ms"], r["echo_max_ms"], r["echo_samples"]],
        ["origin request -> COMMAND_ACK", r["request_p50_ms"], float("nan"), r["request_max_ms"], r["requests_n"]],
        ["the same, without the log", r["request_nolog_p50_ms"], float("nan"), r["request_nolog_max_ms"],
         r["requests_nolog_n"]],
    ])
    print(f"CPU at {IMU_HZ} Hz (% of one core) with a LOCAL_POSITION_NED per sample: "
          f"{r['cpu_pct_400hz_every_sample']:.1f}, {r['cpu_pct_400hz_every_sample_nolog']:.1f} without the log; "
          f"lost at {IMU_HZ} Hz: {r['lost_400hz']} / {r['lost_400hz_nolog']}; load average {r['latency_load_1min']:.1f}")


def _print_repeats(r: dict) -> None:
    print(f"the latency run with the log, {len(r['repeats'])} times (each beside an echo run of its own):")
    print_table(["repeat", "load", "p50 ms", "p99 ms", "max ms", "echo p99 ms", "p99/echo", "chunk close ms",
                 "gc max ms", "slowest turn ms (CPU)", "worst (ms at s)"], [
        [k + 1, x["load_1min"], x["p50_ms"], x["p99_ms"], x["max_ms"], x["echo_p99_ms"], x["p99_over_echo"],
         x["chunk_close_max_ms"], x["gc_max_ms"], "{:.1f} ({:.1f})".format(*x["slowest_turn_ms"]),
         " ".join(f"{ms:.1f}@{at:.1f}" for ms, at in x["worst_ms_at_s"])] for k, x in enumerate(r["repeats"])])
    print(f"worst repeat: p99 {r['worst_repeat_p99_over_echo']:.2f}x its echo's, max {r['worst_repeat_max_ms']:.2f} ms")
