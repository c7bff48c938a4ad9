"""Fixed-interval smoothing of a navigator's run: Rauch-Tung-Striebel on the error state.

The forward filter (:class:`navsvc.navigator.Navigator`) is recorded at its covariance epochs by a
:class:`Recorder` (the filter's ``recorder`` hook); after the run, :func:`backward` walks the
checkpoints from the last epoch to the first and gives each epoch's error estimate and
covariance conditioned on the whole log, and :func:`smooth_run` turns them into a smoothed
solution with its own 1-sigma.

The feedback scheme. After each update the estimated errors are fed back into the INS and
zeroed, so each epoch's estimate refers to a different trajectory. Within epoch ``k`` the
reference is the INS as it came out of the prediction, ``T_k(-)``; there the filter holds the
prior ``x_k(-)``, ``P_k(-)`` and, after every update, feedback and reset of the epoch, the
posterior ``x_k(+) = x_k(+f) + fb_k`` (``x_k(+f)``: what is left in the state after feedback,
``fb_k``: the sum fed back). Between two epochs the INS carries ``T_k(+) = T_k(-) - fb_k`` to
``T_{k+1}(-)``, and the error to ``Phi_{k+1} (x - fb_k)`` plus noise. In these coordinates the
smoother is the plain RTS recursion (the feedback cancels):

    C_k    = P_k(+) Phi_{k+1}^T P_{k+1}(-)^-1
    xs_k   = x_k(+) + C_k (xs_{k+1} - x_{k+1}(-))
    Ps_k   = P_k(+) + C_k (Ps_{k+1} - P_{k+1}(-)) C_k^T

and the smoothed error of the INS as the filter left it at epoch ``k`` (its output) is
``xs_k - fb_k``. The same holds in the cascade scheme, where ``fb`` is zero.

Segments. A reset of the INS to a fix, an alignment or a time jump breaks the chain: the
epoch after it has no transition from the one before (``link`` false), and the backward pass
starts anew there, taking the filter's estimate at the end of each segment as it is. A fix the
filter rejected was never fused: the smoother sees only what the filter used, so it stays out.

Other changes of P. What the filter does to its prior before a fix is part of the epoch's
transition ``x(-) <- A x(-)``, ``P(-) <- A P(-) A^T + N``, ``Phi <- A Phi``: the widening
before the first fix after an outage (the drift its model did not foresee: ``N``), the
receiver-error states bounded by an RTK fix (``A`` scales them) or re-initialised after a ramp
glitch (``A`` drops them, ``N`` is their prior); the recorder applies each to the recorded
prior (an approximation only where constraint updates came first at the same epoch). The
widening after an update where a new GPS latency is taken (the offset along the track it
leaves) is taken as noise of the same epoch's prediction too (the update came first: an
approximation), so that no posterior is wider than its prior and the smoothed covariance
never exceeds the filter's.

Memory: a checkpoint is one epoch's x, P, Phi and prior (three n x n blocks for n error states,
about 11 KB at n = 21) and its INS state. The recorder fills chunks of ``chunk_epochs`` and hands
each full one to a :class:`CheckpointStore`; the backward pass takes them back last first. The
store is the seam: :class:`MemoryCheckpoints` keeps them (tests, short runs), a store on disk
(:mod:`navsvc.io.checkpoints`) keeps the memory of any length of log at two chunks. The
smoothed output itself is compact: a few floats per epoch.

Units and frames as everywhere in navsvc: NED, SI, radians, time in integer microseconds.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from .strapdown import ACCEL_BIAS, ALT, GYRO_BIAS, LAT, LON, N_STATE, QW, QZ, VD, VN, correct


@dataclass(slots=True)
class Chunk:
    """Checkpoints of ``count`` consecutive epochs (rows ``0..count-1`` of each array).

    ``link[i]``: epoch i has a transition from epoch i - 1 (``phi``, ``x_prior``, ``P_prior``
    are that transition's result, in epoch i's prediction); false at a segment's first epoch.
    ``x``, ``P``: the posterior as the filter left it (after feedback); ``fb``: the sum fed back
    at the epoch; ``nominal``: the INS state as the filter left it; ``mode``: the filter's mode.
    """

    time_us: np.ndarray  # (B,) int64
    link: np.ndarray  # (B,) bool
    mode: np.ndarray  # (B,) int8
    nominal: np.ndarray  # (B, m)
    x: np.ndarray  # (B, n)
    fb: np.ndarray  # (B, n)
    P: np.ndarray  # (B, n, n)
    phi: np.ndarray  # (B, n, n)
    x_prior: np.ndarray  # (B, n)
    P_prior: np.ndarray  # (B, n, n)
    count: int = 0

    @classmethod
    def empty(cls, epochs: int, n: int, m: int) -> "Chunk":
        return cls(np.zeros(epochs, np.int64), np.zeros(epochs, bool), np.zeros(epochs, np.int8),
                   np.zeros((epochs, m)), np.zeros((epochs, n)), np.zeros((epochs, n)), np.zeros((epochs, n, n)),
                   np.zeros((epochs, n, n)), np.zeros((epochs, n)), np.zeros((epochs, n, n)))

    FIELDS = ("time_us", "link", "mode", "nominal", "x", "fb", "P", "phi", "x_prior", "P_prior")

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled rows of every field (views)."""
        return {f: getattr(self, f)[:self.count] for f in self.FIELDS}

    @classmethod
    def of(cls, arrays: dict[str, np.ndarray]) -> "Chunk":
        return cls(**{f: arrays[f] for f in cls.FIELDS}, count=len(arrays["time_us"]))


class CheckpointStore(Protocol):
    """Where full chunks go during the forward pass and come back from, last first."""

    def put(self, chunk: Chunk) -> None:
        """Keep ``chunk`` (its filled rows); the caller reuses the chunk's arrays afterwards."""

    def last_first(self) -> Iterator[Chunk]:
        """The chunks kept, the last put first (each may be dropped once the next is asked for)."""


class MemoryCheckpoints:
    """A :class:`CheckpointStore` in memory: copies of the chunks in a list."""

    def __init__(self):
        self._chunks: list[Chunk] = []

    def put(self, chunk: Chunk) -> None:
        self._chunks.append(Chunk.of({k: v.copy() for k, v in chunk.arrays().items()}))

    def last_first(self) -> Iterator[Chunk]:
        while self._chunks:
            yield self._chunks.pop()


class Recorder:
    """Records a filter's covariance epochs for :func:`backward`.

    The filter calls, in this order within an epoch: :meth:`predicted` after its covariance
    step; :meth:`widened`, :meth:`rescaled`, :meth:`reinitialised` where it changes its prior
    before a fix (the epoch's transition then includes the change); :meth:`fed_back` with what
    it resets into the INS; :meth:`split` when it resets the INS to a fix; :meth:`settled` after
    every change of its state, with the state as it now is.
    A :meth:`settled` at a new time without a :meth:`predicted` before it (an alignment, a time
    jump) starts a segment. :meth:`finish` ends the recording.

    Parameters
    ----------
    n : int
        Error states.
    store : CheckpointStore
    nominal_size : int
        Floats of the nominal state (the INS state array's ``N_STATE``).
    chunk_epochs : int
        Epochs per chunk (the memory the recorder and the backward pass hold is about two chunks).
    """

    def __init__(self, n: int, store: CheckpointStore, nominal_size: int = N_STATE, chunk_epochs: int = 2048):
        if chunk_epochs < 1:
            raise ValueError(f"chunk_epochs = {chunk_epochs}: must be at least 1")
        self.n = n
        self.store = store
        self._chunk = Chunk.empty(chunk_epochs, n, nominal_size)
        self._open = False  # row ``count`` of the chunk holds the epoch in progress
        self._settled = False  # ... and it has a posterior
        self.epochs = 0
        self.segments = 0

    def predicted(self, time_us: int, phi: np.ndarray, x: np.ndarray, P: np.ndarray) -> None:
        """The filter's prediction to ``time_us``: ``phi`` the transition, ``x``, ``P`` the prior."""
        self._commit()
        c, i = self._chunk, self._chunk.count
        c.time_us[i] = time_us
        c.link[i] = self.epochs > 0  # (a prediction from nothing recorded links to nothing)
        c.phi[i] = phi
        c.x_prior[i] = x
        c.P_prior[i] = P
        c.fb[i] = 0.0
        self._open, self._settled = True, False

    def fed_back(self, dx: np.ndarray) -> None:
        """The filter reset ``dx`` (its first ``len(dx)`` states) into the INS."""
        if self._open:
            self._chunk.fb[self._chunk.count, :len(dx)] += dx

    def widened(self, idx, noise: np.ndarray) -> None:
        """The filter added ``noise`` to the block ``idx`` of P at the epoch (an outage's
        unmodelled drift, a new GPS latency's offset along the track): process noise of the
        epoch's prediction."""
        if self._open:
            self._chunk.P_prior[self._chunk.count][np.ix_(idx, idx)] += noise

    def rescaled(self, i: int, k: float) -> None:
        """The filter scaled state ``i`` by ``k`` before the epoch's fix (x_i and P's row and column):
        part of the epoch's transition."""
        if self._open:
            c, r = self._chunk, self._chunk.count
            c.phi[r, i] *= k
            c.x_prior[r, i] *= k
            c.P_prior[r, i, :] *= k
            c.P_prior[r, :, i] *= k

    def reinitialised(self, idx, variances: np.ndarray) -> None:
        """The filter set states ``idx`` back to zero with ``variances`` and no correlation before
        the epoch's fix: their transition from the epoch before is dropped, their prior is that."""
        if self._open:
            c, r = self._chunk, self._chunk.count
            c.phi[r, idx, :] = 0.0
            c.x_prior[r, idx] = 0.0
            c.P_prior[r, idx, :] = 0.0
            c.P_prior[r, :, idx] = 0.0
            c.P_prior[r, idx, idx] = variances

    def split(self) -> None:
        """The INS was reset: the epoch in progress starts a segment."""
        if self._open:
            self._chunk.link[self._chunk.count] = False

    def settled(self, time_us: int, nominal: np.ndarray, x: np.ndarray, P: np.ndarray, mode: int) -> None:
        """The filter's state at ``time_us`` now: INS ``nominal``, error state ``x``, ``P``."""
        c = self._chunk
        if not self._open or c.time_us[c.count] != time_us:
            self._commit()
            i = c.count
            c.time_us[i] = time_us
            c.link[i] = False
            c.phi[i] = 0.0
            c.x_prior[i] = 0.0
            c.P_prior[i] = 0.0
            c.fb[i] = 0.0
            self._open = True
        i = c.count
        c.nominal[i] = nominal
        c.x[i] = x
        c.P[i] = P
        c.mode[i] = mode
        self._settled = True

    def finish(self) -> None:
        """The run ended: the last epoch and the last chunk go to the store."""
        self._commit()
        if self._chunk.count:
            self.store.put(self._chunk)
            self._chunk.count = 0

    def _commit(self) -> None:
        if not self._open:
            return
        self._open = False
        if not self._settled:  # a prediction nothing settled (cannot happen in the filter): dropped
            return
        c = self._chunk
        self.segments += not c.link[c.count]
        c.count += 1
        self.epochs += 1
        if c.count == len(c.time_us):
            self.store.put(c)
            c.count = 0


@dataclass(frozen=True, slots=True)
class Smoothed:
    """One epoch of the backward pass: the smoothed error of the filter's output (``d``, in the
    filter's error-state layout) and its covariance ``P``; ``start``: the epoch starts a segment."""

    time_us: int
    d: np.ndarray
    P: np.ndarray
    start: bool


def backward_chunks(store: CheckpointStore) -> Iterator[tuple[Chunk, np.ndarray, np.ndarray]]:
    """The RTS backward pass over the checkpoints in ``store``, one chunk at a time, last first.

    Yields ``(chunk, d, Ps)``: the chunk, and for each of its epochs the smoothed error of the
    filter's output ``d`` (count, n) and its covariance ``Ps`` (count, n, n), valid until the
    next item. An epoch whose ``chunk.link`` is false starts a segment.
    """
    nxt = None  # (link, phi, x_prior, P_prior) of the epoch after the chunk; xs, Ps its smoothed
    xs = Ps = None
    for chunk in store.last_first():
        n = chunk.x.shape[1]
        if nxt is None:
            nxt = (np.zeros(1, bool), np.zeros((n, n)), np.zeros(n), np.zeros((n, n)))
            xs, Ps = np.zeros(n), np.zeros((n, n))
        d = np.empty((chunk.count, n))
        P_s = np.empty((chunk.count, n, n))
        _rts_chunk(chunk.count, chunk.link, chunk.phi, chunk.x_prior, chunk.P_prior, chunk.x, chunk.fb, chunk.P,
                   *nxt, xs, Ps, d, P_s)
        nxt = (chunk.link[:1].copy(), chunk.phi[0].copy(), chunk.x_prior[0].copy(), chunk.P_prior[0].copy())
        yield chunk, d, P_s


@njit(cache=True)
def _rts_chunk(count, link, phi, x_prior, P_prior, x, fb, P, nxt_link, nxt_phi, nxt_xm, nxt_Pm, xs, Ps, d_out, Ps_out):
    """The backward recursion over one chunk's epochs, last first. ``nxt_*``: the transition into
    the epoch after the chunk (``nxt_link[0]`` false: none, or no link); ``xs``, ``Ps``: that
    epoch's smoothed estimate (in its prediction's reference), replaced by the chunk's first."""
    for i in range(count - 1, -1, -1):
        if i == count - 1:
            linked, phi_n, xm_n, Pm_n = nxt_link[0], nxt_phi, nxt_xm, nxt_Pm
        else:
            linked, phi_n, xm_n, Pm_n = link[i + 1], phi[i + 1], x_prior[i + 1], P_prior[i + 1]
        xp = x[i] + fb[i]
        if not linked:
            xs[:] = xp
            Ps[:, :] = P[i]
        else:
            gain = np.ascontiguousarray(_solve(Pm_n, phi_n @ P[i]).T)  # C = P(+) Phi^T P(-)^-1
            xs[:] = xp + gain @ (xs - xm_n)
            new = P[i] + gain @ (Ps - Pm_n) @ np.ascontiguousarray(gain.T)
            Ps[:, :] = 0.5 * (new + new.T)
        d_out[i] = xs - fb[i]
        Ps_out[i] = Ps


@njit(cache=True)
def _solve(a, b):
    """``a^-1 b`` for a covariance ``a`` (least squares where it is singular: a state with no
    spread left carries nothing back)."""
    try:
        return np.linalg.solve(a, b)
    except Exception:
        return np.linalg.lstsq(a, b)[0]


def backward(store: CheckpointStore) -> Iterator[tuple[Chunk, int, Smoothed]]:
    """:func:`backward_chunks` epoch by epoch, last first: ``(chunk, row, smoothed)``."""
    for chunk, d, P_s in backward_chunks(store):
        for i in range(chunk.count - 1, -1, -1):
            yield chunk, i, Smoothed(int(chunk.time_us[i]), d[i], P_s[i], not chunk.link[i])


@dataclass(frozen=True, slots=True)
class SmoothedRun:
    """The smoothed solution at the covariance epochs, in time order.

    ``lla``: lat, lon (rad), height (m); ``vel_n`` m/s; ``quat_nb`` (w, x, y, z); the
    ``*_sigma`` its own 1-sigma (position N, E, D m; velocity m/s; attitude rad, nav frame);
    ``filter_pos_sigma``: the real-time filter's position 1-sigma at the same epochs;
    ``gyro_bias_b``, ``accel_bias_b``: the smoothed sensor biases; ``mode``: the real-time
    filter's :class:`navsvc.types.NavMode`; ``start``: the epoch starts a segment.
    """

    time_us: np.ndarray
    lla: np.ndarray
    vel_n: np.ndarray
    quat_nb: np.ndarray
    pos_sigma: np.ndarray
    vel_sigma: np.ndarray
    att_sigma: np.ndarray
    filter_pos_sigma: np.ndarray
    gyro_bias_b: np.ndarray
    accel_bias_b: np.ndarray
    mode: np.ndarray
    start: np.ndarray

    def __len__(self) -> int:
        return len(self.time_us)

    @property
    def segments(self) -> int:
        return int(self.start.sum())


def smooth_run(store: CheckpointStore, epochs: int, to_full: np.ndarray, sa_idx, sg_idx,
               time_sigma_s: float = 0.0) -> SmoothedRun:
    """The smoothed navigation solution of a navigator's recorded run (``epochs`` of them):
    each epoch's INS state corrected by its smoothed error through the feedback scheme's own
    rule (:func:`navsvc.strapdown.correct`), with the smoothed covariance mapped to the full
    error layout (``to_full``; ``sa_idx``, ``sg_idx``: the scale-factor states, if any), and
    its sigma widened by the fix times' error ``time_sigma_s`` (:func:`fix_time_spread`)."""
    out = {k: np.zeros((epochs, w)) for k, w in (("lla", 3), ("vel_n", 3), ("quat_nb", 4), ("pos_sigma", 3),
                                                  ("vel_sigma", 3), ("att_sigma", 3), ("filter_pos_sigma", 3),
                                                  ("gyro_bias_b", 3), ("accel_bias_b", 3))}
    time_us = np.zeros(epochs, np.int64)
    mode = np.zeros(epochs, np.int8)
    start = np.zeros(epochs, bool)
    t9 = np.ascontiguousarray(to_full[:9])
    sa, sg = np.asarray(sa_idx, np.int64), np.asarray(sg_idx, np.int64)
    end = epochs
    for chunk, d, P_s in backward_chunks(store):
        k = end - chunk.count
        if k < 0:
            raise ValueError(f"the store holds more than the {epochs} epochs said")
        rows = slice(k, end)
        end = k
        s = chunk.nominal[:chunk.count].copy()
        _correct_rows(s, d @ to_full.T, d, sa, sg)
        time_us[rows], mode[rows], start[rows] = chunk.time_us[:chunk.count], chunk.mode[:chunk.count], \
            ~chunk.link[:chunk.count]
        out["lla"][rows] = s[:, [LAT, LON, ALT]]
        out["vel_n"][rows] = s[:, VN:VD + 1]
        out["quat_nb"][rows] = s[:, QW:QZ + 1]
        out["gyro_bias_b"][rows] = s[:, GYRO_BIAS:GYRO_BIAS + 3]
        out["accel_bias_b"][rows] = s[:, ACCEL_BIAS:ACCEL_BIAS + 3]
        sig = np.sqrt(np.maximum(np.einsum("ij,bjk,ik->bi", t9, P_s, t9), 0.0))
        out["pos_sigma"][rows], out["vel_sigma"][rows], out["att_sigma"][rows] = sig[:, 0:3], sig[:, 3:6], sig[:, 6:9]
        P_f = chunk.P[:chunk.count]
        out["filter_pos_sigma"][rows] = np.sqrt(np.maximum(np.einsum("ij,bjk,ik->bi", t9[:3], P_f, t9[:3]), 0.0))
    if end != 0:
        raise ValueError(f"the store holds {epochs - end} epochs, not the {epochs} said")
    if time_sigma_s > 0.0:
        pos_var, vel_var = fix_time_spread(time_us, start, out["vel_n"], time_sigma_s)
        out["pos_sigma"] = np.sqrt(out["pos_sigma"] ** 2 + pos_var)
        out["vel_sigma"] = np.sqrt(out["vel_sigma"] ** 2 + vel_var)
    return SmoothedRun(time_us=time_us, mode=mode, start=start, **out)


def fix_time_spread(time_us: np.ndarray, start: np.ndarray, vel_n: np.ndarray,
                    time_sigma_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The variances (E, 3 each: N, E, D) that an error ``time_sigma_s`` of the fixes' times adds
    to a smoothed position and velocity: the solution follows its fixes, so it is off along the
    track by the velocity times that error, and its velocity by the acceleration times it (the
    filter's rule for a fix's timing R, :meth:`navsvc.measurements.GnssPosVel.timing`, on the
    diagonal). The filter takes the error as white, one draw per fix; after the fact it is
    taken as one draw for the whole run (an error of the latency told: more fixes do not average
    it down), so it is added to the smoothed covariance whole. The acceleration is the smoothed
    velocity's change between epochs, within each segment."""
    t = np.asarray(time_us, np.int64)
    acc = np.zeros_like(vel_n)
    if len(t) > 1:
        dt = np.diff(t) * 1e-6
        ok = (dt > 0.0) & ~np.asarray(start[1:], bool)  # a step k -> k+1 within a segment, time going on
        step = np.zeros_like(vel_n[1:])
        step[ok] = (vel_n[1:][ok] - vel_n[:-1][ok]) / dt[ok, None]
        acc[1:][ok] = step[ok]  # each epoch's from the one before it
        first = np.concatenate([ok, [False]]) & ~np.concatenate([[False], ok])  # none before: from the one after
        acc[first] = step[np.flatnonzero(first)]
    s2 = time_sigma_s * time_sigma_s
    return vel_n * vel_n * s2, acc * acc * s2


@njit(cache=True)
def _correct_rows(s, d_full, d, sa, sg):
    """Each row of INS states ``s`` corrected in place by its row of ``d_full`` (the full layout)
    and the scale-factor errors ``d[:, sa]``, ``d[:, sg]`` (none: empty index arrays)."""
    ka, kg = np.zeros(3), np.zeros(3)
    for r in range(s.shape[0]):
        for j in range(sa.shape[0]):
            ka[j] = d[r, sa[j]]
        for j in range(sg.shape[0]):
            kg[j] = d[r, sg[j]]
        correct(s[r], d_full[r], ka, kg)


def checkpoint_bytes(n: int, nominal_size: int = N_STATE) -> int:
    """Bytes one epoch's checkpoint takes (what a store on disk writes per epoch)."""
    return 8 + 1 + 1 + 8 * (nominal_size + 3 * n + 3 * n * n)


def in_sigma_fraction(err: np.ndarray, sigma: np.ndarray, k: float = 3.0) -> float:
    """Fraction of epochs whose every component of ``err`` (m, d) lies within ``k`` times its
    ``sigma`` (m, d); NaN components are left out of the test, epochs with none of them out of
    the count."""
    err, sigma = np.asarray(err, float), np.asarray(sigma, float)
    have = np.isfinite(err) & np.isfinite(sigma)
    rows = have.any(axis=1)
    if not rows.any():
        return math.nan
    inside = np.where(have, np.abs(err) <= k * sigma, True).all(axis=1)
    return float(inside[rows].mean())


def record(nav, store: CheckpointStore | None = None, chunk_epochs: int = 2048) -> Recorder:
    """Start recording navigator ``nav`` (:class:`navsvc.navigator.Navigator`) into ``store``
    (default: in memory) for :func:`smooth`; before its first sample."""
    nav.recorder = Recorder(nav.model.n, store if store is not None else MemoryCheckpoints(),
                            chunk_epochs=chunk_epochs)
    return nav.recorder


def smooth(nav) -> SmoothedRun:
    """The smoothed solution of the run :func:`record` recorded of ``nav`` (which stops recording)."""
    rec = nav.recorder
    if rec is None:
        raise ValueError("the navigator was not recorded (smoother.record before its first sample)")
    nav.recorder = None
    rec.finish()
    m = nav.model
    return smooth_run(rec.store, rec.epochs, m.to_full, m.sa_idx, m.sg_idx, fix_time_sigma(nav))


def fix_time_sigma(nav) -> float:
    """The 1-sigma of ``nav``'s fix times at the end of the run: ``gps.time_sigma_s`` and the
    spread of the latency it learnt (none where the latency was told). The filter's R takes the
    latter only where ``gps.time_sigma_s`` says the times matter; the smoothed solution follows
    its fixes whatever R was, so a latency learnt to within its spread shifts it along the track
    by as much."""
    return math.hypot(nav.config.gps.time_sigma_s, nav.latency_sigma())
