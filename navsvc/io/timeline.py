"""One service timeline from the messages' own timestamps.

Every sample the codec hands on carries ``time_us`` on a single service
timeline, computed from the timestamp inside the message (never from the
wall clock, so a live run and its replay agree). The rules, per source (a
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
Reboot
    A raw time more than ``reboot_backstep_s`` before the clock's latest raw
    time: the source rebooted. The clock is re-anchored so that service time
    continues from the latest emitted time, advanced by the receive-time gap
    when the caller gave receive times, else by the clock's last step.
    Without receive times the reboot must be confirmed by the next sample
    (as a jump must, below: the first is held back), so one corrupt stamp in
    the past cannot re-anchor the clock. Counted ``clock_reboot``.
Jump forward
    A raw time more than ``jump_forward_s`` after the clock's latest: with
    receive times, the service time advances by the receive-time gap (a
    source clock that leapt is re-anchored; a real gap in the data advances
    by the real gap). Without them the source's own step is trusted once the
    next sample confirms it (continues within ``jump_forward_s`` of it): the
    first sample after the jump is held back (dropped, ``clock_jump_held``),
    so one corrupt far-future stamp cannot move the timeline. Counted
    ``clock_jump``.
Duplicates and reordering
    Each stream (message type and sensor of one clock) must strictly
    increase. A raw time equal to the stream's last is a ``duplicate``
    (e.g. ArduPilot repeats GPS_RAW_INT of one fix at the stream rate); an
    earlier one is ``out_of_order``. Both are dropped, so each stream the
    filter sees is strictly monotonic. Different streams may interleave:
    a GNSS fix is stamped with its measurement time, which may lie before
    the latest IMU time by the receiver's latency.
No timestamp
    A message without one (SIM_STATE, or a zero timestamp) takes the latest
    service time emitted (nudged to keep its stream strictly increasing).
Impossible timestamps
    One beyond ``RAW_MAX_US`` (the year 2286 in UNIX time, 300 years since
    boot), or below zero, is corrupt whatever its base: dropped, ``bad_timestamp``. Two such
    stamps in a row could otherwise confirm a "jump" to them.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from ..config import param

UNIX_MIN_US = 1_000_000_000_000_000  # 2001-09-09: below this, a timestamp is time since boot
RAW_MAX_US = 10_000_000_000_000_000  # 2286-11-20: no clock gives more


@dataclass(frozen=True, slots=True)
class TimelineConfig:
    reboot_backstep_s: float = param(2.0, unit="s", lo=0.1, hi=3600.0,
                                     doc="a timestamp this far behind its clock's latest means a reboot")
    jump_forward_s: float = param(5.0, unit="s", lo=0.1, hi=86400.0,
                                  doc="a timestamp this far ahead of its clock's latest is a jump")


class _Clock:
    __slots__ = ("unix", "offset", "last_raw", "last_rx", "last_step", "streams", "pending_jump")

    def __init__(self, unix: bool, offset: int, raw: int):
        self.unix = unix
        self.offset = offset
        self.last_raw = raw
        self.last_rx: int | None = None
        self.last_step = 1
        self.streams: list[Stream] = []
        self.pending_jump: int | None = None  # an unconfirmed forward jump (raw time)


class Stream:
    """One sequence of samples (a message type and sensor of one source).

    Get one from :meth:`Timeline.stream` and call :meth:`map` per sample:
    the per-sample path is a few comparisons.
    """

    __slots__ = ("_tl", "source", "name", "_clock", "_last_raw", "_last_t")

    def __init__(self, timeline: "Timeline", source: tuple, name: str):
        self._tl = timeline
        self.source = source
        self.name = name
        self._clock: _Clock | None = None
        self._last_raw: int | None = None
        self._last_t = -1

    def map(self, raw_us: int | None, rx_us: int | None = None) -> int | None:
        """Service time of one sample stamped ``raw_us``, or None when dropped (counted).

        Parameters
        ----------
        raw_us : int or None
            The message's own timestamp in microseconds; None or 0 if it has none.
        rx_us : int, optional
            Receive time (any monotonic microsecond clock, e.g. a tlog's stamps);
            used only to measure gaps across reboots and jumps.
        """
        tl = self._tl
        if not raw_us:
            t = tl._latest if tl._latest > self._last_t else self._last_t + 1
            t = max(t, 0)
            self._last_t = t
            if 0 <= tl._latest < t:  # before any timed sample, the timeline is not started by this
                tl._latest = t
            return t
        if raw_us > RAW_MAX_US or raw_us < 0:
            tl.counts["bad_timestamp"] += 1
            return None
        clock = self._clock
        if clock is None or (raw_us >= UNIX_MIN_US) != clock.unix:
            clock = self._clock = tl._clock(self, raw_us)
        step = raw_us - clock.last_raw
        if step < -tl._reboot_us or step > tl._jump_us:
            if not tl._clock_event(clock, step, raw_us, rx_us):
                return None
            step = 0
        last = self._last_raw
        if last is not None and raw_us <= last:
            tl.counts["duplicate" if raw_us == last else "out_of_order"] += 1
            return None
        t = raw_us + clock.offset
        if t <= self._last_t:  # only after a re-anchor that lands behind this stream
            t = self._last_t + 1
        self._last_raw = raw_us
        self._last_t = t
        if step > 0:
            clock.last_step = step
            clock.last_raw = raw_us
        if rx_us is not None:
            clock.last_rx = rx_us
        if t > tl._latest:
            tl._latest = t
        return t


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
        self.counts = counts if counts is not None else Counter()
        self._clocks: dict[tuple, _Clock] = {}
        self._streams: dict[tuple, Stream] = {}
        self._latest = -1

    @property
    def latest_us(self) -> int | None:
        """The latest service time handed out, None before the first."""
        return None if self._latest < 0 else self._latest

    def stream(self, source: tuple, name: str) -> Stream:
        """The stream ``name`` of ``source`` (created on first use)."""
        key = (source, name)
        s = self._streams.get(key)
        if s is None:
            s = self._streams[key] = Stream(self, source, name)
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

    def _clock_event(self, clock: _Clock, step: int, raw_us: int, rx_us: int | None) -> bool:
        """A reboot or a jump: re-anchor; False if the sample is to be held back."""
        if step < 0:
            if rx_us is None or clock.last_rx is None:
                # without receive times a reboot, too, must be confirmed by the next sample
                pending = clock.pending_jump
                if pending is None or not 0 < raw_us - pending <= self._jump_us:
                    clock.pending_jump = raw_us
                    self.counts["clock_jump_held"] += 1
                    return False
                # service time continues as if the held sample had been taken, one step on
                clock.offset = max(self._latest, 0) + max(1, clock.last_step) - pending
                clock.last_raw = raw_us
            else:
                self._reanchor(clock, raw_us, rx_us)
            self.counts["clock_reboot"] += 1
            for s in clock.streams:
                s._last_raw = None
            clock.pending_jump = None
            return True
        if rx_us is not None and clock.last_rx is not None:
            self.counts["clock_jump"] += 1
            self._reanchor(clock, raw_us, rx_us)
            return True
        # Without receive times a jump must be confirmed by the next sample continuing from
        # it: one corrupt far-future stamp is then dropped instead of moving the timeline.
        pending = clock.pending_jump
        if pending is not None and 0 < raw_us - pending <= self._jump_us:
            self.counts["clock_jump"] += 1
            clock.last_raw = raw_us
            clock.pending_jump = None
            return True
        clock.pending_jump = raw_us
        self.counts["clock_jump_held"] += 1
        return False

    def _reanchor(self, clock: _Clock, raw_us: int, rx_us: int | None) -> None:
        if rx_us is not None and clock.last_rx is not None:
            advance = max(1, rx_us - clock.last_rx)
        else:
            advance = max(1, clock.last_step)
        clock.offset = max(self._latest, 0) + advance - raw_us
        clock.last_raw = raw_us
        if rx_us is not None:
            clock.last_rx = rx_us
