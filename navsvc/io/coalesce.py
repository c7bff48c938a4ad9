"""When a live loop may sleep with frames left waiting in the link.

Every datagram woke the loop on its own: at 400 Hz that was 400 wake-ups a second, each
costing about three times the frame's own work (cold caches, the select and the syscalls).
Between two outputs nothing leaves the service, so the frames that come then can wait in the
socket's buffer and be read together. The loop sleeps until just before the next output is due
and is then woken by each frame again, so the frame that makes an output is read as it comes.

When the next output's frame arrives follows from when the frames arrive: the wall time less
the sample time, at its least over the last two seconds (the frames read with the least delay
after they came; a loaded machine reads some late, and a nap timed from those would overshoot).
Naps are taken only while the source runs at real time (its samples' pace against the wall
clock over the last second within 10 %): a source played faster, or one that paused, leaves
the loop woken by every frame.

A loaded machine wakes a sleeper late, and an output whose frame came during that lateness
goes out late (p99 1.8-2.0 -> 3.7-5.2 ms with two busy processes on the 2 cores, 2026-12-17).
So the loop says how late each nap ended (:meth:`Coalescer.woke`), and the margin grows by the
recent worst of it (a peak that decays by half in 100 naps): where wake-ups are late the naps
end that much earlier, and the output's frame wakes the loop itself again.
"""

from __future__ import annotations

PACE_WINDOW_S = 1.0  # the pace and the least offset are measured over windows of this wall time
PACE_TOLERANCE = 0.1  # naps only at real time, within this
MIN_NAP_S = 0.002  # shorter naps are not worth their syscall
LATE_DECAY = 0.5 ** (1.0 / 100)  # per nap: the worst recent lateness halves in 100 naps


class Coalescer:
    """Naps between outputs (module docstring).

    Parameters
    ----------
    margin_s : float
        Wake this long before the next output's frame is due to arrive (0: never nap), plus
        the recent worst lateness of a wake-up.
    max_s : float
        Never nap longer: requests on the links are answered within this.
    """

    def __init__(self, margin_s: float, max_s: float = 0.05):
        self.margin_s = margin_s
        self.max_s = max_s
        self._anchor: tuple[float, int] | None = None  # (wall s, sample us) at the window's start
        self._real_time = False  # the last window's pace was real time
        self._least = (float("inf"), float("inf"))  # least wall - sample (s): this window, the last
        self.late_s = 0.0  # the recent worst lateness of a nap's end (decaying peak)
        self.naps = 0
        self.napped_s = 0.0

    def woke(self, late_s: float) -> None:
        """A nap ended ``late_s`` after it should have (the loop's own measure)."""
        self.late_s = max(late_s, self.late_s * LATE_DECAY)

    def nap_s(self, wall_s: float, sample_us: int, due_us: int) -> float:
        """How long to sleep now, at ``wall_s`` with the samples read up to ``sample_us``, the
        next output due at sample time ``due_us`` (negative: due at once)."""
        if self.margin_s <= 0.0:
            return 0.0
        offset = wall_s - sample_us * 1e-6
        if self._anchor is None:
            self._anchor = (wall_s, sample_us)
        w0, s0 = self._anchor
        if wall_s - w0 >= PACE_WINDOW_S:
            pace = (sample_us - s0) * 1e-6 / (wall_s - w0)
            self._real_time = abs(pace - 1.0) <= PACE_TOLERANCE
            self._anchor = (wall_s, sample_us)
            self._least = (offset, self._least[0])
        else:
            self._least = (min(offset, self._least[0]), self._least[1])
        if not self._real_time or due_us < 0:
            return 0.0
        arrives = due_us * 1e-6 + min(self._least)
        nap = min(arrives - self.margin_s - self.late_s - wall_s, self.max_s)
        if nap < MIN_NAP_S:
            return 0.0
        self.naps += 1
        self.napped_s += nap
        return nap
