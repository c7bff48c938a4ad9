"""The scale of an odometer's (wheels') speed, learnt from the GNSS ground speed.

A wheel speed is the wheel's turn rate times a radius the vehicle assumes: tyre wear and
pressure put it off by a per cent or two (the comma2k19 car's CAN speed reads 1 % below its
u-blox and its reference pose at 15 m/s). Fused as it is, that pulls the INS's speed low
between fixes, and in an outage it is 1 % of the distance run. The scale is fitted to the
fixes: the least squares of each fused fix's ground speed on the wheel speed at the fix's own
time, with older pairs forgotten over ``FORGET_S`` (a tyre warms, wears). Until it has been
fitted, a wheel speed is believed only to its prior scale uncertainty.
"""

from __future__ import annotations

import math
from collections import deque

from .types import SpeedSample

MIN_SPEED_M_S = 3.0  # pairs slower than this say little about a scale and much about timing
MIN_PAIRS = 20  # before this many pairs, the prior holds
FORGET_S = 600.0
SCALE_BOUNDS = (0.8, 1.25)  # a fit outside is a wrong pairing (or wrong units), not a tyre
SCALE_SIGMA_FLOOR = 0.002  # what a fit may claim at best: slip and load change it by that much
HISTORY_US = 2_000_000  # wheel speeds kept to be paired with a fix's (earlier) measurement time


class OdometerScale:
    """Ground speed = ``scale`` x wheel speed, with its 1-sigma ``sigma``."""

    def __init__(self, prior_sigma: float):
        self.prior_sigma = prior_sigma
        self._wheel: deque[SpeedSample] = deque()
        self._sww = self._swg = self._sgg = 0.0  # forgotten sums of w^2, w g, g^2
        self._n = 0.0  # and of the pairs
        self._last_us: int | None = None
        self.scale = 1.0
        self.sigma = prior_sigma
        self.refused = 0  # fits outside SCALE_BOUNDS, not taken

    def add_wheel(self, s: SpeedSample) -> None:
        self._wheel.append(s)
        while self._wheel and s.time_us - self._wheel[0].time_us > HISTORY_US:
            self._wheel.popleft()

    def wheel_at(self, time_us: int) -> float | None:
        """The wheel speed at ``time_us``, interpolated between the samples about it; None
        outside what is kept."""
        w = self._wheel
        if not w or time_us < w[0].time_us or time_us > w[-1].time_us:
            return None
        for a, b in zip(reversed(w), list(reversed(w))[1:]):  # newest pairs first: fixes are recent
            if b.time_us <= time_us <= a.time_us:
                if a.time_us == b.time_us:
                    return a.speed_m_s
                k = (time_us - b.time_us) / (a.time_us - b.time_us)
                return b.speed_m_s + k * (a.speed_m_s - b.speed_m_s)
        return w[-1].speed_m_s  # one sample, at time_us

    def learn(self, time_us: int, ground_speed: float) -> bool:
        """Pair a fused fix's ground speed (at its measurement time) with the wheels'; True if
        the scale was refitted."""
        wheel = self.wheel_at(time_us)
        if wheel is None or wheel < MIN_SPEED_M_S or ground_speed < MIN_SPEED_M_S:
            return False
        if self._last_us is not None and time_us > self._last_us:
            keep = math.exp(-(time_us - self._last_us) * 1e-6 / FORGET_S)
            self._sww, self._swg, self._sgg, self._n = (keep * self._sww, keep * self._swg, keep * self._sgg,
                                                        keep * self._n)
        self._last_us = time_us
        self._sww += wheel * wheel
        self._swg += wheel * ground_speed
        self._sgg += ground_speed * ground_speed
        self._n += 1
        if self._n < MIN_PAIRS:
            return False
        k = self._swg / self._sww
        if not SCALE_BOUNDS[0] <= k <= SCALE_BOUNDS[1]:
            self.refused += 1
            return False
        # the fit's own spread: the residual's mean square over the sum of the wheel's squares
        resid = max(self._sgg - k * self._swg, 0.0)
        self.scale = k
        self.sigma = max(math.sqrt(resid / max(self._n - 1, 1) / self._sww), SCALE_SIGMA_FLOOR)
        return True
