"""A recorded trajectory as the emitter's truth (``trajectory.kind = "recorded"``).

The file (``trajectory.file``) is an ``.npz`` of a reference track: ``t_s`` (seconds,
increasing), ``lat_deg``, ``lon_deg``, ``alt_m`` (ellipsoidal), optionally the
attitude ``roll_deg``, ``pitch_deg``, ``yaw_deg`` and the velocity ``vn_m_s``, ``ve_m_s``,
``vd_m_s`` (a simulator's truth), and
``noise_m``, the reference's own noise (default 0.01 m), which sets how much the
position splines may smooth. :func:`write_reference` writes one
(:func:`navsvc.analysis.calibrate.reference_arrays` makes its arrays from a track).

The positions (north, east, down about the first point) go through quintic
smoothing splines; their first and second derivatives are the NED velocity and
its rate on the IMU grid (with a velocity in the file, its spline and first
derivative instead: the position is then only where the run starts), and latitude, longitude and height are integrated from
that velocity as the motion programs' are, so a WGS-84 strapdown reproduces the
truth. The attitude is the file's (splines of the unwrapped angles, whose
derivatives are the Euler rates) or, without one, a ground vehicle's: level,
heading along the course, the course rate taken only above 0.5 m/s (held below).
The IMU truth then follows as for every trajectory
(:func:`sitl.trajectory.imu_truth`). The run is the file's first ``duration_s``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from navsvc import earth
from navsvc.errors import ConfigError

from .trajectory import PieceStream, Truth, _cumtrapz, _take, imu_truth

MOVING_M_S = 0.5
VEL_NOISE_M_S = 0.01  # how far a velocity spline may smooth a simulator's velocity


def write_reference(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a reference track for ``trajectory.file``: the arrays of the module docstring."""
    np.savez(path, **arrays)


def read_reference(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of a reference file, checked (ConfigError naming the file and what is wrong)."""
    try:
        with np.load(path) as z:
            ref = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"trajectory.file = {str(path)!r}: cannot read it as an .npz ({exc})") from None
    for k in ("t_s", "lat_deg", "lon_deg", "alt_m"):
        if k not in ref:
            raise ConfigError(f"trajectory.file = {str(path)!r}: no {k!r} array")
    n = len(ref["t_s"])
    if n < 8 or np.any(np.diff(ref["t_s"]) <= 0):
        raise ConfigError(f"trajectory.file = {str(path)!r}: t_s must be increasing, 8 points at least")
    return ref


def span_s(path: str | Path) -> float:
    t = read_reference(path)["t_s"]
    return float(t[-1] - t[0])


class RecordedStream(PieceStream):
    """The truth of a recorded trajectory with :class:`sitl.trajectory.TruthStream`'s interface
    (the whole run is computed at once: a recording is minutes, not hours)."""

    def __init__(self, cfg, rate_hz: float, start_us: int = 0):
        super().__init__(cfg.duration_s, rate_hz, start_us)
        ref = read_reference(cfg.file)
        self._truth = truth_of(ref, self.time_us(0, self.n), start_us)

    def rows(self, a: int, b: int) -> Truth:
        """Rows ``a`` to ``b`` (exclusive) plus row ``b`` when it exists."""
        self._advance(a, b)
        return _take(self._truth, a, min(b + 1, self.n))


def truth_of(ref: dict[str, np.ndarray], time_us: np.ndarray, start_us: int) -> Truth:
    """The truth of reference ``ref`` on the grid ``time_us``, its first point at ``start_us``."""
    from scipy.interpolate import UnivariateSpline

    t_ref = ref["t_s"] - ref["t_s"][0]
    t = (time_us - start_us) * 1e-6
    if t[-1] > t_ref[-1] + 1e-6:
        raise ConfigError(f"trajectory.duration_s = {t[-1]:.3f}: the recorded trajectory lasts {t_ref[-1]:.3f} s")
    lat0, lon0, alt0 = math.radians(ref["lat_deg"][0]), math.radians(ref["lon_deg"][0]), float(ref["alt_m"][0])
    r_n0, r_e0 = earth.radii(lat0)
    ned = np.stack([np.radians(ref["lat_deg"] - ref["lat_deg"][0]) * (r_n0 + alt0),
                    np.radians(ref["lon_deg"] - ref["lon_deg"][0]) * (r_e0 + alt0) * math.cos(lat0),
                    -(ref["alt_m"] - alt0)], axis=1)
    noise = float(ref.get("noise_m", 0.01))
    vel_n, accel_n = np.empty((len(t), 3)), np.empty((len(t), 3))
    if "vn_m_s" in ref:  # a simulator's velocity: one derivative fewer than from the positions
        for k, key in enumerate(("vn_m_s", "ve_m_s", "vd_m_s")):
            s = UnivariateSpline(t_ref, ref[key], k=5, s=len(t_ref) * VEL_NOISE_M_S ** 2)
            vel_n[:, k], accel_n[:, k] = s(t), s(t, 1)
    else:
        for k in range(3):
            s = UnivariateSpline(t_ref, ned[:, k], k=5, s=len(t_ref) * noise ** 2)
            vel_n[:, k], accel_n[:, k] = s(t, 1), s(t, 2)
    alt = alt0 - _cumtrapz(vel_n[:, 2], t)
    lat = np.full_like(t, lat0)
    for _ in range(2):
        r_n, _r_e = earth.radii_array(lat)
        lat = lat0 + _cumtrapz(vel_n[:, 0] / (r_n + alt), t)
    r_n, r_e = earth.radii_array(lat)
    lon = lon0 + _cumtrapz(vel_n[:, 1] / ((r_e + alt) * np.cos(lat)), t)
    if "yaw_deg" in ref:
        angles, rates = [], []
        for key in ("roll_deg", "pitch_deg", "yaw_deg"):
            a = np.unwrap(np.radians(ref[key]))
            s = UnivariateSpline(t_ref, a, k=5, s=len(t_ref) * 1e-6)
            angles.append(s(t))
            rates.append(s(t, 1))
        euler = np.stack(angles, axis=1)
    else:  # a ground vehicle: level, heading along the course
        speed2 = vel_n[:, 0] ** 2 + vel_n[:, 1] ** 2
        moving = speed2 > MOVING_M_S ** 2
        course_rate = np.where(moving, (vel_n[:, 0] * accel_n[:, 1] - vel_n[:, 1] * accel_n[:, 0])
                               / np.maximum(speed2, 1e-9), 0.0)
        first = int(np.argmax(moving)) if moving.any() else 0
        yaw0 = math.atan2(vel_n[first, 1], vel_n[first, 0])
        yaw = yaw0 + _cumtrapz(course_rate, t) - _cumtrapz(course_rate, t)[first]
        zero = np.zeros_like(t)
        euler, rates = np.stack([zero, zero, yaw], axis=1), [zero, zero, course_rate]
    return imu_truth(time_us, lat, lon, alt, vel_n, accel_n, euler, tuple(rates), (lat0, lon0, alt0))
