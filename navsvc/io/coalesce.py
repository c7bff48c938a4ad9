"""When a live loop may sleep with frames left waiting in the link.

Every datagram woke the loop on its own: at 400 Hz that was 400 wake-ups a second, each
costing about three times the frame's own work (cold caches, the select and the syscalls).
Between two outputs nothing leaves the service, so the frames that come then can wait in the
socket's buffer and be read together. The loop sleeps until just before the next output is due
and is then woken by each frame again, so the frame that makes an output is read as it comes.

The next output's time is in sample time; the wall time it falls at follows from the pace of
the samples against the wall clock over the last second. A source slower than real time is
taken as real time (a gap in the samples makes the pace look slow, and a nap too long would
make an output late), and no nap is taken before the pace is known.
"""

from __future__ import annotations

PACE_WINDOW_S = 1.0  # the pace is measured over about this much wall time
MIN_NAP_S = 0.002  # shorter naps are not worth their syscall


class Coalescer:
    """Naps between outputs (module docstring).

    Parameters
    ----------
    margin_s : float
        Wake this long before the next output is due (0: never nap).
    max_s : float
        Never nap longer: requests on the links are answered within this.
    """

    def __init__(self, margin_s: float, max_s: float = 0.05):
        self.margin_s = margin_s
        self.max_s = max_s
        self._anchor: tuple[float, int] | None = None  # (wall s, sample us) a window ago
        self._pace: float | None = None  # sample seconds per wall second
        self.naps = 0
        self.napped_s = 0.0

    def nap_s(self, wall_s: float, sample_us: int, due_us: int) -> float:
        """How long to sleep now, at ``wall_s`` with the samples at ``sample_us``, the next
        output due at sample time ``due_us`` (negative: due at once)."""
        if self.margin_s <= 0.0:
            return 0.0
        if self._anchor is None:
            self._anchor = (wall_s, sample_us)
            return 0.0
        w0, s0 = self._anchor
        if wall_s - w0 >= PACE_WINDOW_S:
            self._pace = max(1.0, (sample_us - s0) * 1e-6 / (wall_s - w0))
            self._anchor = (wall_s, sample_us)
        if self._pace is None or due_us < 0:
            return 0.0
        nap = min((due_us - sample_us) * 1e-6 / self._pace - self.margin_s, self.max_s)
        if nap < MIN_NAP_S:
            return 0.0
        self.naps += 1
        self.napped_s += nap
        return nap
