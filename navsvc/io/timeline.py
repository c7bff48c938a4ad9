"""One service timeline from the messages' own timestamps.

Every sample the codec hands on carries ``time_us`` on a single service
timeline, computed from the timestamp inside the message (never from the
wall clock, so a live run and its replay agree). Receive times, when the
caller gives them (the live loop's monotonic clock, logged with the frames),
only bound and measure; they never stamp a sample. The rules, per source (a
MAVLink system/component) and per clock base:

Clock base
    MAVLink timestamps are either time since boot or UNIX time; as the
    MAVLink spec says, the magnitude tells which (``>= UNIX_MIN_US`` is
    UNIX). Each (source, base) is one *clock* with an offset onto the
    service timeline: ``service = raw + offset``.
Anchoring
    The first clock ever seen keeps its own numbers (offset 0). A clock that
    appears later is anchored at the latest service time emitted so far (it
    is taken to be "now"), unless the source's SYSTEM_TIME has tied its UNIX
    time to its boot time (:meth:`Timeline.relate`).
Stale, duplicate
    Each stream (message type and sensor of one clock) strictly increases,
    whichever link its frames came by. A raw time equal to the stream's last
    is a ``duplicate`` (ArduPilot repeats GPS_RAW_INT of one fix at the
    stream rate); an earlier one is ``stale`` (a late copy from a second
    path, a forwarder's buffer). Both are dropped. Different streams may
    interleave: a GNSS fix is stamped with its measurement time, which may
    lie before the latest IMU time by the receiver's latency.
Held runs: reboots and jumps
    A sample that does not continue its clock -- more than
    ``reboot_backstep_s`` behind the clock's latest, more than
    ``jump_forward_s`` ahead of it, or (with receive times) further ahead of
    the wall clock than ``early_s`` -- is held back (dropped: ``stale``
    when behind, ``clock_jump_held`` when ahead). It moves the clock only
    once ``confirm_samples`` samples continue each other from it (each
    within the clock's neighbourhood of the last, and with receive times not
    running ahead of them: they advance at the sample rate):

    - behind: a ``clock_reboot``, and only if no sample continued the old
      clock meanwhile. A late copy of the stream (a second path) interleaves
      with the live one and so never confirms, however long it runs; with
      receive times, a boot-time stamp larger than the time since the old
      clock was last heard cannot be a new boot, and is stale at once. The
      clock is re-anchored so that the run's first sample lands at the
      latest service time plus the receive-time gap (else one step on).
    - ahead beyond ``jump_forward_s``: a ``clock_jump``. With receive times
      the service time advances by the receive-time gap (a source clock that
      leapt), without them by the source's own step.
    - ahead of the wall clock only (beyond ``early_s``) (the first samples heard were delayed,
      say by a socket's backlog, and fresher ones follow): taken at their
      own time, and the bound moves up to them.

    With receive times a reboot or a jump must also have gone on for
    ``confirm_s`` of receive time: a burst of old frames, or a flood of them
    faster than the wall clock, never moves the clock, however many frames
    it holds (a real reboot loses that much data).

    One corrupt stamp therefore never moves the timeline, nor do two.
Early
    One frame stamped early, if taken, would make the genuine samples up to
    its stamp stale: so no sample is taken further ahead of the wall clock
    than ``early_s`` (see Running ahead). The next samples that continue
    the clock drop it; samples that continue from it confirm it.
Gaps
    With receive times, a raw step beyond ``jump_forward_s`` that the wall
    clock saw too (not running ahead of it) is a real gap in the data: taken
    at once, counted ``clock_gap``.
Running ahead
    With receive times, ``service - rx`` of every sample taken is at most
    the largest such lead so far (the least-delayed sample) plus
    ``early_s`` (20 ms): a source clock cannot run ahead of the wall clock.
    A path that becomes faster than any before (the first samples came from
    a backlog) costs ``confirm_samples`` samples while the bound moves up.
No timestamp
    A sensor message whose timestamp is zero or absent is dropped,
    ``no_timestamp``. Streams of messages that have no timestamp field
    (SIM_STATE; ``Timeline.stream(..., untimed=True)``) take the latest
    service time emitted (nudged to keep the stream strictly increasing).
Impossible timestamps
    One beyond ``RAW_MAX_US`` (the year 2286 in UNIX time, 300 years since
    boot), or below zero, is corrupt whatever its base: dropped,
    ``bad_timestamp``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..config import param

UNIX_MIN_US = 1_000_000_000_000_000  # 2001-09-09: below this, a timestamp is time since boot
RAW_MAX_US = 10_000_000_000_000_000  # 2286-11-20: no clock gives more
_BEHIND, _AHEAD = 0, 1

# The state the per-sample rules read and move on lives in int64 arrays, so that the rules are
# written once, compiled (map_time, take), for Stream.map and for a compiled run of samples
# (navsvc.io.imurun) alike; the rest of this module reads it through properties.
S_LAST_RAW, S_HAVE_LAST, S_LAST_T = range(3)  # a stream's
N_S = 3
C_UNIX, C_OFFSET, C_LAST_RAW, C_LAST_STEP, C_LAST_RX, C_HAVE_RX = range(6)  # a clock's
N_C = 6
T_LATEST, T_REBOOT_US, T_JUMP_US, T_SLACK_US, T_LEAD, T_HAVE_LEAD, T_EARLY_US = range(7)  # the timeline's
N_T = 7
# what map_time found
TAKEN, NEW_CLOCK, BAD_TIME, UNUSUAL, DUPLICATE, STALE, AHEAD, HELD_RUN = range(8)


@njit(cache=True)
def take(S, C, T, raw_us, rx_us, has_rx, step):
    """Take a sample of the stream ``S`` of clock ``C``: its service time (moved past the
    stream's last, which only a re-anchor that lands behind it needs), the state moved on."""
    t = raw_us + C[C_OFFSET]
    if t <= S[S_LAST_T]:
        t = S[S_LAST_T] + 1
    S[S_LAST_RAW] = raw_us
    S[S_HAVE_LAST] = 1
    S[S_LAST_T] = t
    if step > 0:
        C[C_LAST_STEP] = step
        C[C_LAST_RAW] = raw_us
    if has_rx:
        C[C_LAST_RX] = rx_us
        C[C_HAVE_RX] = 1
        lead = t - rx_us
        if T[T_HAVE_LEAD] == 0 or lead > T[T_LEAD]:
            T[T_LEAD] = lead
            T[T_HAVE_LEAD] = 1
    if t > T[T_LATEST]:
        T[T_LATEST] = t
    return t


@njit(cache=True)
def map_time(S, C, T, raw_us, rx_us, has_rx, has_clock, run_none):
    """The rules of a timed sample (module docstring), up to where the steady state ends:
    (TAKEN, its service time), or why not (NEW_CLOCK: none yet of its base; BAD_TIME; UNUSUAL:
    beyond the clock's neighbourhood, with the step; DUPLICATE; STALE; AHEAD: ahead of the wall
    clock, with the step; HELD_RUN: its clock holds a run, with the step), for
    :meth:`Stream.map` to act on. ``raw_us`` beyond int64 comes as ``RAW_MAX_US + 1``."""
    if raw_us > RAW_MAX_US or raw_us < 0:
        return BAD_TIME, 0
    if not has_clock or (raw_us >= UNIX_MIN_US) != (C[C_UNIX] != 0):
        return NEW_CLOCK, 0
    step = raw_us - C[C_LAST_RAW]
    if step < -T[T_REBOOT_US] or step > T[T_JUMP_US]:
        return UNUSUAL, step
    if S[S_HAVE_LAST] != 0 and raw_us <= S[S_LAST_RAW]:
        return (DUPLICATE if raw_us == S[S_LAST_RAW] else STALE), 0
    if has_rx and T[T_HAVE_LEAD] != 0 and raw_us + C[C_OFFSET] - rx_us > T[T_LEAD] + T[T_EARLY_US]:
        return AHEAD, step
    if not run_none:
        return HELD_RUN, step
    return TAKEN, take(S, C, T, raw_us, rx_us, has_rx, step)


def _int_field(index: int, doc: str) -> property:
    def get(self) -> int:
        return self.a.item(index)

    def set(self, value: int) -> None:
        self.a[index] = value

    return property(get, set, doc=doc)


def _optional_field(index: int, have: int, doc: str) -> property:
    def get(self) -> int | None:
        a = self.a
        return a.item(index) if a[have] else None

    def set(self, value: int | None) -> None:
        a = self.a
        a[have] = value is not None
        a[index] = 0 if value is None else value

    return property(get, set, doc=doc)


@dataclass(frozen=True, slots=True)
class TimelineConfig:
    reboot_backstep_s: float = param(2.0, unit="s", lo=0.1, hi=3600.0,
                                     doc="a timestamp this far behind its clock's latest may be a reboot")
    jump_forward_s: float = param(5.0, unit="s", lo=0.1, hi=86400.0,
                                  doc="a timestamp this far ahead of its clock's latest may be a jump")
    confirm_samples: int = param(10, lo=2, hi=10000,
                                 doc="samples that must continue a reboot or jump before the clock moves")
    ahead_slack_s: float = param(0.25, unit="s", lo=0.001, hi=3600.0,
                                 doc="with receive times: how far a run of samples may get ahead of the wall "
                                     "clock and still continue each other, or a source's boot time exceed its "
                                     "silence, or a step the wall clock saw exceed it")
    early_s: float = param(0.02, unit="s", lo=0.001, hi=3600.0,
                           doc="with receive times: how far a sample may run ahead of the wall clock (beyond "
                               "the least-delayed sample so far) before it is held until others confirm it")
    confirm_s: float = param(0.5, unit="s", lo=0.0, hi=3600.0,
                             doc="with receive times: how long a reboot or a jump must continue, in step "
                                 "with the wall clock, before the clock moves (a burst or a flood of old "
                                 "frames never does)")


class _Run:
    """Held samples that may confirm a reboot (behind) or a jump (ahead)."""

    __slots__ = ("kind", "first_raw", "last_raw", "first_rx", "last_rx", "n", "idle")

    def __init__(self, kind: int, raw: int, rx: int | None):
        self.kind = kind
        self.first_raw = self.last_raw = raw
        self.first_rx = self.last_rx = rx
        self.n = 1
        self.idle = 0  # samples of the clock taken since the run's last


class _Clock:
    __slots__ = ("a", "streams", "run")

    def __init__(self, unix: bool, offset: int, raw: int):
        self.a = np.zeros(N_C, np.int64)
        self.a[:C_LAST_RX] = (unix, offset, raw, 1)
        self.streams: list[Stream] = []
        self.run: _Run | None = None  # held samples, see the module docstring

    @property
    def unix(self) -> bool:
        return bool(self.a[C_UNIX])

    offset = _int_field(C_OFFSET, "service = raw + offset")
    last_raw = _int_field(C_LAST_RAW, "the clock's latest raw time")
    last_step = _int_field(C_LAST_STEP, "its last step forward")
    last_rx = _optional_field(C_LAST_RX, C_HAVE_RX, "receive time of its latest sample taken")


_NO_CLOCK = np.zeros(N_C, np.int64)


class Stream:
    """One sequence of samples (a message type and sensor of one source).

    Get one from :meth:`Timeline.stream` and call :meth:`map` per sample:
    the per-sample path is one compiled call (:func:`map_time`).
    """

    __slots__ = ("_tl", "source", "name", "untimed", "_clock", "a")

    def __init__(self, timeline: "Timeline", source: tuple, name: str, untimed: bool = False):
        self._tl = timeline
        self.source = source
        self.name = name
        self.untimed = untimed
        self._clock: _Clock | None = None
        self.a = np.zeros(N_S, np.int64)
        self.a[S_LAST_T] = -1

    _last_raw = _optional_field(S_LAST_RAW, S_HAVE_LAST, "the stream's last raw time taken")
    _last_t = _int_field(S_LAST_T, "its last service time")

    def map(self, raw_us: int | None, rx_us: int | None = None) -> int | None:
        """Service time of one sample stamped ``raw_us``, or None when dropped (counted).

        Parameters
        ----------
        raw_us : int or None
            The message's own timestamp in microseconds; None or 0 if it has none.
        rx_us : int, optional
            Receive time (a monotonic microsecond clock: the live loop's, or the
            one logged with the frames); bounds and measures, never stamps.
        """
        tl = self._tl
        if not raw_us:
            if not self.untimed:
                tl.counts["no_timestamp"] += 1
                return None
            t = tl._latest if tl._latest > self._last_t else self._last_t + 1
            t = max(t, 0)
            self._last_t = t
            if 0 <= tl._latest < t:  # before any timed sample, the timeline is not started by this
                tl._latest = t
            return t
        clock = self._clock
        has_rx = rx_us is not None
        raw = raw_us if raw_us <= RAW_MAX_US else RAW_MAX_US + 1  # (beyond int64 too)
        why, v = map_time(self.a, _NO_CLOCK if clock is None else clock.a, tl.a, raw, rx_us if has_rx else 0,
                          has_rx, clock is not None, clock is None or clock.run is None)
        if why == NEW_CLOCK:
            clock = self._clock = tl._clock(self, raw_us)
            why, v = map_time(self.a, clock.a, tl.a, raw_us, rx_us if has_rx else 0, has_rx, True, clock.run is None)
        if why == TAKEN:
            return v
        if why == BAD_TIME:
            tl.counts["bad_timestamp"] += 1
            return None
        if why == UNUSUAL:
            return tl._unusual(self, clock, raw_us, rx_us, v)
        if why == DUPLICATE or why == STALE:
            tl.counts["duplicate" if why == DUPLICATE else "stale"] += 1
            return None
        if why == AHEAD:
            return tl._hold(self, clock, _AHEAD, raw_us, rx_us, v)
        # HELD_RUN: the old clock goes on: what fell behind was late, not a reboot; a run ahead
        # that no longer continues was a corrupt stamp
        run = clock.run
        run.idle += 1
        if run.kind == _BEHIND or run.idle > tl._confirm:
            clock.run = None
        return self._take(clock, raw_us, rx_us, v)

    def run_state(self) -> tuple | None:
        """The state arrays (stream, clock, timeline) for a compiled run of samples in the steady
        state (:func:`map_time` without receive times); None while there is none (no clock yet,
        or it holds a run)."""
        clock = self._clock
        if clock is None or clock.run is not None:
            return None
        return self.a, clock.a, self._tl.a

    def _take(self, clock: _Clock, raw_us: int, rx_us: int | None, step: int) -> int:
        has_rx = rx_us is not None
        return take(self.a, clock.a, self._tl.a, raw_us, rx_us if has_rx else 0, has_rx, step)


class Timeline:
    """Maps (source, stream, raw timestamp) onto the service timeline.

    Parameters
    ----------
    config : TimelineConfig
    counts : Counter, optional
        Where events and drops are counted (the decoder shares its own).
    """

    def __init__(self, config: TimelineConfig | None = None, counts: Counter | None = None):
        cfg = config or TimelineConfig()
        self._reboot_us = int(cfg.reboot_backstep_s * 1e6)
        self._jump_us = int(cfg.jump_forward_s * 1e6)
        self._confirm = cfg.confirm_samples
        self._slack_us = int(cfg.ahead_slack_s * 1e6)
        self._confirm_us = int(cfg.confirm_s * 1e6)
        self.counts = counts if counts is not None else Counter()
        self._clocks: dict[tuple, _Clock] = {}
        self._streams: dict[tuple, Stream] = {}
        self.a = np.zeros(N_T, np.int64)  # (T_*) the latest service time, the bounds, the lead
        self.a[:T_LEAD] = (-1, self._reboot_us, self._jump_us, self._slack_us)
        self.a[T_EARLY_US] = int(cfg.early_s * 1e6)

    _latest = _int_field(T_LATEST, "the latest service time handed out (-1: none)")
    _lead = _optional_field(T_LEAD, T_HAVE_LEAD, "the largest service - receive time of a sample taken")

    @property
    def latest_us(self) -> int | None:
        """The latest service time handed out, None before the first."""
        return None if self._latest < 0 else self._latest

    def stream(self, source: tuple, name: str, untimed: bool = False) -> Stream:
        """The stream ``name`` of ``source`` (created on first use); ``untimed``: its message
        has no timestamp field (it takes the latest service time)."""
        key = (source, name)
        s = self._streams.get(key)
        if s is None:
            s = self._streams[key] = Stream(self, source, name, untimed)
        return s

    def map(self, source: tuple, stream: str, raw_us: int | None, rx_us: int | None = None) -> int | None:
        """``self.stream(source, stream).map(raw_us, rx_us)``."""
        return self.stream(source, stream).map(raw_us, rx_us)

    def relate(self, source: tuple, unix_us: int, boot_us: int) -> None:
        """Tie ``source``'s UNIX clock to its boot clock (from SYSTEM_TIME).

        Without it a UNIX-stamped stream is anchored at its first arrival;
        with it, at the instant the source itself says. Re-anchored only when
        off by more than a millisecond (SYSTEM_TIME's resolution), counted
        ``clock_sync``.
        """
        boot = self._clocks.get((source, False))
        if boot is None or not UNIX_MIN_US <= unix_us <= RAW_MAX_US or not 0 < boot_us <= RAW_MAX_US:
            return
        offset = boot.offset + boot_us - unix_us
        clock = self._clocks.get((source, True))
        if clock is None:
            self._clocks[(source, True)] = _Clock(True, offset, unix_us)
        elif abs(clock.offset - offset) > 1000:
            clock.offset = offset
            self.counts["clock_sync"] += 1

    def _clock(self, stream: Stream, raw_us: int) -> _Clock:
        unix = raw_us >= UNIX_MIN_US
        key = (stream.source, unix)
        clock = self._clocks.get(key)
        if clock is None:
            offset = 0 if self._latest < 0 else self._latest - raw_us
            clock = self._clocks[key] = _Clock(unix, offset, raw_us)
        if stream not in clock.streams:
            clock.streams.append(stream)
        stream._last_raw = None  # raw times of another base do not compare
        return clock

    def _unusual(self, stream: Stream, clock: _Clock, raw_us: int, rx_us: int | None, step: int) -> int | None:
        """A sample beyond the clock's neighbourhood: a real gap (taken), else held."""
        if step > 0 and rx_us is not None and clock.last_rx is not None and self._lead is not None \
                and raw_us + clock.offset - rx_us <= self._lead + self._slack_us:
            self.counts["clock_gap"] += 1
            clock.run = None
            return stream._take(clock, raw_us, rx_us, step)
        return self._hold(stream, clock, _BEHIND if step < 0 else _AHEAD, raw_us, rx_us, step)

    def _follows(self, run: _Run, raw_us: int, rx_us: int | None) -> bool:
        if not -self._reboot_us <= raw_us - run.last_raw <= self._jump_us:
            return False
        if rx_us is None or run.first_rx is None:
            return True
        return raw_us - run.first_raw <= rx_us - run.first_rx + self._slack_us

    def _long_enough(self, run: _Run, kind: int, step: int) -> bool:
        """Whether a run that would move the clock (a reboot, a jump) has gone on for ``confirm_s``
        of receive time (always, without receive times: its samples alone confirm it)."""
        if run.first_rx is None or run.last_rx is None or not (kind == _BEHIND or step > self._jump_us):
            return True
        return run.last_rx - run.first_rx >= self._confirm_us

    def _hold(self, stream: Stream, clock: _Clock, kind: int, raw_us: int, rx_us: int | None,
              step: int) -> int | None:
        """Hold a sample back, or take it as the one that confirms its run (module docstring)."""
        run = clock.run
        if kind == _BEHIND and not clock.unix and rx_us is not None and clock.last_rx is not None \
                and raw_us > rx_us - clock.last_rx + self._slack_us:
            # a source that rebooted has been up no longer than it has been silent: this is late
            self.counts["stale"] += 1
            return None
        if run is None or run.kind != kind or not self._follows(run, raw_us, rx_us):
            clock.run = _Run(kind, raw_us, rx_us)
            self.counts["stale" if kind == _BEHIND else "clock_jump_held"] += 1
            return None
        run.n += 1
        run.idle = 0
        if raw_us > run.last_raw:
            run.last_raw = raw_us
        if rx_us is not None:
            run.last_rx = rx_us
        if run.n < self._confirm or run.last_raw == run.first_raw or not self._long_enough(run, kind, step):
            self.counts["stale" if kind == _BEHIND else "clock_jump_held"] += 1
            return None
        clock.run = None
        if kind == _BEHIND or step > self._jump_us:
            measured = run.first_rx is not None and clock.last_rx is not None
            if measured or kind == _BEHIND:
                # a jump without receive times keeps the offset: the source's own step is trusted
                advance = max(1, run.first_rx - clock.last_rx) if measured else max(1, clock.last_step)
                clock.offset = max(self._latest, 0) + advance - run.first_raw
                for s in clock.streams:
                    s._last_raw = None
            self.counts["clock_reboot" if kind == _BEHIND else "clock_jump"] += 1
        clock.last_raw = raw_us
        if rx_us is not None:
            # the run kept to the wall clock: its lead is the new bound
            lead = raw_us + clock.offset - rx_us
            if self._lead is None or lead > self._lead:
                self._lead = lead
        if stream._last_raw is not None and raw_us <= stream._last_raw:
            self.counts["duplicate" if raw_us == stream._last_raw else "stale"] += 1
            return None
        return stream._take(clock, raw_us, rx_us, 0)
