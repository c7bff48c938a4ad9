"""How long the garbage collector held a live run up.

A live run freezes what it built before its loop (``gc.freeze``: a full collection no longer
walks it), but its loop still makes objects, and each collection of them stops the loop for
its length. :class:`GcPauses` times every collection while it is installed (``gc.callbacks``):
the run's summary gives their count and the longest, so that ``navsvc bench live`` can set a
repeat's worst latencies beside them and tell a collection's stall from another cause's
(the log, the machine).
"""

from __future__ import annotations

import gc
import time


class GcPauses:
    """Collections while installed (from construction to :meth:`close`): ``count``, ``total_s``
    and the longest, ``max_s`` (wall time), with its generation ``max_generation``."""

    def __init__(self, clock=time.perf_counter):
        self.count = 0
        self.total_s = 0.0
        self.max_s = 0.0
        self.max_generation: int | None = None
        self._clock = clock
        self._started: float | None = None
        gc.callbacks.append(self._on_phase)

    def _on_phase(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._started = self._clock()
            return
        if self._started is None:  # installed during a collection: its end only
            return
        took = self._clock() - self._started
        self._started = None
        self.count += 1
        self.total_s += took
        if took > self.max_s:
            self.max_s, self.max_generation = took, info.get("generation")

    def summary(self) -> dict:
        """The run summary's ``gc``: collections, their total and the longest (ms, and its generation)."""
        return {"collections": self.count, "total_ms": round(self.total_s * 1e3, 3),
                "max_ms": round(self.max_s * 1e3, 3), "max_generation": self.max_generation}

    def close(self) -> None:
        if self._on_phase in gc.callbacks:
            gc.callbacks.remove(self._on_phase)
