"""A recorded flight as the MAVLink a live vehicle sends (``navsvc sim --from LOG``).

``.BIN`` (ArduPilot DataFlash): the importer's samples (navsvc.io.dataflash)
encoded here, not by navsvc's codec (a codec bug must not cancel itself out):

- IMU -> RAW_IMU in ArduPilot's units (mG, mrad/s, mgauss, rounded) or
  HIGHRES_IMU (float32 SI), ``time_usec`` the log's ``TimeUS``;
- GPS -> GPS_RAW_INT (degE7, mm, cm/s along the course, accuracies in mm);
  it has no vertical velocity, so the log's is lost on the way, as it is
  from a real ArduPilot;
- SIM (the simulator's truth) -> HIL_STATE_QUATERNION, which has a timestamp
  (SIM_STATE has none, and lands on the nearest IMU sample's time);
- SYSTEM_TIME once a second, tying the boot clock to a UNIX time.

``.ulg`` (PX4 ULog): the same, from navsvc.io.ulog's samples, HIGHRES_IMU by default (what
PX4 streams); its parameters (``EKF2_GPS_DELAY``...) are answered as the log has them.

``.tlog``: its frames as they are (they are a vehicle's own MAVLink).

The log's parameters (``PARM`` records; a tlog's PARAM_VALUE frames) are what
the playing autopilot (:mod:`sitl.autopilot`) answers parameter requests with.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from navsvc.errors import InputError
from navsvc.io.timeline import UNIX_MIN_US

from .emitter import UNIX_EPOCH_AT_BOOT_US

_G0 = 9.80665


@dataclass
class LogFlight:
    """A log's frames to play: (time_us, message name, frame) in time order, and its parameters."""

    frames: list[tuple[int, str, bytes]]
    params: dict[str, float]
    source: str
    # what was taken off the log's own times (a log on UNIX time goes out on boot time): a live
    # run's solution plus this is on the log's clock
    time_shift_us: int = 0


def load_flight(path: str | Path, imu: str | None = None, sysid: int = 1, compid: int = 1) -> LogFlight:
    """The frames and parameters of a ``.BIN``, ``.ulg`` or ``.tlog`` flight (``imu``: raw or
    highres; None: the autopilot's own, RAW_IMU for a ``.BIN``, HIGHRES_IMU for a ``.ulg``)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix == ".bin":
        from navsvc.io.dataflash import open_dataflash
        return _from_samples(open_dataflash(p), p, imu or "raw", sysid, compid)
    if suffix == ".ulg":
        from navsvc.io.ulog import open_ulog
        return _from_samples(open_ulog(p), p, imu or "highres", sysid, compid)
    if suffix == ".tlog":
        return _from_tlog(p)
    raise InputError(f"{p}: sim --from plays .BIN, .ulg and .tlog logs")


def _from_samples(log, p: Path, imu: str, sysid: int, compid: int) -> LogFlight:
    """An imported log (DataflashLog, UlogLog: ``samples()`` and ``params``) as frames."""
    from pymavlink.dialects.v20 import common as mavlink2

    from navsvc.types import GnssFix, ImuSample, TruthSample

    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out: list[tuple[int, str, bytes]] = []
    next_time = None
    unix_at_boot = None  # a log on UNIX time (the ULog importer's) goes out on boot time
    shift = 0

    def add(t: int, msg) -> None:
        out.append((t, msg.get_type(), msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256

    for s in log.samples():
        if unix_at_boot is None:
            # booted a second before the log's first sample, as a vehicle sends boot time
            unix_at_boot = s.time_us - 1_000_000 if s.time_us >= UNIX_MIN_US else UNIX_EPOCH_AT_BOOT_US
        if s.time_us >= UNIX_MIN_US:
            shift = unix_at_boot
            s = dataclasses.replace(s, time_us=s.time_us - unix_at_boot)
        t = s.time_us
        if next_time is None or t >= next_time:
            next_time = (t // 1_000_000 + 1) * 1_000_000
            add(t, mavlink2.MAVLink_system_time_message(unix_at_boot + t, t // 1000))
        if isinstance(s, ImuSample):
            add(t, _imu_message(mavlink2, s, imu))
        elif isinstance(s, GnssFix):
            add(t, _gps_message(mavlink2, s))
        elif isinstance(s, TruthSample):
            add(t, _truth_message(mavlink2, s))
    return LogFlight(out, dict(log.params), str(p), shift)


def _i16(v: float) -> int:
    return max(-32767, min(32767, int(round(v))))


def _imu_message(mavlink2, s, imu: str):
    g, a = s.gyro_b, s.accel_b
    m = s.mag_b or (0.0, 0.0, 0.0)
    if imu == "highres":
        flags = 0x3F | (0x1C0 if s.mag_b else 0)
        return mavlink2.MAVLink_highres_imu_message(s.time_us, *a, *g, *m, 0.0, 0.0, 0.0, 0.0, flags, 0)
    return mavlink2.MAVLink_raw_imu_message(
        s.time_us, *(_i16(x / _G0 * 1000.0) for x in a), *(_i16(x * 1000.0) for x in g),
        *(_i16(x * 1000.0) for x in m), 0, 0)


def _gps_message(mavlink2, f):
    vn, ve = f.vel_ne if f.vel_ne is not None else (0.0, 0.0)
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if f.vel_ne is not None else 65535

    def mm(v):
        return 0 if v is None else max(1, int(round(v * 1000)))

    return mavlink2.MAVLink_gps_raw_int_message(
        f.time_us, int(f.fix_type), int(round(math.degrees(f.lat_rad) * 1e7)), int(round(math.degrees(f.lon_rad) * 1e7)),
        int(round(f.alt_m * 1000)), 65535, 65535, int(round(speed * 100)) if f.vel_ne is not None else 65535, cog,
        f.satellites if f.satellites is not None else 255, int(round(f.alt_m * 1000)), mm(f.h_acc_m),
        mm(f.v_acc_m), mm(f.vel_acc_m_s), 0, 0)


def _truth_message(mavlink2, s):
    vn, ve, vd = s.vel_n
    speed = int(min(65535, round(math.sqrt(vn * vn + ve * ve + vd * vd) * 100)))
    return mavlink2.MAVLink_hil_state_quaternion_message(
        s.time_us, list(s.quat_nb), 0.0, 0.0, 0.0, int(round(math.degrees(s.lat_rad) * 1e7)),
        int(round(math.degrees(s.lon_rad) * 1e7)), int(round(s.alt_m * 1000)), _i16(vn * 100), _i16(ve * 100),
        _i16(vd * 100), speed, speed, 0, 0, 0)


def _from_tlog(p: Path) -> LogFlight:
    from navsvc.io.codec import decode_message
    from navsvc.io.tlog import read_tlog

    out: list[tuple[int, str, bytes]] = []
    params: dict[str, float] = {}
    for t, frame in read_tlog(p):
        msg = decode_message(frame)
        if msg is None:
            continue
        name = msg.get_type()
        if name == "PARAM_VALUE":
            params[msg.param_id.rstrip("\x00")] = float(msg.param_value)
            continue  # answered on request, not replayed
        out.append((t, name, frame))
    return LogFlight(out, params, str(p))
