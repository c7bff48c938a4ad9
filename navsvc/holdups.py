"""What held a live run's loop up: its garbage collections and its slowest turns.

A live run freezes what it built before its loop (``gc.freeze``: a full collection no longer
walks it), but its loop still makes objects, and each collection of them stops the loop for its
length; and a turn of the loop (the frames read at once fed, the outputs sent, the log's chunks
closed) that takes long delays every frame behind it. :class:`Holdups` times every collection
while it is installed (``gc.callbacks``) and keeps the slowest turns with the CPU this thread
spent in them: a turn whose CPU is a fraction of its wall time was held up by the machine
(another process on the core, a write the kernel made wait), not by navsvc's work. The run's
summary gives both, and ``navsvc bench live`` sets them beside a repeat's worst latencies.
"""

from __future__ import annotations

import gc
import heapq
import time

WORST_TURNS = 5


class Holdups:
    """From construction to :meth:`close`: collections (``count``, ``total_s``, the longest
    ``max_s`` with its generation) and the :data:`WORST_TURNS` slowest turns marked by
    :meth:`turn_start` / :meth:`turn_end` (wall and thread CPU seconds, and the data time)."""

    def __init__(self, clock=time.perf_counter, cpu_clock=time.thread_time):
        self.count = 0
        self.total_s = 0.0
        self.max_s = 0.0
        self.max_generation: int | None = None
        self._clock, self._cpu = clock, cpu_clock
        self._started: float | None = None
        self._turns: list[tuple[float, float, int]] = []  # a min-heap of (wall, cpu, data time us)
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

    def turn_start(self) -> tuple[float, float]:
        return self._clock(), self._cpu()

    def turn_end(self, started: tuple[float, float], data_us: int | None) -> None:
        wall, cpu = self._clock() - started[0], self._cpu() - started[1]
        item = (wall, cpu, data_us if data_us is not None else -1)
        if len(self._turns) < WORST_TURNS:
            heapq.heappush(self._turns, item)
        elif wall > self._turns[0][0]:
            heapq.heapreplace(self._turns, item)

    def summary(self) -> dict:
        """The run summary's ``gc`` (collections, their total and the longest, ms, with its
        generation) and ``worst_turns`` (slowest first: wall and CPU ms, data time us)."""
        return {"gc": {"collections": self.count, "total_ms": round(self.total_s * 1e3, 3),
                       "max_ms": round(self.max_s * 1e3, 3), "max_generation": self.max_generation},
                "worst_turns": [{"wall_ms": round(w * 1e3, 3), "cpu_ms": round(c * 1e3, 3), "t_us": t}
                                for w, c, t in sorted(self._turns, reverse=True)]}

    def close(self) -> None:
        if self._on_phase in gc.callbacks:
            gc.callbacks.remove(self._on_phase)
