"""Alignment: levelling at rest, a first gyro bias, and the initial heading.

The navigator starts its INS from a GNSS fix once the IMU has been levelled
(or at once when the vehicle is already moving): roll and pitch from the
mean specific force, the gyro bias from the mean rate of a resting IMU, and
the heading from the magnetometer, a receiver heading or the GPS course, in
that order of preference. This module only measures and chooses; the
navigator starts the INS and its covariance from what it says.
"""

from __future__ import annotations

import collections
import math
from typing import NamedTuple

import numpy as np

from . import earth, geomag
from .rotation import euler_to_quat, quat_to_dcm
from .types import GnssFix, ImuSample

NOISE_SAMPLES = 20  # fewer at rest say little of the noise
NOISE_STEPS = 1000  # the latest steps kept
# the magnetometer samples a heading at alignment is taken from (the most recent)
MAG_SAMPLES = 512


class Heading(NamedTuple):
    yaw: float  # rad
    sigma: float  # rad, 1-sigma
    source: str  # "magnetometer", "receiver heading", "GPS course"


def level(force_b) -> tuple[float, float]:
    """Roll and pitch (rad) of a body at rest whose mean specific force is ``force_b`` (FRD):
    at rest the accelerometers read minus gravity, ``f_b = C_bn (0, 0, -g)``."""
    fx, fy, fz = force_b
    return math.atan2(-fy, -fz), math.atan2(fx, math.hypot(fy, fz))


class Levelling:
    """Running means of the IMU at rest, for levelling and a first gyro bias, and its recent
    magnetometer samples for a heading."""

    __slots__ = ("count", "acc", "gyro", "steps", "last", "mags", "t0", "t1", "static",
                 "rest_noise")

    def __init__(self):
        self.rest_noise = None  # the noise of the last window at rest that motion ended
        self.count = 0
        self.reset()

    def reset(self) -> None:
        if self.count:
            self.rest_noise = self._density() or self.rest_noise
        self.count = 0
        self.acc = [0.0, 0.0, 0.0]
        self.gyro = [0.0, 0.0, 0.0]
        # the steps between samples, for the noise at rest: white noise doubles in a step, a
        # smooth motion (a walker's sway) hardly shows, and a jolt is trimmed off
        self.steps: collections.deque = collections.deque(maxlen=NOISE_STEPS)
        self.last = None
        self.mags: collections.deque = collections.deque(maxlen=MAG_SAMPLES)
        self.t0 = self.t1 = None
        self.static = True

    def add(self, s: ImuSample, a) -> None:
        g = s.gyro_b
        if math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) > a.static_gyro_max:
            # turning: not at rest; keep a short window so a moving start can still level roughly
            if self.static or self.count > 200:
                self.reset()
            self.static = False
        if self.t0 is None:
            self.t0 = s.time_us
        self.t1 = s.time_us
        self.count += 1
        a_b, last = s.accel_b, self.last
        for i in range(3):
            self.acc[i] += a_b[i]
            self.gyro[i] += g[i]
        if last is not None:
            self.steps.append((a_b[0] - last[0], a_b[1] - last[1], a_b[2] - last[2],
                               g[0] - last[3], g[1] - last[4], g[2] - last[5]))
        self.last = (*a_b, *g)
        if s.mag_b is not None and all(math.isfinite(v) for v in s.mag_b):
            self.mags.append(s.mag_b)

    def ready(self, a) -> bool:
        return self.count > 0 and (self.t1 - self.t0) >= a.level_time_s * 1e6

    def level(self) -> tuple[float, float]:
        return level(tuple(v / self.count for v in self.acc))

    def noise_density(self) -> tuple[float, float] | None:
        """The accelerometers' and gyros' white noise at rest (m/s^2/sqrt(Hz), rad/s/sqrt(Hz)):
        the steps between samples (their RMS, the largest 1 % left out, over the square root of
        2), RMS over the axes, times the square root of the sample interval; of this window, else of the last at rest before motion restarted
        the levelling. None unless at rest over NOISE_SAMPLES samples or more."""
        return self._density() or self.rest_noise

    def _density(self) -> tuple[float, float] | None:
        n = self.count
        if not self.static or n < NOISE_SAMPLES or not self.t1 > self.t0:
            return None
        dt = (self.t1 - self.t0) * 1e-6 / (n - 1)
        sq = np.sort(np.square(np.array(self.steps)), axis=0)
        keep = len(sq) - max(1, len(sq) // 100)
        var = sq[:keep].mean(axis=0) / 2.0
        return tuple(float(np.sqrt(var[k:k + 3].mean() * dt)) for k in (0, 3))

    def mag_median(self) -> np.ndarray:
        """Per axis: one corrupt sample (a count pinned at its limit) cannot turn the heading,
        as it could the mean."""
        return np.median(np.array(self.mags), axis=0)

    def gyro_bias(self, quat_nb, lat: float) -> tuple[float, float, float] | None:
        """A resting IMU's mean rate is its gyro bias plus the Earth rate: good enough to start
        from. None unless the IMU rested over more than one sample (a single sample, as when a
        fix comes in motion right after the first, is no mean)."""
        if not (self.static and self.t1 > self.t0):
            return None
        w_ie_b = quat_to_dcm(quat_nb).T @ np.array(earth.earth_rate_n(lat))
        return tuple(float(v) for v in np.array(self.gyro) / self.count - w_ie_b)

    def span_s(self) -> float:
        return (self.t1 - self.t0) * 1e-6


def course_heading(f: GnssFix, a, vel_sigma: float) -> Heading:
    """The heading of the GPS course: the vehicle's own, give or take a sideslip
    (``align.yaw_sigma_course_rad``) and what the velocity's noise does to the course at this
    speed (10 deg at 1 m/s with 0.18 m/s of noise)."""
    speed = math.hypot(*f.vel_ne)
    return Heading(math.atan2(f.vel_ne[1], f.vel_ne[0]), math.hypot(a.yaw_sigma_course_rad, vel_sigma / speed),
                   "GPS course")


def initial_heading(lvl: Levelling, f: GnssFix, a, roll: float, pitch: float, moving: bool,
                    vel_sigma: float, declination: float) -> Heading | None:
    """The heading to start from, by the first source that has one (None: wait)."""
    if a.use_mag and lvl.mags:
        m = quat_to_dcm(euler_to_quat(roll, pitch, 0.0)) @ lvl.mag_median()
        return Heading(math.atan2(-m[1], m[0]) + declination, a.yaw_sigma_mag_rad, "magnetometer")
    if f.yaw_rad is not None and math.isfinite(f.yaw_rad):
        return Heading(f.yaw_rad, a.yaw_sigma_gps_rad, "receiver heading")
    if moving:
        return course_heading(f, a, vel_sigma)
    return None


class Start(NamedTuple):
    """The INS's start from a fix: its state at the IMU time and its 1-sigmas."""

    lat: float
    lon: float
    alt: float
    vel_n: tuple
    quat_nb: np.ndarray
    pos_sigma: float
    vel_sigma: float
    att_sigma: tuple  # roll, pitch, heading
    gyro_bias: tuple | None
    level_s: float
    heading: Heading
    declination: float | None  # as :func:`declination` gave it (None: not known)


def start_at_fix(lvl: Levelling, f: GnssFix, a, meas, declination_of, imu_us: int,
                 earth_radius_m: float) -> Start | str:
    """Where the INS starts from ``f`` at the IMU time ``imu_us`` (``meas``: the GNSS
    measurement, for the fix's sigmas, latency and lever arm; ``declination_of()``: the
    magnetic declination, asked once levelled), or why it cannot yet (levelling, waiting for a
    heading). The fix is of an earlier instant (its latency): it is carried to the
    IMU time with its velocity, and from the antenna to the IMU."""
    speed = math.hypot(*f.vel_ne) if f.vel_ne is not None else 0.0
    moving = speed >= a.course_min_speed
    if not lvl.ready(a) and not moving:
        return "levelling"
    roll, pitch = lvl.level()
    sig_h, _, sig_vel = meas.sigmas(f)
    decl = declination_of()
    heading = initial_heading(lvl, f, a, roll, pitch, moving, sig_vel, 0.0 if decl is None else decl)
    if heading is None:
        return "levelled, waiting for heading"
    q = euler_to_quat(roll, pitch, heading.yaw)
    vel = (0.0, 0.0, 0.0)
    if f.vel_ne is not None:
        vel = (f.vel_ne[0], f.vel_ne[1], f.vel_d if f.vel_d is not None else 0.0)
    lat, lon, alt = f.lat_rad, f.lon_rad, f.alt_m
    r_n, r_e = earth.radii(lat, earth_radius_m)
    late = (imu_us - (f.time_us - meas.ins_latency_us)) * 1e-6
    off = np.array(vel) * late
    lever_n = meas.lever_n(quat_to_dcm(q))
    if lever_n is not None:
        off -= lever_n
    lat += float(off[0]) / (r_n + alt)
    lon += float(off[1]) / ((r_e + alt) * math.cos(lat))
    alt -= float(off[2])
    return Start(lat, lon, alt, vel, q, sig_h, sig_vel, (a.tilt_sigma_rad, a.tilt_sigma_rad, heading.sigma),
                 lvl.gyro_bias(q, lat), lvl.span_s(), heading, decl)


def declination(a, year: float | None, f: GnssFix) -> float | None:
    """``align.mag_declination_rad`` where it is set (not 0); else the World Magnetic Model's at
    the fix, for a known date (the filter has no clock); else None (not known: the alignment
    takes 0). ValueError for a date or place outside the model."""
    if a.mag_declination_rad != 0.0:
        return a.mag_declination_rad
    if year is None or not a.declination_from_model:
        return None
    return geomag.declination_rad(f.lat_rad, f.lon_rad, f.alt_m, year)
