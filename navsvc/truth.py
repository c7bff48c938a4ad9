"""Solution minus truth: the one rule that pairs a truth (or reference) track with a solution's
epochs, and the one difference between them.

Every figure of accuracy comes from :func:`minus_truth`: the run summary
(:class:`navsvc.analysis.scoring.TruthScore`), the live ``/navsvc/error`` topic, the report,
the replay's comparison table (:mod:`navsvc.analysis.compare`) and the benches. So their
numbers agree by construction.

The pairing rule
    The truth is interpolated linearly in time (latitude, longitude, height and velocity) to
    each solution epoch that lies inside the truth's span and not inside one of its gaps (two
    truth epochs further apart than ``max_gap_us``; an epoch on a truth epoch needs no
    interval). Nothing is extrapolated, except that with ``reach_us`` a solution up to that
    far past the last truth epoch is compared with the last truth carried along its velocity:
    the live plot's case, where the truth of an epoch arrives after its solution.
The difference
    ``solution - truth`` in NED metres in the frame at the (interpolated) truth point
    (:func:`navsvc.earth.ned_offset`); horizontal is the norm of north and east, vertical is
    the down error. Attitude (:func:`attitude_minus_truth`): ``conj(q_truth) * q``, the truth
    quaternion interpolated component-wise in one hemisphere and renormalised.

No I/O: the core, ``navsvc.io`` and the analysis may all import it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .earth import ned_offset
from .rotation import quat_product

FRAMES = ("lla", "ned")


@dataclass(frozen=True, slots=True)
class TruthErrors:
    """Solution minus truth at the solution epochs that could be paired.

    ``index`` (m,) are those epochs' indices into the solution's arrays, ``time_us`` (m,) their
    times; ``pos_ned`` (m, 3) m and, when velocities were given, ``vel_ned`` (m, 3) m/s (else
    None). Down is NaN where the truth (or solution) has no height.
    """

    index: np.ndarray
    time_us: np.ndarray
    pos_ned: np.ndarray
    vel_ned: np.ndarray | None

    def __len__(self) -> int:
        return len(self.time_us)

    @property
    def horizontal(self) -> np.ndarray:
        """(m,) horizontal error, m."""
        return horizontal(self.pos_ned)

    @property
    def vertical(self) -> np.ndarray:
        """(m,) vertical (down) error, m."""
        return self.pos_ned[:, 2]


def horizontal(err_ned) -> np.ndarray:
    """(N,) horizontal magnitude of (N, >=2) NED errors."""
    e = np.asarray(err_ned, dtype=float)
    return np.hypot(e[:, 0], e[:, 1])


def minus_truth(time_us, pos, truth_time_us, truth_pos, *, vel_n=None, truth_vel_n=None, frame: str = "lla",
                max_gap_us: int = 1_000_000, reach_us: int = 0) -> TruthErrors:
    """``solution - truth`` at the solution epochs, by the module's pairing rule.

    Parameters
    ----------
    time_us : (n,) int
        The solution's epochs.
    pos : (n, 3) float
        Latitude rad, longitude rad, height m (``frame="lla"``), or NED m about one shared
        origin (``frame="ned"``).
    truth_time_us : (k,) int
        The truth's epochs; sorted here, repeated times keep the first. Epochs whose latitude
        or longitude (north or east) is not finite are left out.
    truth_pos : (k, 3) float
        In the same frame as ``pos``.
    vel_n, truth_vel_n : (n, 3), (k, 3) float, optional
        NED velocities, m/s: both give ``vel_ned``; ``truth_vel_n`` is needed for ``reach_us``.
    max_gap_us : int
        Solution epochs between two truth epochs further apart than this are not compared.
    reach_us : int
        How far past the last truth epoch a solution is still compared (0: not at all).
    """
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
    t = np.asarray(time_us, dtype=np.int64).reshape(-1)
    p = np.asarray(pos, dtype=float).reshape(-1, 3)
    tt = np.asarray(truth_time_us, dtype=np.int64).reshape(-1)
    tp = np.asarray(truth_pos, dtype=float).reshape(-1, 3)
    has_tv = truth_vel_n is not None
    tv = np.asarray(truth_vel_n, dtype=float).reshape(-1, 3) if has_tv else np.zeros((len(tt), 3))
    tt, tp, tv = _usable(tt, tp, tv)
    with_vel = vel_n is not None and has_tv
    if len(tt) == 0 or len(t) == 0:
        return TruthErrors(np.zeros(0, np.intp), np.zeros(0, np.int64), np.zeros((0, 3)),
                           np.zeros((0, 3)) if with_vel else None)
    idx, err, ref_vel = _pair(t, np.ascontiguousarray(p), tt, tp, tv, has_tv, frame == "lla", int(max_gap_us),
                              int(reach_us))
    vel = np.asarray(vel_n, dtype=float).reshape(-1, 3)[idx] - ref_vel if with_vel else None
    return TruthErrors(idx, t[idx], err, vel)


@dataclass(frozen=True, slots=True)
class AttitudeErrors:
    """Solution attitude relative to the truth's, ``q_err = conj(q_truth) * q`` (m, 4), at the
    solution epochs ``index`` (m,) / ``time_us`` (m,) that could be paired."""

    index: np.ndarray
    time_us: np.ndarray
    quat_err: np.ndarray

    def __len__(self) -> int:
        return len(self.time_us)

    @property
    def angle(self) -> np.ndarray:
        """(m,) rotation angle of the error, rad (either sign of a quaternion)."""
        return 2.0 * np.arccos(np.clip(np.abs(self.quat_err[:, 0]), 0.0, 1.0))


def attitude_minus_truth(time_us, quat_nb, truth_time_us, truth_quat_nb, *,
                         max_gap_us: int = 1_000_000) -> AttitudeErrors:
    """The solution's attitude against the truth's, paired by the module's rule.

    ``quat_nb`` (n, 4) and ``truth_quat_nb`` (k, 4) are ``(w, x, y, z)``, body -> NED, of any
    sign and norm; truth epochs without a finite quaternion are left out. The truth is
    interpolated component-wise (in one hemisphere) and renormalised.
    """
    t = np.asarray(time_us, dtype=np.int64).reshape(-1)
    q = np.asarray(quat_nb, dtype=float).reshape(-1, 4)
    tt = np.asarray(truth_time_us, dtype=np.int64).reshape(-1)
    tq = np.asarray(truth_quat_nb, dtype=float).reshape(-1, 4)
    good = np.isfinite(tq).all(axis=1)
    tt, tq, _ = _usable(tt[good], tq[good], tq[good])
    if len(tt) == 0 or len(t) == 0:
        return AttitudeErrors(np.zeros(0, np.intp), np.zeros(0, np.int64), np.zeros((0, 4)))
    idx, a, b, w = _brackets(t, tt, int(max_gap_us))
    q0, q1 = tq[a], tq[b]
    q1 = np.where((np.sum(q0 * q1, axis=1) < 0)[:, None], -q1, q1)  # the same hemisphere
    qt = q0 + w[:, None] * (q1 - q0)
    qt /= np.linalg.norm(qt, axis=1)[:, None]
    qs = q[idx] / np.linalg.norm(q[idx], axis=1)[:, None]
    err = np.column_stack(quat_product((qt[:, 0], -qt[:, 1], -qt[:, 2], -qt[:, 3]), qs.T))
    return AttitudeErrors(idx, t[idx], err)


def error_at(time_us: int, pos: tuple[float, float, float], truth_time_us, truth_pos, truth_vel_n, *,
             max_gap_us: int = 1_000_000, reach_us: int = 0):
    """:func:`minus_truth` of one geodetic solution epoch against a few truth samples, without
    the arrays around the solution: the live plot's case, at a few microseconds.

    Returns ``(pos_ned, truth_vel_n)`` as tuples (the truth velocity at the epoch, for the
    caller's velocity error), or None when the epoch cannot be paired.
    """
    tt, tp, tv = _usable(np.asarray(truth_time_us, dtype=np.int64), np.asarray(truth_pos, dtype=float),
                         np.asarray(truth_vel_n, dtype=float))
    if len(tt) == 0:
        return None
    ok, e0, e1, e2, v0, v1, v2 = _pair_one(time_us, pos[0], pos[1], pos[2], tt, tp, tv, True, True,
                                           max_gap_us, reach_us)
    return ((e0, e1, e2), (v0, v1, v2)) if ok else None


def _usable(tt, tp, tv):
    """The truth epochs that can be paired, strictly increasing (repeated times keep the first);
    one epoch is doubled, so that it is an interval of length 0."""
    if not _tidy(tt, tp):
        good = np.nonzero(np.isfinite(tp[:, 0]) & np.isfinite(tp[:, 1]))[0]
        good = good[np.argsort(tt[good], kind="stable")]
        good = good[np.concatenate(([True], np.diff(tt[good]) > 0))] if len(good) else good
        tt, tp, tv = tt[good], tp[good], tv[good]
    if len(tt) == 1:
        tt, tp, tv = np.repeat(tt, 2), np.repeat(tp, 2, axis=0), np.repeat(tv, 2, axis=0)
    return np.ascontiguousarray(tt), np.ascontiguousarray(tp), np.ascontiguousarray(tv)


@njit(cache=True)
def _tidy(tt, tp) -> bool:
    """Truth epochs strictly increasing, each with a position."""
    for i in range(tt.shape[0]):
        if not (np.isfinite(tp[i, 0]) and np.isfinite(tp[i, 1])) or (i and tt[i] <= tt[i - 1]):
            return False
    return True


# The pairing rule, for every caller: compiled so that the live plot's one epoch costs
# microseconds and a report's hour of epochs a fraction of a second.
@njit(cache=True)
def _bracket(ti, tt, max_gap_us, reach_us, can_reach):
    """``(paired, a, b, w, ahead_s)``: the truth at ``ti`` is ``(1 - w) truth[a] + w truth[b]``,
    carried ``ahead_s`` seconds along its velocity."""
    k = tt.shape[0]
    b = min(max(np.searchsorted(tt, ti, side="right"), 1), k - 1)
    a = b - 1
    if tt[0] <= ti <= tt[k - 1]:
        if tt[b] - tt[a] > max_gap_us and ti != tt[a] and ti != tt[b]:
            return False, a, b, 0.0, 0.0  # inside a gap of the truth
        return True, a, b, (ti - tt[a]) / max(tt[b] - tt[a], 1), 0.0
    if can_reach and ti > tt[k - 1] and ti - tt[k - 1] <= reach_us:
        return True, a, b, 1.0, (ti - tt[k - 1]) * 1e-6
    return False, a, b, 0.0, 0.0


@njit(cache=True)
def _pair_one(ti, s0, s1, s2, tt, tp, tv, has_tv, geodetic, max_gap_us, reach_us):
    """``(paired, error n, e, d, truth velocity n, e, d)`` of one solution epoch."""
    ok, a, b, w, ahead_s = _bracket(ti, tt, max_gap_us, reach_us, has_tv)
    if not ok:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    r0 = tp[a, 0] * (1.0 - w) + tp[b, 0] * w
    r1 = tp[a, 1] * (1.0 - w) + tp[b, 1] * w
    r2 = tp[a, 2] * (1.0 - w) + tp[b, 2] * w
    if geodetic:
        d0, d1, d2 = ned_offset(s0, s1, s2, r0, r1, r2)
    else:
        d0, d1, d2 = s0 - r0, s1 - r1, s2 - r2
    v0 = tv[a, 0] * (1.0 - w) + tv[b, 0] * w
    v1 = tv[a, 1] * (1.0 - w) + tv[b, 1] * w
    v2 = tv[a, 2] * (1.0 - w) + tv[b, 2] * w
    # past the last truth epoch, that truth carried along its velocity
    return True, d0 - ahead_s * v0, d1 - ahead_s * v1, d2 - ahead_s * v2, v0, v1, v2


@njit(cache=True)
def _brackets(t, tt, max_gap_us):
    """:func:`_bracket` of every epoch (no reach): ``(index, a, b, w)`` of those paired."""
    n = t.shape[0]
    idx, a_, b_, w_ = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n)
    m = 0
    for i in range(n):
        ok, a, b, w, _ = _bracket(t[i], tt, max_gap_us, 0, False)
        if ok:
            idx[m], a_[m], b_[m], w_[m] = i, a, b, w
            m += 1
    return idx[:m], a_[:m], b_[:m], w_[:m]


@njit(cache=True)
def _pair(t, pos, tt, tp, tv, has_tv, geodetic, max_gap_us, reach_us):
    n = t.shape[0]
    idx = np.empty(n, np.int64)
    err = np.empty((n, 3))
    ref_vel = np.empty((n, 3))
    m = 0
    for i in range(n):
        ok, e0, e1, e2, v0, v1, v2 = _pair_one(t[i], pos[i, 0], pos[i, 1], pos[i, 2], tt, tp, tv, has_tv, geodetic,
                                               max_gap_us, reach_us)
        if ok:
            idx[m] = i
            err[m, 0], err[m, 1], err[m, 2] = e0, e1, e2
            ref_vel[m, 0], ref_vel[m, 1], ref_vel[m, 2] = v0, v1, v2
            m += 1
    return idx[:m], err[:m], ref_vel[:m]
