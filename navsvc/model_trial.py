"""Which GNSS error model the fixes support: two navigators on the same data, scored by how
likely each found the fixes.

A receiver's error may be slow (a stand-alone fix wandering by metres over a minute, carried by
the filter's receiver-error states, ``gps.pos_gm_*``) or white at what its fixes scatter by (a
noise-free simulator, which states 0.3 m and steps with the INS to millimetres; an RTK fix).
The fixes' own steps cannot tell the two apart where a receiver smooths its solution: a
smoothed u-blox steps as cleanly as a simulator, yet wanders by decimetres. The INS can: each
navigator predicts every fix with its own innovation variance, and the one whose predictions
the fixes keep falling inside is the one whose model they support. The score is the sum of the
Gaussian log-likelihoods of the innovations (per row: ``-(nu^2 / S + ln S) / 2``, the square
capped so that one glitch cannot decide), and the test a sequential probability ratio test: the
difference of the sums past ``threshold`` (natural log), after ``min_fixes`` scored fixes on
both over ``min_s`` seconds, decides. The slow model leads first and is always navigated; the white one beside it
until the ratio refutes it for good (a receiver whose errors are slow does not become a
simulator), which leaves one navigator's cost.
"""

from __future__ import annotations

import math

from .types import FixOutcome, FixReport

_SCORED = (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED, FixOutcome.REJECTED)
ROWS = 5  # position N, E, D and velocity N, E: what every fix with a velocity gives
NU2_CAP = 25.0  # a row's squared innovation over its variance counts at most this (5 sigma)


def log_likelihood(rep: FixReport) -> float | None:
    """The fix's innovation log-likelihood over its first ``ROWS`` rows (without the constant),
    or None where it was not innovated (skipped, a reset) or gave fewer rows."""
    if rep.outcome not in _SCORED or len(rep.innovation) < ROWS or len(rep.innovation_var) < ROWS:
        return None
    total = 0.0
    for nu, s in zip(rep.innovation[:ROWS], rep.innovation_var[:ROWS]):
        if not s > 0.0:
            return None
        total -= 0.5 * (min(nu * nu / s, NU2_CAP) + math.log(s))
    return total


class ModelTrial:
    """The log-likelihood ratio of the white model against the slow one, held within
    ``[-cap, cap]``, and what it says of the one leading.

    The ratio is held within its bounds so that the evidence of the last stretch of fixes
    decides, not a lead built while the slow model was still settling: a smoothed receiver's
    fixes look white for tens of seconds, then wander.

    Parameters
    ----------
    threshold : float
        The natural-log ratio either way that moves the lead (hysteresis: from +threshold to
        white, back to slow at -threshold).
    cap : float
        The bound; at -cap the white model is refuted and no longer navigated.
    min_fixes : int
        Fixes scored on both before any decision.
    min_s : float
        Seconds of them: a slow error shows over its own correlation time, not over a number of
        fixes. A white lead the fixes then refute goes back to the slow model at -threshold
        (on the car's smoothed receiver the ratio sat at +cap for 10 s and fell to -cap in the
        next 10; on the walk it crossed zero three times in 35 s), so the wait only has to keep
        a first lead from being taken on luck; every second of it, a simulator's noise-free
        fixes are navigated as a stand-alone receiver's (0.25 m where the white model keeps
        0.01 m, on ArduPilot SITL 00000004).
    """

    __slots__ = ("threshold", "cap", "min_fixes", "min_us", "llr", "fixes", "first_us", "last_us")

    def __init__(self, threshold: float = math.log(1e4), cap: float = 4 * math.log(1e4), min_fixes: int = 25,
                 min_s: float = 10.0):
        self.threshold, self.cap, self.min_fixes = threshold, cap, min_fixes
        self.min_us = int(min_s * 1e6)
        self.llr = 0.0  # white minus slow
        self.fixes = 0
        self.first_us: int | None = None
        self.last_us = 0

    def fix(self, slow: FixReport, white: FixReport) -> None:
        """One fix as each model's navigator reported it (both must have innovated it to count)."""
        a, b = log_likelihood(slow), log_likelihood(white)
        if a is None or b is None:
            return
        self.llr = min(max(self.llr + b - a, -self.cap), self.cap)
        self.fixes += 1
        if self.first_us is None:
            self.first_us = slow.time_us
        self.last_us = slow.time_us

    def decide(self, leading: str) -> str | None:
        """With ``leading`` ("slow" or "white") in the lead: "white" or "slow" (that one takes
        the lead), "drop" (the white model is refuted: stop navigating it), or None."""
        if self.fixes < self.min_fixes or self.first_us is None or self.last_us - self.first_us < self.min_us:
            return None
        if self.llr <= -self.cap:
            return "drop" if leading == "slow" else "slow"
        if leading == "slow" and self.llr >= self.threshold:
            return "white"
        if leading == "white" and self.llr <= -self.threshold:
            return "slow"
        return None
