"""The fixes as the whole log tells them, for the smoother: their latency fitted, their world told.

The real-time filter takes its fixes as of ``time - latency`` with the latency told or learnt
online (:mod:`navsvc.latency`, to 10 ms), and their positions on its own Earth (the ellipsoid
until it learns otherwise: :mod:`navsvc.fix_earth`). After the flight every fix is at hand, so
the latency can be fitted to all of them: the one under which the filter's innovations are
likeliest (reported; the smoother takes it only with ``gps.refit_latency``: on the ArduPilot
SITL logs it comes out 1-4 ms from the 192 ms by which their fixes lag the IMU, where the
203.3 ms told holds, and the smoother at the fit is then behind the real time: 2.4 and 2.1 cm
against 1.2 on 00000001 and 00000021). And where the log says its positions are on another
Earth than the INS's (a simulator's sphere: ``gps.world_radius_m``), the smoother can take them
there without running the filter again: the steps the INS took on the ellipsoid before it
learnt the sphere.

Both are changes of the fixes' ``y`` that the filter, linear in its measurements, answers
linearly. A fix taken ``dL`` later than the latency ``tau_k`` it was formed with has its ``y``
changed by ``-g_k dL`` (``g_k``: the INS's velocity and acceleration then,
:meth:`navsvc.measurements.GnssPosVel.time_gradient`): ``H u_k dL``, with ``u_k`` the error state
holding ``-g_k`` in its position and velocity. A fix whose position is on a sphere of radius
``R_s`` lies, on the INS's Earth (radii ``R_N``, ``R_E``), ``eps = (R_N - R_s) / (R_s + h)``
(and ``eps_e`` east) of each step it took on that Earth further (0.33 % shorter north and 0.11 %
longer east on the WGS-84 ellipsoid than on ArduPilot SITL's sphere at 35 deg S; nothing once
the INS is on the sphere), which is ``H w_k`` with ``w_k`` holding the sum of those steps from
the run's first fix (:func:`offsets`) in the position. With the true latency ``L`` and world the
filter's estimate at every epoch would have been off from the one it had by ``L a - b + c``,
where ``a``, ``b``, ``c`` are what the inputs ``u_k``, ``tau_k u_k`` and ``w_k`` make of the
filter's error estimate (``b = tau a`` where the latency was told). Each runs as the filter ran,
on its recorded transitions and covariances alone:

    a_k(-) = Phi_k a_{k-1}(+)                     (the feedback is a change of coordinates)
    a_k(+) = a_k(-) + (P_k(-) - P_k(+)) P_k(-)^-1 (u_k - a_k(-))       (K H = that)

and so the innovations would have been ``nu_k + H (L d_a - d_b + d_c)``, ``d_a = u_k - a_k(-)``,
``d_b = tau_k u_k - b_k(-)``, ``d_c = w_k - c_k(-)``, with the same covariance ``S_k``. Their
likelihood is least squares in ``L``; with ``H^T S^-1 nu = P(-)^-1 (x(+) - x(-))`` and ``H^T S^-1 H
= P(-)^-1 (P(-) - P(+)) P(-)^-1`` it needs nothing the checkpoints do not hold (:class:`FixPass`,
during the recording, epoch by epoch in time order), and ``1 / sqrt`` of its curvature is the
estimate's 1-sigma. The smoother carries ``a``, ``b``, ``c`` back with its own gains
(:func:`navsvc.smoother.backward_chunks`), corrects its error estimate by ``L a - b`` (the fit
used) and ``c``, and gives the solution's position on the fixes' world (:func:`to_world`).

What is left out: the vertical (``u`` holds the horizontal position and velocity only); an update that widened P after a fix at the same epoch (a new online latency) is taken as
the fix's, and the updates of other sources at a fix's epoch come before it (the navigator's
order: its epoch sources, then the fix); the first :data:`SETTLE_US` of each segment, the filter's convergence, from the fit. A
latency fitted outside the online estimator's grid (0-0.5 s), or from fixes with no motion to
tell it, is not used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import earth

LAG_MAX_S = 0.5  # the online estimator's grid (navsvc.latency): beyond it no latency is believed
# an alignment's or a reset's first seconds are the filter's convergence, with errors too large
# for the linear model that carries the lag: left out of the fit. On the simulated flight of
# tests/core/test_fix_time.py (fixes 200 ms late, 25 Hz IMU) the fit from the start gives 185.5 ms,
# from 5, 10, 20 and 30 s 195.7, 196.7, 199.7 and 199.7 ms
SETTLE_US = 20_000_000
LAG_ROWS = (0, 1, 3, 4)  # of GnssPosVel.time_gradient (and of the full error state): N, E position and velocity


@dataclass(frozen=True, slots=True)
class World:
    """The fixes' world where it is not the filter's Earth: a sphere of ``radius_m``, the
    positions taken from the first fix fused (``lat0``, ``lon0``, rad) by the same distance on
    both. The INS's Earth may change during the run (the told ``earth_radius_m``, or the sphere
    it learns from the fixes: :mod:`navsvc.fix_earth`), so each step is stretched by the Earth
    the INS was on when it was taken (:func:`offsets`)."""

    radius_m: float
    lat0: float
    lon0: float

    def stretch(self, lat, alt, earth_m) -> tuple:
        """``(eps_n, eps_e)``: how much further a distance north and east is on the INS's Earth
        (``earth_m``: 0 the WGS-84 ellipsoid, else a sphere) than on the fixes' world, as a
        fraction of it (scalars or arrays alike)."""
        r_n, r_e = _radii(lat, earth_m)
        r = self.radius_m + alt
        return (r_n - self.radius_m) / r, (r_e - self.radius_m) / r


def _radii(lat, earth_m):
    """(R_N, R_E) of the INS's Earth ``earth_m`` (0: the ellipsoid) at ``lat``, elementwise."""
    lat, earth_m = np.asarray(lat, float), np.asarray(earth_m, float)
    r_n, r_e = earth.radii_array(lat)
    sphere = earth_m > 0.0
    return np.where(sphere, earth_m, r_n), np.where(sphere, earth_m, r_e)


def offsets(world: World, lla: np.ndarray, earth_m: np.ndarray, start: tuple[float, float, float] | None = None,
            lat0: float = 0.0, lon0: float = 0.0) -> np.ndarray:
    """How far (E, 2: lat, lon rad) the positions ``lla`` (E, 3: lat, lon rad, height m, in time
    order) on the INS's Earth are from the same distances on the fixes' world: the sum over the
    steps between them, from ``start`` (the position before the first, ``lat0``, ``lon0`` off;
    None: the world's first fix, off by nothing), of each step stretched by the Earth the INS was
    on at its end (``earth_m``, E). With one Earth all along it is ``eps`` times the angle from
    the first fix; where the INS took another Earth it is the offset built up until then, and
    what the new one adds."""
    lla = np.asarray(lla, float).reshape(-1, 3)
    lat, lon = lla[:, 0], lla[:, 1]
    s = (world.lat0, world.lon0, 0.0) if start is None else start
    eps_n, eps_e = world.stretch(lat, lla[:, 2], earth_m)
    out = np.empty((len(lla), 2))
    out[:, 0] = lat0 + np.cumsum(eps_n * np.diff(lat, prepend=s[0]))
    out[:, 1] = lon0 + np.cumsum(eps_e * np.diff(lon, prepend=s[1]))
    return out


def to_world(lla: np.ndarray, earth_m: np.ndarray, world: World) -> np.ndarray:
    """Positions (E, 3: lat, lon rad, height m, in time order) on the INS's Earth at each
    (``earth_m``, E: 0 the WGS-84 ellipsoid) as the same distances from the first fix on the
    fixes' world (:func:`offsets`)."""
    out = np.array(lla, float)
    if len(out):
        out[:, :2] += offsets(world, out, earth_m)
    return out


# the fit is used where it agrees with what the filter knew of the latency to this many sigmas
AGREE_SIGMAS = 3.0


@dataclass(frozen=True, slots=True)
class LagEstimate:
    """The fixes' latency fitted to the whole log (s), its 1-sigma, the latency the filter ended
    with, and whether the smoother uses it (``used``: false where it falls outside 0-0.5 s, or
    disagrees with what the filter knew of the latency: :meth:`FixPass.estimate`)."""

    lag_s: float
    sigma_s: float
    filter_lag_s: float
    used: bool


class FixPass:
    """The forward runs ``a``, ``b``, ``c`` and the likelihood's sums, chunk by chunk in time order.

    Parameters
    ----------
    n : int
        Error states.
    rows : sequence of int
        The error-state index of each of :data:`LAG_ROWS` (the full layout's rows in the model's).
    world_radius_m, earth_radius_m : float
        The fixes' world (0: the filter's Earth) and the filter's told Earth (0: the WGS-84
        ellipsoid, or the sphere the INS learns): the world is taken where they differ.
    """

    def __init__(self, n: int, rows, world_radius_m: float = 0.0, earth_radius_m: float = 0.0):
        self.rows = np.asarray(rows, np.int64)
        self.g = np.zeros((3, n))  # a, b, c
        self.sums = np.zeros(4)  # sum d_a' P^-1 dx, d_a' M d_b, d_a' M d_c, d_a' M d_a
        self.fixes = 0
        self._radii = (world_radius_m, earth_radius_m)
        self.world: World | None = None
        self._last_fix: tuple[float, float, float] | None = None  # the last fix fused on the world, and the
        self._off = np.zeros(2)  # offset of its angles there (offsets): each fix's adds its step
        self._segment_us = np.zeros(1, np.int64)  # when the segment in progress started
        self.last_tau_s = 0.0

    def fix(self, u: np.ndarray, w: np.ndarray, tau: np.ndarray, row: int, g: np.ndarray, latency_s: float,
            lla: tuple[float, float, float], earth_m: float = 0.0) -> None:
        """Epoch ``row`` of the chunk in progress fused a fix at ``lla`` (lat, lon rad, height m)
        of time gradient ``g`` (6), formed with ``latency_s``, the INS on the Earth ``earth_m``
        (0: the WGS-84 ellipsoid): its inputs into ``u``, ``w``, ``tau``."""
        u[row, self.rows] = -np.asarray(g, float)[list(LAG_ROWS)]
        tau[row] = latency_s
        self.fixes += 1
        self.last_tau_s = latency_s
        radius, earth_radius = self._radii
        if radius > 0.0 and radius != earth_radius:
            if self.world is None:
                self.world = World(radius, lla[0], lla[1])
            self._off = offsets(self.world, np.array([lla]), np.array([earth_m]), self._last_fix, *self._off)[0]
            self._last_fix = lla
            lat, _lon, alt = lla
            r_n, r_e = earth.radii(lat, earth_m)  # the angles in metres on the INS's Earth, as its y
            w[row, self.rows[0]] = self._off[0] * (r_n + alt)
            w[row, self.rows[1]] = self._off[1] * (r_e + alt) * math.cos(lat)

    def run(self, chunk, has_fix, x_mid, P_mid, u: np.ndarray, w: np.ndarray, tau: np.ndarray) -> None:
        """The chunk's epochs (a full one, or the last) through ``a``, ``b``, ``c``: their values
        before and after each epoch's updates go into the chunk's ``g_m`` and ``g_p``; the sums grow.
        ``has_fix``, ``x_mid``, ``P_mid``: each epoch fused a fix, and the state just before it."""
        _pass_chunk(chunk.count, chunk.time_us, self._segment_us, chunk.link, chunk.phi, chunk.P_prior, chunk.x_prior,
                    chunk.x, chunk.fb, chunk.P, has_fix, x_mid, P_mid, u, w, tau, self.g, self.sums, chunk.g_m,
                    chunk.g_p)

    def estimate(self, known_s: float | None = None, known_sigma_s: float = 0.0, use: bool = True) \
            -> LagEstimate | None:
        """The latency that fits every fused fix best (None: no fix, or none with motion to tell
        it); used where it lies within 0-0.5 s and within :data:`AGREE_SIGMAS` (its sigma and
        ``known_sigma_s`` together) of ``known_s``, what the filter knew of the latency: a fit
        far from it is a model's error, not the fixes' (the RTK walk's gait fits 38-46 ms where
        the fixes fit its reference best 10-15 ms late, and its own online estimate is 5-8 ms),
        and only where ``use`` (``gps.refit_latency``)."""
        num, cross_b, cross_c, den = self.sums.tolist()
        if not self.fixes or not den > 0.0:
            return None
        lag = (cross_b - cross_c - num) / den
        sigma = 1.0 / math.sqrt(den)
        ok = math.isfinite(lag) and 0.0 <= lag <= LAG_MAX_S
        if known_s is not None:
            ok = ok and abs(lag - known_s) <= AGREE_SIGMAS * math.hypot(sigma, known_sigma_s)
        return LagEstimate(lag, sigma, self.last_tau_s, ok and use)


@njit(cache=True)
def _pass_chunk(count, time_us, segment_us, link, phi, P_prior, x_prior, x, fb, P, has_fix, x_mid, P_mid, u, w, tau,
                g, sums, g_m, g_p):
    """``g`` (``a``, ``b``, ``c``: carried in place from the epoch before) through epochs
    ``0..count-1``; the sums from :data:`SETTLE_US` after each segment's start (``segment_us``).
    At an epoch that fused a fix, the updates before it (``x_mid``, ``P_mid``: the state and P
    just before the fix's update) and the fix's own are two steps: the inputs act on the fix's alone."""
    zero = np.zeros(x.shape[1])
    for i in range(count):
        if not link[i]:  # a segment starts: nothing of the epochs before reaches past the reset
            segment_us[0] = time_us[i]
            g[:, :] = 0.0
            g_m[i] = 0.0
            g_p[i] = 0.0
            continue
        for j in range(3):
            g_m[i, j] = phi[i] @ g[j]
        g[:, :] = g_m[i]
        fit = time_us[i] - segment_us[0] >= SETTLE_US
        if has_fix[i]:
            _step(P_prior[i], P_mid[i], x_mid[i] - x_prior[i], zero, zero, 0.0, g, sums, fit)
            _step(P_mid[i], P[i], x[i] + fb[i] - x_mid[i], u[i], w[i], tau[i], g, sums, fit)
        else:
            _step(P_prior[i], P[i], x[i] + fb[i] - x_prior[i], zero, zero, 0.0, g, sums, fit)
        g_p[i] = g


@njit(cache=True)
def _step(Pm, Pp, dx, u, w, tau, g, sums, fit):
    """One update from ``Pm`` to ``Pp`` (its estimate moved by ``dx``), whose measurements the
    inputs ``u`` (the latency: ``a`` at 1, ``b`` at ``tau``) and ``w`` (the world) change: ``g``
    (a, b, c) carried through it in place, and its terms added to the sums where ``fit``."""
    dP = Pm - Pp
    if not np.any(dP != 0.0):  # no update
        return
    da = _solve(Pm, u - g[0])
    db = _solve(Pm, tau * u - g[1])
    dc = _solve(Pm, w - g[2])
    dpa = dP @ da
    g[0] += dpa
    g[1] += dP @ db
    g[2] += dP @ dc
    if fit:
        sums[0] += da @ dx
        sums[1] += dpa @ db
        sums[2] += dpa @ dc
        sums[3] += dpa @ da


@njit(cache=True)
def _solve(m, v):
    """``m^-1 v`` for a covariance ``m`` (least squares where it is singular)."""
    try:
        return np.ascontiguousarray(np.linalg.solve(m, v))
    except Exception:
        return np.ascontiguousarray(np.linalg.lstsq(m, v.reshape(-1, 1))[0][:, 0])
