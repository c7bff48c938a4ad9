"""A source's own rate: due at most once every period (its errors are not white: fused
faster, it would be believed too much)."""

from __future__ import annotations


class Every:
    """Due at the first time at or after the last due time plus ``period_us``."""

    __slots__ = ("period_us", "next_us")

    def __init__(self, rate_hz: float):
        self.period_us = int(round(1e6 / rate_hz))
        self.next_us = 0

    def due(self, t: int) -> bool:
        if t < self.next_us:
            return False
        self.next_us = t + self.period_us
        return True
