"""The fix clock: when GNSS fixes came, when one was last fused, and the outages between.

No fix fused for ``gps.timeout_s`` ends aiding (the GPS timeout: prediction mode). No fix heard
for as long is an outage; the first fix after one is the time the fixes came back, from which a
fix that fails its gate may be tried against P widened for the outage, and after which the
latency is learnt again only once the INS has settled (:data:`LATENCY_QUIET_US`). A time jump or
a new IMU timeline puts the clock on the new time: prediction until the next fix.

Times are the fixes' (integer microseconds, the service clock).
"""

from __future__ import annotations

# fixes learn the latency only this long after GPS came back from an outage: while the INS
# converges its velocity moves with the corrections, not the vehicle (ArduPilot 00000004 after a
# 20 s outage: 220 -> 100 ms, lag 203)
LATENCY_QUIET_US = 10_000_000


class FixClock:
    """The GPS timeout (``timeout_s``) and the times it is counted from."""

    __slots__ = ("timeout_us", "heard_us", "fused_us", "back_us", "outage_end_us")

    def __init__(self, timeout_s: float):
        self.timeout_us = int(round(timeout_s * 1e6))
        self.heard_us: int | None = None  # the last fix that passed its checks
        self.fused_us: int | None = None  # the last fix fused, reset to or aligned at
        self.back_us = 0  # the first fix after the last outage
        self.outage_end_us = -LATENCY_QUIET_US  # the same, not counting the first of all

    def heard(self, t: int) -> None:
        """A fix at ``t`` passed its checks: the end of an outage if none came for the timeout."""
        if self.heard_us is None or t - self.heard_us > self.timeout_us:
            self.back_us = t  # fixes come again after an outage (or the first of all)
            if self.heard_us is not None:
                self.outage_end_us = t
        self.heard_us = t

    def fused(self, t: int) -> None:
        """The fix at ``t`` was fused (or the INS reset or aligned to it)."""
        self.fused_us = t

    def lost(self, t: int) -> bool:
        """Whether the GPS timeout has passed at ``t`` (a fix was fused before)."""
        return t - self.fused_us > self.timeout_us

    def lost_at_us(self) -> int:
        """The first time at which :meth:`lost` holds (a fix was fused before)."""
        return self.fused_us + self.timeout_us + 1

    def since_fused(self, t: int) -> int | None:
        """Microseconds from the last fix fused to ``t``; None before any."""
        return None if self.fused_us is None else t - self.fused_us

    def back_after_outage(self, t: int, since: int) -> bool:
        """Whether the fix at ``t``, ``since`` after the last fused, comes within the timeout of
        the end of an outage longer than the timeout (fixes that did not come: a run of fixes
        that came and were rejected is no outage)."""
        return since > self.timeout_us and t - self.back_us <= self.timeout_us

    def settled(self, t: int) -> bool:
        """Whether the fix at ``t`` comes :data:`LATENCY_QUIET_US` after the last outage ended."""
        return t - self.outage_end_us >= LATENCY_QUIET_US

    def restart(self, t: int) -> None:
        """The IMU is on a new timeline from ``t`` (a time jump, a clock restarted): the fixes'
        times are of the old one, so no fix was heard, and the GPS timeout has passed."""
        if self.fused_us is not None:
            self.fused_us = t - self.timeout_us - 1
        self.heard_us = None
