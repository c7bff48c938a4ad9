"""The errors real sensors have and the navigation filter does not model (issue 15).

Each one is off by default (its setting 0 or ``"none"``), so a profile without them
gives the legacy numbers to the bit; the ``realistic-*`` scenarios switch them on.
Every draw here comes from keyed blocks (:class:`sitl.noise.BlockNormals`, one key
per process, or one generator per time slot), never from the legacy streams, so
the run is the same whatever its pieces and whatever else is switched on. The
numbers and their sources are in sitl/README.md ("Realistic errors").
"""

from __future__ import annotations

import math

import numpy as np

from navsvc import earth

from .imudata import ImuData, ImuErrors
from .noise import BandStream, BlockNormals

G0 = 9.80665
DEG = math.pi / 180.0
VIBRATIONS = ("none", "multirotor", "car", "plane", "walk", "measured")
WALK_FULL_M_S = 1.2  # the walk's gait is at full amplitude from this speed, in proportion below it
# the measured kind is on in the motion it was measured in: from 0.5 m/s or 1 m above the start, ramped
# over these (a smooth level: its rate enters the body's motion, see ImuErrorsModel.moved)
MEASURED_SPEED_M_S, MEASURED_RAMP_M_S = 0.5, 0.5
MEASURED_HEIGHT_M, MEASURED_RAMP_M = 1.0, 1.0

# Vibration lines per vehicle: (harmonic of the base frequency, accel amplitude FRD m/s^2,
# gyro amplitude FRD rad/s), plus a broadband floor (accel, gyro rms per sample). The
# base frequency follows the vehicle (see _base_hz). Amplitudes are after the sensor's
# own low-pass, at the level ArduPilot calls acceptable (VIBE below 30 m/s^2 peak).
LINES = {
    "multirotor": ([(1.0, (3.0, 3.0, 6.0), (0.05, 0.05, 0.02)), (2.0, (1.5, 1.5, 3.0), (0.02, 0.02, 0.01)),
                    (0.5, (1.0, 1.0, 0.5), (0.01, 0.01, 0.005))], (1.5, 0.02)),
    "car": ([(1.0, (0.3, 0.3, 0.6), (0.005, 0.005, 0.003)), (2.0, (0.1, 0.1, 0.3), (0.002, 0.002, 0.001))],
            (0.4, 0.01)),
    "plane": ([(1.0, (2.0, 2.0, 3.0), (0.03, 0.03, 0.03)), (2.0, (0.8, 0.8, 1.2), (0.01, 0.01, 0.01))],
              (1.0, 0.01)),
    "walk": ([(1.0, (1.5, 0.0, 2.5), (0.0, 0.10, 0.0)), (2.0, (0.4, 0.0, 1.0), (0.0, 0.03, 0.0)),
              (0.5, (0.0, 0.8, 0.0), (0.15, 0.0, 0.20))], (0.3, 0.02)),
}


def _rot(rpy_rad) -> np.ndarray:
    r, p, y = rpy_rad
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3, 3) cross-product matrices [v x] of (N, 3) rows."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def _offdiag(rng, sigma) -> np.ndarray:
    e = rng.standard_normal((3, 3)) * sigma
    np.fill_diagonal(e, 0.0)
    return e


class ImuErrorsModel:
    """The realistic IMU errors of one run (``cfg``: :class:`sitl.imu.ImuConfig`)."""

    def __init__(self, cfg, n: int, key: tuple[int, ...]):
        self.cfg, self.n, self.key = cfg, n, tuple(key)
        self._g_lim = cfg.gyro_range_deg_s * DEG
        self._a_lim = cfg.accel_range_g * G0
        self.on = bool(cfg.vibration != "none" or cfg.misalignment_deg or any(cfg.mounting_deg)
                       or cfg.gyro_g_sens_deg_s_g or cfg.temp_gyro_bias_deg_s or cfg.temp_accel_bias_mg
                       or cfg.gyro_drift_deg_s_min
                       or cfg.accel_lsb_mg or cfg.gyro_lsb_deg_s or cfg.time_jitter_us or cfg.drop_pct
                       or cfg.repeat_pct or cfg.mag_soft_iron_pct or any(cfg.mag_motor_gauss))
        rng = np.random.default_rng(np.random.SeedSequence([*self.key, 0]))
        self.mis_g = np.eye(3) + _offdiag(rng, cfg.misalignment_deg * DEG)
        self.mis_a = np.eye(3) + _offdiag(rng, cfg.misalignment_deg * DEG)
        self.mount = _rot(np.radians(cfg.mounting_deg)).T  # body to sensor
        self.g_sens = rng.standard_normal((3, 3)) * cfg.gyro_g_sens_deg_s_g * DEG / G0  # rad/s per m/s^2
        self.temp_g = rng.standard_normal(3) * cfg.temp_gyro_bias_deg_s * DEG
        self.temp_a = rng.standard_normal(3) * cfg.temp_accel_bias_mg * 1e-3 * G0
        soft = rng.standard_normal((3, 3)) * cfg.mag_soft_iron_pct * 1e-2
        self.soft_iron = np.eye(3) + 0.5 * (soft + soft.T)
        if cfg.vibration == "measured":  # one line at a fixed frequency and a floor, per axis
            lines = [(1.0, cfg.vibration_line_accel_m_s2, cfg.vibration_line_gyro_rad_s)]
            self.floor = (np.asarray(cfg.vibration_accel_m_s2), np.asarray(cfg.vibration_gyro_rad_s))
        else:
            lines, self.floor = LINES.get(cfg.vibration, ([], (0.0, 0.0)))
        self.lines = [(h, np.array(a) * cfg.vibration_scale, np.array(g) * cfg.vibration_scale,
                       rng.uniform(0, 2 * math.pi, 3), rng.uniform(0, 2 * math.pi, 3)) for h, a, g in lines]
        self._broad = BlockNormals((*self.key, 1), 6)
        # a measured floor with its band (calibrate's) is the body's motion (moved()): a displacement
        # whose second difference is the force, an angle whose first is the rate, each falling as f^-4
        # above the band; without one, the first difference of white rows on the sensed signals
        dt = 1.0 / cfg.rate_hz
        measured = cfg.vibration == "measured"
        self._bands = (BandStream(self._broad, (0, 1, 2), n, dt, cfg.vibration_floor_accel_hz, 4)
                       if measured and cfg.vibration_floor_accel_hz else None,
                       BandStream(self._broad, (3, 4, 5), n, dt, cfg.vibration_floor_gyro_hz, 3)
                       if measured and cfg.vibration_floor_gyro_hz else None)
        self._timing = BlockNormals((*self.key, 2), 3)
        self._phase = 0.0  # the running phase of the base frequency, cycles (moved())
        self._line = None  # (first row, line force, line rate) of the last piece moved()
        self._last = None  # the last sample (gyro, accel, mag) sent: what a repeated row repeats
        self._drop_z = _quantile(1.0 - cfg.drop_pct / 100.0)
        self._repeat_z = _quantile(1.0 - cfg.repeat_pct / 100.0)

    def drawn(self) -> dict[str, str]:
        """The errors drawn once for the run, for the log's metadata."""
        c = self.cfg
        return {"vibration": c.vibration, "vibration_scale": str(c.vibration_scale),
                "gyro_misalignment": str(self.mis_g.round(9).tolist()),
                "accel_misalignment": str(self.mis_a.round(9).tolist()),
                "mounting_rpy_deg": str(list(c.mounting_deg)),
                "gyro_g_sensitivity_rad_s_per_m_s2": str(self.g_sens.round(12).tolist()),
                "temp_gyro_bias_end_rad_s": str(self.temp_g.tolist()),
                "temp_accel_bias_end_m_s2": str(self.temp_a.tolist()), "temp_tau_s": str(c.temp_tau_s),
                "gyro_drift_deg_s_min": str(c.gyro_drift_deg_s_min), "gyro_drift_time_min": str(c.gyro_drift_time_min),
                "gyro_drift_start_s": str(c.gyro_drift_start_s),
                "mag_soft_iron": str(self.soft_iron.round(9).tolist()),
                "mag_motor_gauss": str(list(c.mag_motor_gauss)),
                "time_jitter_us": str(c.time_jitter_us), "drop_pct": str(c.drop_pct),
                "repeat_pct": str(c.repeat_pct)}

    def clip(self, gyro: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's range: a reading beyond it reads the range."""
        return np.clip(gyro, -self._g_lim, self._g_lim), np.clip(accel, -self._a_lim, self._a_lim)

    def _base_hz(self, truth, accel_true, m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Base vibration frequency, vibration level (0-1) and throttle (0-1) per sample."""
        speed = np.linalg.norm(truth.vel_n[:m], axis=1)
        kind = self.cfg.vibration
        if kind == "multirotor":
            airborne = (truth.alt[:m] - truth.origin[2] > 0.2) | (speed > 0.2)
            thrust = np.linalg.norm(accel_true, axis=1) / G0
            throttle = np.where(airborne, np.clip(0.5 * thrust, 0.0, 1.0), 0.0)
            # blade-pass frequency of a 2-blade prop: ~190 Hz at hover, rising with the square root of thrust
            return 190.0 * np.sqrt(np.maximum(thrust, 0.1)), airborne.astype(float), throttle
        if kind == "car":
            # a four-cylinder engine's firing order (2 per rev): idle 800 rpm, about 2.2 Hz per m/s in gear
            return 26.7 + 2.2 * speed, np.ones(m), np.clip(speed / 20.0, 0.0, 1.0)
        if kind == "plane":
            return np.full(m, 120.0), np.ones(m), np.clip(speed / 25.0, 0.0, 1.0)
        if kind == "walk":
            return np.full(m, 1.8), np.clip(speed / WALK_FULL_M_S, 0.0, 1.0), np.zeros(m)
        if kind == "measured":  # measured in motion (above 0.5 m/s, or 1 m above the start): so it is here
            x_s, x_h = self._measured_level_args(truth, m)
            moving = np.clip(np.maximum(x_s, x_h), 0.0, 1.0)
            return np.full(m, self.cfg.vibration_line_hz), moving, np.clip(speed / 20.0, 0.0, 1.0)
        return np.zeros(m), np.zeros(m), np.clip(speed / 20.0, 0.0, 1.0)

    def moved(self, a: int, b: int, truth):
        """``truth`` (rows ``a`` on, :class:`sitl.trajectory.Truth`) with the vibration lines as what they
        are, the body's own small motion: an attitude oscillation ``theta`` and a displacement ``dp`` in
        the body axes, zero-mean, whose second derivative is each line. The truth's attitude, velocity
        and position carry them, and the true rate and specific force are those of the moving body: the
        rate plus ``theta``'s and less ``theta`` x rate, the force less ``theta`` x force (gravity seen
        tilted) plus ``dp``'s. A line added to the sensed signals alone would tell a strapdown a motion
        the truth does not have: a gyro line integrates to a tilt offset wherever it starts or stops
        (up to amplitude / omega: 1.4 deg for a 0.25 rad/s gait at 1.6 Hz, a 0.24 m/s^2 error of
        gravity), an accelerometer line to a velocity step, both outside any navigation filter's model.
        Pieces are asked for in order (the lines' phase runs on from where the last piece left it)."""
        from .trajectory import Truth, euler_to_quat

        n = len(truth)
        if (not self.lines and not any(self._bands)) or n == 0:
            return truth
        dt = 1.0 / self.cfg.rate_hz
        base, level, _ = self._base_hz(truth, truth.accel_b, n)
        level_dot = self._level_rate(truth, n)
        # the phase runs on (a sequential sum from where the last piece left it; a piece's halo row
        # after b is not carried)
        cyc = np.cumsum(np.concatenate([[self._phase], base * dt]))
        self._phase = cyc[min(b - a, n)]
        cyc = cyc[:n]
        th, th_d, dp, dv, da = (np.zeros((n, 3)) for _ in range(5))
        for h, amp_a, amp_g, ph_a, ph_g in self.lines:
            arg = 2 * math.pi * h * cyc[:, None]
            w = 2 * math.pi * h * base[:, None]
            th -= amp_g / w * np.cos(arg + ph_g)
            th_d += amp_g * np.sin(arg + ph_g)
            dp -= amp_a / w ** 2 * np.sin(arg + ph_a)
            dv -= amp_a / w * np.cos(arg + ph_a)
            da += amp_a * np.sin(arg + ph_a)
        self._add_bands(a, n, dt, th, th_d, dp, dv, da)
        lv, ld = level[:, None], level_dot[:, None]
        theta, theta_d = lv * th, lv * th_d + ld * th
        d_pos, d_vel, d_acc = lv * dp, lv * dv + ld * dp, lv * da + 2.0 * ld * dv
        # the body b' is the nominal b turned by R = exp([theta x]); its rate is R^T w + J_r(theta) theta'
        # (J_r = I - [theta x] / 2 + [theta x]^2 / 6: without the second term, lines on two axes out of
        # phase would cone into a steady drift), its force R^T (f + the displacement's acceleration,
        # with the nominal body's own turn rate in it)
        mat = truth.mat_nb()
        sk = _skew(theta)
        ang = np.linalg.norm(theta, axis=1)[:, None, None]
        small = ang < 1e-8
        safe = np.where(small, 1.0, ang)
        c1 = np.where(small, 1.0, np.sin(safe) / safe)
        c2 = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe ** 2)
        rot_b = np.eye(3) + c1 * sk + c2 * (sk @ sk)  # Rodrigues
        jr = np.eye(3) - 0.5 * sk + (sk @ sk) / 6.0
        w_nb = truth.rate_nb_b
        d_acc = d_acc + 2.0 * np.cross(w_nb, d_vel) + np.cross(w_nb, np.cross(w_nb, d_pos))
        turn = np.einsum("nij,nj->ni", jr, theta_d)
        rt = np.transpose(rot_b, (0, 2, 1))
        gyro = np.einsum("nij,nj->ni", rt, truth.gyro_b) + turn
        accel = np.einsum("nij,nj->ni", rt, truth.accel_b + d_acc)
        rate = np.einsum("nij,nj->ni", rt, w_nb) + turn
        self._line = (a, accel - truth.accel_b, gyro - truth.gyro_b)  # the lines' part, for measure()'s log
        rot = mat @ rot_b
        euler = np.stack([np.arctan2(rot[:, 2, 1], rot[:, 2, 2]), -np.arcsin(np.clip(rot[:, 2, 0], -1, 1)),
                          np.arctan2(rot[:, 1, 0], rot[:, 0, 0])], axis=1)
        euler[:, 2] = truth.euler[:, 2] + (euler[:, 2] - truth.euler[:, 2] + math.pi) % (2 * math.pi) - math.pi
        dp_n, dv_n, da_n = (np.einsum("nij,nj->ni", mat, x) for x in (d_pos, d_vel, d_acc))
        r_n, r_e = earth.radii_array(truth.lat)
        return Truth(truth.time_us, truth.lat + dp_n[:, 0] / (r_n + truth.alt),
                     truth.lon + dp_n[:, 1] / ((r_e + truth.alt) * np.cos(truth.lat)), truth.alt - dp_n[:, 2],
                     truth.vel_n + dv_n, truth.accel_n + da_n, euler,
                     rate, euler_to_quat(euler),
                     gyro, accel, truth.origin)

    def _add_bands(self, a, n, dt, th, th_d, dp, dv, da) -> None:
        """The measured floors with a band (sitl.noise.BandStream), as motion of rows ``a`` to ``a + n``:
        the gyro's an angle ``dt x / s1`` whose backward difference over dt (what the gyro senses and a
        strapdown sums back to the angle) has the floor's rms; the accelerometer's a displacement whose
        second difference over dt^2 has it."""
        (acc, gyr), c = self._bands, self.cfg
        if gyr is not None:
            x = gyr.rows(a, a + n) * (np.asarray(c.vibration_gyro_rad_s) * c.vibration_scale / gyr.diff_std(1))
            th += dt * x[2:]
            th_d += x[2:] - x[1:-1]
        if acc is not None:
            y = acc.rows(a, a + n) * (np.asarray(c.vibration_accel_m_s2) * c.vibration_scale / acc.diff_std(2))
            dp += dt * dt * y[2:]
            dv += dt * (y[2:] - y[1:-1])
            da += y[2:] - 2.0 * y[1:-1] + y[:-2]

    def _level_rate(self, truth, m) -> np.ndarray:
        """The time derivative of ``_base_hz``'s level where it follows the motion smoothly (the walk,
        the measured kind); 0 elsewhere (a multirotor's or engine's lines are fast: their angle and
        displacement are micro-radians and micrometres, and their level steps with the motors)."""
        kind = self.cfg.vibration
        if kind not in ("walk", "measured"):
            return np.zeros(m)
        v = truth.vel_n[:m]
        speed = np.linalg.norm(v, axis=1)
        speed_dot = np.einsum("ni,ni->n", v, truth.accel_n[:m]) / np.maximum(speed, 1e-6)
        if kind == "walk":
            return np.where(speed < WALK_FULL_M_S, speed_dot / WALK_FULL_M_S, 0.0)
        x_s, x_h = self._measured_level_args(truth, m)
        x = np.maximum(x_s, x_h)
        rate = np.where(x_s >= x_h, speed_dot / MEASURED_RAMP_M_S, -v[:, 2] / MEASURED_RAMP_M)
        return np.where((x > 0.0) & (x < 1.0), rate, 0.0)

    @staticmethod
    def _measured_level_args(truth, m):
        """The measured kind's level before clipping, by speed and by height: it ramps from 0 to 1
        over ``MEASURED_RAMP_*`` about the motion it was measured in (above 0.5 m/s, or 1 m up)."""
        speed = np.linalg.norm(truth.vel_n[:m], axis=1)
        x_s = (speed - MEASURED_SPEED_M_S) / MEASURED_RAMP_M_S + 0.5
        x_h = (truth.alt[:m] - truth.origin[2] - MEASURED_HEIGHT_M) / MEASURED_RAMP_M + 0.5
        return x_s, x_h

    def _drift(self, t: np.ndarray) -> np.ndarray:
        """The gyro drift ramp at seconds ``t`` of the run: a triangle of slope gyro_drift_deg_s_min per
        minute, turning every gyro_drift_time_min, alike on every axis (as ArduPilot SITL's gyro_drift)."""
        c = self.cfg
        if not c.gyro_drift_deg_s_min:
            return np.zeros(len(t))
        period = 2.0 * c.gyro_drift_time_min
        minutes = np.mod((t + c.gyro_drift_start_s) / 60.0, period)
        return np.where(minutes < 0.5 * period, minutes, period - minutes) * c.gyro_drift_deg_s_min * DEG

    def measure(self, a, b, s, gyro_true, accel_true, mag_true, g_bias, a_bias, g_w, a_w, m_w, truth):
        """The realistic measurement of rows ``a`` to ``b``; ``s`` is the legacy :class:`ImuStream`.
        The true rates and force are the moving body's (:meth:`moved`: the lines are in them)."""
        cfg, m = self.cfg, b - a
        dt = s.dt
        t = (truth.time_us[:m] - truth.time_us[0] + a * round(dt * 1e6)) * 1e-6  # seconds of the run
        _, level, throttle = self._base_hz(truth, accel_true, m)
        vib_a, vib_g = np.zeros((m, 3)), np.zeros((m, 3))
        if cfg.vibration == "measured":
            # an oscillation, not a drift: the first difference of white rows, whose sum (the angle
            # and velocity it adds) stays bounded, with the same rms per sample
            w = self._broad.rows(a, b + 1)
            broad = (w[1:] - w[:-1]) / math.sqrt(2.0)
            for cols, band in zip((slice(0, 3), slice(3, 6)), self._bands):
                if band is not None:  # the body's motion: in moved()'s lines part
                    broad[:, cols] = 0.0
        else:
            broad = self._broad.rows(a, b)
        vib_a += broad[:, :3] * self.floor[0] * cfg.vibration_scale
        vib_g += broad[:, 3:] * self.floor[1] * cfg.vibration_scale
        vib_a *= level[:, None]
        vib_g *= level[:, None]
        logged_a, logged_g = vib_a.copy(), vib_g.copy()
        if self._line is not None and self._line[0] == a:
            logged_a += self._line[1][:m]
            logged_g += self._line[2][:m]

        warm = (1.0 - np.exp(-t / cfg.temp_tau_s))[:, None]
        g_bias = g_bias + warm * self.temp_g + self._drift(t)[:, None]
        a_bias = a_bias + warm * self.temp_a
        g_sens = accel_true @ self.g_sens.T
        gyro_s = (gyro_true + vib_g) @ (self.mis_g @ self.mount).T
        accel_s = (accel_true + vib_a) @ (self.mis_a @ self.mount).T
        gyro = (1.0 + s.g_k) * gyro_s + g_bias + g_sens + g_w
        accel = (1.0 + s.a_k) * accel_s + a_bias + a_w
        mag = mag_true @ (self.soft_iron @ self.mount).T + np.asarray(cfg.mag_hard_iron_gauss) + m_w \
            + throttle[:, None] * np.asarray(cfg.mag_motor_gauss)
        clipped = (np.abs(gyro) > self._g_lim).any(axis=1) | (np.abs(accel) > self._a_lim).any(axis=1)
        gyro, accel = self.clip(gyro, accel)
        if cfg.accel_lsb_mg:
            lsb = cfg.accel_lsb_mg * 1e-3 * G0
            accel = np.rint(accel / lsb) * lsb
        if cfg.gyro_lsb_deg_s:
            lsb = cfg.gyro_lsb_deg_s * DEG
            gyro = np.rint(gyro / lsb) * lsb

        z = self._timing.rows(a, b)
        keep = z[:, 1] <= self._drop_z if cfg.drop_pct else np.ones(m, bool)
        if cfg.repeat_pct:  # the sensor did not update: the row holds the last one sent
            rep = z[:, 2] > self._repeat_z
            out = np.concatenate([gyro, accel, mag], axis=1)
            prev = self._last if self._last is not None else out[0]
            for i in np.flatnonzero(rep):
                out[i] = prev if i == 0 else out[i - 1]
            gyro, accel, mag = out[:, :3], out[:, 3:6], out[:, 6:]
            self._last = out[-1].copy()
        else:
            rep = np.zeros(m, bool)
        stamps = None
        if cfg.time_jitter_us:
            period = round(dt * 1e6)
            j = np.clip(np.rint(z[:, 0] * cfg.time_jitter_us), -(period // 3), period // 3).astype(np.int64)
            # not before boot: a run starts 1 ms after it (START_US), closer than a jitter may reach
            stamps = np.maximum(truth.time_us[:m] + j, 1)
        extra = {"vibration_accel_m_s2": logged_a, "vibration_gyro_rad_s": logged_g, "gyro_g_sens_rad_s": g_sens,
                 "clipped": clipped.astype(float), "repeated": rep.astype(float), "dropped": (~keep).astype(float),
                 "mag_interference_gauss": throttle[:, None] * np.asarray(cfg.mag_motor_gauss)}
        if stamps is not None:
            extra["stamp_error_us"] = (stamps - truth.time_us[:m]).astype(float)
        return ImuData(gyro, accel, mag, ImuErrors(g_bias, a_bias, s.g_k, s.a_k, extra), stamps, keep)


def _quantile(p: float) -> float:
    from statistics import NormalDist
    return NormalDist().inv_cdf(min(max(p, 1e-12), 1 - 1e-12))


FIX_CLASSES = {  # fix_type, noise scale (white and correlated), share of slots
    "consumer": [(3, 1.0, 0.6), (4, 0.6, 0.4)],
    "rtk": [(3, 1.0, 0.15), (4, 0.6, 0.2), (5, 0.25, 0.3), (6, 0.02, 0.35)],
}


class GnssErrorsModel:
    """The realistic receiver errors of one run (``cfg``: :class:`sitl.gnss.GnssConfig`)."""

    SLOT_S = 10.0  # multipath bursts: at most one starts in each slot of this length

    def __init__(self, cfg, key: tuple[int, ...]):
        self.cfg, self.key = cfg, tuple(key)
        self.on = bool(cfg.multipath_per_h or cfg.heavy_tail_dof or cfg.fix_mix != "none"
                       or cfg.h_acc_lie_pct or cfg.latency_untold_s)
        self._tail = BlockNormals((*self.key, 4), max(int(cfg.heavy_tail_dof), 1), block=1024)
        self._slots: dict[tuple[str, int], tuple] = {}

    def _slot(self, kind: str, k: int) -> tuple:
        got = self._slots.get((kind, k))
        if got is None:
            rng = np.random.default_rng(np.random.SeedSequence([*self.key, 5 if kind == "mp" else 6, k]))
            got = tuple(rng.random(8))
            if len(self._slots) > 4096:
                self._slots.clear()
            self._slots[(kind, k)] = got
        return got

    def apply(self, ja: int, valid_rel_us: np.ndarray, w_pos: np.ndarray, pw: np.ndarray, gm: np.ndarray):
        """(error to add, white noise scale factor per fix, reported-accuracy factor, fix types or
        None, extra arrays) for fixes valid at ``valid_rel_us`` (from the run's start)."""
        cfg, m = self.cfg, len(valid_rel_us)
        t = valid_rel_us * 1e-6
        add = np.zeros((m, 3))
        scale = np.ones(m)
        acc_factor = np.ones(m)
        fix = None
        if cfg.heavy_tail_dof:  # Student-t white noise: the same Gaussian draw over a chi-square
            nu = int(cfg.heavy_tail_dof)
            chi = (self._tail.rows(ja, ja + m) ** 2).sum(axis=1)
            f = np.sqrt(nu / np.maximum(chi, 1e-9))
            add += (w_pos * pw) * (f[:, None] - 1.0)
        if cfg.fix_mix != "none":
            classes = FIX_CLASSES[cfg.fix_mix]
            cum = np.cumsum([c[2] for c in classes])
            slot = np.floor(t / cfg.fix_slot_s).astype(np.int64)
            fix = np.empty(m, np.int64)
            for k in np.unique(slot):
                u = self._slot("fix", int(k))[0]
                c = classes[min(int(np.searchsorted(cum, u * cum[-1])), len(classes) - 1)]
                sel = slot == k
                fix[sel] = c[0]
                scale[sel] = c[1]
            add += (gm + w_pos * pw) * (scale[:, None] - 1.0)
            acc_factor *= scale
        mp = np.zeros((m, 3))
        if cfg.multipath_per_h:
            p_start = cfg.multipath_per_h * self.SLOT_S / 3600.0
            k_now = np.floor(t / self.SLOT_S).astype(np.int64)
            back = int(math.ceil(6 * cfg.multipath_mean_s / self.SLOT_S)) + 1
            for k in range(int(k_now.min()) - back, int(k_now.max()) + 1) if m else ():
                if k < 0:
                    continue
                u = self._slot("mp", k)
                if u[0] >= p_start:
                    continue
                t0 = (k + u[1]) * self.SLOT_S
                dur = -cfg.multipath_mean_s * math.log(max(u[2], 1e-12))
                sel = (t >= t0) & (t < t0 + dur)
                if not sel.any():
                    continue
                ang = 2 * math.pi * u[3]
                amp = cfg.multipath_sigma_m * math.sqrt(-2 * math.log(max(u[4], 1e-12)))  # Rayleigh
                wob = 0.5 + 0.5 * np.sin(2 * math.pi * (t[sel] - t0) / 8.0 + 2 * math.pi * u[5])
                mp[sel] += np.stack([amp * math.cos(ang) * wob, amp * math.sin(ang) * wob,
                                     1.5 * amp * (u[6] - 0.5) * 2 * wob], axis=1)
                # the receiver sees something: its accuracy grows, but by far less than the error
                acc_factor[sel] *= cfg.multipath_acc_factor
            add += mp
        lie = np.zeros(m, bool)
        if cfg.h_acc_lie_pct:
            slot = np.floor(t / self.SLOT_S).astype(np.int64)
            for k in np.unique(slot):
                if self._slot("fix", int(k))[1] < cfg.h_acc_lie_pct / 100.0:
                    lie |= slot == k
            acc_factor = np.where(lie, acc_factor * 0.4, acc_factor)
        extra = {"multipath_n_m": mp, "h_acc_lies": lie.astype(float), "noise_scale": scale.copy(),
                 "untold_latency_s": np.full(m, cfg.latency_untold_s)}
        return add, acc_factor, fix, extra

    def drawn(self) -> dict[str, str]:
        c = self.cfg
        return {"gnss_latency_told_s": str(c.latency_s), "gnss_latency_untold_s": str(c.latency_untold_s),
                "gnss_multipath_per_h": str(c.multipath_per_h), "gnss_multipath_sigma_m": str(c.multipath_sigma_m),
                "gnss_heavy_tail_dof": str(c.heavy_tail_dof), "gnss_fix_mix": c.fix_mix,
                "gnss_h_acc_lie_pct": str(c.h_acc_lie_pct)}
