"""Sample-time rates and wall-clock pacing: when to send or log, and when to let a frame go.

:class:`Every` decides on sample time alone (so a replay decides the same);
:class:`Pacer` is the one place a recorded or simulated stream is held back to
wall-clock speed.
"""

from __future__ import annotations

import time


class Every:
    """True once per period of sample time; 0 Hz: always.

    The due epochs stay on a fixed grid (multiples of the period), so a
    replay of a log cut at any point picks the same epochs as the run.
    """

    __slots__ = ("period_us", "next_us")

    def __init__(self, hz: float):
        self.period_us = int(round(1e6 / hz)) if hz > 0 else 0
        self.next_us = -1  # the earliest time that is due (-1: any)

    def due(self, time_us: int) -> bool:
        if time_us < self.next_us:
            return False
        if self.period_us:
            self.next_us = (time_us // self.period_us + 1) * self.period_us
        return True


class Pacer:
    """Holds frames back until their sample time has passed on the wall clock."""

    def __init__(self, clock=time.monotonic, sleep=time.sleep):
        self._clock, self._sleep = clock, sleep
        self._t0_wall: float | None = None
        self._t0_us = 0

    def wait(self, time_us: int) -> None:
        now = self._clock()
        if self._t0_wall is None:
            self._t0_wall, self._t0_us = now, time_us
            return
        ahead = (time_us - self._t0_us) * 1e-6 - (now - self._t0_wall)
        if ahead > 0.001:  # sleeping for less costs more than it keeps
            self._sleep(ahead)
        elif ahead < -1.0:  # fell far behind (a stall, a paused process): re-anchor rather than burst
            self._t0_wall, self._t0_us = now, time_us
