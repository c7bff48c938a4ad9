"""Strapdown mechanisation in the local-level NED frame on a WGS-84 Earth.

The IMU reports rates (rad/s) and specific force (m/s^2) at sample instants,
not increments. Between two samples the rates and forces are taken as linear
in time; integrating that model gives the angle and velocity increments with
their exact second-order coning and sculling terms:

    dtheta = (w0 + w1) T / 2            coning   = T^2 / 12 * (w0 x w1)
    dv     = (f0 + f1) T / 2            sculling = T^2 / 12 * (w0 x f1 + f0 x w1)
    dv_b   = dv + dtheta x dv / 2 + sculling       (velocity rotation + sculling)

Attitude: ``q_nb <- q(-w_in T) * q_nb * q(dtheta + coning)`` (the nav frame
rotates at Earth rate plus transport rate). Velocity: the body increment is
rotated into the nav frame at the start of the interval, corrected for the
nav-frame rotation over the interval, and gravity and Coriolis are added.
Position is geodetic (lat, lon, alt), integrated with the mean velocity.

The per-sample path is plain Python floats: on small arrays numpy costs ten
times more per call than the arithmetic itself (see shared/measured.md).
Radii and normal gravity change slowly, so they are refreshed every
``SLOW_EVERY`` samples rather than every sample.
"""

from __future__ import annotations

import math

from . import earth
from .rotation import quat_to_dcm

SLOW_EVERY = 8  # samples between refreshes of radii, gravity and Earth rate


class Strapdown:
    """The INS state as plain floats, and its integration step.

    Parameters
    ----------
    time_us : int
        Time of the state.
    lat, lon, alt : float
        Geodetic position, rad, rad, m.
    vel_n : sequence of 3 floats
        NED velocity, m/s.
    quat_nb : sequence of 4 floats
        Attitude, body to nav, (w, x, y, z).

    Attributes
    ----------
    gyro_bias_b, accel_bias_b : list of 3 floats
        Sensor corrections subtracted from every sample (feedback scheme).
    dv_n_sum : list of 3 floats
        Sum of nav-frame specific-force increments since the last
        :meth:`take_force`, for the error model's specific-force terms.
    """

    __slots__ = ("time_us", "lat", "lon", "alt", "vn", "ve", "vd", "qw", "qx", "qy", "qz",
                 "gyro_bias_b", "accel_bias_b", "gyro_gain_b", "accel_gain_b", "dth_b_sum", "dv_b_sum", "_w0", "_f0", "_count", "_r_n", "_r_e", "_g",
                 "_wie_n", "_wie_d", "dv_n_sum", "dt_sum")

    def __init__(self, time_us: int, lat: float, lon: float, alt: float, vel_n, quat_nb):
        self.time_us = int(time_us)
        self.lat, self.lon, self.alt = float(lat), float(lon), float(alt)
        self.vn, self.ve, self.vd = (float(v) for v in vel_n)
        self.qw, self.qx, self.qy, self.qz = (float(v) for v in quat_nb)
        self.gyro_bias_b = [0.0, 0.0, 0.0]
        self.accel_bias_b = [0.0, 0.0, 0.0]
        # 1 - scale-factor correction: corrected = (measured - bias) * gain
        self.gyro_gain_b = [1.0, 1.0, 1.0]
        self.accel_gain_b = [1.0, 1.0, 1.0]
        self.dth_b_sum = [0.0, 0.0, 0.0]
        self.dv_b_sum = [0.0, 0.0, 0.0]
        self._w0 = None  # previous corrected rate and force: the start of the interval
        self._f0 = None
        self.dv_n_sum = [0.0, 0.0, 0.0]
        self.dt_sum = 0.0
        self._count = 0
        self.refresh_earth()

    def refresh_earth(self) -> None:
        """Recompute radii of curvature, normal gravity and Earth rate at the current position."""
        self._r_n, self._r_e = earth.radii(self.lat)
        self._g = earth.gravity(self.lat, self.alt)
        self._wie_n = earth.RATE * math.cos(self.lat)
        self._wie_d = -earth.RATE * math.sin(self.lat)

    @property
    def gravity(self) -> float:
        return self._g

    @property
    def radii(self) -> tuple[float, float]:
        return self._r_n, self._r_e

    def restart(self, time_us: int) -> None:
        """Forget the previous sample: the next one starts a new interval (after a gap)."""
        self._w0 = None
        self._f0 = None
        self.time_us = int(time_us)

    def step(self, time_us: int, gyro_b, accel_b) -> float:
        """Integrate from the previous sample to this one.

        Parameters
        ----------
        time_us : int
            Sample time; must be later than the previous one (the caller checks).
        gyro_b, accel_b : sequence of 3 floats
            Measured rate (rad/s) and specific force (m/s^2), body frame.

        Returns
        -------
        float
            The interval integrated, s (0 for the first sample after a restart).
        """
        gb, ab, gk, ak = self.gyro_bias_b, self.accel_bias_b, self.gyro_gain_b, self.accel_gain_b
        w1x, w1y, w1z = (gyro_b[0] - gb[0]) * gk[0], (gyro_b[1] - gb[1]) * gk[1], (gyro_b[2] - gb[2]) * gk[2]
        f1x, f1y, f1z = (accel_b[0] - ab[0]) * ak[0], (accel_b[1] - ab[1]) * ak[1], (accel_b[2] - ab[2]) * ak[2]
        w0, f0 = self._w0, self._f0
        self._w0 = (w1x, w1y, w1z)
        self._f0 = (f1x, f1y, f1z)
        t = (time_us - self.time_us) * 1e-6
        self.time_us = time_us
        if w0 is None:
            return 0.0
        w0x, w0y, w0z = w0
        f0x, f0y, f0z = f0

        # increments of the linear-in-time rate and force model
        h = 0.5 * t
        c = t * t / 12.0
        ax, ay, az = (w0x + w1x) * h, (w0y + w1y) * h, (w0z + w1z) * h
        vx, vy, vz = (f0x + f1x) * h, (f0y + f1y) * h, (f0z + f1z) * h
        px = ax + c * (w0y * w1z - w0z * w1y)
        py = ay + c * (w0z * w1x - w0x * w1z)
        pz = az + c * (w0x * w1y - w0y * w1x)
        bx = vx + 0.5 * (ay * vz - az * vy) + c * (w0y * f1z - w0z * f1y + f0y * w1z - f0z * w1y)
        by = vy + 0.5 * (az * vx - ax * vz) + c * (w0z * f1x - w0x * f1z + f0z * w1x - f0x * w1z)
        bz = vz + 0.5 * (ax * vy - ay * vx) + c * (w0x * f1y - w0y * f1x + f0x * w1y - f0y * w1x)

        self._count += 1
        if self._count >= SLOW_EVERY:
            self._count = 0
            self.refresh_earth()
        r_n = self._r_n + self.alt
        r_e = self._r_e + self.alt
        vn, ve, vd = self.vn, self.ve, self.vd
        tan_lat = math.tan(self.lat)
        wie_n, wie_d = self._wie_n, self._wie_d
        wen_n, wen_e, wen_d = ve / r_e, -vn / r_n, -ve * tan_lat / r_e
        win_n, win_e, win_d = wie_n + wen_n, wen_e, wie_d + wen_d

        # body increment into the nav frame at the start of the interval
        qw, qx, qy, qz = self.qw, self.qx, self.qy, self.qz
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        dn = (1 - 2 * (yy + zz)) * bx + 2 * (xy - wz) * by + 2 * (xz + wy) * bz
        de = 2 * (xy + wz) * bx + (1 - 2 * (xx + zz)) * by + 2 * (yz - wx) * bz
        dd = 2 * (xz - wy) * bx + 2 * (yz + wx) * by + (1 - 2 * (xx + yy)) * bz
        # the nav frame turns by w_in T over the interval: take the increment at mid-rotation
        dn, de, dd = (dn - h * (win_e * dd - win_d * de), de - h * (win_d * dn - win_n * dd),
                      dd - h * (win_n * de - win_e * dn))
        s = self.dth_b_sum
        s[0] += ax
        s[1] += ay
        s[2] += az
        s = self.dv_b_sum
        s[0] += vx
        s[1] += vy
        s[2] += vz
        s = self.dv_n_sum
        s[0] += dn
        s[1] += de
        s[2] += dd
        self.dt_sum += t
        # Coriolis and transport: (2 w_ie + w_en) x v
        cn, ce, cd = 2 * wie_n + wen_n, wen_e, 2 * wie_d + wen_d
        vn1 = vn + dn - (ce * vd - cd * ve) * t
        ve1 = ve + de - (cd * vn - cn * vd) * t
        vd1 = vd + dd - (cn * ve - ce * vn) * t + self._g * t
        self.vn, self.ve, self.vd = vn1, ve1, vd1

        self.lat += h * (vn + vn1) / r_n
        self.lon += h * (ve + ve1) / (r_e * math.cos(self.lat))
        self.alt -= h * (vd + vd1)

        # attitude: body rotation on the right, nav-frame rotation on the left
        a2 = px * px + py * py + pz * pz
        if a2 < 1e-12:
            rw, rs = 1.0 - a2 / 8.0, 0.5 - a2 / 48.0
        else:
            a = math.sqrt(a2)
            rw, rs = math.cos(0.5 * a), math.sin(0.5 * a) / a
        rx, ry, rz = rs * px, rs * py, rs * pz
        q1w = qw * rw - qx * rx - qy * ry - qz * rz
        q1x = qw * rx + qx * rw + qy * rz - qz * ry
        q1y = qw * ry - qx * rz + qy * rw + qz * rx
        q1z = qw * rz + qx * ry - qy * rx + qz * rw
        # nav rotation by -w_in T: small, first order is exact to 1e-15 at these rates
        nx, ny, nz = -h * win_n, -h * win_e, -h * win_d
        q2w = q1w - nx * q1x - ny * q1y - nz * q1z
        q2x = nx * q1w + q1x + ny * q1z - nz * q1y
        q2y = ny * q1w + q1y + nz * q1x - nx * q1z
        q2z = nz * q1w + q1z + nx * q1y - ny * q1x
        k = 1.0 / math.sqrt(q2w * q2w + q2x * q2x + q2y * q2y + q2z * q2z)
        self.qw, self.qx, self.qy, self.qz = q2w * k, q2x * k, q2y * k, q2z * k
        return t

    def take_force(self) -> tuple[tuple[float, float, float], float]:
        """Mean nav-frame specific force (m/s^2) since the last call, and the time it covers."""
        s, t = self.dv_n_sum, self.dt_sum
        out = (s[0] / t, s[1] / t, s[2] / t) if t > 0.0 else (0.0, 0.0, -self._g)
        self.dv_n_sum = [0.0, 0.0, 0.0]
        self.dt_sum = 0.0
        return out, t

    def take_body_means(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Mean body rate (rad/s) and specific force (m/s^2) over the last ``t`` seconds of steps."""
        a, v = self.dth_b_sum, self.dv_b_sum
        self.dth_b_sum = [0.0, 0.0, 0.0]
        self.dv_b_sum = [0.0, 0.0, 0.0]
        if t <= 0.0:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        return (a[0] / t, a[1] / t, a[2] / t), (v[0] / t, v[1] / t, v[2] / t)

    @property
    def quat_nb(self) -> tuple[float, float, float, float]:
        return (self.qw, self.qx, self.qy, self.qz)

    @property
    def vel_n(self) -> tuple[float, float, float]:
        return (self.vn, self.ve, self.vd)

    def mat_nb(self):
        """Body-to-nav DCM as a numpy array (for the error model, at the covariance rate)."""
        return quat_to_dcm(self.quat_nb)
