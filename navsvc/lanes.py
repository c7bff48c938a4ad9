"""Which IMU leads, where a vehicle has several: one navigator per IMU instance (a lane, as
ArduPilot's EKF3 and PX4's multi-instance EKF2 run them), each fed the same GNSS.

A bad IMU (a gyro that drifts, one shaken by vibration, a frozen sensor) makes its lane's INS
disagree with the GNSS: its fixes' test ratios climb while a good IMU's stay low. A lane's
error score is the running mean of its fixes' larger test ratio (position, velocity). The lead
changes when its score says it fails (above ``switch_score``: fixes outside the gate) and an
aided lane's score is a fraction (``switch_ratio``) of it, and not more often than every
``dwell_s``. A GNSS fault moves every lane's score together and changes nothing. A lead whose
IMU falls silent hands over at once to an aided lane that is not. A lane may lead only once it
has a window of scored fixes and its IMU comes at least half as often as the lead's: a stray
stream of an odd sensor id, a few frames now and then, is a lane but never leads.
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import param
from .types import FixOutcome, FixReport

_JUDGED = (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED, FixOutcome.REJECTED, FixOutcome.RESET)
_INTERVAL_ALPHA = 0.05
_RATIO_CAP = 10.0  # one wild fix moves a score by at most this over the window


@dataclass(frozen=True, slots=True)
class LaneConfig:
    count: int = param(3, lo=1, hi=3, doc="IMU instances navigated, one lane each (the first heard, or the "
                                          "chosen one, leads); 1: that one only")
    score_window: float = param(10.0, unit="fixes", lo=1.0, hi=1000.0, doc="averaging window of a lane's score")
    switch_score: float = param(1.0, lo=0.01, hi=100.0,
                                doc="a lead whose score is above this fails: another lane may take over")
    switch_ratio: float = param(0.3, lo=0.01, hi=1.0,
                                doc="the lane taking over has at most this fraction of the lead's score")
    dwell_s: float = param(5.0, unit="s", lo=0.0, hi=3600.0, doc="least time between two changes of lead")
    silent_s: float = param(0.5, unit="s", lo=0.01, hi=60.0,
                            doc="a lead IMU silent this long hands over to one that is not")


class LaneChooser:
    """Scores the lanes and says when the lead changes (the pipeline owns the navigators)."""

    def __init__(self, cfg: LaneConfig):
        self.cfg = cfg
        self.scores: dict[int, float] = {}
        self._fixes: dict[int, int] = {}  # fixes scored, by lane
        self._interval: dict[int, float] = {}  # the IMU's mean sample interval (us), by lane
        self._last_imu: dict[int, int] = {}
        self._switched_us: int | None = None

    def imu(self, lane: int, time_us: int) -> None:
        self.imus(lane, (time_us,))

    def imus(self, lane: int, times) -> None:
        """A lane's IMU sample times, in order: its last, and the mean interval between them."""
        last, mean = self._last_imu.get(lane), self._interval.get(lane)
        for t in times:
            if last is not None and t > last:
                dt = float(t - last)
                mean = dt if mean is None else mean + (dt - mean) * _INTERVAL_ALPHA
            last = t
        if mean is not None:
            self._interval[lane] = mean
        if last is not None:
            self._last_imu[lane] = last

    def fix(self, lane: int, rep: FixReport) -> None:
        if rep.outcome not in _JUDGED:
            return
        r = min(max(rep.test_ratio_pos, rep.test_ratio_vel), _RATIO_CAP)
        s = self.scores.get(lane)
        self.scores[lane] = r if s is None else s + (r - s) / self.cfg.score_window
        self._fixes[lane] = self._fixes.get(lane, 0) + 1

    def choose(self, time_us: int, lead: int, aligned: set[int]) -> tuple[int, str] | None:
        """The lane to lead from now on, and why; None to keep ``lead``."""
        c, last = self.cfg, self._last_imu
        alive = {k for k in aligned if k != lead and time_us - last.get(k, -1 << 62) <= c.silent_s * 1e6
                 and self._fixes.get(k, 0) >= c.score_window and self._steady(k, lead)}
        if not alive:
            return None
        best = min(alive, key=lambda k: self.scores.get(k, _RATIO_CAP))
        if time_us - last.get(lead, -1 << 62) > c.silent_s * 1e6:
            return self._switch(time_us, best, f"IMU {lead} silent")
        if self._switched_us is not None and time_us - self._switched_us < c.dwell_s * 1e6:
            return None
        mine, theirs = self.scores.get(lead), self.scores.get(best)
        if mine is None or theirs is None or mine <= c.switch_score or theirs > c.switch_ratio * mine:
            return None
        return self._switch(time_us, best, f"IMU {lead} disagrees with the GPS (score {mine:.2f}, "
                                           f"IMU {best} {theirs:.2f})")

    def _steady(self, lane: int, lead: int) -> bool:
        mine, theirs = self._interval.get(lane), self._interval.get(lead)
        return mine is not None and (theirs is None or mine <= 2.0 * theirs)

    def _switch(self, time_us: int, to: int, why: str) -> tuple[int, str]:
        self._switched_us = time_us
        return to, why
