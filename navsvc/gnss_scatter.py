"""What a receiver's fixes really scatter by, learnt from the fixes against the INS.

A receiver states an accuracy (or none), and a configuration guesses how much of its error is
slow (``gps.pos_gm_*``). Neither says how much the fixes move from one epoch to the next, which
is what the INS can check: between two fixes a fraction of a second apart the INS's own
position step is good to millimetres, so the GPS step minus the INS step (both at the fixes'
measurement times) is the receiver's error moving over that interval:

    d = (p_gps(t1) - p_gps(t0)) - (p_ins(t1) - p_ins(t0)),
    var(d) = 2 sigma_white^2 + (the slow error's growth over t1 - t0) + (the INS step's error).

Its per-axis variance ``s^2`` bounds the white sigma from above by ``s / sqrt(2)``. A
noise-free simulator's fixes step with the INS to 5-10 mm where they state 0.3 m; a real RTK
fix to 2-3 cm; a stand-alone receiver by decimetres. The bound is the median over the last
``window`` steps: a glitch or a jump moves it little, and neither is white. It says nothing of
an error that moves slowly (a smoothed receiver's steps are as clean as a simulator's): whether
the fixes have one is :mod:`navsvc.model_trial`'s question. None is given before ``settled``
steps.
"""

from __future__ import annotations

import collections
import math
from typing import NamedTuple

import numpy as np

# median of a chi-square with 2 and 1 degrees of freedom: median(x^2 + y^2) = 1.386 s^2 and
# median(z^2) = 0.455 s^2 for x, y, z ~ N(0, s^2)
_MEDIAN_CHI2_2 = 2.0 * math.log(2.0)
_MEDIAN_CHI2_1 = 0.4549364


class Scatter(NamedTuple):
    """What the fixes were seen to scatter by: the white 1-sigmas (m, at least the floor asked
    for), and their ratios to the accuracies the fixes state (None: too few stated one)."""

    sigma_h: float
    sigma_v: float
    scale_h: float | None
    scale_v: float | None


class FixScatter:
    """The last ``window`` fix-to-fix steps of the GPS against the INS, and the bounds they give.

    Parameters
    ----------
    window : int
        Steps the medians are taken over.
    settled : int
        Steps before any bound is given.
    max_dt_s : float
        Longer intervals between fixes are not steps (an outage, a dropped fix).
    """

    __slots__ = ("settled", "max_dt_us", "_h", "_v", "_stated_h", "_stated_v")

    def __init__(self, window: int = 100, settled: int = 30, max_dt_s: float = 0.5):
        self.settled = settled
        self.max_dt_us = int(max_dt_s * 1e6)
        self._h: collections.deque = collections.deque(maxlen=window)  # d_n^2 + d_e^2
        self._v: collections.deque = collections.deque(maxlen=window)  # d_d^2
        self._stated_h: collections.deque = collections.deque(maxlen=window)  # the fixes' own accuracies
        self._stated_v: collections.deque = collections.deque(maxlen=window)

    def add(self, dt_us: int, step_gps_ned, step_ins_ned, stated: tuple[float | None, float | None] = (None, None)
            ) -> bool:
        """One step between consecutive fixes ``dt_us`` apart (NED metres, GPS and INS), with
        the accuracies the later fix states (horizontal, vertical; None: none stated); False
        where it does not count (the interval is not a step)."""
        if not 0 < dt_us <= self.max_dt_us:
            return False
        d = np.asarray(step_gps_ned, dtype=float) - np.asarray(step_ins_ned, dtype=float)
        if not np.all(np.isfinite(d)):
            return False
        self._h.append(float(d[0] * d[0] + d[1] * d[1]))
        self._v.append(float(d[2] * d[2]))
        for q, acc in zip((self._stated_h, self._stated_v), stated):
            if acc is not None and acc > 0.0:
                q.append(acc)
        return True

    @property
    def count(self) -> int:
        return len(self._h)

    def step_var(self) -> tuple[float, float] | None:
        """(horizontal per axis, vertical) variance of a step, m^2; None until settled."""
        if len(self._h) < self.settled:
            return None
        return float(np.median(self._h)) / _MEDIAN_CHI2_2, float(np.median(self._v)) / _MEDIAN_CHI2_1

    def white_sigma(self) -> tuple[float, float] | None:
        """Upper bounds of the white 1-sigma (horizontal per axis, vertical), m."""
        s = self.step_var()
        return None if s is None else (math.sqrt(s[0] / 2.0), math.sqrt(s[1] / 2.0))

    def stated_scale(self) -> tuple[float | None, float | None]:
        """What the fixes scatter by over what they state (horizontal, vertical; None where too
        few stated an accuracy): a receiver's accuracy changes with its solution (an RTK fix,
        a float one), and what it states of one fix against another still holds where its
        level does not."""
        white = self.white_sigma()
        out = []
        for k, q in enumerate((self._stated_h, self._stated_v)):
            out.append(white[k] / float(np.median(q)) if white is not None and len(q) >= self.settled else None)
        return out[0], out[1]

    def learnt(self, least: float) -> Scatter | None:
        """The white sigmas, at least ``least``, with their ratios to the stated accuracies;
        None until settled."""
        white = self.white_sigma()
        if white is None:
            return None
        return Scatter(max(white[0], least), max(white[1], least), *self.stated_scale())
