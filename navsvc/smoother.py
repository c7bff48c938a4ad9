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

from .aiding.source import full_rows
from .fix_model import LAG_ROWS, FixPass, LagEstimate, World, to_world
from .strapdown import ACCEL_BIAS, ALT, GYRO_BIAS, LAT, LON, N_STATE, QW, QZ, SPHERE, VD, VN, correct


@dataclass(slots=True)
class Chunk:
    """Checkpoints of ``count`` consecutive epochs (rows ``0..count-1`` of each array).

    ``link[i]``: epoch i has a transition from epoch i - 1 (``phi``, ``x_prior``, ``P_prior``
    are that transition's result, in epoch i's prediction); false at a segment's first epoch.
    ``x``, ``P``: the posterior as the filter left it (after feedback); ``fb``: the sum fed back
    at the epoch; ``nominal``: the INS state as the filter left it; ``mode``: the filter's mode;
    ``g_m``, ``g_p``: the runs ``a``, ``b``, ``c`` of the fixes' latency and world before (``m``)
    and after (``p``) the epoch's updates (:mod:`navsvc.fix_model`; zero where the fixes are not
    recorded).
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
    g_m: np.ndarray  # (B, 3, n)
    g_p: np.ndarray  # (B, 3, n)
    count: int = 0

    @classmethod
    def empty(cls, epochs: int, n: int, m: int) -> "Chunk":
        return cls(np.zeros(epochs, np.int64), np.zeros(epochs, bool), np.zeros(epochs, np.int8),
                   np.zeros((epochs, m)), np.zeros((epochs, n)), np.zeros((epochs, n)), np.zeros((epochs, n, n)),
                   np.zeros((epochs, n, n)), np.zeros((epochs, n)), np.zeros((epochs, n, n)),
                   np.zeros((epochs, 3, n)), np.zeros((epochs, 3, n)))

    FIELDS = ("time_us", "link", "mode", "nominal", "x", "fb", "P", "phi", "x_prior", "P_prior",
              "g_m", "g_p")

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
    every change of its state, with the state as it now is; :meth:`fix_fused` after a fix's
    update (:meth:`fix_prior` before it), for the fixes' latency and world after the fact
    (:mod:`navsvc.fix_model`).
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
    lag_rows : sequence of int, optional
        The error-state index of the north and east position and velocity (:data:`navsvc.fix_model.LAG_ROWS`):
        with them the fixes' latency is fitted (:meth:`lag_estimate`); without, :meth:`fix_fused` is ignored.
    world_radius_m, earth_radius_m : float
        The fixes' world (``gps.world_radius_m``: 0 the filter's Earth) and the filter's Earth.
    """

    def __init__(self, n: int, store: CheckpointStore, nominal_size: int = N_STATE, chunk_epochs: int = 2048,
                 lag_rows=None, world_radius_m: float = 0.0, earth_radius_m: float = 0.0):
        if chunk_epochs < 1:
            raise ValueError(f"chunk_epochs = {chunk_epochs}: must be at least 1")
        self.n = n
        self.store = store
        self._chunk = Chunk.empty(chunk_epochs, n, nominal_size)
        self._fixes = FixPass(n, lag_rows, world_radius_m, earth_radius_m) if lag_rows is not None else None
        self._u = np.zeros((chunk_epochs, n))  # each epoch's inputs of the fixes' latency and world (FixPass.fix)
        self._w = np.zeros((chunk_epochs, n))
        self._tau = np.zeros(chunk_epochs)
        self._has_fix = np.zeros(chunk_epochs, bool)
        self._x_mid = np.zeros((chunk_epochs, n))  # the state (fed back added) and P just before a fix's update
        self._P_mid = np.zeros((chunk_epochs, n, n))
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
        self._u[i] = self._w[i] = 0.0
        self._has_fix[i] = False
        self._open, self._settled = True, False

    def fed_back(self, dx: np.ndarray) -> None:
        """The filter reset ``dx`` (its first ``len(dx)`` states) into the INS."""
        if self._open:
            self._chunk.fb[self._chunk.count, :len(dx)] += dx

    def fix_prior(self, x: np.ndarray, P: np.ndarray) -> None:
        """The filter's state just before a fix's update at the epoch (after the epoch's others)."""
        if self._open and self._fixes is not None:
            r = self._chunk.count
            self._x_mid[r] = x + self._chunk.fb[r]
            self._P_mid[r] = P

    def fix_fused(self, g: np.ndarray, latency_s: float, lla: tuple[float, float, float],
                  earth_m: float = 0.0) -> None:
        """The epoch's update (after :meth:`fix_prior`) fused a fix at ``lla`` (lat, lon rad,
        height m) formed with ``latency_s``, whose ``y`` moves with its time by ``-g``
        (:meth:`navsvc.measurements.GnssPosVel.time_gradient`), the INS on the Earth ``earth_m``
        (its ``sphere``: 0 the WGS-84 ellipsoid)."""
        if self._open and self._fixes is not None:
            self._has_fix[self._chunk.count] = True
            self._fixes.fix(self._u, self._w, self._tau, self._chunk.count, g, latency_s, lla, earth_m)

    def lag_estimate(self, known_s: float | None = None, known_sigma_s: float = 0.0,
                     use: bool = True) -> LagEstimate | None:
        """The fixes' latency fitted to the run recorded (after :meth:`finish`; None: not fitted),
        used where ``use`` and it agrees with ``known_s`` (:meth:`navsvc.fix_model.FixPass.estimate`)."""
        return self._fixes.estimate(known_s, known_sigma_s, use) if self._fixes is not None else None

    @property
    def world(self) -> World | None:
        """The fixes' world, where it is not the filter's Earth and a fix was fused."""
        return self._fixes.world if self._fixes is not None else None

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
            self._u[i] = self._w[i] = 0.0
            self._has_fix[i] = False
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
            self._put()

    def _put(self) -> None:
        c = self._chunk
        if self._fixes is not None:
            self._fixes.run(c, self._has_fix, self._x_mid, self._P_mid, self._u, self._w, self._tau)
        self.store.put(c)
        c.count = 0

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
            self._put()


@dataclass(frozen=True, slots=True)
class Smoothed:
    """One epoch of the backward pass: the smoothed error of the filter's output (``d``, in the
    filter's error-state layout) and its covariance ``P``; ``start``: the epoch starts a segment."""

    time_us: int
    d: np.ndarray
    P: np.ndarray
    start: bool


def backward_chunks(store: CheckpointStore, lag: LagEstimate | None = None, world: bool = False) \
        -> Iterator[tuple[Chunk, np.ndarray, np.ndarray, np.ndarray]]:
    """The RTS backward pass over the checkpoints in ``store``, one chunk at a time, last first.

    Yields ``(chunk, d, Ps, a)``: the chunk, and for each of its epochs the smoothed error of the
    filter's output ``d`` (count, n), its covariance ``Ps`` (count, n, n) and the latency's run
    ``a`` smoothed (count, n: what a second of latency moves ``d`` by), valid until the next item. An epoch whose ``chunk.link`` is false starts a segment. With ``lag`` (used) and
    ``world`` (the fixes' world recorded), the fixes taken as of that latency and on that world
    (:mod:`navsvc.fix_model`): ``d`` corrected by ``L a - b + c`` smoothed, ``Ps`` widened by
    ``a a^T`` times the latency's variance.
    """
    nxt = None  # (link, phi, x_prior, P_prior, g_m) of the epoch after the chunk; xs, Ps, hs its smoothed
    xs = Ps = hs = None
    use = lag is not None and lag.used
    coef = np.array([lag.lag_s if use else 0.0, -1.0 if use else 0.0, 1.0 if world else 0.0])
    lag_var = lag.sigma_s ** 2 if use else 0.0
    for chunk in store.last_first():
        n = chunk.x.shape[1]
        if nxt is None:
            nxt = (np.zeros(1, bool), np.zeros((n, n)), np.zeros(n), np.zeros((n, n)), np.zeros((3, n)))
            xs, Ps, hs = np.zeros(n), np.zeros((n, n)), np.zeros((3, n))
        d = np.empty((chunk.count, n))
        P_s = np.empty((chunk.count, n, n))
        a_s = np.empty((chunk.count, n))
        _rts_chunk(chunk.count, chunk.link, chunk.phi, chunk.x_prior, chunk.P_prior, chunk.x, chunk.fb, chunk.P,
                   chunk.g_m, chunk.g_p, *nxt, xs, Ps, hs, coef, lag_var, d, P_s, a_s)
        nxt = (chunk.link[:1].copy(), chunk.phi[0].copy(), chunk.x_prior[0].copy(), chunk.P_prior[0].copy(),
               chunk.g_m[0].copy())
        yield chunk, d, P_s, a_s


@njit(cache=True)
def _rts_chunk(count, link, phi, x_prior, P_prior, x, fb, P, g_m, g_p,
               nxt_link, nxt_phi, nxt_xm, nxt_Pm, nxt_gm, xs, Ps, hs, coef, lag_var, d_out, Ps_out, a_out):
    """The backward recursion over one chunk's epochs, last first. ``nxt_*``: the transition into
    the epoch after the chunk (``nxt_link[0]`` false: none, or no link); ``xs``, ``Ps``: that
    epoch's smoothed estimate (in its prediction's reference), replaced by the chunk's first;
    ``hs``: the fixes' runs ``a``, ``b``, ``c`` smoothed likewise, added to ``d`` at ``coef``."""
    for i in range(count - 1, -1, -1):
        if i == count - 1:
            linked, phi_n, xm_n, Pm_n, gm_n = nxt_link[0], nxt_phi, nxt_xm, nxt_Pm, nxt_gm
        else:
            linked, phi_n, xm_n, Pm_n, gm_n = link[i + 1], phi[i + 1], x_prior[i + 1], P_prior[i + 1], g_m[i + 1]
        xp = x[i] + fb[i]
        if not linked:
            xs[:] = xp
            Ps[:, :] = P[i]
            hs[:, :] = g_p[i]
        else:
            gain = np.ascontiguousarray(_solve(Pm_n, phi_n @ P[i]).T)  # C = P(+) Phi^T P(-)^-1
            xs[:] = xp + gain @ (xs - xm_n)
            new = P[i] + gain @ (Ps - Pm_n) @ np.ascontiguousarray(gain.T)
            Ps[:, :] = 0.5 * (new + new.T)
            for j in range(3):
                hs[j] = g_p[i, j] + gain @ (hs[j] - gm_n[j])
        d_out[i] = xs - fb[i] + coef @ hs
        Ps_out[i] = Ps + lag_var * np.outer(hs[0], hs[0])
        a_out[i] = hs[0]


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
    for chunk, d, P_s, _a in backward_chunks(store):
        for i in range(chunk.count - 1, -1, -1):
            yield chunk, i, Smoothed(int(chunk.time_us[i]), d[i], P_s[i], not chunk.link[i])


@dataclass(frozen=True, slots=True)
class SmoothedRun:
    """The smoothed solution at the covariance epochs, in time order.

    ``lla``: lat, lon (rad), height (m); ``vel_n`` m/s; ``quat_nb`` (w, x, y, z); the
    ``*_sigma`` its own 1-sigma (position N, E, D m; velocity m/s; attitude rad, nav frame);
    ``filter_pos_sigma``: the real-time filter's position 1-sigma at the same epochs;
    ``lag_pos_sigma``: the share of ``pos_sigma`` that the fitted latency's own spread makes;
    ``gyro_bias_b``, ``accel_bias_b``: the smoothed sensor biases; ``mode``: the real-time
    filter's :class:`navsvc.types.NavMode`; ``start``: the epoch starts a segment; ``lag``: the
    fixes' latency fitted to the whole run (:mod:`navsvc.fix_model`; None: not fitted), which the
    solution is corrected to where ``lag.used``; ``world``: the fixes' world, where the solution
    is given (None: the filter's Earth).
    """

    time_us: np.ndarray
    lla: np.ndarray
    vel_n: np.ndarray
    quat_nb: np.ndarray
    pos_sigma: np.ndarray
    vel_sigma: np.ndarray
    att_sigma: np.ndarray
    filter_pos_sigma: np.ndarray
    lag_pos_sigma: np.ndarray
    gyro_bias_b: np.ndarray
    accel_bias_b: np.ndarray
    mode: np.ndarray
    start: np.ndarray
    lag: LagEstimate | None = None
    world: World | None = None

    def __len__(self) -> int:
        return len(self.time_us)

    @property
    def segments(self) -> int:
        return int(self.start.sum())


def smooth_run(store: CheckpointStore, epochs: int, to_full: np.ndarray, sa_idx, sg_idx,
               time_sigma_s: float = 0.0, lag: LagEstimate | None = None, imu_delay_us: int = 0,
               world: World | None = None) -> SmoothedRun:
    """The smoothed navigation solution of a navigator's recorded run (``epochs`` of them):
    each epoch's INS state corrected by its smoothed error through the feedback scheme's own
    rule (:func:`navsvc.strapdown.correct`), with the smoothed covariance mapped to the full
    error layout (``to_full``; ``sa_idx``, ``sg_idx``: the scale-factor states, if any). With
    the fixes' lag fitted (``lag`` used) the smoothed error is the one under that latency and
    its covariance holds the lag's own spread; else the sigma is widened by the fix times'
    error ``time_sigma_s`` (:func:`fix_time_spread`). The INS is as late as its IMU's samples
    (``imu_delay_us``: ``imu.delay_s``), and so is every estimate tied to it: the solution is
    given at its epochs' times less that delay. With the fixes' ``world`` the smoothed error is
    the one with the fixes on it, and the positions are given there (:func:`navsvc.fix_model.to_world`)."""
    out = {k: np.zeros((epochs, w)) for k, w in (("lla", 3), ("vel_n", 3), ("quat_nb", 4), ("pos_sigma", 3),
                                                  ("vel_sigma", 3), ("att_sigma", 3), ("filter_pos_sigma", 3), ("lag_pos_sigma", 3),
                                                  ("gyro_bias_b", 3), ("accel_bias_b", 3))}
    earth_m = np.zeros(epochs)  # the INS's Earth at each epoch (strapdown.SPHERE), for the fixes' world
    time_us = np.zeros(epochs, np.int64)
    mode = np.zeros(epochs, np.int8)
    start = np.zeros(epochs, bool)
    t9 = np.ascontiguousarray(to_full[:9])
    sa, sg = np.asarray(sa_idx, np.int64), np.asarray(sg_idx, np.int64)
    end = epochs
    lag_sd = lag.sigma_s if lag is not None and lag.used else 0.0
    for chunk, d, P_s, a_s in backward_chunks(store, lag, world is not None):
        k = end - chunk.count
        if k < 0:
            raise ValueError(f"the store holds more than the {epochs} epochs said")
        rows = slice(k, end)
        end = k
        s = chunk.nominal[:chunk.count].copy()
        _correct_rows(s, d @ to_full.T, d, sa, sg)
        time_us[rows], mode[rows], start[rows] = chunk.time_us[:chunk.count] - imu_delay_us, chunk.mode[:chunk.count], \
            ~chunk.link[:chunk.count]
        out["lla"][rows] = s[:, [LAT, LON, ALT]]
        out["vel_n"][rows] = s[:, VN:VD + 1]
        out["quat_nb"][rows] = s[:, QW:QZ + 1]
        out["gyro_bias_b"][rows] = s[:, GYRO_BIAS:GYRO_BIAS + 3]
        earth_m[rows] = s[:, SPHERE]
        out["accel_bias_b"][rows] = s[:, ACCEL_BIAS:ACCEL_BIAS + 3]
        sig = np.sqrt(np.maximum(np.einsum("ij,bjk,ik->bi", t9, P_s, t9), 0.0))
        out["pos_sigma"][rows], out["vel_sigma"][rows], out["att_sigma"][rows] = sig[:, 0:3], sig[:, 3:6], sig[:, 6:9]
        out["lag_pos_sigma"][rows] = np.abs(a_s @ t9[:3].T) * lag_sd
        P_f = chunk.P[:chunk.count]
        out["filter_pos_sigma"][rows] = np.sqrt(np.maximum(np.einsum("ij,bjk,ik->bi", t9[:3], P_f, t9[:3]), 0.0))
    if end != 0:
        raise ValueError(f"the store holds {epochs - end} epochs, not the {epochs} said")
    if time_sigma_s > 0.0 and not (lag is not None and lag.used):
        pos_var, vel_var = fix_time_spread(time_us, start, out["vel_n"], time_sigma_s)
        out["pos_sigma"] = np.sqrt(out["pos_sigma"] ** 2 + pos_var)
        out["vel_sigma"] = np.sqrt(out["vel_sigma"] ** 2 + vel_var)
    if world is not None:
        out["lla"] = to_world(out["lla"], earth_m, world)
    return SmoothedRun(time_us=time_us, mode=mode, start=start, lag=lag, world=world, **out)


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
    one = Chunk.empty(1, n, nominal_size)
    return sum(getattr(one, f).nbytes for f in Chunk.FIELDS)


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
                            chunk_epochs=chunk_epochs, lag_rows=full_rows(nav.model.to_full, LAG_ROWS),
                            world_radius_m=nav.config.gps.world_radius_m, earth_radius_m=nav.config.earth_radius_m)
    return nav.recorder


def smooth(nav) -> SmoothedRun:
    """The smoothed solution of the run :func:`record` recorded of ``nav`` (which stops recording)."""
    rec = nav.recorder
    if rec is None:
        raise ValueError("the navigator was not recorded (smoother.record before its first sample)")
    nav.recorder = None
    rec.finish()
    m, cfg = nav.model, nav.config
    lag = rec.lag_estimate(*known_latency(nav), use=cfg.gps.refit_latency)
    return smooth_run(rec.store, rec.epochs, m.to_full, m.sa_idx, m.sg_idx, fix_time_sigma(nav), lag,
                      int(round(cfg.imu.delay_s * 1e6)), rec.world)


def known_latency(nav) -> tuple[float | None, float]:
    """What ``nav`` knew of its fixes' latency at the end of its run, and how well (s): the one
    told, to ``gps.time_sigma_s``; else its online estimate (:mod:`navsvc.latency`), else none;
    each against the INS, as the fit is (the one told less the IMU's delay, ``imu.delay_s``)."""
    gps = nav.config.gps
    if gps.latency_s > 0.0 or not gps.estimate_latency:
        return max(gps.latency_s - nav.config.imu.delay_s, 0.0), gps.time_sigma_s
    return nav.inside().get("gps_latency_estimate_s"), 0.0


def fix_time_sigma(nav) -> float:
    """The 1-sigma of ``nav``'s fix times at the end of the run: ``gps.time_sigma_s`` and the
    spread of the latency it learnt (none where the latency was told). The filter's R takes the
    latter only where ``gps.time_sigma_s`` says the times matter; the smoothed solution follows
    its fixes whatever R was, so a latency learnt to within its spread shifts it along the track
    by as much."""
    return math.hypot(nav.config.gps.time_sigma_s, nav.latency_sigma())
