"""Reference solutions and simulator truth from a MAVLink telemetry log (``.tlog``).

A tlog is a sequence of the ground station's receive time (UNIX microseconds)
and one MAVLink packet (:mod:`navsvc.io.tlog`). The autopilot's own solution
is GLOBAL_POSITION_INT (and LOCAL_POSITION_NED about GPS_GLOBAL_ORIGIN); a
simulator's truth is SIM_STATE or ArduPilot's SIMSTATE.

Timeline: ``time_boot_ms`` where the message has it; SIM_STATE and SIMSTATE
have no time of their own and are placed by their receive time minus the
median (receive time - boot time) of the messages that have both. A tlog
spanning a reboot of the autopilot is not split: its boot times restart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..earth import lla_to_ned_array
from ..rotation import euler_to_quat
from ..types import ReferenceSample, TruthSample
from .dataflash import location_offset
from .tlog import read_tlog


@dataclass(frozen=True, slots=True)
class TlogReferences:
    """What :func:`references_from_tlog` found."""

    references: tuple  # ReferenceSample, time order
    truth: tuple  # TruthSample, time order
    used: dict  # message type -> messages used
    notes: tuple  # one line per thing a user should know

    def summary(self) -> str:
        used = ", ".join(f"{k} {v}" for k, v in self.used.items()) or "nothing"
        return "\n".join([f"  references: {used}", *(f"  note: {n}" for n in self.notes)])


def tlog_messages(path: str | Path):
    """Yield ``(receive_time_us, message)`` for every good packet of a tlog.

    Framing (and skipping what frames nothing) is :func:`navsvc.io.tlog.read_tlog`'s;
    packets that fail their CRC are skipped here. Decoded with the ardupilotmega
    MAVLink 2 dialect, so extension fields and SIMSTATE are kept.
    """
    from pymavlink.dialects.v20 import ardupilotmega as dialect

    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    for ts, frame in read_tlog(path):
        for m in mav.parse_buffer(frame) or ():
            if m.get_type() != "BAD_DATA":
                yield ts, m


def references_from_tlog(path: str | Path) -> TlogReferences:
    """The autopilot's solutions and the simulator's truth in a tlog, in SI on the boot timeline.

    - GLOBAL_POSITION_INT: ``lat``/``lon`` degE7, ``alt`` mm AMSL, ``vx/vy/vz`` cm/s NED;
    - LOCAL_POSITION_NED: ``x/y/z`` m, ``vx/vy/vz`` m/s about the last GPS_GLOBAL_ORIGIN
      (``latitude``/``longitude`` degE7, ``altitude`` mm), mapped as ArduPilot maps them;
    - SIM_STATE: ``lat_int``/``lon_int`` degE7 (float ``lat``/``lon`` deg when absent),
      ``alt`` m, ``vn/ve/vd`` m/s, ``q1..q4``;
    - SIMSTATE: ``lat``/``lng`` degE7, Euler angles rad; no height (NaN) and a
      horizontal velocity differenced from its positions.
    """
    gpi, lpn, sim_state, simstate, offsets = [], [], [], [], []
    origin = None
    unplaced = no_position = 0
    for ts, m in tlog_messages(path):
        kind = m.get_type()
        boot_ms = getattr(m, "time_boot_ms", None)
        if boot_ms is not None:
            offsets.append(ts - boot_ms * 1000)
        if kind == "GLOBAL_POSITION_INT" and m.lat == 0 and m.lon == 0:
            no_position += 1  # ArduPilot sends zeros until it has a position
        elif kind == "GLOBAL_POSITION_INT":
            gpi.append(ReferenceSample(boot_ms * 1000, kind, math.radians(m.lat * 1e-7), math.radians(m.lon * 1e-7),
                                       m.alt * 1e-3, (m.vx * 0.01, m.vy * 0.01, m.vz * 0.01)))
        elif kind == "GPS_GLOBAL_ORIGIN":
            origin = (m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)
        elif kind == "LOCAL_POSITION_NED" and origin is not None:
            lat, lon = location_offset(origin[0], origin[1], m.x, m.y)
            lpn.append(ReferenceSample(boot_ms * 1000, kind, float(lat), float(lon), origin[2] - m.z,
                                       (m.vx, m.vy, m.vz)))
        elif kind == "LOCAL_POSITION_NED":
            unplaced += 1
        elif kind == "SIM_STATE":
            sim_state.append((ts, m))
        elif kind == "SIMSTATE":
            simstate.append((ts, m))
    notes = []
    offset = int(np.median(offsets)) if offsets else None
    if offset is None and (sim_state or simstate):
        notes.append("no message with time_boot_ms: truth timed by receive time")
        offset = 0
    truth = _sim_state(sim_state, offset) or _simstate(simstate, offset, notes)
    if simstate and sim_state:
        notes.append("both SIM_STATE and SIMSTATE: SIM_STATE used")
    if unplaced:
        notes.append(f"{unplaced} LOCAL_POSITION_NED before any GPS_GLOBAL_ORIGIN: not used")
    if no_position:
        notes.append(f"{no_position} GLOBAL_POSITION_INT at 0, 0 (no position yet): not used")
    used = {k: n for k, n in (("GLOBAL_POSITION_INT", len(gpi)), ("LOCAL_POSITION_NED", len(lpn)),
                              ("SIM_STATE" if sim_state else "SIMSTATE", len(truth))) if n}
    if not gpi and not lpn:
        notes.append("no GLOBAL_POSITION_INT or LOCAL_POSITION_NED: no autopilot reference")
    refs = sorted(gpi + lpn, key=lambda r: r.time_us)
    return TlogReferences(tuple(refs), tuple(sorted(truth, key=lambda s: s.time_us)), used, tuple(notes))


def _sim_state(msgs: list, offset: int) -> list[TruthSample]:
    out = []
    for ts, m in msgs:
        lat = m.lat_int * 1e-7 if m.lat_int else m.lat
        lon = m.lon_int * 1e-7 if m.lon_int else m.lon
        q = np.array([m.q1, m.q2, m.q3, m.q4], dtype=float)
        q /= np.linalg.norm(q)
        out.append(TruthSample(ts - offset, math.radians(lat), math.radians(lon), float(m.alt),
                               (float(m.vn), float(m.ve), float(m.vd)), tuple(float(x) for x in q)))
    return out


def _simstate(msgs: list, offset: int, notes: list) -> list[TruthSample]:
    if not msgs:
        return []
    t = np.array([ts - offset for ts, _ in msgs], dtype=np.int64)
    lat = np.radians([m.lat * 1e-7 for _, m in msgs])
    lon = np.radians([m.lng * 1e-7 for _, m in msgs])
    if len(t) > 2 and np.all(np.diff(t) > 0):
        ne = lla_to_ned_array(lat, lon, np.zeros(len(t)), (lat[0], lon[0], 0.0))[:, :2]
        vel = np.gradient(ne, t * 1e-6, axis=0)
    else:
        vel = np.full((len(t), 2), np.nan)
    notes.append("SIMSTATE has no height or velocity: truth height NaN, horizontal velocity differenced")
    return [TruthSample(int(t[i]), float(lat[i]), float(lon[i]), math.nan,
                        (float(vel[i, 0]), float(vel[i, 1]), math.nan),
                        tuple(float(x) for x in euler_to_quat(m.roll, m.pitch, m.yaw)))
            for i, (_, m) in enumerate(msgs)]
