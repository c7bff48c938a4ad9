"""Wall-clock pacing: when to let a recorded or simulated frame go.

:class:`Pacer` is the one place a stream is held back to wall-clock speed. When an output is
due is decided on sample time alone, in :mod:`navsvc.schedule`.
"""

from __future__ import annotations

import time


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
