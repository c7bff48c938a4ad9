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
    is taken to be "now": the best that can be done without SYSTEM_TIME).
Reboot
    A raw time more than ``reboot_backstep_s`` before the clock's latest raw
    time: the source rebooted. The clock is re-anchored so that service time
    continues from the latest emitted time, advanced by the receive-time gap
    when the caller gave receive times, else by the clock's last step.
    Counted ``clock_reboot``.
Jump forward
    A raw time more than ``jump_forward_s`` after the clock's latest: with
    receive times, the service time advances by the receive-time gap (a
    source clock that leapt is re-anchored; a real gap in the data advances
    by the real gap); without them the source's own step is trusted.
    Counted ``clock_jump``.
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
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from ..config import param

UNIX_MIN_US = 1_000_000_000_000_000  # 2001-09-09: below this, a timestamp is time since boot


@dataclass(frozen=True, slots=True)
class TimelineConfig:
    reboot_backstep_s: float = param(2.0, unit="s", lo=0.1, hi=3600.0,
                                     doc="a timestamp this far behind its clock's latest means a reboot")
    jump_forward_s: float = param(5.0, unit="s", lo=0.1, hi=86400.0,
                                  doc="a timestamp this far ahead of its clock's latest is a jump")


class _Clock:
    __slots__ = ("offset", "last_raw", "last_rx", "last_step")

    def __init__(self, offset: int, raw: int):
        self.offset = offset
        self.last_raw = raw
        self.last_rx: int | None = None
        self.last_step = 1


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
        self._streams: dict[tuple, int] = {}  # (source, base, stream) -> last raw
        self._stream_last: dict[tuple, int] = {}  # same key -> last service time
        self.latest_us: int | None = None

    def map(self, source: tuple, stream: str, raw_us: int | None, rx_us: int | None = None) -> int | None:
        """Service time of one sample, or None when it is dropped (counted).

        Parameters
        ----------
        source : tuple
            Who stamped it, e.g. ``(sysid, compid)``.
        stream : str
            Which sequence it belongs to, e.g. ``"RAW_IMU:0"``.
        raw_us : int or None
            The message's own timestamp in microseconds; None or 0 if it has none.
        rx_us : int, optional
            Receive time (any monotonic microsecond clock, e.g. a tlog's stamps);
            used only to measure gaps across reboots and jumps.
        """
        if not raw_us:
            return self._untimed(source, stream)
        base = raw_us >= UNIX_MIN_US
        ckey = (source, base)
        clock = self._clocks.get(ckey)
        if clock is None:
            offset = 0 if self.latest_us is None else self.latest_us - raw_us
            clock = self._clocks[ckey] = _Clock(offset, raw_us)
        else:
            step = raw_us - clock.last_raw
            if step < -self._reboot_us:
                self.counts["clock_reboot"] += 1
                self._reanchor(clock, raw_us, rx_us)
                self._forget_streams(ckey)
            elif step > self._jump_us:
                self.counts["clock_jump"] += 1
                if rx_us is not None and clock.last_rx is not None:
                    self._reanchor(clock, raw_us, rx_us)
        skey = (source, base, stream)
        last_raw = self._streams.get(skey)
        if last_raw is not None and raw_us <= last_raw:
            self.counts["duplicate" if raw_us == last_raw else "out_of_order"] += 1
            return None
        t = raw_us + clock.offset
        last_t = self._stream_last.get(skey)
        if last_t is not None and t <= last_t:  # only after a re-anchor that lands behind
            t = last_t + 1
        self._streams[skey] = raw_us
        self._stream_last[skey] = t
        if raw_us > clock.last_raw:
            clock.last_step = raw_us - clock.last_raw
            clock.last_raw = raw_us
        if rx_us is not None:
            clock.last_rx = rx_us
        if self.latest_us is None or t > self.latest_us:
            self.latest_us = t
        return t

    def _reanchor(self, clock: _Clock, raw_us: int, rx_us: int | None) -> None:
        if rx_us is not None and clock.last_rx is not None:
            advance = max(1, rx_us - clock.last_rx)
        else:
            advance = max(1, clock.last_step)
        clock.offset = (self.latest_us or 0) + advance - raw_us
        clock.last_raw = raw_us

    def _forget_streams(self, ckey: tuple) -> None:
        source, base = ckey
        for k in [k for k in self._streams if k[0] == source and k[1] == base]:
            del self._streams[k]

    def _untimed(self, source: tuple, stream: str) -> int:
        skey = (source, None, stream)
        t = self.latest_us if self.latest_us is not None else 0
        last = self._stream_last.get(skey)
        if last is not None and t <= last:
            t = last + 1
        self._stream_last[skey] = t
        if self.latest_us is None or t > self.latest_us:
            self.latest_us = t
        return t
