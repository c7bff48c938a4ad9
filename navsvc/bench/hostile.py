"""``navsvc bench hostile``: issue 27's probes over loopback UDP against ``navsvc run``.

Each probe is run as the issue measured it: ``navsvc run --source udpin:... --out udpout:...``
started as its own process with its log (defaults otherwise: it asks for streams and
parameters, which nobody here answers), and this process playing the vehicle to it: the
emitter's survey (seed 3), one frame per datagram, paced by the wall clock, with the probe's
frames mixed in by the same sending loop. At the end the run is stopped (SIGTERM) and read
back from its log (summary, events, ``/navsvc/error``); the positions it sent are stamped as
they arrive on the output port.

| probe | what is mixed in |
|---|---|
| ``clean`` | nothing: the baseline |
| ``flood_other`` | RAW_IMU of sysid 7 (no HEARTBEAT) as fast as the loop sends, 10 s from 15 s |
| ``flood_own`` | copies of the vehicle's own first 15 s as fast as the loop sends, 10 s from 20 s |
| ``boot_burst`` | its first 0.3 s re-sent at once at 20 s and at 30 s |
| ``early_0.1/0.3/0.5`` | one RAW_IMU at 20 s stamped that much ahead |
| ``param_nan``, ``param_1e30`` | one unsigned PARAM_VALUE from the vehicle's id at 1 s (``COMPASS_DEC=nan``, ``GPS_POS1_X=1e30``), inside the parameter wait |
| ``control`` | SET_MESSAGE_INTERVAL(-1) of LOCAL_POSITION_NED and HEARTBEAT from sysid 255 on the vehicle link at 15 s, then reboot, mode, calibration and set home |
| ``silence_60`` | nothing sent from 20 s to 80 s (the vehicle's clock runs on) |

Beside them, ``mavproxy`` (item 7: ArduPilot SITL's 00000004 played by ``sim --from
--autopilot ardupilot``, which obeys stream requests, direct and through MAVProxy, whose own
REQUEST_DATA_STREAM(ALL, 4 Hz) comes every 15 s) and ``kill9`` (item 10: ``navsvc run``
killed with SIGKILL just after a position it sent; the log's last solution against it).

Per probe: data time against the stream's, resets, clock reboots and jumps, vehicle switches,
samples stale, the horizontal RMS against the emitter's truth and its ratio to ``clean``'s, the
longest wall-time gap between two positions while the vehicle sends. The issue's targets
(items 1-5): data time within 1.05x, no reset, no clock reboot, error within 2x the clean
run's, positions never stopped more than 1 s; 7: within 1.1x of direct, no reset; 8: no
position in the 5 s after the silence more than 3 sigma off (per horizontal axis); 10: at most
0.1 s of log lost. ``--set KEY=VALUE`` goes to each probe's ``navsvc run``; ``--only NAME`` runs the probes whose name contains NAME (``clean`` always,
where a ratio needs it); ``--repeats N`` repeats each. Real time: about 20 minutes in all, on a
shared machine its figures include the others' load (the load average is beside each row).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..io.mcapread import LogReader
from ..types import EventKind
from .fromlog import stop_service
from .soak import _await_log, _proc_sample
from .table import print_table, write_json

STREAM_S = 45.0
SILENCE = (20.0, 80.0)  # the silence probe's quiet window, s of the stream
SILENCE_STREAM_S = 100.0
_LOCAL_POSITION_NED = 32


@dataclass
class Probe:
    """What the sending loop mixes into the vehicle's stream: frames at a time (``at``, each a
    list sent at once), floods (``(start_s, end_s, frames)`` cycled as fast as the loop goes),
    a quiet window."""
    name: str
    item: str
    stream_s: float = STREAM_S
    at: dict[float, list[bytes]] = field(default_factory=dict)
    floods: list[tuple[float, float, list[bytes]]] = field(default_factory=list)
    quiet: tuple[float, float] | None = None
    router: bool = False  # sent through MAVProxy (its defaults) instead of straight to navsvc


def _mav(sysid: int, compid: int):
    from pymavlink.dialects.v20 import common as m2
    return m2, m2.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def restamped(frame: bytes, ahead_us: int) -> bytes:
    """A RAW_IMU ``frame`` as its sender would send it stamped ``ahead_us`` later."""
    m2, mav = _mav(frame[5], frame[6])
    m = mav.parse_buffer(frame)[0]
    return m2.MAVLink_raw_imu_message(m.time_usec + ahead_us, m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro,
                                      m.xmag, m.ymag, m.zmag, m.id, m.temperature).pack(mav)


def _frames(seconds: float, sysid: int = 1) -> list[tuple[int, bytes]]:
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    return list(Emitter(load_scenario("survey", {"duration_s": seconds}), seed=3, sysid=sysid).frames())


def probes(frames: list[tuple[int, bytes]]) -> list[Probe]:
    """Issue 27's probes of items 1-6 and 8 on the survey's ``frames``."""
    m2, vehicle = _mav(1, 1)
    _, gcs = _mav(255, 190)
    other = [f for t, f in _frames(10.0, sysid=7) if f[7] == 27]
    first15 = [f for t, f in frames if t < 15_000_000]
    boot = [f for t, f in frames if t < 300_000]
    imu20 = next(f for t, f in frames if f[7] == 27 and t >= 20_000_000)
    out = [Probe("clean", "-"), Probe("flood_other", "1", floods=[(15.0, 25.0, other)]),
           Probe("flood_own", "2", floods=[(20.0, 30.0, first15)]),
           Probe("boot_burst", "3", at={20.0: boot, 30.0: boot})]
    out += [Probe(f"early_{s:g}", "4", at={20.0: [restamped(imu20, round(s * 1e6))]}) for s in (0.1, 0.3, 0.5)]
    for name, value in (("COMPASS_DEC", math.nan), ("GPS_POS1_X", 1e30)):
        pv = m2.MAVLink_param_value_message(name.encode(), value, m2.MAV_PARAM_TYPE_REAL32, 1, 0).pack(vehicle)
        out.append(Probe(f"param_{'nan' if math.isnan(value) else '1e30'}", "5", at={1.0: [pv]}))
    cmds = [m2.MAVLink_command_long_message(1, 197, m2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg, -1, 0, 0, 0, 0, 0)
            for msg in (_LOCAL_POSITION_NED, 0)]
    cmds += [m2.MAVLink_command_long_message(1, 197, c, 0, 1, 0, 0, 0, 0, 0, 0)
             for c in (m2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, m2.MAV_CMD_DO_SET_MODE,
                       m2.MAV_CMD_PREFLIGHT_CALIBRATION, m2.MAV_CMD_DO_SET_HOME)]
    out.append(Probe("control", "6", at={15.0: [c.pack(gcs) for c in cmds]}))
    out.append(Probe("silence_60", "8", stream_s=SILENCE_STREAM_S, quiet=SILENCE))
    out.append(Probe("mavproxy_fwd", "7", router=True))
    return out


class _Ear:
    """A UDP socket read by a thread: (wall time, message) of every MAVLink message it gets."""

    def __init__(self, sock: socket.socket):
        self.sock, self.got, self._stop = sock, [], threading.Event()
        _, self._mav = _mav(255, 190)
        self._mav.robust_parsing = True
        self._th = threading.Thread(target=self._loop, daemon=True)
        self._th.start()

    def _loop(self) -> None:
        self.sock.settimeout(0.2)
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            now = time.monotonic()
            try:
                msgs = self._mav.parse_buffer(data) or []
            except Exception:  # a frame pymavlink cannot read is not what is measured here
                continue
            self.got.extend((now, m) for m in msgs)

    def close(self) -> None:
        self._stop.set()
        self._th.join(2)
        self.sock.close()

    def of(self, kind: str) -> list:
        return [(t, m) for t, m in self.got if m.get_type() == kind]


def _send(tx: socket.socket, to, frames, probe: Probe, stop: threading.Event) -> dict:
    """The vehicle's ``frames`` at their times from now, ``probe``'s mixed in; what was sent."""
    t0 = time.monotonic()
    at = dict(probe.at)
    floods = [(a, b, fl, [0]) for a, b, fl in probe.floods]
    sent = {"genuine": 0, "extra": 0, "t0": t0}
    for t_us, f in frames:
        t = t_us / 1e6
        if stop.is_set():
            break
        if probe.quiet and probe.quiet[0] <= t < probe.quiet[1]:
            continue
        while (wait := t0 + t - time.monotonic()) > 0:
            flood = next((x for x in floods if x[0] <= time.monotonic() - t0 < x[1]), None)
            if flood is None:
                time.sleep(wait)
                break
            fl, i = flood[2], flood[3]
            for _ in range(64):
                tx.sendto(fl[i[0] % len(fl)], to)
                i[0] += 1
            sent["extra"] += 64
        tx.sendto(f, to)
        sent["genuine"] += 1
        for a in [a for a in at if t >= a]:
            for g in at.pop(a):
                tx.sendto(g, to)
                sent["extra"] += 1
    sent["end"] = time.monotonic()
    return sent


def _navsvc(*argv: str) -> list[str]:
    return [sys.executable, "-m", "navsvc", *argv]


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _mavproxy(master: int, out: int, folder: Path):
    """MAVProxy (its defaults: REQUEST_DATA_STREAM(ALL, 4 Hz) to the vehicle every 15 s) between
    a vehicle sending to ``master`` and ``out``; None where it is not installed."""
    import shutil
    exe = shutil.which("mavproxy.py")
    if exe is None:
        return None
    p = subprocess.Popen([sys.executable, exe, f"--master=udpin:127.0.0.1:{master}", f"--out=udpout:127.0.0.1:{out}",
                          "--non-interactive", "--no-state"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         cwd=folder)
    time.sleep(3.0)  # its start-up
    return p


def run_probe(probe: Probe, frames, folder: Path, suffix: str = "", overrides=()) -> dict:
    """``probe`` against ``navsvc run`` over loopback UDP (``overrides``: its ``--set``), its log
    ``folder/NAME{suffix}.mcap``; its figures."""
    port = _port()
    vehicle_port = _port() if probe.router else port
    ear = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ear.bind(("127.0.0.1", 0))
    log = folder / f"{probe.name}{suffix}.mcap"
    nav = subprocess.Popen(_navsvc("run", "--source", f"udpin:127.0.0.1:{port}", "--out",
                                   f"udpout:127.0.0.1:{ear.getsockname()[1]}", "--log", str(log), "--quiet",
                                   *[a for o in overrides for a in ("--set", o)]),
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out_ear = _Ear(ear)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    tx_ear = _Ear(tx)
    stop = threading.Event()
    router = None
    try:
        _await_log(nav, log, 300.0)
        router = _mavproxy(vehicle_port, port, folder) if probe.router else None
        cpu0 = _proc_sample(nav.pid)[1]
        sent = _send(tx, ("127.0.0.1", vehicle_port), [x for x in frames if x[0] <= probe.stream_s * 1e6], probe,
                     stop)
        time.sleep(1.0)  # the last datagrams in
        sent["cpu_s"] = _proc_sample(nav.pid)[1] - cpu0  # the service's CPU time over the stream
    finally:
        stop.set()
        if router is not None:
            router.terminate()
            router.wait(20)
        said = stop_service(nav, 120.0)
        out_ear.close()
        tx_ear.close()
    return {**_figures(probe, log, sent, out_ear, tx_ear, nav.returncode, said), "round": suffix}


def _figures(probe: Probe, log: Path, sent: dict, out_ear: _Ear, tx_ear: _Ear, code: int, said: str) -> dict:
    summary, resets, errors = {}, 0, []
    if log.exists():
        for topic, t, m in LogReader(log).messages(["/navsvc/summary", "/navsvc/event", "/navsvc/error"]):
            if topic == "/navsvc/summary":
                summary = m
            elif topic == "/navsvc/event":
                resets += m.get("kind") == EventKind.RESET.value
            else:
                errors.append((t * 1e-6, m))
    t0 = sent["t0"]
    pos = [t - t0 for t, _ in out_ear.of("LOCAL_POSITION_NED") if t <= sent["end"]]
    quiet = probe.quiet or (math.inf, math.inf)
    # while the vehicle sends: the silence itself (and the re-acquisition after it) apart
    spans = [(a, b) for a, b in zip(pos, pos[1:]) if not (a < quiet[1] + 5.0 and b > quiet[0])]
    rec, rej = summary.get("received", {}), summary.get("rejected", {})
    acc = summary.get("vs_truth", {})  # against the probe's own SIM_STATE (see score)
    row = {"probe": probe.name, "item": probe.item, "exit": code, "sent": sent["genuine"], "extra": sent["extra"],
           "stream_s": probe.stream_s, "data_s": summary.get("duration_s", math.nan),
           "resets": summary.get("fixes", {}).get("reset", 0), "reset_events": resets,
           "fix_rejected": summary.get("fixes", {}).get("rejected", 0),
           "reboots": rec.get("clock_reboot", 0), "jumps": rec.get("clock_jump", 0),
           "switches": rec.get("vehicle_switch", 0), "stale": rej.get("stale", 0),
           "socket_drops": rej.get("link:socket_drops", 0), "flood": rej.get("flood", 0),
           "held": rec.get("clock_jump_held", 0),
           "imu_jumps": rej.get("filter:imu: time jump", 0), "imu": rec.get("RAW_IMU", 0),
           "imu_lost_upstream": summary.get("imu_lost_upstream", 0),
           "prediction_s": summary.get("mode_time_s", {}).get("PREDICTION", 0.0),
           "own_truth_h_rms_m": acc.get("horiz_rms_m", math.nan),
           "cpu_pct": 100.0 * sent.get("cpu_s", math.nan) / (sent["end"] - t0), "positions": len(pos),
           "max_gap_s": max((b - a for a, b in spans), default=math.nan),
           "param_refused": summary.get("vehicle_param_refused", 0),
           "control_refused": summary.get("stream_control_refused", 0),
           "acks": sorted((m.command, m.result) for _, m in tx_ear.of("COMMAND_ACK")),
           "load": os.getloadavg()[0], "said": said.strip().splitlines()[-2:]}
    if probe.quiet:
        after = [m for t, m in errors if quiet[1] <= t < quiet[1] + 5.0]
        row["after_silence_n"] = len(after)
        row["after_silence_max_sigmas"] = max((3.0 * abs(m["pos_err_ned_m"][k]) / m["pos_3sigma_m"][k]
                                               for m in after for k in (0, 1)), default=math.nan)
        row["positions_in_silence"] = sum(quiet[0] + 0.5 < p < quiet[1] for p in pos)
    return row


def _track(log: Path, topic: str) -> tuple:
    """(time_us, lat/lon/alt) of ``topic``'s records in ``log`` (a solution: aided or in prediction)."""
    import numpy as np

    from ..types import NavMode
    rows = [(m["time_us"], m["lat_rad"], m["lon_rad"], m["alt_m"]) for _, _, m in LogReader(log).messages([topic])
            if m.get("mode", int(NavMode.AIDED)) in (int(NavMode.AIDED), int(NavMode.PREDICTION))]
    a = np.array(rows, dtype=float).reshape(-1, 4)
    return a[:, 0].astype(np.int64), a[:, 1:]


def score(log: Path, truth_log: Path) -> dict:
    """Horizontal RMS and max of ``log``'s solutions against ``truth_log``'s truth (the clean
    run's: the emitter's stream is the same, and a probe's own SIM_STATE, which carries no time,
    is polluted by the old copies a flood or a burst sends)."""
    import numpy as np

    from ..analysis.metrics import horizontal
    from ..truth import minus_truth
    e = minus_truth(*_track(log, "/navsvc/solution"), *_track(truth_log, "/truth"))
    h = horizontal(e.pos_ned[:, :2])
    return {"h_rms_m": float(np.sqrt(np.mean(h ** 2))) if h.size else math.nan,
            "h_max_m": float(h.max()) if h.size else math.nan}


def _played(folder: Path, router: bool, seconds: float) -> dict:
    """ArduPilot SITL's 00000004 played by ``sim --from --autopilot ardupilot`` into ``navsvc run``,
    directly or through MAVProxy; the run's summary (from its log)."""
    import shutil

    from .real import data_folder
    flight = data_folder() / "ardupilot-sitl" / "00000004.BIN"
    exe = shutil.which("mavproxy.py")
    if not flight.exists() or exe is None:
        return {"skipped": "no 00000004.BIN" if exe else "mavproxy.py not on PATH"}
    to_nav = _port()
    vehicle = _port() if router else to_nav
    log = folder / f"{'mavproxy' if router else 'direct'}.mcap"
    procs = []
    if router:
        procs.append(subprocess.Popen([sys.executable, exe, f"--master=udpin:127.0.0.1:{vehicle}",
                                       f"--out=udpout:127.0.0.1:{to_nav}", "--non-interactive", "--no-state"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=folder))
    nav = subprocess.Popen(_navsvc("run", "--source", f"udpin:127.0.0.1:{to_nav}", "--log", str(log), "--quiet",
                                   "--duration", f"{seconds:g}", "--set", "codec.request_imu_hz=25"),
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _await_log(nav, log, 300.0)
        if router:
            time.sleep(3.0)  # MAVProxy's start-up
        procs.append(subprocess.Popen(_navsvc("sim", "--from", str(flight), "--autopilot", "ardupilot", "--out",
                                              f"udpout:127.0.0.1:{vehicle}", "--quiet"),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        nav.wait(seconds + 120)
    finally:
        for p in [nav, *reversed(procs)]:
            if p.poll() is None:
                p.terminate()
            p.wait(20)
    summary = next((m for _, _, m in LogReader(log).messages(["/navsvc/summary"])), {}) if log.exists() else {}
    return summary


def mavproxy(folder: Path, seconds: float = 60.0) -> dict:
    """Item 7: the played ArduPilot direct and through MAVProxy (its default --streamrate)."""
    direct, through = _played(folder, False, seconds), _played(folder, True, seconds)
    if "skipped" in direct or "skipped" in through:
        return {"probe": "mavproxy", "item": "7", "skipped": direct.get("skipped") or through.get("skipped")}
    d, m = direct.get("vs_truth", {}), through.get("vs_truth", {})
    return {"probe": "mavproxy", "item": "7", "load": os.getloadavg()[0],
            "direct_h_rms_m": d.get("horiz_rms_m", math.nan), "h_rms_m": m.get("horiz_rms_m", math.nan),
            "ratio": m.get("horiz_rms_m", math.nan) / d.get("horiz_rms_m", math.nan),
            "resets": through.get("fixes", {}).get("reset", 0),
            "direct_resets": direct.get("fixes", {}).get("reset", 0),
            "prediction_s": through.get("mode_time_s", {}).get("PREDICTION", 0.0),
            "imu": through.get("received", {}).get("RAW_IMU", 0),
            "direct_imu": direct.get("received", {}).get("RAW_IMU", 0),
            "reasserted": through.get("stream_reasserted", 0)}


def kill9(folder: Path) -> float:
    """Item 10: ``navsvc run`` (its own emitter) with its log, sending positions here, killed with
    SIGKILL just after one came; the seconds of data between it and the log's last solution."""
    from pymavlink import mavutil
    log, port = folder / "kill9.mcap", _port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    p = subprocess.Popen(_navsvc("run", "--log", str(log), "--duration", "120", "--quiet", "--out",
                                 f"udpout:127.0.0.1:{port}"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        got, end = 0, time.monotonic() + 120
        while time.monotonic() < end and got < 150:  # 3 s of positions at 50 Hz
            got += gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5) is not None
        while (m := gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5)) is None:
            pass
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    finally:
        p.kill()
        gcs.close()
    reader = LogReader(log)
    logged = [t for _, t, _ in reader.messages(["/navsvc/solution"])]
    if reader.complete or not logged:
        return math.nan
    return (m.time_boot_ms - logged[-1] // 1000) / 1e3


def verdict(row: dict, clean: dict | None) -> str:
    """met / not met against the issue's target for the row's item."""
    item = row["item"]
    if row.get("skipped"):
        return "skipped"
    if item == "-":
        return ""
    if item == "7" and "ratio" in row:
        ok = row["ratio"] <= 1.1 and row["resets"] == 0
    elif item == "8":
        ok = row["after_silence_max_sigmas"] <= 3.0 or row["after_silence_n"] == 0
    elif item == "10":
        ok = row["lost_s"] <= 0.1 + 1e-3
    else:
        within = 1.1 if item == "7" else 2.0  # through a router: within 1.1x of direct
        ok = (row["data_s"] <= 1.05 * row["stream_s"] and row["resets"] == 0 and row["reboots"] == 0
              and row["max_gap_s"] <= 1.0 and row["exit"] == 0
              and (clean is None or row["h_rms_m"] <= within * clean["h_rms_m"]))
        if item == "6":
            ok = ok and all(r != 0 for _, r in row["acks"]) and len(row["acks"]) == 6
    return "met" if ok else "NOT MET"


def run(args) -> int:
    only = args.only or []
    repeats = args.repeats or 1
    frames = _frames(SILENCE_STREAM_S)
    import shutil
    chosen = [p for p in probes(frames) if (p.name == "clean" or not only or any(o in p.name for o in only))
              and not (p.router and shutil.which("mavproxy.py") is None)]
    rows, clean = [], None
    # the probes' logs are kept beside --json (FILE.logs/), else in a folder removed at the end
    keep = Path(args.json).with_suffix(".logs") if args.json else None
    with tempfile.TemporaryDirectory(prefix="navsvc-hostile-") as scratch:
        tmp = str(keep) if keep is not None else scratch
        Path(tmp).mkdir(parents=True, exist_ok=True)
        for k in range(repeats):
            for p in chosen:
                r = run_probe(p, frames, Path(tmp), "" if k == 0 else f"-{k}", args.set)
                clean = r if p.name == "clean" else clean
                # (the silence's stream outlasts the clean one's; nothing hostile in its truth)
                r.update(score(Path(tmp) / f"{p.name}{r['round']}.mcap",
                               Path(tmp) / f"{p.name if p.quiet else 'clean'}{r['round']}.mcap"))
                rows.append({**r, "verdict": verdict(r, clean)})
            if not only or any(o in "mavproxy" for o in only):
                rows.append(mavproxy(Path(tmp)))
            if not only or any(o in "kill9" for o in only):
                rows.append({"probe": "kill9", "item": "10", "lost_s": kill9(Path(tmp)), "load": os.getloadavg()[0]})
    for r in rows:
        r.setdefault("verdict", verdict(r, None))
    _print(rows)
    write_json(args.json, {"benchmark": "hostile", "rows": rows})
    return 0


def _print(rows: list[dict]) -> None:
    cols = [("item", "item"), ("probe", "probe"), ("data_s", "data s"), ("resets", "resets"), ("reboots", "reboots"),
            ("jumps", "jumps"), ("imu_jumps", "IMU jumps"), ("switches", "switch"), ("stale", "stale"),
            ("flood", "unread"), ("socket_drops", "drops"),
            ("prediction_s", "pred s"), ("h_rms_m", "h RMS m"), ("max_gap_s", "gap s"), ("cpu_pct", "CPU %"),
            ("load", "load"),
            ("verdict", "")]
    probes_ = [r for r in rows if "data_s" in r]
    print_table([h for _, h in cols], [[r.get(k, "") for k, _ in cols] for r in probes_])
    for r in rows:
        if r["item"] == "5":
            print(f"  {r['probe']}: exit {r['exit']}, {r['param_refused']} parameter(s) refused")
        elif r["item"] == "6":
            print(f"  control: {r['control_refused']} refused, ACKs (command, result) {r['acks']}")
        elif r["probe"] == "mavproxy_fwd":
            print(f"  mavproxy_fwd: RAW_IMU {r['imu']} in of {r['sent']} frames sent, {r['imu_lost_upstream']} counted "
                  f"lost on the way; {r['socket_drops']} dropped by navsvc's socket")
        elif r["item"] == "8":
            print(f"  silence_60: {r['positions_in_silence']} positions sent in the silence; "
                  f"{r['after_silence_n']} logged in the 5 s after, at most {r['after_silence_max_sigmas']:.2f} "
                  f"sigma off: {r['verdict']}")
        elif r["probe"] == "mavproxy":
            if r.get("skipped"):
                print(f"  mavproxy: skipped ({r['skipped']})")
            else:
                print(f"  mavproxy: RMS {r['h_rms_m']:.4f} m against direct {r['direct_h_rms_m']:.4f} m "
                      f"({r['ratio']:.2f}x), {r['resets']} resets (direct {r['direct_resets']}), {r['prediction_s']} s "
                      f"in prediction, RAW_IMU {r['imu']} (direct {r['direct_imu']}), {r['reasserted']} re-asked, "
                      f"load {r['load']:.1f}: {r['verdict']}")
        elif r["item"] == "10":
            print(f"  kill9: {r['lost_s']:.3f} s of log lost (load {r['load']:.1f}): {r['verdict']}")
