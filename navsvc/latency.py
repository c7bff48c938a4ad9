"""The GPS latency, where the vehicle does not tell it: when the GPS velocity changes, against
when the INS's did.

The INS velocity changes the moment the IMU feels an acceleration; a receiver reports the same
change its latency later. For each fix taken while the vehicle's velocity is changing, the
squared difference between the GPS velocity and the INS velocity at ``t_fix - tau`` is added,
for every ``tau`` of a grid from 0 to ``max_s``, to a running mean; the latency is where that
mean is least (refined between grid points by a parabola). In steady motion every ``tau`` fits
alike, so only fixes with a velocity change over the grid's span count. Unlike the position
innovation's projection on the velocity (tried: it drifted 20-45 ms above the known lag of the
ArduPilot logs, other errors along the track leaking into it), the velocity differences hold no
position error; an INS velocity pulled towards late fixes by the filter lags a little itself,
which biases the estimate low, never past the true lag.
"""

from __future__ import annotations

import numpy as np


class LatencyEstimator:
    __slots__ = ("grid", "cost", "count", "alpha", "min_change", "_hist")

    def __init__(self, max_s: float = 0.5, step_s: float = 0.01, window: float = 200.0, min_change: float = 0.1):
        self.grid = np.arange(0.0, max_s + step_s / 2, step_s)
        self.cost = np.zeros(len(self.grid))
        self.count = 0
        self.alpha = 1.0 / window
        self.min_change = min_change

    def add(self, v_gps, v_ins: np.ndarray) -> bool:
        """One fix's velocity (3) against the INS's at the grid's lags (n x 3, as ``grid``); True
        if it counted (the INS velocity changed by ``min_change`` or more over the grid)."""
        if np.abs(v_ins - v_ins[0]).sum(axis=1).max() < self.min_change:
            return False
        e = np.sum((v_ins - np.asarray(v_gps, dtype=float)) ** 2, axis=1)
        self.count += 1
        a = max(self.alpha, 1.0 / self.count)
        self.cost += a * (e - self.cost)
        return True

    def gain(self, tau: float) -> float:
        """How much worse ``tau`` fits than the best: the mean cost there over the least (1: as well)."""
        least = float(self.cost.min())
        return float(np.interp(tau, self.grid, self.cost)) / least if least > 0 else float("inf")

    def estimate(self) -> float | None:
        """The latency (s), or None before any fix counted or where the least cost is at an end
        of the grid (no minimum inside: a latency beyond it, or none to tell)."""
        if not self.count:
            return None
        k = int(np.argmin(self.cost))
        if k == 0 or k == len(self.grid) - 1:
            return float(self.grid[k]) if k == 0 else None
        c0, c1, c2 = self.cost[k - 1:k + 2]
        den = c0 - 2.0 * c1 + c2
        step = self.grid[1] - self.grid[0]
        return float(self.grid[k] + (0.5 * (c0 - c2) / den * step if den > 0 else 0.0))
