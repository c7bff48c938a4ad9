"""The MAVLink wire fields the emitter fills, and what a perfect decoder reads back from them.

Quantisation (round to nearest, saturated to the field's type):

- RAW_IMU / SCALED_IMU: acceleration int16 mG (1 G = 9.80665 m/s^2), rate int16
  mrad/s, field int16 mgauss, as ArduPilot fills them. SCALED_IMU stamps
  ``time_boot_ms`` (the sample time in whole milliseconds).
- HIGHRES_IMU: float32 SI.
- GPS_RAW_INT: lat/lon int32 degE7, alt int32 mm (ellipsoidal: the emitter's
  geoid is the ellipsoid, so ``alt == alt_ellipsoid``), vel uint16 cm/s (ground
  speed) and cog uint16 cdeg, eph/epv HDOP/VDOP x 100, h_acc/v_acc uint32 mm,
  vel_acc uint32 mm/s (accuracies floored at 1 cm). A no-fix message (fix_type
  < 2) carries zeros and the "unknown" values (65535 for eph/epv/vel/cog).
- SIM_STATE: float32, position from lat_int/lon_int (degE7) and alt (float32 m).
  SIM_STATE has no timestamp: it follows the IMU message of its epoch.
- HIL_STATE_QUATERNION (``truth.message``): time_usec, float32 quaternion and
  body rates, lat/lon int32 degE7, alt int32 mm, NED velocity int16 cm/s,
  airspeeds uint16 cm/s (no wind: the ground speed), specific force int16 mG.

The ``decode_*`` functions give the SI values the decoded fields stand for,
scaled by multiplication in the order a per-message decoder uses (``x * 1e-3``,
``(lat * 1e-7) * pi/180``...): ``ImuSample``/``GnssFix``/``TruthSample`` are built
from those, so they equal what navsvc's codec produces from the bytes, to the
last bit.
"""

from __future__ import annotations

import math

import numpy as np

from .imu import G0

DEG = math.pi / 180.0
UNKNOWN16 = 65535


def _int(x: np.ndarray, lo: int, hi: int, dtype=np.int64) -> np.ndarray:
    return np.clip(np.rint(x), lo, hi).astype(dtype)


def imu_fields(message: str, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray) -> dict[str, np.ndarray]:
    """(N, 3) SI arrays -> wire arrays ``acc``, ``gyro``, ``mag`` (int16 or float32)."""
    if message == "highres":
        return {"acc": accel.astype(np.float32), "gyro": gyro.astype(np.float32), "mag": mag.astype(np.float32)}
    return {"acc": _int(accel / G0 * 1000.0, -32768, 32767), "gyro": _int(gyro * 1000.0, -32768, 32767),
            "mag": _int(mag * 1000.0, -32768, 32767)}


def decode_imu(message: str, f: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wire arrays -> (gyro rad/s, accel m/s^2, mag gauss) float64."""
    if message == "highres":
        return f["gyro"].astype(float), f["acc"].astype(float), f["mag"].astype(float)
    return f["gyro"] * 1e-3, f["acc"] * (G0 * 1e-3), f["mag"] * 1e-3


def imu_time_us(message: str, time_us: np.ndarray) -> np.ndarray:
    """The sample time a decoder reads (SCALED_IMU carries whole milliseconds)."""
    return (time_us // 1000) * 1000 if message == "scaled" else time_us


def gps_fields(g) -> dict[str, np.ndarray]:
    """:class:`sitl.gnss.GnssData` -> GPS_RAW_INT wire arrays."""
    good = g.fix_type >= 2
    told = np.isfinite(g.h_acc_m)  # a receiver that reports no accuracy (gnss.acc_report = 0) sends 0: unknown
    speed = np.hypot(g.vel_n[:, 0], g.vel_n[:, 1])
    cog = np.mod(_int(np.degrees(np.mod(np.arctan2(g.vel_n[:, 1], g.vel_n[:, 0]), 2 * math.pi)) * 100.0,
                      0, 36000), 36000)
    alt = _int(g.alt * 1000.0, -2**31, 2**31 - 1)
    return {
        "fix_type": g.fix_type.astype(np.int64),
        "lat": np.where(good, _int(np.degrees(g.lat) * 1e7, -900000000, 900000000), 0),
        "lon": np.where(good, _int(np.degrees(g.lon) * 1e7, -1800000000, 1800000000), 0),
        "alt": np.where(good, alt, 0),
        "alt_ellipsoid": np.where(good, alt, 0),
        "eph": np.where(good, _int(g.hdop * 100.0, 0, 65534), UNKNOWN16),
        "epv": np.where(good, _int(g.vdop * 100.0, 0, 65534), UNKNOWN16),
        "vel": np.where(good, _int(speed * 100.0, 0, 65534), UNKNOWN16),
        "cog": np.where(good, cog, UNKNOWN16),
        "satellites_visible": _int(g.satellites, 0, 255),
        "h_acc": np.where(good & told, _int(np.maximum(np.nan_to_num(g.h_acc_m), 0.01) * 1000.0, 0, 2**32 - 1), 0),
        "v_acc": np.where(good & told, _int(np.maximum(np.nan_to_num(g.v_acc_m), 0.01) * 1000.0, 0, 2**32 - 1), 0),
        "vel_acc": np.where(good & told, _int(np.maximum(np.nan_to_num(g.vel_acc_m_s), 0.01) * 1000.0, 0, 2**32 - 1), 0),
    }


def decode_gps(f: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """GPS_RAW_INT wire arrays -> SI arrays (``vel_ok``/``acc_ok`` say where a value exists).

    Velocity is left as ground speed and course (rad): the caller resolves it
    with ``math.cos``/``math.sin``, as a per-message decoder does.
    """
    return {
        "lat": f["lat"] * 1e-7 * DEG, "lon": f["lon"] * 1e-7 * DEG, "alt": f["alt"] * 1e-3,
        "speed": f["vel"] * 0.01, "course": f["cog"] * 0.01 * DEG,
        "vel_ok": (f["vel"] != UNKNOWN16) & (f["cog"] != UNKNOWN16),
        "h_acc": f["h_acc"] * 1e-3, "v_acc": f["v_acc"] * 1e-3, "vel_acc": f["vel_acc"] * 1e-3,
        "acc_ok": (f["fix_type"] >= 2) & (f["h_acc"] > 0),
    }


def sim_state_fields(quat: np.ndarray, euler: np.ndarray, accel_b: np.ndarray, gyro_b: np.ndarray,
                     lat: np.ndarray, lon: np.ndarray, alt: np.ndarray, vel_n: np.ndarray) -> dict[str, np.ndarray]:
    """Truth arrays -> SIM_STATE wire arrays (yaw wrapped to [-pi, pi))."""
    f32 = np.float32
    yaw = np.mod(euler[:, 2] + math.pi, 2 * math.pi) - math.pi
    return {"quat": quat.astype(f32), "rpy": np.stack([euler[:, 0], euler[:, 1], yaw], 1).astype(f32),
            "acc": accel_b.astype(f32), "gyro": gyro_b.astype(f32),
            "lat_deg": np.degrees(lat).astype(f32), "lon_deg": np.degrees(lon).astype(f32),
            "alt": alt.astype(f32), "vel": vel_n.astype(f32),
            "lat_int": _int(np.degrees(lat) * 1e7, -900000000, 900000000),
            "lon_int": _int(np.degrees(lon) * 1e7, -1800000000, 1800000000)}


def hil_state_fields(quat: np.ndarray, gyro_b: np.ndarray, accel_b: np.ndarray, lat: np.ndarray,
                     lon: np.ndarray, alt: np.ndarray, vel_n: np.ndarray) -> dict[str, np.ndarray]:
    """Truth arrays -> HIL_STATE_QUATERNION wire arrays."""
    speed = _int(np.linalg.norm(vel_n, axis=1) * 100.0, 0, 65535)
    return {"quat": quat.astype(np.float32), "gyro": gyro_b.astype(np.float32),
            "lat": _int(np.degrees(lat) * 1e7, -900000000, 900000000),
            "lon": _int(np.degrees(lon) * 1e7, -1800000000, 1800000000),
            "alt": _int(alt * 1000.0, -2**31, 2**31 - 1), "vel": _int(vel_n * 100.0, -32768, 32767),
            "airspeed": speed, "acc": _int(accel_b / G0 * 1000.0, -32768, 32767)}


def decode_hil_state(f: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {"lat": f["lat"] * 1e-7 * DEG, "lon": f["lon"] * 1e-7 * DEG, "alt": f["alt"] * 1e-3,
            "vel_n": f["vel"] * 0.01, "quat": f["quat"].astype(float)}


def decode_sim_state(f: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {"lat": f["lat_int"] * 1e-7 * DEG, "lon": f["lon_int"] * 1e-7 * DEG, "alt": f["alt"].astype(float),
            "vel_n": f["vel"].astype(float), "quat": f["quat"].astype(float)}
