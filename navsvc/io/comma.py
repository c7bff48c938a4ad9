"""A comma2k19 segment (numpy arrays ``t``/``value`` per signal) as navsvc samples.

Time: ``time_us`` is the device's boot time (the arrays' ``t``, seconds) in
microseconds, for every signal.

What becomes what:

- ``processed_log/IMU/accelerometer`` (m/s^2) and ``gyro`` (rad/s; Android's
  bias-corrected rate, what the phone reports; ``gyro_uncalibrated`` on request,
  whose z bias here is about 0.07 rad/s) -> :class:`~navsvc.types.ImuSample`. The
  axes are forward, right, down already (at rest the specific force is -g on
  the third axis).
- ``processed_log/GNSS/live_gnss_ublox`` (latitude deg, longitude deg, speed
  m/s, UTC ms, altitude m, bearing deg) -> :class:`~navsvc.types.GnssFix`, 3D,
  with no accuracy (the log has none). Stamped with the receiver's
  measurement time: its UTC, turned into boot time by the receiver's own clock,
  which ``raw_gnss_ublox`` shows (each epoch's GPS time of week beside the boot
  time its measurements came at). The fixes arrive about 80 ms after it.
  ``global_pose`` records a GPS-to-boot offset too, but 126 ms off the
  receiver's: fixes put on boot time by it lead comma's pose by 125 ms (1.9 m
  along the track at 15 m/s), where the pose itself keeps the IMU's time (its
  yaw rate and lateral acceleration fit the gyro's and the accelerometer's best
  at 0 +- 5 ms). Without raw measurements, the pose's offset is used (``clock``
  says which).
- ``processed_log/CAN/speed`` (m/s) -> :class:`SpeedSample`.
- ``global_pose`` (ECEF positions of the camera) -> :class:`~navsvc.types.ReferenceSample`
  ``source="global_pose"``, latitude/longitude/ellipsoidal height. The
  camera is not at the IMU: that lever arm (under a metre or two) is ignored.

Bad rows (non-finite values, times not increasing) are counted by reason.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import earth
from ..errors import InputError
from ..types import FixType, GnssFix, ImuSample, ReferenceSample

_DEG = math.pi / 180.0
_GPS_EPOCH_UNIX_S = 315_964_800
_GPS_UTC_LEAP_S = 18  # GPS - UTC since 2017-01-01
_WEEK_S = 604_800


@dataclass(frozen=True, slots=True)
class SpeedSample:
    """A vehicle's speed over ground from its wheels (CAN), m/s."""

    time_us: int
    speed_m_s: float


@dataclass(frozen=True, slots=True)
class CommaSegment:
    """One segment: samples of each kind in time order, and what was dropped and why."""

    imu: list[ImuSample]
    gnss: list[GnssFix]
    speed: list[SpeedSample]
    reference: list[ReferenceSample]
    gps_minus_boot_s: float  # GPS time (s since the GPS epoch) minus boot time
    clock: str  # where that offset came from: "raw_gnss_ublox" or "global_pose"
    rejected: Counter = field(default_factory=Counter)


def _load(folder: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    d = folder / name
    if not (d / "t").exists() or not (d / "value").exists():
        raise InputError(f"{d}: no t/value arrays")
    return np.load(d / "t"), np.load(d / "value")


def _increasing(t: np.ndarray, ok: np.ndarray, rejected: Counter, what: str) -> np.ndarray:
    """``ok`` without the rows whose time does not increase over the last kept one."""
    keep = ok.copy()
    last = -math.inf
    for i in np.nonzero(ok)[0]:
        if t[i] <= last:
            keep[i] = False
            rejected[f"{what}: time not increasing"] += 1
        else:
            last = t[i]
    return keep


def _gps_minus_boot(log: Path, ft: np.ndarray, fg: np.ndarray, rejected: Counter) -> tuple[float, str]:
    """GPS time less boot time, s, and what told it: the raw u-blox measurements' own times where
    the segment's ``log`` has them (a row per satellite: satellite, GPS week, time of week, ...),
    else the pose frames' (``ft`` boot times, ``fg`` GPS week and time of week)."""
    gps_minus_boot, clock = float(np.median(fg[:, 0] * _WEEK_S + fg[:, 1] - ft)), "global_pose"
    raw = log / "GNSS" / "raw_gnss_ublox"
    if (raw / "t").exists() and (raw / "value").exists():
        tr, vr = _load(log / "GNSS", "raw_gnss_ublox")
        ok = np.isfinite(tr) & np.isfinite(vr[:, 1:3]).all(axis=1) if vr.ndim == 2 and vr.shape[1] >= 3 \
            else np.zeros(len(tr), bool)
        rejected["raw_gnss: non-finite or short"] += int((~ok).sum())
        if ok.any():
            gps_minus_boot, clock = float(np.median(vr[ok, 1] * _WEEK_S + vr[ok, 2] - tr[ok])), "raw_gnss_ublox"
    return gps_minus_boot, clock


def open_segment(path: str | Path, gyro: str = "gyro") -> CommaSegment:
    """Read a segment folder (the one holding ``processed_log`` and ``global_pose``).

    ``gyro`` is ``"gyro"`` (bias-corrected by Android) or ``"gyro_uncalibrated"``.
    """
    root = Path(path)
    log = root / "processed_log"
    if not log.is_dir():
        raise InputError(f"{root}: no processed_log folder")
    if gyro not in ("gyro", "gyro_uncalibrated"):
        raise InputError(f"gyro must be gyro or gyro_uncalibrated, got {gyro!r}")
    rejected: Counter = Counter()

    # the reference first: it gives the GPS-to-boot offset the fixes need
    pose = root / "global_pose"
    ft = np.load(pose / "frame_times")
    fg = np.load(pose / "frame_gps_times")
    fp = np.load(pose / "frame_positions")
    gps_minus_boot, clock = _gps_minus_boot(log, ft, fg, rejected)
    ok = np.isfinite(ft) & np.isfinite(fp).all(axis=1)
    rejected["global_pose: non-finite"] += int((~ok).sum())
    ok = _increasing(ft, ok, rejected, "global_pose")
    reference = []
    for i in np.nonzero(ok)[0]:
        lat, lon, alt = earth.ecef_to_lla(*fp[i].tolist())
        reference.append(ReferenceSample(int(round(ft[i] * 1e6)), "global_pose", lat, lon, alt, None))

    ta, acc = _load(log / "IMU", "accelerometer")
    tg, rate = _load(log / "IMU", gyro)
    if len(ta) != len(tg) or np.any(ta != tg):
        # one sample holds both: the rate at the accelerometer's times
        rate = np.column_stack([np.interp(ta, tg, rate[:, k]) for k in range(3)])
    ok = np.isfinite(ta) & np.isfinite(acc).all(axis=1) & np.isfinite(rate).all(axis=1)
    rejected["imu: non-finite"] += int((~ok).sum())
    ok = _increasing(ta, ok, rejected, "imu")
    imu = [ImuSample(int(round(ta[i] * 1e6)), tuple(rate[i].tolist()), tuple(acc[i].tolist()))
           for i in np.nonzero(ok)[0]]

    tn, fix = _load(log / "GNSS", "live_gnss_ublox")
    ok = np.isfinite(fix).all(axis=1)
    rejected["gnss: non-finite"] += int((~ok).sum())
    # the measurement time: UTC ms -> GPS s -> boot s
    meas = fix[:, 3] * 1e-3 - _GPS_EPOCH_UNIX_S + _GPS_UTC_LEAP_S - gps_minus_boot
    ok = _increasing(meas, ok, rejected, "gnss")
    gnss = []
    for i in np.nonzero(ok)[0]:
        lat, lon, speed, _utc, alt, bearing = fix[i].tolist()
        c = bearing * _DEG
        gnss.append(GnssFix(int(round(meas[i] * 1e6)), int(FixType.FIX_3D), lat * _DEG, lon * _DEG, alt,
                            (speed * math.cos(c), speed * math.sin(c)), None))

    ts, sp = _load(log / "CAN", "speed")
    sp = sp.reshape(len(sp), -1)[:, 0]
    ok = np.isfinite(ts) & np.isfinite(sp)
    rejected["speed: non-finite"] += int((~ok).sum())
    ok = _increasing(ts, ok, rejected, "speed")
    speed = [SpeedSample(int(round(ts[i] * 1e6)), float(sp[i])) for i in np.nonzero(ok)[0]]

    return CommaSegment(imu, gnss, speed, reference, gps_minus_boot, clock, Counter({k: v for k, v in rejected.items() if v}))
