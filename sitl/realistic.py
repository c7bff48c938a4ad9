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

from .imudata import ImuData, ImuErrors
from .noise import BlockNormals

G0 = 9.80665
DEG = math.pi / 180.0
VIBRATIONS = ("none", "multirotor", "car", "plane", "walk", "measured")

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
        self._timing = BlockNormals((*self.key, 2), 3)
        self._phase = 0.0  # the running phase of the base frequency, cycles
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
            return np.full(m, 1.8), np.clip(speed / 1.2, 0.0, 1.0), np.zeros(m)
        if kind == "measured":  # measured in motion (above 0.5 m/s, or 1 m above the start): so it is here
            moving = (speed > 0.5) | (truth.alt[:m] - truth.origin[2] > 1.0)
            return np.full(m, self.cfg.vibration_line_hz), moving.astype(float), np.clip(speed / 20.0, 0.0, 1.0)
        return np.zeros(m), np.zeros(m), np.clip(speed / 20.0, 0.0, 1.0)

    def measure(self, a, b, s, gyro_true, accel_true, mag_true, g_bias, a_bias, g_w, a_w, m_w, truth):
        """The realistic measurement of rows ``a`` to ``b``; ``s`` is the legacy :class:`ImuStream`."""
        cfg, m = self.cfg, b - a
        dt = s.dt
        t = (truth.time_us[:m] - truth.time_us[0] + a * round(dt * 1e6)) * 1e-6  # seconds of the run
        base, level, throttle = self._base_hz(truth, accel_true, m)
        # the phase runs on (a sequential sum from where the last piece left it)
        cyc = np.cumsum(np.concatenate([[self._phase], base * dt]))
        self._phase = cyc[-1]
        cyc = cyc[:-1]
        vib_a, vib_g = np.zeros((m, 3)), np.zeros((m, 3))
        for h, amp_a, amp_g, ph_a, ph_g in self.lines:
            arg = 2 * math.pi * h * cyc[:, None]
            vib_a += amp_a * np.sin(arg + ph_a)
            vib_g += amp_g * np.sin(arg + ph_g)
        if cfg.vibration == "measured":
            # an oscillation, not a drift: the first difference of white rows, whose sum (the angle
            # and velocity it adds) stays bounded, with the same rms per sample
            w = self._broad.rows(a, b + 1)
            broad = (w[1:] - w[:-1]) / math.sqrt(2.0)
        else:
            broad = self._broad.rows(a, b)
        vib_a += broad[:, :3] * self.floor[0] * cfg.vibration_scale
        vib_g += broad[:, 3:] * self.floor[1] * cfg.vibration_scale
        vib_a *= level[:, None]
        vib_g *= level[:, None]

        warm = (1.0 - np.exp(-t / cfg.temp_tau_s))[:, None]
        g_bias = g_bias + warm * self.temp_g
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
        extra = {"vibration_accel_m_s2": vib_a, "vibration_gyro_rad_s": vib_g, "gyro_g_sens_rad_s": g_sens,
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
