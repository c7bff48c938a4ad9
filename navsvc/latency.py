"""The GPS latency, where the vehicle does not tell it: when the GPS velocity changes, against
when the INS's did.

The INS velocity changes the moment the IMU feels an acceleration; a receiver reports the same
change its latency later. Each fix gives its mean velocity since the last fix (its position
step over the time), and the INS gives its own over the same span taken ``tau`` earlier, for
every ``tau`` of a grid from 0 to ``max_s``. The INS's is the free INS's: its mechanisation
alone, never pulled by a fix's correction, for an INS corrected towards fixes taken as of a
wrong time lags with them, and fits a lag between its own and the true one. The free INS's
velocity is off by what its mechanisation drifted by, nearly the same over a few seconds: over
the last ``block`` fixes, the difference between the two, less its mean over them, is squared
and added to a running mean for every ``tau``. The latency is where that mean is least (refined
between grid points by a parabola). In steady motion every ``tau`` fits alike, so only blocks
over which the velocity changed count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


_STALE = object()
MAX_S = 0.5  # the grid ends here: a latency not yet learnt is taken to be anywhere below


def untold_latency_sigma(u: float) -> float:
    """The RMS of ``tau - u`` for a latency ``tau`` anywhere in 0 - :data:`MAX_S` (uniform): how
    far off a latency ``u`` taken for one not told may be."""
    return math.sqrt(((MAX_S - u) ** 3 + u ** 3) / (3.0 * MAX_S))


@njit(cache=True)
def block_cost(v, g):
    """The block's cost at each lag: with ``d = v - g[:, None, :]`` (v: fixes x lags x 3, the
    free INS's; g: fixes x 3, the GPS's), the mean over the fixes of ``|d - mean(d)|^2``,
    summed in numpy's order (``np.sum((d - d.mean(axis=0)) ** 2, axis=(0, 2)) / n``: fix after
    fix, each fix's three axes first), so bit for bit its result, at a tenth of its time."""
    n, m, _ = v.shape
    d = np.empty((n, m, 3))
    mean = np.zeros((m, 3))
    for i in range(n):
        for j in range(m):
            for k in range(3):
                d[i, j, k] = v[i, j, k] - g[i, k]
                mean[j, k] += d[i, j, k]
    mean /= n
    e = np.zeros(m)
    for i in range(n):
        for j in range(m):
            r = 0.0
            for k in range(3):
                q = d[i, j, k] - mean[j, k]
                r += q * q
            e[j] += r
    return e / n


class LatencyEstimator:
    __slots__ = ("grid", "cost", "count", "alpha", "min_change", "block", "_v", "_g", "_ext", "_lo", "_hi", "_tau")

    def __init__(self, max_s: float = MAX_S, step_s: float = 0.01, window: float = 200.0, min_change: float = 0.1,
                 block: int = 20):
        self.grid = np.arange(0.0, max_s + step_s / 2, step_s)
        self.cost = np.zeros(len(self.grid))
        self.count = 0
        self.alpha = 1.0 / window
        self.min_change = min_change
        self.block = block
        # the last ``block`` fixes, oldest first, at rows _lo.._hi - 1 of buffers twice as long
        # (moved to the front when full): the block is a C-contiguous view, as numpy's array of
        # them would be, so its sums run in the same order
        self._v = np.empty((2 * block, len(self.grid), 3))  # the INS's velocities over the lags
        self._g = np.empty((2 * block, 3))  # the fix's
        self._ext = np.empty((2 * block, 6))  # each fix's maxima then minima over the lags
        self._lo = self._hi = 0
        self._tau = _STALE  # estimate()'s, until the cost changes (the log asks it at 10 Hz)

    def restart(self) -> None:
        """The next fix starts a new block: the last was not its neighbour (an outage between),
        or the INS history no longer reaches it (the INS restarted)."""
        self._lo = self._hi = 0

    def add(self, v_gps, v_ins: np.ndarray) -> bool:
        """One fix's mean velocity (3) against the free INS's at the grid's lags (n x 3, as
        ``grid``) over the same span. True if it counted: the block is full and the INS velocity
        changed by ``min_change`` or more over it."""
        n, lo, hi = self.block, self._lo, self._hi
        if hi == 2 * n:
            keep = hi - lo
            for b in (self._v, self._g, self._ext):
                b[:keep] = b[lo:hi]
            lo, hi = 0, keep
        v = self._v[hi]
        v[...] = v_ins
        self._g[hi] = v_gps
        # each fix's extremes over the lags, kept beside it: the block's change is the spread of
        # those (max and min are exact in any order), not a pass over the whole block
        e = self._ext[hi]
        v.max(axis=0, out=e[:3])
        v.min(axis=0, out=e[3:])
        hi += 1
        lo = max(lo, hi - n)
        self._lo, self._hi = lo, hi
        if hi - lo < n:
            return False
        ext = self._ext[lo:hi]
        if (ext[:, :3].max(axis=0) - ext[:, 3:].min(axis=0)).max() < self.min_change:
            return False
        e = block_cost(self._v[lo:hi], self._g[lo:hi])
        self.count += 1
        a = max(self.alpha, 1.0 / self.count)
        self.cost += a * (e - self.cost)
        self._tau = _STALE
        return True

    def gain(self, tau: float) -> float:
        """How much worse ``tau`` fits than the best: the mean cost there over the least (1: as well)."""
        least = float(self.cost.min())
        return float(np.interp(tau, self.grid, self.cost)) / least if least > 0 else float("inf")

    def estimate(self) -> float | None:
        """The latency (s), or None before any fix counted or where the least cost is at an end
        of the grid (no minimum inside: a latency beyond it, or none to tell)."""
        if self._tau is _STALE:
            self._tau = self._estimate()
        return self._tau

    def _estimate(self) -> float | None:
        if not self.count:
            return None
        k = int(np.argmin(self.cost))
        if k == 0 or k == len(self.grid) - 1:
            return float(self.grid[k]) if k == 0 else None
        c0, c1, c2 = self.cost[k - 1:k + 2]
        den = c0 - 2.0 * c1 + c2
        step = self.grid[1] - self.grid[0]
        return float(self.grid[k] + (0.5 * (c0 - c2) / den * step if den > 0 else 0.0))
