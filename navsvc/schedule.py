"""When a periodic output is due: one grid of sample time for every rate.

Every rate of a run -- the MAVLink outputs (LOCAL_POSITION_NED, ESTIMATOR_STATUS, HEARTBEAT,
GPS_INPUT, GPS_GLOBAL_ORIGIN), the log's topics, the Foxglove ones and the truth score -- is an
:class:`Every`, due at the first sample at or after each multiple of its period. The due
epochs therefore depend on sample time alone: a live run and its replay, or a replay of a log
cut anywhere, pick the same epochs, and a rate that divides another's period falls on its
epochs. A :class:`Schedule` holds the rates of one run by group, so that a batch of samples
can be asked "when is anything of this group due next?" without knowing who wants what.

No clock, no I/O: the pure core may use it too.
"""

from __future__ import annotations

NEVER = 1 << 62  # a due time no sample reaches


class Every:
    """Due once per period of sample time, on the grid of its multiples; 0 Hz: always; None: never.

    ``next_us`` is the earliest time that is due (-1: any).
    """

    __slots__ = ("period_us", "next_us")

    def __init__(self, hz: float | None):
        self.period_us = 0
        self.next_us = -1
        self.set_rate(hz)

    def set_rate(self, hz: float | None) -> None:
        """A new rate (None: off); the next sample is due, and the grid goes on from it."""
        if hz is None:
            self.period_us, self.next_us = 0, NEVER
        else:
            self.period_us = int(round(1e6 / hz)) if hz > 0 else 0
            self.next_us = -1

    def due(self, time_us: int) -> bool:
        """Whether an output is due at ``time_us``; if so, the next one is a period on the grid."""
        if time_us < self.next_us:
            return False
        if self.period_us:
            self.next_us = (time_us // self.period_us + 1) * self.period_us
        return True


class Schedule:
    """The rates of one run, by group (who asks is the group's business, not the schedule's)."""

    def __init__(self):
        self._groups: dict[str, list[Every]] = {}
        self._joined: dict[tuple, list[Every]] = {}  # the rates of several groups, as asked

    def rate(self, hz: float | None, group: str | None = None) -> Every:
        """A new rate, counted in ``group`` (None: asked only through the rate itself)."""
        e = Every(hz)
        if group is not None:
            self.add(e, group)
        return e

    def add(self, rate: Every, group: str) -> None:
        self._groups.setdefault(group, []).append(rate)
        self._joined.clear()

    def remove(self, rate: Every, group: str) -> None:
        rates = self._groups.get(group, [])
        if rate in rates:
            rates.remove(rate)
            self._joined.clear()

    def next_us(self, *groups: str) -> int:
        """The earliest time at which a rate of the ``groups`` is due (-1: the next sample; NEVER:
        none)."""
        rates = self._joined.get(groups)
        if rates is None:
            rates = self._joined[groups] = [e for g in groups for e in self._groups.get(g, ())]
        due = NEVER
        for e in rates:  # (asked after every output of a batch: kept plain)
            if e.next_us < due:
                due = e.next_us
        return due


class OutputPlan:
    """Every periodic output of one run, by name: the one owner of its rates.

    The sinks decide nothing of *when*: the MAVLink encoder, the MCAP logger's Foxglove topics,
    the truth score and the pipeline's own logged topics are each handed their rates from here,
    and :attr:`schedule` holds them by group (who waits for what, see :class:`Schedule`), so
    that a batch of samples can ask when anything is due next. A rate changed in flight (a
    ground station's SET_MESSAGE_INTERVAL, a vehicle's parameter) is changed on the object
    here, and every sink and the schedule see it.

    Parameters
    ----------
    codec : CodecConfig
        The MAVLink outputs' rates.
    output : OutputConfig, optional
        The logged topics' rates (None: the encoder's alone, as a stand-alone encoder has).
    log : LogConfig, optional
        ``foxglove_rate_hz`` (None: 10 Hz).
    logged : bool
        Whether a log is written: only then do the logged topics wait in a group.
    """

    def __init__(self, codec, output=None, log=None, logged: bool = False):
        self.schedule = sch = Schedule()
        # MAVLink: group "solution" (due at positioned solutions), "pipeline" (the pipeline's
        # time), "origin" (asked once the first origin went out, its grid starting there)
        self.local_position = sch.rate(codec.local_position_hz, "solution")
        # asked by whoever makes the status (at this rate or faster), so in no group
        self.estimator_status = sch.rate(codec.estimator_status_hz)
        self.heartbeat = sch.rate(codec.heartbeat_hz, "pipeline")
        self.origin = sch.rate(1.0 / codec.origin_interval_s if codec.origin_interval_s > 0 else None, "origin")
        self.gps_input = sch.rate(codec.gps_input_hz, "solution" if codec.gps_input else None)
        self.attitude = sch.rate(codec.attitude_hz or None, "solution")
        # before any sample there is no sample time: the HEARTBEAT then goes by the live loop's clock
        self.unheard_heartbeat = sch.rate(codec.heartbeat_hz)
        fox_hz = 10.0 if log is None else log.foxglove_rate_hz
        self.fox_solution, self.fox_truth, self.fox_smoothed = Every(fox_hz), Every(fox_hz), Every(fox_hz)
        self.truth_score = Every(20.0)  # the summary's errors against truth
        self.track = sch.rate(10.0)  # the positioned solution kept for the comparison (the pipeline's track)
        if output is None:
            return
        # the log: group "logged" (any solution) and "pipeline" where one is written
        logged_sol, logged_now = ("logged", "pipeline") if logged else (None, None)
        self.solution_log = sch.rate(output.solution_log_hz, logged_sol)
        self.truth_log = sch.rate(output.solution_log_hz)  # at truth samples' times
        self.filter_log = sch.rate(output.filter_log_hz if output.filter_log_hz > 0 else None, logged_now)
        self.counts_log = sch.rate(1.0, logged_now)
        # the status is computed as often as ESTIMATOR_STATUS goes out (0 Hz: every sample) and
        # logged at its own rate
        est_hz = codec.estimator_status_hz
        self.status = sch.rate(max(est_hz, output.status_log_hz) if est_hz > 0 else 0.0, "pipeline")
        self.status_log = sch.rate(output.status_log_hz)
