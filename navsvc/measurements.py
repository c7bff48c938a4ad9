"""Measurement models: each forms its innovation, H and R from the INS and one sample.

A model says what a sample predicts about the error state, ``y = H dx + v``
with ``v ~ N(0, R)``, and nothing else: whether the sample is fused,
down-weighted or refused, and whether the INS is reset, is decided by the
controls (:mod:`navsvc.gnss_control`). The navigator gates the formed rows
(:class:`navsvc.kalman.Gate`) and fuses the ones that pass (Joseph form).

``y`` is always INS minus measurement, in NED metres and m/s, so that a
positive innovation means the INS is ahead (north, east, down) of the
measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .state_layout import ATT, BA, BG, POS, VEL
from .gnss_scatter import Scatter
from .rotation import skew
from .types import FixType, GnssFix


@dataclass(frozen=True, slots=True)
class Group:
    """Rows ``lo:hi`` of a formed measurement, gated together (``r_var``: their nominal R;
    ``stated``: whether it is what the source says of itself, not a configured guess)."""

    name: str
    lo: int
    hi: int
    r_var: float
    stated: bool = True


@dataclass(slots=True)
class Formed:
    """A measurement formed against the error state: its innovation ``nu = y - H x`` over all
    rows, ``P H^T`` and ``H P H^T``, and the groups its rows are gated in."""

    y: list
    H: np.ndarray
    nu: np.ndarray
    pht: np.ndarray
    hph: np.ndarray  # H P H^T, plus the full part of R given to :meth:`against`
    groups: list

    @classmethod
    def against(cls, y: list, H: np.ndarray, groups: list, x: np.ndarray, P: np.ndarray,
                r_more: np.ndarray | None = None) -> "Formed":
        """``r_more`` (a full, correlated part of R) rides in ``hph``: the gate sees S = H P H^T
        + R whole, and so does the Joseph update, which is given R's diagonal rest alone and
        takes K R K^T from S (the correlated part in it exactly as a full R would be)."""
        nu = np.array(y) - H @ x
        pht = P @ H.T
        hph = H @ pht
        return cls(y, H, nu, pht, hph if r_more is None else hph + r_more, groups)


class InsHistory:
    """INS states (time, lat, lon, alt, vn, ve, vd) at the covariance epochs over the last few
    seconds, for measurements that refer to the past (a GNSS fix's latency).

    States are stored plus the corrections applied since (:meth:`shift`), so that a feedback
    reset need not rewrite the history; the velocities stored are therefore the INS's as if it
    had never been corrected (:meth:`free_positions`).
    """

    __slots__ = ("_buf", "_cap", "_lo", "_hi", "_off")

    def __init__(self, seconds: float, rate_hz: float):
        self._cap = int(rate_hz * seconds) + 2
        # the last _cap states (time, lat, lon, alt, vn, ve, vd: the time in us, exact as a
        # float), oldest first, at rows _lo.._hi - 1 of a buffer twice as long plus the row
        # after them, where :meth:`free_positions` puts the INS now (moved to the front when
        # full): one array for numpy's passes, not a row of Python floats per state
        self._buf = np.empty((2 * self._cap + 1, 7))
        self._lo = self._hi = 0
        self._off = [0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

    def clear(self) -> None:
        self._lo = self._hi = 0

    def record(self, ins) -> None:
        o, lo, hi = self._off, self._lo, self._hi
        if hi == 2 * self._cap:
            self._buf[:hi - lo] = self._buf[lo:hi]
            lo, hi = 0, hi - lo
        self._buf[hi] = (ins.time_us, ins.lat + o[1], ins.lon + o[2], ins.alt + o[3], ins.vn + o[4],
                         ins.ve + o[5], ins.vd + o[6])
        hi += 1
        self._lo, self._hi = max(lo, hi - self._cap), hi

    def shift(self, dlat: float, dlon: float, dalt: float, dvn: float, dve: float, dvd: float) -> None:
        """The INS was corrected by these amounts (removed from it): every stored state is too."""
        o = self._off
        o[1] += dlat
        o[2] += dlon
        o[3] += dalt
        o[4] += dvn
        o[5] += dve
        o[6] += dvd

    def _state(self, k: int) -> list:
        """Stored state ``k`` (time as an int, as recorded)."""
        st = self._buf[k].tolist()
        st[0] = int(st[0])
        return st

    def at(self, ins, t_us: int) -> tuple[tuple, bool]:
        """The INS state at ``t_us``, interpolated, or carried at its velocity beyond either end;
        and whether ``t_us`` was older than the history (after a restart)."""
        lo, hi = self._lo, self._hi
        if t_us >= ins.time_us or hi == lo:
            return carried(ins, t_us, (ins.time_us, ins.lat, ins.lon, ins.alt, ins.vn, ins.ve, ins.vd)), False
        o = self._off
        older = np.flatnonzero(self._buf[lo:hi, 0] <= t_us)  # the newest at or before t_us
        if not len(older):
            return carried(ins, t_us, tuple(a - c for a, c in zip(self._state(lo), o))), True
        k = lo + int(older[-1])
        older = self._state(k)
        newer = self._state(k + 1) if k + 1 < hi else (
            ins.time_us, ins.lat + o[1], ins.lon + o[2], ins.alt + o[3], ins.vn + o[4], ins.ve + o[5], ins.vd + o[6])
        span = newer[0] - older[0]
        w = (t_us - older[0]) / span if span > 0 else 0.0
        return tuple(a + w * (b - a) - c for a, b, c in zip(older, newer, o)), False

    def positions(self, ins, t_us: np.ndarray) -> np.ndarray:
        """The INS position (n x 3: lat, lon, alt) at each of ``t_us`` (sorted), interpolated;
        None where the first is older than the history."""
        if not self._covers(t_us):
            return None
        lo, hi, o = self._lo, self._hi, self._off
        a = self._buf[lo:hi + 1, :4].copy()
        a[:-1, 1:] -= o[1:4]
        a[-1] = (ins.time_us, ins.lat, ins.lon, ins.alt)
        return _at_times(t_us, a[:, 0], a[:, 1:])

    def free_positions(self, ins, t_us: np.ndarray) -> np.ndarray | None:
        """Where the INS would be (n x 3, NED m from a point of the history's own) at each of
        ``t_us`` (sorted) had no fix ever corrected its velocity: its mechanisation alone, with
        the attitude and biases as corrected. Differences of these hold nothing the fixes put in
        the INS, where :meth:`positions` holds the velocity corrections made since. None where
        the first is older than the history."""
        if not self._covers(t_us):
            return None
        o, hi = self._off, self._hi
        self._buf[hi, 0] = ins.time_us
        self._buf[hi, 4:] = (ins.vn + o[4], ins.ve + o[5], ins.vd + o[6])
        a = self._buf[self._lo:hi + 1]
        return free_at(np.asarray(t_us, dtype=np.float64), a[:, 0], a[:, 4:])

    def _covers(self, t_us: np.ndarray) -> bool:
        """Whether the history reaches back to the first of ``t_us`` (sorted)."""
        return self._hi > self._lo and t_us[0] >= self._buf[self._lo, 0]


@njit(cache=True)
def free_at(t_us, times, vel):
    """The positions (n x 3) at ``t_us`` (sorted) of velocities ``vel`` (m x 3) at ``times``
    (us, rising), integrated by trapezoids from the first: numpy's ``cumsum`` of the trapezoids
    and ``interp`` of each column at ``t_us`` (its value at a node, its ends beyond them), in
    their arithmetic, bit for bit."""
    m = len(times)
    p = np.zeros((m, 3))
    for i in range(1, m):
        dt = (times[i] - times[i - 1]) * 1e-6
        for c in range(3):
            x = 0.5 * (vel[i, c] + vel[i - 1, c]) * dt
            p[i, c] = x if i == 1 else p[i - 1, c] + x
    out = np.empty((len(t_us), 3))
    j = 0
    for q in range(len(t_us)):
        x = t_us[q]
        if x < times[0] or x >= times[m - 1]:
            k = 0 if x < times[0] else m - 1
            out[q, 0], out[q, 1], out[q, 2] = p[k, 0], p[k, 1], p[k, 2]
            continue
        while j > 0 and times[j] > x:
            j -= 1
        while times[j + 1] <= x:
            j += 1
        for c in range(3):
            if times[j] == x:
                out[q, c] = p[j, c]
                continue
            slope = (p[j + 1, c] - p[j, c]) / (times[j + 1] - times[j])
            r = slope * (x - times[j]) + p[j, c]
            if math.isnan(r):  # (numpy's way out of an infinite slope)
                r = slope * (x - times[j + 1]) + p[j + 1, c]
                if math.isnan(r) and p[j, c] == p[j + 1, c]:
                    r = p[j, c]
            out[q, c] = r
    return out


def _at_times(t_us: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Each column of ``values`` (at ``times``) interpolated at ``t_us``: len(t_us) x columns."""
    return np.stack([np.interp(t_us, times, values[:, k]) for k in range(values.shape[1])], axis=1)


def carried(ins, t_us: int, st: tuple) -> tuple:
    """The INS state ``st`` (time, lat, lon, alt, vn, ve, vd) carried to ``t_us`` at its velocity."""
    t0, lat, lon, alt, vn, ve, vd = st
    k = (t_us - t0) * 1e-6
    r_n, r_e = ins.radii
    return (t_us, lat + vn * k / (r_n + alt), lon + ve * k / ((r_e + alt) * math.cos(lat)), alt - vd * k,
            vn, ve, vd)


def _scaled(stated: float | None, scale: float | None, white: float) -> float:
    """A fix's stated accuracy times what the fixes scatter by over what they state, else the
    scatter itself."""
    return stated * scale if scale is not None and stated is not None and stated > 0 else white


class GnssPosVel:
    """GNSS position and velocity: ``y = INS at the antenna - GPS = dp - b + noise, dv + noise``.

    The fix refers to ``time_us - latency``; an IMU whose samples are ``imu_delay_s`` late
    against the motion (``imu.delay_s``) has an INS as late: it saw that instant
    ``ins_latency_us`` before the fix's stamp, and the INS there comes from the history. The lever
    arm enters ``H`` through the attitude (and the gyro bias, for the velocity). The receiver's
    accuracies are totals; where the model carries the receiver's slow error (``gps_idx``),
    the white R is what is left of them.
    """

    def __init__(self, model, gps_cfg, imu_delay_s: float = 0.0):
        self._model = model
        self._cfg = gps_cfg
        t = model.to_full
        h = np.zeros((6, 15))
        h[0:3, POS] = np.eye(3)
        h[3:6, VEL] = np.eye(3)
        self._H_base = h @ t
        h_lag = np.zeros((6, 15))
        h_lag[0:3, VEL] = np.eye(3)
        self._H_vel_to_pos = h_lag @ t
        if model.gps_idx:
            self._H_base[0:3, model.gps_idx] -= np.eye(3)
        self._lever = np.array(gps_cfg.lever_arm_b, dtype=float)
        self._has_lever = bool(self._lever.any())
        self.latency_us = int(round(gps_cfg.latency_s * 1e6))
        self.imu_delay_us = int(round(imu_delay_s * 1e6))

    @property
    def ins_latency_us(self) -> int:
        """How long before its stamp the INS saw what the fix measured (the latency less the
        IMU's delay; never a time the INS has not reached)."""
        return max(self.latency_us - self.imu_delay_us, 0)

    def sigmas(self, f: GnssFix, learnt: Scatter | None = None) -> tuple[float, float, float]:
        """(horizontal, vertical, velocity) white 1-sigma of the fix; ``learnt`` (the white
        error model's, :mod:`navsvc.gnss_scatter`): the (horizontal, vertical) sigmas the
        fixes were seen to scatter by, below which the floors come down, and their ratios to
        the accuracies stated (None: none), which scale each fix's own."""
        g = self._cfg
        if g.receiver_accuracy:
            h = f.h_acc_m if f.h_acc_m is not None and f.h_acc_m > 0 else g.pos_sigma_m
            v = f.v_acc_m if f.v_acc_m is not None and f.v_acc_m > 0 else g.alt_sigma_m
            s = f.vel_acc_m_s if f.vel_acc_m_s is not None and f.vel_acc_m_s > 0 else g.vel_sigma_m_s
        else:
            h, v, s = g.pos_sigma_m, g.alt_sigma_m, g.vel_sigma_m_s
        if self._model.gps_idx:
            # the accuracies are totals; the correlated part is carried by the GNSS error states
            h = math.sqrt(max(h * h - g.pos_gm_h_m ** 2, 0.0))
            v = math.sqrt(max(v * v - g.pos_gm_v_m ** 2, 0.0))
        floor = g.rtk_floor_m if f.fix_type == FixType.RTK_FIXED else g.pos_floor_m
        floor_h = floor_v = floor
        if learnt is not None:  # no slow part: the fixes are what they scatter by
            floor_h, floor_v = min(floor, learnt.sigma_h), min(floor, learnt.sigma_v)
            said_h, said_v = (f.h_acc_m, f.v_acc_m) if g.receiver_accuracy else (None, None)
            h, v = _scaled(said_h, learnt.scale_h, learnt.sigma_h), _scaled(said_v, learnt.scale_v, learnt.sigma_v)
        return max(h, floor_h), max(v, floor_v), max(s, g.vel_floor_m_s)

    def timing(self, st: tuple, before: tuple, latency_sigma: float = 0.0) -> np.ndarray | None:
        """The part of R that the fix's time uncertainty (``gps.time_sigma_s``, and
        ``latency_sigma`` for a latency being learnt) makes: a fix taken ``dt`` from the time
        it is compared at is off by the velocity times ``dt`` in position and the acceleration
        times ``dt`` in velocity, one error along the track for all six rows: ``g g^T
        sigma_t^2``, ``g`` :meth:`time_gradient`. None where the time is taken as exact."""
        if self._cfg.time_sigma_s <= 0.0:
            return None
        sig = math.hypot(self._cfg.time_sigma_s, latency_sigma)
        g = self.time_gradient(st, before)
        return np.outer(g, g) * (sig * sig)

    @staticmethod
    def time_gradient(st: tuple, before: tuple) -> np.ndarray:
        """How the INS at a fix's time moves with that time (6: velocity, then acceleration, NED):
        the INS's at the fix's time ``st`` and ``before`` it (the acceleration from the velocity
        change since). A fix ``dt`` later than taken changes ``y`` by ``-g dt``."""
        span = (st[0] - before[0]) * 1e-6
        acc = [(a - b) / span for a, b in zip(st[4:7], before[4:7])] if span > 0 else [0.0, 0.0, 0.0]
        return np.array([*st[4:7], *acc])

    @property
    def lever_arm_b(self) -> np.ndarray:
        """The antenna's offset from the IMU in use (body FRD, m)."""
        return self._lever.copy()

    def set_lever_arm(self, lever_b) -> None:
        """A lever arm learnt (:mod:`navsvc.lever_arm`) in place of the one configured."""
        self._lever = np.array(lever_b, dtype=float)
        self._has_lever = bool(self._lever.any())

    def lever_n(self, mat_nb: np.ndarray) -> np.ndarray | None:
        """The antenna's NED offset from the IMU (None without a lever arm)."""
        return mat_nb @ self._lever if self._has_lever else None

    def rows(self, ins, st: tuple, f: GnssFix, last_gyro) -> tuple[list, np.ndarray]:
        """``y`` (6 floats; the velocity rows 0 when the fix has none) and ``H`` (6 x n), with
        ``st`` the INS (time, lat, lon, alt, vn, ve, vd) at the fix's measurement time."""
        _, lat, lon, alt, vn, ve, vd = st
        r_n, r_e = ins.radii
        y = [(lat - f.lat_rad) * (r_n + alt), (lon - f.lon_rad) * (r_e + alt) * math.cos(lat), -(alt - f.alt_m)]
        v_ins = [vn, ve, vd]
        H = self._H_base
        age = (ins.time_us - st[0]) * 1e-6
        if age > 0.0:
            # the error state is the INS's now, the fix is of its past: x then = (I - F age +
            # F^2 age^2 / 2) x now, to the terms that matter, with F's velocity rows [f_n x] phi
            # + C_nb dba (f_n the mean specific force since, from the INS's velocity change):
            # dp then = dp now - age dv + age^2 / 2 (...), dv then = dv now - age (...). Without
            # the position's, a velocity corrected by a late fix left the position off by that
            # correction times the lag (0.18 m after an outage's 0.9 m/s at 200 ms); without the
            # velocity's, a tilt (left by a bridged IMU gap in a roll) grew the velocity error
            # for 0.2 s more than the fix shows, and the fix put right some 60 % of it as all
            H = H - age * self._H_vel_to_pos
            f_age = (ins.vn - vn, ins.ve - ve, ins.vd - vd - ins.gravity * age)
            h_f = np.zeros((6, 15))
            h_f[3:6, ATT] = skew(f_age)
            h_f[3:6, BA] = ins.mat_nb() * age
            h_f[0:3] = -0.5 * age * h_f[3:6]
            H = H - h_f @ self._model.to_full
        if self._has_lever:
            mat_nb = ins.mat_nb()
            arm_n = mat_nb @ self._lever
            rate_b = np.subtract(last_gyro, ins.gyro_bias_b)
            arm_v = mat_nb @ np.cross(rate_b, self._lever)
            y = (np.array(y) + arm_n).tolist()
            v_ins = (np.array(v_ins) + arm_v).tolist()
            h_arm = np.zeros((6, 15))
            h_arm[0:3, ATT] = skew(arm_n)
            h_arm[3:6, ATT] = skew(arm_v)
            h_arm[3:6, BG] = -mat_nb @ skew(self._lever)
            H = H + h_arm @ self._model.to_full
        if f.vel_ne is not None:
            y += [v_ins[0] - f.vel_ne[0], v_ins[1] - f.vel_ne[1], v_ins[2] - (f.vel_d if f.vel_d is not None else 0.0)]
        else:
            y += [0.0, 0.0, 0.0]
        return y, H

    def groups(self, f: GnssFix, sig_h: float, sig_v: float, sig_vel: float) -> list[Group]:
        """Horizontal position, height and (2-D or 3-D) velocity, each gated on its own."""
        out = [Group("pos", 0, 2, sig_h * sig_h, self._stated(f.h_acc_m, f.acc_from_dop)),
               Group("hgt", 2, 3, sig_v * sig_v, self._stated(f.v_acc_m, f.acc_from_dop))]
        if f.vel_ne is not None:
            v2, said = sig_vel * sig_vel, self._stated(f.vel_acc_m_s, False)
            out.append(Group("vel3", 3, 6, v2, said) if self.uses_vel_d(f) else Group("vel2", 3, 5, v2, said))
        return out

    def _stated(self, acc: float | None, from_dop: bool) -> bool:
        """Is a group's sigma the receiver's own accuracy (or one set on purpose, with
        ``receiver_accuracy`` off), rather than the default taken for one it did not give or
        one made from its DOP?"""
        return not self._cfg.receiver_accuracy or (acc is not None and acc > 0 and not from_dop)

    def uses_vel_d(self, f: GnssFix) -> bool:
        return f.vel_ne is not None and f.vel_d is not None and self._cfg.use_vel_d
