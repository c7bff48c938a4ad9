"""A tiny truth generator for the filter's fault tests (the emitter lives in sitl/).

The truth is the mechanisation itself fed with exact sensor values for a
commanded motion (rest, accelerate, cruise, turns), so it is consistent with
the INS by construction; the test IMU adds biases and white noise, the GNSS
adds white noise. Seeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navsvc import earth
from navsvc.rotation import quat_to_dcm
from navsvc.strapdown import Strapdown
from navsvc.types import GnssFix, ImuSample

LAT0, LON0, ALT0 = math.radians(45.0), math.radians(20.0), 200.0


@dataclass
class Run:
    imu: list  # ImuSample
    fixes: list  # GnssFix
    truth_t: np.ndarray  # (N,) us
    truth: np.ndarray  # (N, 7): lat, lon, alt, vn, ve, vd, yaw


def commanded(t: float, rest_s: float):
    """Forward acceleration and yaw rate: rest, speed up to 15 m/s, then S-turns."""
    if t < rest_s:
        return 0.0, 0.0
    u = t - rest_s
    acc = 1.5 if u < 10.0 else 0.0
    rate = 0.0 if u < 15.0 else 0.15 * math.sin(2 * math.pi * (u - 15.0) / 40.0)
    return acc, rate


def generate(duration_s=120.0, seed=1, imu_hz=100.0, gps_hz=5.0, rest_s=3.0, gyro_bias=(2e-3, -1e-3, 3e-3),
             accel_bias=(0.05, -0.08, 0.1), gyro_noise=1e-4, accel_noise=1e-3, pos_sigma=0.5, alt_sigma=1.0,
             vel_sigma=0.1, mag=False) -> Run:
    rng = np.random.default_rng(seed)
    dt_us = int(round(1e6 / imu_hz))
    n = int(duration_s * imu_hz) + 1
    sd = Strapdown(0, LAT0, LON0, ALT0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    imu, fixes, tt, truth = [], [], [], []
    speed = 0.0
    gps_every = int(round(imu_hz / gps_hz))
    mag_n = np.array([0.22, 0.02, 0.42])
    for k in range(n):
        t = k * dt_us * 1e-6
        acc, rate = commanded(t, rest_s)
        mat_bn = quat_to_dcm(sd.quat_nb).T
        w_in = np.add(earth.earth_rate_n(sd.lat), earth.transport_rate_n(sd.lat, sd.alt, sd.vel_n))
        g = earth.gravity(sd.lat, sd.alt)
        # level flight: forward acceleration, centripetal force, gravity reaction, Coriolis kept level
        cor = np.cross(2 * np.array(earth.earth_rate_n(sd.lat)) + np.array(earth.transport_rate_n(
            sd.lat, sd.alt, sd.vel_n)), sd.vel_n)
        f_b = np.array([acc, speed * rate, 0.0]) + mat_bn @ (cor + np.array([0.0, 0.0, -g]))
        w_b = np.array([0.0, 0.0, rate]) + mat_bn @ w_in
        sd.step(k * dt_us, tuple(w_b), tuple(f_b))
        sd.vd, sd.alt = 0.0, ALT0  # hold the level: a truth, not an INS
        speed = math.hypot(sd.vn, sd.ve)
        yaw = math.atan2(2 * (sd.qw * sd.qz + sd.qx * sd.qy), 1 - 2 * (sd.qy ** 2 + sd.qz ** 2))
        tt.append(k * dt_us)
        truth.append((sd.lat, sd.lon, sd.alt, sd.vn, sd.ve, sd.vd, yaw))
        gyro = w_b + np.array(gyro_bias) + gyro_noise * math.sqrt(imu_hz) * rng.normal(size=3)
        accel = f_b + np.array(accel_bias) + accel_noise * math.sqrt(imu_hz) * rng.normal(size=3)
        m = tuple(quat_to_dcm(sd.quat_nb).T @ mag_n) if mag else None
        imu.append(ImuSample(k * dt_us, tuple(float(v) for v in gyro), tuple(float(v) for v in accel), m))
        if k % gps_every == 0 and k > 0:
            r_n, r_e = earth.radii(sd.lat)
            e = rng.normal(size=6)
            fixes.append(GnssFix(k * dt_us, 3, sd.lat + pos_sigma * e[0] / (r_n + sd.alt),
                                 sd.lon + pos_sigma * e[1] / ((r_e + sd.alt) * math.cos(sd.lat)),
                                 sd.alt + alt_sigma * e[2], (sd.vn + vel_sigma * e[3], sd.ve + vel_sigma * e[4]),
                                 sd.vd + vel_sigma * e[5], pos_sigma, alt_sigma, vel_sigma, 12))
    return Run(imu, fixes, np.array(tt), np.array(truth))


def merged(run: Run, fixes=None):
    """IMU samples and fixes in time order (a fix after the IMU sample of the same time)."""
    fixes = run.fixes if fixes is None else fixes
    out, j = [], 0
    for s in run.imu:
        out.append(s)
        while j < len(fixes) and fixes[j].time_us <= s.time_us:
            out.append(fixes[j])
            j += 1
    return out


def errors(sol_list, run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time_us, NED position error (N,3), velocity error (N,3)) of solutions against the truth."""
    idx = {t: i for i, t in enumerate(run.truth_t)}
    ts, pe, ve = [], [], []
    for s in sol_list:
        i = idx.get(s.time_us)
        if i is None:
            continue
        lat, lon, alt, vn, vE, vd, _ = run.truth[i]
        r_n, r_e = earth.radii(lat)
        ts.append(s.time_us)
        pe.append(((s.lat_rad - lat) * (r_n + alt), (s.lon_rad - lon) * (r_e + alt) * math.cos(lat),
                   -(s.alt_m - alt)))
        ve.append(np.subtract(s.vel_n, (vn, vE, vd)))
    return np.array(ts), np.array(pe), np.array(ve)
