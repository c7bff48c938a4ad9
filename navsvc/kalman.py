"""Kalman mechanics: predict, Joseph-form update, chi-square gating and adaptive R.

The prediction is numpy matrix products; the Joseph-form update is a small
numba kernel (Cholesky of S, the gain and the covariance multiplied out at
O(n^2 m)). filterpy's ``KalmanFilter`` does the same arithmetic with per-call
overhead we do not need, and stays the reference the tests compare this
module against step by step.

Gating and adaptive R, per measurement group (horizontal position, height,
velocity) of one GNSS fix:

* normalised innovation squared ``NIS = nu^T S^-1 nu`` with ``S = H P H^T + R``;
* test ratio ``NIS / chi2_quantile(gate_prob, dof)``: above 1 the group is rejected;
* above the softer ``chi2_quantile(downweight_prob, dof)`` the group is fused with
  R scaled so that its NIS would sit on that threshold ("down-weighted": the
  paper's adaptive correction of R against large random deviations);
* a slow innovation-based estimate of the R scale (IAE, Mohamed & Schwarz 1999):
  ``k = (nu^T nu - tr(H P H^T)) / tr(R)``, exponentially averaged over the
  fused fixes and held in [1, r_scale_max], follows a receiver noisier than it
  says (and, where the sigma was only a guess, down to a floor below 1, one
  less noisy than guessed); it is applied once it has averaged a full window of
  fixes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit


class ErrorStateKalman:
    """State ``x`` (n,) and covariance ``P`` (n, n) with predict and Joseph-form update."""

    __slots__ = ("x", "P")

    def __init__(self, x: np.ndarray, P: np.ndarray):
        self.x = np.array(x, dtype=float)
        self.P = np.array(P, dtype=float)

    def predict(self, Phi: np.ndarray, Qd: np.ndarray, state: bool = True) -> None:
        """x <- Phi x, P <- Phi P Phi^T + Qd (skip x when it is known to be zero)."""
        if state:
            self.x = Phi @ self.x
        self.P = Phi @ self.P @ Phi.T + Qd

    def add_noise(self, Qd: np.ndarray) -> None:
        """P <- P + Qd: process noise no transition carries (in place)."""
        self.P += Qd

    def innovation(self, y: np.ndarray, H: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nu, S): innovation ``y - H x`` and its covariance ``H P H^T + R``."""
        return y - H @ self.x, H @ self.P @ H.T + R

    def update(self, nu: np.ndarray, S: np.ndarray, H: np.ndarray, R: np.ndarray,
               PHt: np.ndarray | None = None) -> None:
        """Joseph-form update: P <- (I - K H) P (I - K H)^T + K R K^T (``PHt``: P H^T if already known)."""
        if PHt is None:
            PHt = self.P @ H.T
        if not _joseph(self.x, self.P, np.ascontiguousarray(nu, dtype=float), np.ascontiguousarray(S, dtype=float),
                       np.ascontiguousarray(PHt, dtype=float)):
            raise np.linalg.LinAlgError("innovation covariance is not positive definite")

    def update_rows(self, nu_all: np.ndarray, hph_all: np.ndarray, pht_all: np.ndarray, rows: np.ndarray,
                    r_diag: np.ndarray) -> None:
        """:meth:`update` with the rows ``rows`` of a measurement whose innovations ``nu_all``,
        ``H P H^T`` and ``P H^T`` are worked out for all its rows, and R's diagonal (``r_diag``,
        one per row taken): the subsets are gathered inside the kernel. A correlated part of R
        may ride in ``hph_all``: the Joseph form is then the one with the full R, since its
        K R K^T term is taken as K S K^T - K H P H^T K^T."""
        if not _joseph_rows(self.x, self.P, nu_all, hph_all, pht_all, rows, r_diag):
            raise np.linalg.LinAlgError("innovation covariance is not positive definite")

    # The reset primitives: every change to x and P besides predict and update goes through
    # one of these, so that what a reset does to the covariance is stated once, here.

    def predict_with(self, kernel, *args) -> bool:
        """A model's in-place covariance step: ``kernel(*args, x, P)`` (its own truth value)."""
        return kernel(*args, self.x, self.P)

    def set_states(self, idx, variances, values=None) -> None:
        """States ``idx`` known anew: uncorrelated with every other, variance ``variances``,
        value ``values`` (None: kept)."""
        self.P[idx, :] = 0.0
        self.P[:, idx] = 0.0
        for k, i in enumerate(idx):
            self.P[i, i] = variances[k]
            if values is not None:
                self.x[i] = values[k]

    def shift(self, idx, by) -> None:
        """x[idx] -= ``by``: what those states held moved into the model they are the errors of
        (a measurement's reference), P unchanged."""
        for i, d in zip(idx, by):
            self.x[i] -= d

    def inflate(self, idx, var: float) -> None:
        """P[i, i] += ``var`` for each of ``idx``: an error grown that no transition carried."""
        for i in idx:
            self.P[i, i] += var

    def inflate_block(self, idx, block: np.ndarray) -> None:
        """P[idx, idx] += ``block``."""
        self.P[np.ix_(idx, idx)] += block

    def scale_state(self, i: int, k: float) -> None:
        """State ``i`` and its row and column of P times ``k`` (a congruence: P stays positive)."""
        self.P[i, :] *= k
        self.P[:, i] *= k
        self.x[i] *= k

    def tie(self, states, biases) -> None:
        """Each of ``states`` was just set from a measurement that holds the bias of the same
        place in ``biases``: the biases go back to zero, keep their variance and lose every
        correlation but the one with their state (``x_i = truth + b_j``: cov(x_i, b_j) = P_jj,
        and P_ii grows by it)."""
        self.x[biases] = 0.0
        p_b = np.diag(self.P)[biases].copy()
        self.P[biases, :] = 0.0
        self.P[:, biases] = 0.0
        for i, j, pb in zip(states, biases, p_b):
            self.P[j, j] = pb
            self.P[i, j] = self.P[j, i] = pb
            self.P[i, i] += pb

    def clear_states(self, stop: int) -> None:
        """x[:stop] = 0: those errors were fed back into what they are the errors of."""
        self.x[:stop] = 0.0

    def saved(self) -> np.ndarray:
        """A copy of P, for :meth:`restore`."""
        return self.P.copy()

    def restore(self, P: np.ndarray) -> None:
        """P back to what :meth:`saved` copied (a tried widening not kept)."""
        self.P[:, :] = P


@njit(cache=True)
def _joseph_rows(x, P, nu_all, hph_all, pht_all, rows, r_diag):
    m = rows.shape[0]
    nu = np.empty(m)
    S = np.empty((m, m))
    PHt = np.empty((P.shape[0], m))
    for i in range(m):
        nu[i] = nu_all[rows[i]]
        for j in range(m):
            S[i, j] = hph_all[rows[i], rows[j]]
        S[i, i] += r_diag[i]
        PHt[:, i] = pht_all[:, rows[i]]
    return _joseph(x, P, nu, S, PHt)


@njit(cache=True)
def _joseph(x, P, nu, S, PHt):
    """In place: K = P H^T S^-1 (Cholesky), x += K nu, and (I - K H) P (I - K H)^T + K R K^T
    multiplied out, P - K (P H^T)^T - (P H^T) K^T + K S K^T: the same expression for any gain K,
    at O(n^2 m) instead of O(n^3); symmetrised. False if S is not positive definite."""
    n, m = PHt.shape
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = S[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if acc <= 0.0:
                    return False
                L[i, i] = np.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    # K^T = S^-1 (P H^T)^T: forward then back substitution, one column of PHt^T at a time
    K = np.empty((n, m))
    y = np.empty(m)
    for r in range(n):
        for i in range(m):
            acc = PHt[r, i]
            for k in range(i):
                acc -= L[i, k] * y[k]
            y[i] = acc / L[i, i]
        for i in range(m - 1, -1, -1):
            acc = y[i]
            for k in range(i + 1, m):
                acc -= L[k, i] * K[r, k]
            K[r, i] = acc / L[i, i]
    for r in range(n):
        acc = 0.0
        for i in range(m):
            acc += K[r, i] * nu[i]
        x[r] += acc
    KS = np.zeros((n, m))
    for r in range(n):
        for j in range(m):
            acc = 0.0
            for i in range(m):
                acc += K[r, i] * S[i, j]
            KS[r, j] = acc
    for r in range(n):
        for c in range(r, n):
            acc = 0.0
            for i in range(m):
                acc += KS[r, i] * K[c, i] - K[r, i] * PHt[c, i] - PHt[r, i] * K[c, i]
            v = P[r, c] + acc
            P[r, c] = v
            P[c, r] = v
    return True


def chi2_cdf(x: float, dof: int) -> float:
    """Chi-square CDF for integer ``dof`` (closed forms and their recurrence)."""
    if x <= 0.0:
        return 0.0
    h = 0.5 * x
    if dof % 2 == 0:
        p, term = 1.0 - math.exp(-h), math.exp(-h)
        for k in range(1, dof // 2):
            term *= h / k
            p -= term
        return p
    p = math.erf(math.sqrt(h))
    term = math.sqrt(h / math.pi) * math.exp(-h) * 2.0
    for k in range(1, (dof - 1) // 2 + 1):
        p -= term
        term *= h / (k + 0.5)
    return p


def chi2_quantile(prob: float, dof: int) -> float:
    """Inverse of :func:`chi2_cdf`, by bisection (called once per configuration)."""
    lo, hi = 0.0, 1.0
    while chi2_cdf(hi, dof) < prob:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_cdf(mid, dof) < prob:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def unaided_reach(accel_m_s2: float, t_s: float) -> tuple[float, float]:
    """(position, velocity) variance per axis, m^2 and (m/s)^2, of what an acceleration error of
    ``accel_m_s2`` that the INS does not model can have done over ``t_s`` alone: ``(a t^2 / 2)^2``
    and ``(a t)^2``. What an outage's end (``gate.outage_accel_m_s2``) and a refused GNSS's
    recovery widen the INS's reach by: a realistic IMU drifts faster than its P says."""
    return (0.5 * accel_m_s2 * t_s * t_s) ** 2, (accel_m_s2 * t_s) ** 2


def quad_inv(nu, hph, add: float = 0.0) -> float:
    """``nu^T (hph + add I)^-1 nu`` for a small (k <= 3) symmetric ``hph``, in closed form
    (Cholesky for k = 3); infinite when ``hph + add I`` is not positive definite.

    ``nu`` and ``hph`` are sequences (a list, a nested list): on one GNSS fix's groups
    plain floats cost a fraction of numpy's per-call overhead.
    """
    k = len(nu)
    if k == 1:
        s = hph[0][0] + add
        return nu[0] * nu[0] / s if s > 0.0 else math.inf
    if k == 2:
        a, b, d = hph[0][0] + add, hph[0][1], hph[1][1] + add
        det = a * d - b * b
        if a <= 0.0 or det <= 0.0:
            return math.inf
        x, y = nu[0], nu[1]
        return (d * x * x - 2.0 * b * x * y + a * y * y) / det
    if k == 3:
        a, d, f = hph[0][0] + add, hph[1][1] + add, hph[2][2] + add
        if a <= 0.0:
            return math.inf
        l11 = math.sqrt(a)
        l21, l31 = hph[1][0] / l11, hph[2][0] / l11
        p22 = d - l21 * l21
        if p22 <= 0.0:
            return math.inf
        l22 = math.sqrt(p22)
        l32 = (hph[2][1] - l31 * l21) / l22
        p33 = f - l31 * l31 - l32 * l32
        if p33 <= 0.0:
            return math.inf
        y1 = nu[0] / l11
        y2 = (nu[1] - l21 * y1) / l22
        y3 = (nu[2] - l31 * y1 - l32 * y2) / math.sqrt(p33)
        return y1 * y1 + y2 * y2 + y3 * y3
    raise ValueError(f"quad_inv: {k} components (at most 3)")


@dataclass(frozen=True, slots=True)
class GroupTest:
    """The gate's verdict on one measurement group."""

    nis: float
    dof: int
    test_ratio: float  # NIS / gate threshold: > 1 rejects
    r_scale: float  # applied to R if fused
    passed: bool
    downweighted: bool


class Gate:
    """Chi-square gate with per-fix down-weighting and a slow adaptive R scale for one group."""

    __slots__ = ("dof", "gate", "soft", "r_scale", "alpha", "r_scale_max", "_estimate", "_count")

    def __init__(self, dof: int, gate_prob: float, downweight_prob: float, window: float, r_scale_max: float):
        self.dof = dof
        self.gate = chi2_quantile(gate_prob, dof)
        self.soft = chi2_quantile(downweight_prob, dof)
        self.r_scale = 1.0  # the scale applied: the estimate, once it has averaged a full window
        self._estimate = 1.0
        self._count = 0
        self.alpha = 1.0 / window
        self.r_scale_max = r_scale_max

    def test(self, nu, hph, r_var: float) -> GroupTest:
        """Judge ``nu`` (k floats) against ``H P H^T`` (k x k, nested) and the nominal
        ``R = r_var I`` (scaled by the adaptive estimate)."""
        scale = self.r_scale
        nis = quad_inv(nu, hph, scale * r_var)
        ratio = nis / self.gate
        if ratio > 1.0:
            return GroupTest(nis, self.dof, ratio, scale, False, False)
        down = nis > self.soft
        if down:
            # scale R so that the NIS would sit on the soft threshold (R dominating S)
            tr_h, tr_r = _trace(hph), r_var * len(nu)
            scale = max(scale, (nis / self.soft * (tr_h + scale * tr_r) - tr_h) / tr_r)
        return GroupTest(nis, self.dof, ratio, scale, True, down)

    def learn(self, nu, hph, r_var: float, least: float = 1.0) -> None:
        """Feed a fused innovation to the innovation-based R scale estimate, held in
        [``least``, ``r_scale_max``]."""
        k = (sum(v * v for v in nu) - _trace(hph)) / (r_var * len(nu))
        s = (1.0 - self.alpha) * self._estimate + self.alpha * k
        self._estimate = min(self.r_scale_max, max(least, s))
        self._count += 1
        # a handful of innovations says little about R: apply the estimate after a full window
        if self._count * self.alpha >= 1.0:
            self.r_scale = self._estimate


def _trace(m) -> float:
    return sum(m[i][i] for i in range(len(m)))


class ProcessNoiseScale:
    """Innovation-based scale of the process noise Q: the paper's adaptive R, extended to Q.

    ``k = (nu^T nu - tr R) / tr(H P(-) H^T)``: how much of the innovations' spread the predicted
    covariance did not foresee, once the measurement's own noise (as the adaptive R has it) is
    taken out; 1 on average for a filter whose Q is right. An IMU noisier than configured
    (vibration, errors the model does not carry) shows as ``k > 1`` fix after fix. ``k`` is
    exponentially averaged over ``window`` innovations; the scale applied is that average once
    it is past ``DEAD_BAND`` (three times its spread over a window when Q is right, so a right
    Q stays as it is), held at most ``q_scale_max``. It never goes below 1: the configured Q is
    the least the filter assumes.
    """

    DEAD_BAND = 1.3

    __slots__ = ("alpha", "q_scale_max", "scale", "_estimate", "_count")

    def __init__(self, window: float, q_scale_max: float):
        self.alpha = 1.0 / window
        self.q_scale_max = q_scale_max
        self.scale = 1.0
        self._estimate = 1.0
        self._count = 0

    def learn(self, nu, hph, r_total: float) -> bool:
        """Feed one fused group's innovation (``r_total``: the trace of its R); True when the
        scale to apply moved by more than 5 %."""
        tr_h = _trace(hph)
        if tr_h <= 0.0:
            return False
        k = (sum(v * v for v in nu) - r_total) / tr_h
        self._estimate = min(self.q_scale_max, max(0.0, (1.0 - self.alpha) * self._estimate + self.alpha * k))
        self._count += 1
        if self._count * self.alpha < 1.0:
            return False
        want = self._estimate if self._estimate > self.DEAD_BAND else 1.0
        if abs(want - self.scale) <= 0.05 * self.scale:
            return False
        self.scale = want
        return True
