"""The service: link -> codec -> filter -> codec -> link, with everything logged.

:class:`Pipeline` is the part that computes: it takes bytes (or typed
samples, for logs that are not MAVLink) and never reads the wall clock, so a
live run and a replay of its log give the same numbers. :func:`run` adds
what a live process needs: a source paced in real time, the output links, a
status line, and a clean stop on SIGINT/SIGTERM.
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import gc
import math
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from . import __version__
from .config import to_dict
from .errors import ConfigError, ConnectionStringError, UsageError
from .filter import FilterConfig
from .navigator import Navigator
from .gnss_attacks import FixAttacker
from .lanes import LaneChooser
from .model_trial import ModelTrial
from .io.codec import Decoded, Decoder, Encoder, vehicle_kind
from .io.framing import msgid_low_byte
from .io.mcaplog import McapLogger, run_metadata
from .analysis.scoring import TruthScore
from .io.coalesce import Coalescer
from .io.pacing import Pacer
from .holdups import Holdups
from .geomag import decimal_year
from .schedule import OutputPlan
from .settings import ServiceConfig, explicit_keys, load_config
from .types import (EventKind, FilterStatus, FixOutcome, FixReport, GnssFix, ImuSample, NavEvent, NavMode,
                    NavSolution, SpeedSample, TruthSample)

# STATUSTEXT severities (MAV_SEVERITY)
_WARNING, _NOTICE = 4, 5
TEXT_PERIOD_US = 5_000_000  # at most one STATUSTEXT of a kind per 5 s
NO_DATA_TEXT_US = 2_000_000  # "no data from the vehicle" once it has been silent this long
IDLE_HEALTH_US = 1_000_000  # silent this long: heartbeat and status go out by the wall clock
_NAN3 = (math.nan, math.nan, math.nan)  # a block row's magnetometer where the sample has none


_CMD_REQUEST_MESSAGE = 512  # MAV_CMD_REQUEST_MESSAGE
_COUNTS_SCHEMA = {"type": "object", "additionalProperties": {"type": "integer"},
                  "description": "inputs dropped so far, by reason (codec reasons; filter:... for the filter's)"}


class _RunBuffers:
    """Frame offsets and decoded samples of one block of :meth:`Pipeline.feed_frames`."""

    def __init__(self, n: int):
        self.size = n
        self.starts = np.zeros(n, np.int64)
        self.time_us = np.zeros(n, np.int64)
        self.gyro_b = np.zeros((n, 3))
        self.accel_b = np.zeros((n, 3))
        self.mag_b = np.zeros((n, 3))
        self.out = (self.time_us, self.gyro_b, self.accel_b, self.mag_b)

    def sample(self, k: int, sensor: int) -> ImuSample:
        """Sample ``k`` as a typed sample (for the filter's rules one sample at a time)."""
        m = self.mag_b[k]
        return ImuSample(int(self.time_us[k]), tuple(self.gyro_b[k].tolist()), tuple(self.accel_b[k].tolist()),
                         None if math.isnan(m[0]) else tuple(m.tolist()), sensor)


def white_model(config: FilterConfig) -> FilterConfig:
    """``config`` with the white GNSS error model (``gps.error_model``): R exactly what the fixes
    scatter by, no adaptive R, so that the hypothesis is tested as it is stated."""
    return dataclasses.replace(config, gps=dataclasses.replace(config.gps, error_model="white"),
                               gate=dataclasses.replace(config.gate, r_scale_max=1.0))


class Pipeline:
    """Bytes in, navigation out: decode, filter, encode, log. No wall clock.

    Parameters
    ----------
    config : ServiceConfig
    logger : McapLogger, optional
    send : callable, optional
        Called with every outgoing MAVLink frame.
    """

    def __init__(self, config: ServiceConfig, logger: McapLogger | None = None, send=None,
                 gps_outages_s: Iterable[tuple[float, float]] = (), gps_attacks=()):
        self.config = config
        # what-if outages: GNSS fixes in these windows (seconds from the first sample) never reach the filter
        self._outages_us = [(int(a * 1e6), int(b * 1e6)) for a, b in gps_outages_s]
        # what-if attacks (navsvc.gnss_attacks.Attack, seconds from the first sample) on the fixes
        self._attacker = FixAttacker(gps_attacks, config.filter.earth_radius_m) if gps_attacks else None
        self._gps_instance = 0  # of the last fix (the autopilot's GPS instance a spoofing signal names)
        self.year: float | None = None  # the date, where a clock tells it (the magnetic model's)
        self.navigator_made = None  # called with each navigator made after the first (replay --smooth)
        self.new_navigator(config.filter)
        self.decoder = Decoder(config.codec)
        out = config.output
        # every output rate, on one grid of sample time, owned by the plan (navsvc.schedule); the
        # encoder, the logger and the score are its sinks
        self.plan = plan = OutputPlan(config.codec, out, config.log, logged=logger is not None)
        self.schedule = plan.schedule
        # with no link and no raw or decoded log, what goes out is only counted
        self.encoder = Encoder(config.codec, count_only=send is None and (
            logger is None or not (out.log_raw or out.log_decoded)), plan=plan)
        self.logger = logger
        if logger is not None:
            logger.follow(plan)
        self._send = send
        self._log_raw = logger is not None and out.log_raw
        self._log_decoded = logger is not None and out.log_decoded
        self._sol_every, self._truth_every, self._filter_every = plan.solution_log, plan.truth_log, plan.filter_log
        self._counts_every, self._status_every, self._status_log_every = plan.counts_log, plan.status, plan.status_log
        self.now_us = 0
        self.first_us: int | None = None
        self.solution: NavSolution | None = None
        self.status: FilterStatus | None = None
        self.origin_sent = False
        self.counts: Counter = Counter()  # messages in/out, fixes by outcome
        self.mode_time_us: Counter = Counter()
        self._last_mode_t: int | None = None
        self.score = TruthScore(rate=plan.truth_score)
        # the positioned solution at 10 Hz of sample time when a list is set (replay compares it
        # with the log's own references)
        self._track: list[NavSolution] | None = None
        self.fix_reports: list[FixReport] | None = None  # when a list: every fix's report, as the lead made it
        self._in_run = False  # inside _imu_run: its samples go to the shadow navigator after the lead's
        self._track_every = plan.track
        self._run = _RunBuffers(0)
        self._one = self._blk = _RunBuffers(1)  # a sample that came alone; the block being taken
        self._last_taken: int | None = None  # index in the run buffers of the sample to settle
        self._text_last: dict[str, int] = {}  # STATUSTEXT kind -> time of the last sent
        # after a time jump the INS holds its pre-gap state: no solution goes out until a fix
        # fused after the jump (the time it was seen, else None)
        self._jumps = 0
        self._held_since: int | None = None
        self._idle_us = -1  # health time last used while the source was silent
        self._unheard_hb = plan.unheard_heartbeat  # (by the wall clock: no sample time yet)
        self.silent_us = 0  # the wall time since the source last sent a sample (the live loop's)
        self.decoder.keep_dropped = self._log_raw
        self._rx_us: int | None = None  # receive time of what is being fed
        self.listener = None  # called with every accepted frame after the pipeline's own handling
        self.hold = None  # True for a sample held back (a vehicle link awaiting the vehicle's parameters)
        self.note = ""  # what the status line adds (a vehicle link's warning)

    @property
    def track(self) -> list[NavSolution] | None:
        return self._track

    @track.setter
    def track(self, track: list[NavSolution] | None) -> None:
        self._track = track
        self.schedule.remove(self._track_every, "solution")
        if track is not None:
            self.schedule.add(self._track_every, "solution")

    # -- inputs ------------------------------------------------------------------------------

    def new_navigator(self, filter_config: FilterConfig) -> None:
        """A navigator for this configuration (at start, or with a vehicle's parameters before
        its first sample), told the date where one is known."""
        gps = filter_config.gps
        auto = gps.error_model == "auto" and filter_config.model == "full" and gps.pos_gm_h_m + gps.pos_gm_v_m > 0
        self.nav = Navigator(filter_config)
        # the receiver's error model (gps.error_model auto, navsvc.model_trial): the slow one leads,
        # the white one is navigated beside it on the lead IMU's samples, and the fixes' likelihood
        # says which leads
        self.shadow: Navigator | None = Navigator(white_model(filter_config)) if auto else None
        self.model_trial = ModelTrial() if auto else None
        self.gnss_model = "white" if gps.error_model == "white" else "slow"
        # one navigator per IMU instance (navsvc.lanes): the first heard leads, the lead's is nav
        self.lanes: dict[int, Navigator] = {}
        self.lead_imu: int | None = None
        self.chooser = LaneChooser(filter_config.lanes)
        if self.year is not None:
            self.set_date(self.year)
        if self.navigator_made is not None:
            for nav in self._navigators():
                self.navigator_made(nav)

    def set_date(self, year: float) -> None:
        self.year = year
        for nav in self._navigators():
            nav.set_date(year)

    def _navigators(self) -> list[Navigator]:
        navs = list(self.lanes.values()) or [self.nav]
        return navs + [self.shadow] if self.shadow is not None else navs

    def _lane(self, sensor_id: int) -> Navigator | None:
        """The navigator of an IMU instance's lane (made at its first sample), or None beyond
        ``filter.lanes.count``."""
        nav = self.lanes.get(sensor_id)
        if nav is not None:
            return nav
        if self.lead_imu is None:
            self.lead_imu = sensor_id if self.decoder.imu_sensor is None else self.decoder.imu_sensor
            if sensor_id != self.lead_imu:
                self.lanes[self.lead_imu] = self.nav
                return self._lane(sensor_id)
            nav = self.nav
        elif len(self.lanes) >= self.nav.config.lanes.count:
            return None
        else:
            nav = Navigator(self.nav.config)
            if self.year is not None:
                nav.set_date(self.year)
            nav.set_vehicle(self.nav.vehicle)
            nav.origin = self.nav.origin  # one origin for every lane's local positions
            if self.navigator_made is not None:
                self.navigator_made(nav)
        self.lanes[sensor_id] = nav
        return nav

    def feed(self, data: bytes, link: str = "in", rx_us: int | None = None) -> None:
        """Bytes from a link: any chunking. ``rx_us``: when they arrived (monotonic us; see
        :meth:`navsvc.io.codec.Decoder.feed`). Their whole frames go the way of a log's
        (:meth:`feed_frames`): a datagram is a block."""
        self._rx_us = rx_us
        self._frames(self.decoder.frames(data, link, rx_us), link, False)
        if self.decoder.notices:
            self._notices()

    def _notices(self) -> None:
        """The decoder's news (vehicle chosen or switched, a second vehicle): STATUSTEXT and log."""
        for kind, text in self.decoder.notices:
            self.text(kind, _NOTICE if kind == "vehicle" else _WARNING, text, self.now_us)
        self.decoder.notices.clear()

    def text(self, kind: str, severity: int, text: str, time_us: int) -> None:
        """STATUSTEXT ``text``, at most one of ``kind`` per 5 s of ``time_us`` (the rest counted
        ``statustext_suppressed``); the log's /log gets every one."""
        if self.logger:
            self.logger.text(time_us, "info" if severity >= _NOTICE else "warning", text)
        if not self._text_due(kind, time_us):
            self.counts["statustext_suppressed"] += 1
            return
        self._text_last[kind] = time_us
        self._emit(self.encoder.statustext(text, severity, time_us))

    def _text_due(self, kind: str, time_us: int) -> bool:
        """Whether a STATUSTEXT of ``kind`` may go at ``time_us`` (one per kind per 5 s)."""
        last = self._text_last.get(kind)
        return last is None or not 0 <= time_us - last < TEXT_PERIOD_US

    def feed_frames(self, frames: list[bytes], link: str = "in") -> None:
        """Whole frames (a log's, one per message, unchecked): the same as :meth:`feed` on each
        in turn.

        Runs of IMU frames (RAW_IMU, HIGHRES_IMU, SCALED_IMU/2/3) are decoded and integrated a run at a time
        (the decoder's :meth:`~navsvc.io.codec.Decoder.imu_run` and the filter's
        :meth:`~navsvc.navigator.Navigator.add_imu_run`), the outputs made only at the samples
        where one is due; any other frame goes through :meth:`feed`.
        """
        self._rx_us = None
        self._frames(frames, link, True)

    def _frames(self, frames: list[bytes], link: str, logged: bool) -> None:
        """The block path of :meth:`feed` (the decoder's whole frames of a datagram or chunk) and
        of :meth:`feed_frames` (``logged``: a log's frames, each framed again where not in a run)."""
        n = len(frames)
        dec = self.decoder
        block = None
        i = 0
        while i < n:
            # a frame that may not start a run (not the IMU message's id byte; any while a vehicle
            # link holds samples back) the usual way
            hot = dec.imu_run_id_byte
            while i < n and (self.hold is not None or msgid_low_byte(frames[i]) != hot):
                self._frame(frames[i], link, logged)
                i += 1
                hot = dec.imu_run_id_byte
            if i == n:
                break
            if block is None:
                block = self._block(frames)
            j = i if logged and dec.pending(link) else dec.imu_run(*block, i, n, link, self._run.out)
            if j > i:
                self._run_frames(frames, i, j, link)
                self._imu_run(i, j)
                if self.listener is not None:
                    self._heard(frames, i, j, link)
            if j < n:  # frame j is not for the run
                self._frame(frames[j], link, logged)
            i = j + 1

    def _block(self, frames: list[bytes]) -> tuple:
        """The frames as one byte array with each one's start and length (for the run decoder)."""
        n = len(frames)
        if self._run.size < n:
            self._run = _RunBuffers(n)
        r = self._run
        lens = np.fromiter(map(len, frames), np.int64, n)
        r.starts[0] = 0
        if n > 1:
            np.cumsum(lens[:-1], out=r.starts[1:n])
        return np.frombuffer(b"".join(frames) if n > 1 else frames[0], np.uint8), r.starts, lens

    def _frame(self, frame: bytes, link: str, logged: bool) -> None:
        """One frame the usual way: a log's framed again (it may be damaged), one of the decoder's
        :meth:`~navsvc.io.codec.Decoder.frames` accepted as it is."""
        dec = self.decoder
        if logged:
            for d in dec.feed(frame, link):
                self.on_decoded(d)
            if dec.notices:
                self._notices()
            return
        d = dec.accept(frame, link)
        if d is not None:
            self.on_decoded(d)

    def _run_frames(self, frames: list[bytes], start: int, stop: int, link: str) -> None:
        """What :meth:`on_decoded` does with each frame of a run before its sample: counted in,
        logged at the time it moves the pipeline to."""
        self.counts["in"] += stop - start
        r = self._run
        if self._log_raw or self._log_decoded:
            t = self.now_us
            for k, tk in enumerate(r.time_us[start:stop].tolist(), start):
                t = max(t, tk)
                if self._log_raw:
                    self.logger.raw(t, frames[k], link, self._rx_us)
                if self._log_decoded:
                    self.logger.mavlink(t, frames[k], "in")

    def _heard(self, frames: list[bytes], start: int, stop: int, link: str) -> None:
        """A run's frames to the listener, after the pipeline took them, as :meth:`on_decoded` does."""
        dec, r = self.decoder, self._run
        sensor = dec.imu_run_sensor
        for k in range(start, stop):
            self.listener(dec.decoded(frames[k], r.sample(k, sensor), link))

    def _imu_run(self, start: int, stop: int, one: ImuSample | None = None) -> None:
        """Samples ``start``..``stop - 1`` of a block through the filter's block path
        (:meth:`~navsvc.filter.Navigator.add_imu_run`), the outputs at the samples where one is
        due. ``one``: the block is that sample alone (:meth:`_block_of_one`), counted as it came."""
        r = self._blk = self._one if one is not None else self._run
        nav = self.nav
        times = r.time_us[start:stop].tolist()
        sensor = self.decoder.imu_run_sensor if one is None else one.sensor_id
        if self.lead_imu is not None and sensor != self.lead_imu:  # another lane's: its samples one by one
            for k in range(start, stop):
                self.on_sample(r.sample(k, sensor))
            return
        self.chooser.imus(sensor, times)
        k = start
        self._in_run = True  # the shadow takes the run whole, after the lead (_shadow_run)
        while k < stop:
            k2 = nav.add_imu_run(r.time_us, r.gyro_b, r.accel_b, k, stop, r.mag_b)
            # where the filter's steps fell due at the last sample taken, its outputs follow them
            steps = k2 > k and nav.steps_due()
            self._run_outputs(times, start, k, k2 - 1 if steps else k2)
            if steps:
                nav.take_steps()
                self._run_outputs(times, start, k2 - 1, k2)
                self._events()
            elif k2 < stop:  # due for more than an integration: the filter's rules, one sample
                self._settle()
                if one is not None:
                    self._after_imu(nav.add_imu(one))
                else:
                    self.on_sample(r.sample(k2, sensor))
                k2 += 1
            k = k2
        self._settle()
        self._in_run = False
        if self.shadow is not None:
            self._shadow_run(start, stop, sensor)

    def _block_of_one(self, s: ImuSample) -> None:
        """A lead IMU sample that came alone (a live datagram's, a frame logged on its own): a
        block of one through :meth:`_imu_run`, the corridor of a log's runs."""
        b = self._one
        b.time_us[0] = s.time_us
        b.gyro_b[0] = s.gyro_b
        b.accel_b[0] = s.accel_b
        b.mag_b[0] = s.mag_b if s.mag_b is not None else _NAN3
        self._imu_run(0, 1, s)

    def _shadow_run(self, start: int, stop: int, sensor: int) -> None:
        """The run's samples to the shadow navigator, as :meth:`_imu_run` gives them to the lead
        (integrated a run at a time, a sample due for more the usual way); no outputs."""
        r, nav = self._blk, self.shadow
        k = start
        while k < stop:
            k2 = nav.add_imu_run(r.time_us, r.gyro_b, r.accel_b, k, stop, r.mag_b)
            if k2 > k and nav.steps_due():
                nav.take_steps()
            elif k2 < stop:
                nav.add_imu(r.sample(k2, sensor))
                k2 += 1
            k = k2
        nav.drain_events()

    def _settle(self) -> None:
        """:attr:`solution` at the last sample a run took (made only when the run hands over:
        in between, the next sample's replaces it)."""
        j, self._last_taken = self._last_taken, None
        if j is None:
            return
        t = int(self._blk.time_us[j])
        if self.solution is None or self.solution.time_us != t:
            self.solution = self.nav.solution_at(t, self.nav.run_states[j].tolist())

    def _run_outputs(self, times: list[int], base: int, k: int, stop: int) -> None:
        """The outputs of samples ``k``..``stop - 1`` that the filter only integrated, at the
        samples where one is due; the counts for all (a block of one was counted as it came)."""
        if k >= stop:
            return
        nav = self.nav
        mode = nav.mode
        positioned = mode in (NavMode.AIDED, NavMode.PREDICTION)
        if self._blk is self._run:
            self.counts["samples"] += stop - k
        self._track_mode(mode, times[k - base])
        i = k
        while i < stop:
            due_sol, due_now = self._next_due(positioned)
            j = i if self.now_us >= due_now else bisect.bisect_left(times, min(due_sol, due_now), i - base,
                                                                       stop - base) + base
            if j >= stop:
                break
            t = times[j - base]
            if t > self.now_us:
                self.now_us = t
            sol = nav.solution_at(t, nav.run_states[j].tolist())
            # due for the solution's outputs alone: status, counts, filter, heartbeat are not yet,
            # and the events of the filter's steps are drained by _imu_run after these outputs
            if t < due_now:
                self._solution_out(sol)
            else:
                self._after_imu(sol)
            i = j + 1
        t = times[stop - 1 - base]
        if t > self.now_us:
            self.now_us = t
        self._last_taken = stop - 1
        self._track_mode(mode, t)

    def next_output_us(self) -> int:
        """The sample time at which the next output is due (-1: at once): until then a live
        loop may leave the frames waiting in the link (:mod:`navsvc.io.coalesce`)."""
        return min(self._next_due(self.nav.mode in (NavMode.AIDED, NavMode.PREDICTION)))

    def _next_due(self, positioned: bool) -> tuple[int, int]:
        """The earliest solution time and pipeline time at which :meth:`_after_imu` does more
        than count (-1: at once)."""
        if not self.origin_sent and self.nav.origin is not None:
            return -1, -1
        sch = self.schedule
        due_sol = sch.next_us("logged", "solution") if positioned else sch.next_us("logged")
        due_now = sch.next_us("pipeline", "origin") if self.origin_sent else sch.next_us("pipeline")
        return due_sol, due_now

    def on_decoded(self, d: Decoded) -> None:
        if d.dropped:  # logged (with its receive time) so that a replay sees what the run saw
            if self._log_raw:
                self.logger.raw(self.now_us, d.frame, d.link or "in", self._rx_us)
            return
        s = d.sample
        # a sample held back (the vehicle's parameters awaited) moves no time on: it is given to
        # the filter later, and its outputs are then made at its own time
        if s is not None and self.hold is not None and self.hold(s):
            s = None
        elif s is not None and s.time_us > self.now_us:
            self._advance(s.time_us)
        self.counts["in"] += 1
        if self._log_raw:
            self.logger.raw(self.now_us, d.frame, d.link or "in", self._rx_us)
        if self._log_decoded:
            self.logger.mavlink(self.now_us, d.frame, "in")
        if s is not None:
            self.on_sample(s)
        elif d.msg_type == "HEARTBEAT" and any(nav.vehicle is None for nav in self._navigators()):
            # (every navigator: one made after the last, the white model's beside the lead, a lane)
            kind = vehicle_kind(d.fields().get("type"))
            for nav in self._navigators():
                nav.set_vehicle(kind)
        if d.request == "GPS_GLOBAL_ORIGIN":
            self._answer_origin_request(d)
        if self.listener is not None:  # a live vehicle link's client (navsvc.io.vehicle)
            self.listener(d)

    def on_sample(self, s) -> None:
        """A typed sample (from the codec, or from an importer of non-MAVLink logs)."""
        if self.hold is not None and self.hold(s):
            return
        self.counts["samples"] += 1
        if s.time_us > self.now_us:
            self._advance(s.time_us)
        if isinstance(s, ImuSample):
            self._on_imu(s)
        elif isinstance(s, GnssFix):
            self._on_gnss(s)
        elif isinstance(s, SpeedSample):
            self.nav.add_speed(s)
            if self.shadow is not None:
                self.shadow.add_speed(s)
        elif isinstance(s, TruthSample):
            self.score.truth(s, self.solution)
            # truth comes at the IMU rate; the log keeps it at the solution's rate
            if self.logger and self._truth_every.due(s.time_us):
                self.logger.truth(s)

    def _advance(self, t: int) -> None:
        if self.first_us is None:
            self.first_us = t
        self.now_us = t

    def _on_imu(self, s: ImuSample) -> None:
        nav = self._lane(s.sensor_id)
        if nav is None:
            self.counts["imu_beyond_lanes"] += 1
            return
        if nav is self.nav and self._in_run:  # a sample a run handed back: the filter's rules
            self._after_imu(nav.add_imu(s))
        elif nav is self.nav:
            self._block_of_one(s)
        else:  # a lane that does not lead: navigated, not output (the lead's runs tell the chooser theirs)
            self.chooser.imu(s.sensor_id, s.time_us)
            nav.add_imu(s)
            nav.drain_events()

    def _after_imu(self, sol: NavSolution | None) -> None:
        t = self.now_us
        if sol is not None:
            self._solution_out(sol)
            if not self.origin_sent and self.nav.origin is not None:
                self.origin_sent = True
                self.encoder.origin_due(t)  # the repeats' grid starts here
                self._emit([self.encoder.origin(*self.nav.origin, t)])
            elif self.origin_sent and self.encoder.origin_due(t):
                self._emit([self.encoder.origin(*self.nav.origin, t)])
        if self._status_every.due(t):
            st = self.nav.status()
            self.status = st
            self._emit(self.encoder.status(st, sol))
            if self.logger and self._status_log_every.due(t):
                self.logger.status(st)
        if self.logger and self._counts_every.due(t):
            self.logger.json("/navsvc/rejections", t, self.rejections(), "navsvc.Rejections", _COUNTS_SCHEMA)
        if self.logger and sol is not None and self._filter_every.due(t):
            self.logger.filter_inside(t, self.inside())
        self._emit(self.encoder.heartbeat(t))
        self._events()

    def _solution_out(self, sol: NavSolution) -> None:
        """What a new solution is for: the track, LOCAL_POSITION_NED and the log, each at its rate."""
        self._track_mode(sol.mode, sol.time_us)
        if self._stale(sol):
            return
        self.solution = sol
        if self._track is not None and sol.mode in (NavMode.AIDED, NavMode.PREDICTION) \
                and self._track_every.due(sol.time_us):
            self._track.append(sol)
        self._emit(self.encoder.solution(sol, self.nav.last_gyro_b))
        if self.logger and self._sol_every.due(sol.time_us):
            self.logger.solution(sol)

    def _stale(self, sol: NavSolution) -> bool:
        """Whether ``sol`` is the INS's pre-gap state carried over a time jump (held back until a
        fix fused after the jump, which the navigator reports as a fresh ``time_since_fix_us``)."""
        jumps = self.nav.rejected.get("imu: time jump", 0)
        if jumps != self._jumps:
            self._jumps = jumps
            self._held_since = sol.time_us
        since = self._held_since
        if since is None:
            return False
        age = sol.time_since_fix_us
        if age is not None and sol.time_us - age >= since:
            self._held_since = None
            return False
        self.counts["held_after_jump"] += 1
        return True

    def idle(self, silent_us: int) -> None:
        """The source has been silent for ``silent_us`` of wall time (the live loop's clock; the
        pipeline itself has none): HEARTBEAT, and ESTIMATOR_STATUS saying there is no position,
        go on at their rates, and "no data from the vehicle" is said after 2 s. Before the
        first sample HEARTBEAT and an ESTIMATOR_STATUS with no solution go out together, at the
        HEARTBEAT's rate from the start."""
        self.silent_us = silent_us
        if self.first_us is None:
            # nothing heard yet (``silent_us`` is the time since the loop began): a ground
            # station sees the component from the first second, whatever the vehicle sends
            if self._unheard_hb.due(silent_us):
                self._emit([self.encoder.heartbeat_frame(self.now_us),
                            self.encoder.status_frame(self.nav.status())])
            return
        if silent_us < IDLE_HEALTH_US:
            return
        t = self.now_us + silent_us
        if t <= self._idle_us:
            return
        self._idle_us = t
        st = self.status
        if st is not None:
            self._emit(self.encoder.status(dataclasses.replace(
                st, time_us=t, mode=NavMode.WAITING, aligned=False, gps_glitch=False)))
        self._emit(self.encoder.heartbeat(t))
        if silent_us >= NO_DATA_TEXT_US and self._text_due("no data", t):
            # (asked at every turn of the loop: the log's line too goes once per 5 s)
            self.text("no data", _WARNING, f"no data from the vehicle for {silent_us // 1_000_000} s", t)

    def _on_gnss(self, f: GnssFix) -> None:
        got = f
        if self._attacker is not None:
            got = self._attacker.apply(f, (f.time_us - (self.first_us or f.time_us)) * 1e-6)
        if got is None:
            rep = FixReport(f.time_us, FixOutcome.SKIPPED, "injected jamming", 0.0, 0.0, 1.0, (), ())
        elif self._outages_us and self._in_outage(f.time_us):
            rep = FixReport(f.time_us, FixOutcome.SKIPPED, "injected outage", 0.0, 0.0, 1.0, (), ())
        else:
            f = got
            rep = self.nav.add_gnss(f)
            if self.shadow is not None:
                self._shadow_fix(f, rep)
            self._lanes_fix(f, rep)
        if self.fix_reports is not None:
            self.fix_reports.append(rep)
        self.counts[f"fix_{rep.outcome.name.lower()}"] += 1
        self._gps_instance = f.sensor_id
        self.encoder.satellites = f.satellites or 0
        if self.logger:
            self.logger.gnss(f)
            self.logger.fix_report(rep)
        self._events()

    def _shadow_fix(self, f: GnssFix, rep: FixReport) -> None:
        """The fix to the shadow navigator; both models' reports to the likelihood test (once the
        white one knows what the fixes scatter by); its decision."""
        shadow, mt = self.shadow, self.model_trial
        other = shadow.add_gnss(f)
        shadow.drain_events()
        white = shadow if self.gnss_model == "slow" else self.nav
        if not white.scatter_learnt:
            return
        if self.gnss_model == "slow":
            mt.fix(rep, other)
        else:
            mt.fix(other, rep)
        decision = mt.decide(self.gnss_model)
        if decision is not None:
            self._gnss_model_decided(decision, f.time_us)

    def _gnss_model_decided(self, decision: str, time_us: int, why: str = "") -> None:
        """The model ``decision`` names takes the lead, or ("drop") the white one is no longer
        navigated."""
        mt, shadow = self.model_trial, self.shadow
        if decision in ("white", "slow"):
            if self.lead_imu is not None and self.lanes.get(self.lead_imu) is self.nav:
                self.lanes[self.lead_imu] = shadow
            self.nav, self.shadow = shadow, self.nav
            self.gnss_model = decision
            self.counts["gnss_model_switches"] += 1
        else:
            self.shadow = None
        white = self.nav if self.gnss_model == "white" else shadow
        scatter = (white.inside().get("gps_scatter") if white is not None else None) or {}
        floor = scatter.get("floor_m")
        text = f"GNSS errors {'white' if self.gnss_model == 'white' else 'slow'}" + (
            f" at {floor[0] * 100:.1f} cm" if self.gnss_model == "white" and floor else "") + (
            f": {why}" if why else f" (log-likelihood ratio {mt.llr:+.0f} over {mt.fixes} fixes)")
        if self.logger:
            self.logger.event(NavEvent(time_us, EventKind.GNSS_MODEL, text))
        self.text(EventKind.GNSS_MODEL.value, _NOTICE, text, time_us)

    def _lanes_fix(self, f: GnssFix, rep: FixReport) -> None:
        """The fix to the lanes that do not lead; their scores; a change of lead where due."""
        if len(self.lanes) < 2:
            return
        self.chooser.fix(self.lead_imu, rep)
        for sensor, nav in self.lanes.items():
            if nav is not self.nav:
                self.chooser.fix(sensor, nav.add_gnss(f))
                nav.drain_events()
        aided = {k for k, nav in self.lanes.items() if nav.mode == NavMode.AIDED}
        pick = self.chooser.choose(f.time_us, self.lead_imu, aided)
        if pick is None:
            return
        self.lead_imu, why = pick
        self.nav = self.lanes[self.lead_imu]
        if self.shadow is not None:  # the shadow navigated the old lead's IMU: the slow model goes on alone
            self.gnss_model = "slow"
            self._gnss_model_decided("drop", f.time_us, "the IMU changed")
        self.counts["imu_switches"] += 1
        text = f"IMU {self.lead_imu} leads: {why}"
        if self.logger:
            self.logger.event(NavEvent(f.time_us, EventKind.IMU_SWITCH, text))
        self.text(EventKind.IMU_SWITCH.value, _WARNING, text, f.time_us)

    def _in_outage(self, t: int) -> bool:
        rel = t - (self.first_us or t)
        return any(a <= rel < b for a, b in self._outages_us)

    def _events(self) -> None:
        for ev in self.nav.drain_events():
            if self.logger:
                self.logger.event(ev)
            if ev.kind in (EventKind.SPOOFING, EventKind.SPOOFING_END):
                # every start and end, whatever the STATUSTEXT rate limit below
                self._emit(self.encoder.spoof_signal(ev.kind == EventKind.SPOOFING, self._gps_instance,
                                                     *self.decoder.vehicle, ev.time_us))
            last = self._text_last.get(ev.kind.value)
            if last is not None and 0 <= ev.time_us - last < TEXT_PERIOD_US:
                self.counts["statustext_suppressed"] += 1
                continue
            self._text_last[ev.kind.value] = ev.time_us
            self._emit(self.encoder.event(ev))

    def _answer_origin_request(self, d: Decoded) -> None:
        if self.nav.origin is None:
            self._emit([self.encoder.command_ack(_CMD_REQUEST_MESSAGE, 1, d.sysid, d.compid, self.now_us)])
            return
        self._emit([self.encoder.command_ack(_CMD_REQUEST_MESSAGE, 0, d.sysid, d.compid, self.now_us),
                    self.encoder.origin(*self.nav.origin, self.now_us)])

    def _track_mode(self, mode: NavMode, t: int) -> None:
        if self._last_mode_t is not None:
            self.mode_time_us[self._last_mode._name_] += t - self._last_mode_t  # (.name runs Python code)
        self._last_mode, self._last_mode_t = mode, t

    def _emit(self, frames: list[bytes]) -> None:
        for frame in frames:
            self.counts["out"] += 1
            if self._send is not None:
                self._send(frame)
            if self._log_raw:
                self.logger.raw(self.now_us, frame, "out")
            if self._log_decoded:
                self.logger.mavlink(self.now_us, frame, "out")

    # -- the end -----------------------------------------------------------------------------

    def inside(self) -> dict:
        """The leading navigator's inside figures, with the pipeline's own (lanes, the GNSS model)."""
        out = self.nav.inside()
        out["gnss_model"] = self.gnss_model
        if self.model_trial is not None:
            out["gnss_model_trial"] = {"running": self.shadow is not None, "llr": self.model_trial.llr,
                                       "fixes": self.model_trial.fixes}
        if len(self.lanes) > 1:
            out["imu"] = self.lead_imu
            out["lane_scores"] = {str(k): v for k, v in sorted(self.chooser.scores.items())}
        return out

    def rejections(self) -> dict[str, int]:
        """Every input dropped so far, by reason: the codec's, then the filter's (``filter:``)."""
        out = dict(self.decoder.rejected())
        out.update({f"filter:{k}": v for k, v in self.nav.rejected.items()})
        return out

    def summary(self) -> dict:
        """Counts, mode time, rejections and (with truth) accuracy: for the terminal and the log."""
        dur = (self.now_us - self.first_us) / 1e6 if self.first_us is not None else 0.0
        rejected = self.rejections()
        received = {k: v for k, v in self.decoder.counts.items() if k not in rejected}
        out = {
            "duration_s": round(dur, 3),
            "messages_in": self.counts["in"],
            "messages_out": self.counts["out"],
            "samples": self.counts["samples"],
            "received": dict(sorted(received.items())),
            "rejected": dict(sorted(rejected.items())),
            "fixes": {k[4:]: v for k, v in sorted(self.counts.items()) if k.startswith("fix_")},
            "mode_time_s": {k: round(v / 1e6, 3) for k, v in sorted(self.mode_time_us.items())},
        }
        if self.lanes:
            out["imu"] = {"lead": self.lead_imu, "lanes": sorted(self.lanes), "switches": self.counts["imu_switches"]}
        out["gnss_model"] = self.gnss_model
        out["aid"] = self.nav.aid_summary()  # every aid source the same way (navsvc.aiding)
        for k in ("statustext_suppressed", "held_after_jump", "imu_beyond_lanes", "vehicle_param_refused",
                  "stream_control_refused", "stream_reasserted", "imu_lost_upstream", "gnss_model_switches"):
            if self.counts[k]:
                out[k] = self.counts[k]
        acc = self.score.summary()
        if acc:
            out["vs_truth"] = acc
        if self.logger is not None:
            out["log"] = str(self.logger.path)
            out["log_failures"] = self.logger.failures
        return out


def format_summary(s: dict) -> str:
    # a flight log's importer gives samples, not MAVLink messages: count what came in
    came_in = (f"{s['samples']} samples in (read from the log, not MAVLink)" if s["samples"] and not s["messages_in"]
               else f"{s['messages_in']} messages in ({s['samples']} samples)")
    lines = [f"{s['duration_s']:.1f} s of data, {came_in}, {s['messages_out']} messages out"]
    if s["fixes"]:
        lines.append("GPS fixes: " + ", ".join(f"{k} {v}" for k, v in s["fixes"].items()))
    if s["mode_time_s"]:
        lines.append("time in mode: " + ", ".join(f"{k.lower()} {v:.1f} s" for k, v in s["mode_time_s"].items()))
    lines.append("rejected: " + (", ".join(f"{k} {v}" for k, v in s["rejected"].items()) or "none"))
    if s.get("statustext_suppressed"):
        lines.append(f"STATUSTEXT suppressed (over one per kind per 5 s): {s['statustext_suppressed']}")
    if s.get("held_after_jump"):
        lines.append(f"solutions held after a time jump (until a fix was fused): {s['held_after_jump']}")
    for note in s.get("notes", []):
        lines.append(note)
    if s.get("naps"):
        lines.append(f"read in batches between outputs: {s['naps']['count']} naps, {s['naps']['s']:.1f} s")
    if s.get("gc", {}).get("collections"):
        g = s["gc"]
        lines.append(f"garbage collections: {g['collections']}, {g['total_ms']:.1f} ms in all, the longest "
                     f"{g['max_ms']:.2f} ms (generation {g['max_generation']})")
    if s.get("worst_turns"):
        lines.append("slowest loop turns (wall / CPU ms at s of data): " + " ".join(
            f"{w['wall_ms']:.1f}/{w['cpu_ms']:.1f}@{w['t_us'] / 1e6:.1f}" for w in s["worst_turns"]))
    acc = s.get("vs_truth")
    if acc:
        lines.append(f"vs truth: horizontal RMS {acc['horiz_rms_m']:.2f} m, CEP50 {acc['cep50_m']:.2f} m, "
                     f"CEP95 {acc['cep95_m']:.2f} m, max {acc['horiz_max_m']:.2f} m, "
                     f"vertical RMS {acc['vert_rms_m']:.2f} m ({acc['n']} epochs)")
    for note in s.get("import", []):
        lines.append(note.rstrip())
    cmp_ = s.get("comparison")
    if cmp_:
        lines.append(f"{'comparison':<22} {'h RMS':>8} {'h CEP95':>8} {'h max':>8} {'v RMS':>8} {'n':>7}")
        for name, c in cmp_.items():
            lines.append(f"{name:<22} {c.get('h_rms_m', float('nan')):8.3f} {c.get('h_cep95_m', float('nan')):8.3f} "
                         f"{c.get('h_max_m', float('nan')):8.3f} {c.get('v_rms_m', float('nan')):8.3f} {c.get('n', 0):7d}")
    sm = s.get("smoother")
    if sm:
        lines.append(f"smoothed: {sm['epochs']} epochs in {sm['segments']} segment(s) (resets split them)")
    if acc and acc.get("outage_ends"):
        for e in acc["outage_ends"]:
            lines.append(f"outage of {e['length_s']:.1f} s ending at {e['t_s']:.1f} s: horizontal error "
                         f"{e['horiz_err_m']:.2f} m, 1-sigma {e['horiz_sigma_m']:.2f} m"
                         f"{'' if e['inside_3sigma'] else ' (outside 3-sigma)'}")
    if "log" in s:
        notes = [f"{s['log_failures']} write failures"] if s.get("log_failures") else []
        if s.get("log_dropped_messages"):
            notes.append(f"{s['log_dropped_messages']} messages dropped: the disk fell behind")
        if "log_chunk_close_max_ms" in s:
            notes.append(f"longest chunk close {s['log_chunk_close_max_ms']:.2f} ms")
        lines.append(f"log: {s['log']}" + (f" ({', '.join(notes)})" if notes else ""))
    return "\n".join(lines)


# pymavlink connection kinds navsvc does not open, and what to use instead
_REFUSED_KINDS = {
    "udpbcast": "broadcast output is not supported: name the ground station (udpout:HOST:PORT) "
                "or let it connect (udpin:0.0.0.0:PORT)",
    "mcast": "multicast is not supported: use udpin:0.0.0.0:PORT or udpout:HOST:PORT",
}


def open_link(connection: str, baud: int | None = None):
    """A live MAVLink link for a pymavlink connection string (udpin:, udpout:, tcp:, tcpin:, serial).

    ``baud`` (``--baudrate``) applies to a serial ``DEVICE`` given without its own ``,BAUD``.
    """
    from .io.links import MavlinkLink
    kind, sep, rest = connection.partition(":")
    if sep and kind in _REFUSED_KINDS:
        raise ConnectionStringError(f"{connection}: {_REFUSED_KINDS[kind]}")
    if baud is not None:
        if baud <= 0:
            raise ConfigError(f"--baudrate {baud}: must be a positive number of bit/s")
        if _takes_baud(connection):
            connection = f"{connection},{baud}"
    return MavlinkLink(connection)


def _takes_baud(connection: str) -> bool:
    """Whether ``--baudrate`` applies to ``connection``: a serial device without its own ``,BAUD``."""
    kind, sep, _ = connection.partition(":")
    return not (sep and kind.isalpha()) and "," not in connection


def _check_baud(baud: int | None, connections: Iterable[str]) -> None:
    """``--baudrate`` with no serial link to take it is a mistake said, not a setting ignored."""
    connections = list(connections)
    if baud is not None and not any(_takes_baud(c) for c in connections):
        raise UsageError(f"--baudrate {baud}: no serial link takes it ({', '.join(connections) or 'no link'}): "
                         "it is for a serial DEVICE given without its own ,BAUD")


# -- sources ---------------------------------------------------------------------------------

def sim_frames(scenario: str, seed: int) -> tuple[Iterator[tuple[int, bytes]], dict]:
    """The built-in emitter's frames (time_us, frame), and what to record about it."""
    from sitl.emitter import Emitter
    from sitl.scenario import EMITTER_DATE, load_scenario
    em = Emitter(load_scenario(scenario), seed=seed)
    # the date its SYSTEM_TIME says, for the magnetic model as on a live link (logged: a replay
    # of the run's log uses it too)
    return em.frames(), {"source": "sim", "scenario": scenario, "seed": seed, "date": EMITTER_DATE}


def file_frames(path: str) -> Iterator[tuple[int, bytes]]:
    """Recorded frames (time_us, frame) of an MCAP or .tlog file, in file order."""
    p = Path(path)
    if p.suffix.lower() in (".bin", ".ulg"):
        raise UsageError(f"{p}: a flight log, not a link: use navsvc replay {p}")
    if not p.exists():
        raise UsageError(f"{p}: no such file")
    if p.is_dir():
        raise UsageError(f"{p}: is a directory, not a log")
    if p.suffix == ".mcap":
        from .io.mcapread import LogReader
        return mcap_frames(LogReader(p))
    if p.suffix == ".tlog":
        from .io.tlog import read_tlog
        return iter(read_tlog(p))
    raise UsageError(f"{p}: not a log navsvc can replay as a source (.mcap, .tlog)")


def _is_file_source(source: str) -> bool:
    """Whether ``--source`` names a file (or a directory: refused) rather than a link: a
    connection string is KIND:..., a serial device is not a regular file."""
    if ":" in source and source.partition(":")[0].isalpha():
        return False
    p = Path(source)
    return p.is_file() or p.is_dir() or p.suffix.lower() in (".mcap", ".tlog", ".bin", ".ulg")


def mcap_frames(reader) -> Iterator[tuple[int, bytes]]:
    """The frames (time_us, frame) an MCAP log received, from its :class:`~navsvc.io.mcapread.LogReader`."""
    return ((t, f) for t, link, f in reader.raw_frames() if link != "out")


class StatusLine:
    """A live status line on stderr, once a second of wall time."""

    def __init__(self, pipeline: Pipeline, enabled: bool, stream=None, clock=time.monotonic):
        self.p = pipeline
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr  # the one in force now, not at import
        self.tty = self.stream.isatty()
        self._clock = clock
        self._last = clock()
        self._last_in = 0
        self._last_out = 0
        self.silent_s = 0.0  # how long the source has been silent (the live loop says)

    def tick(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = self._clock()
        dt = now - self._last
        if dt < 1.0 and not force:
            return
        p = self.p
        rin = (p.counts["in"] - self._last_in) / max(dt, 1e-3)
        rout = (p.counts["out"] - self._last_out) / max(dt, 1e-3)
        self._last, self._last_in, self._last_out = now, p.counts["in"], p.counts["out"]
        st = p.status
        mode = st.mode.name.lower() if st else "waiting"
        if self.silent_s >= NO_DATA_TEXT_US / 1e6:
            mode = f"no data {self.silent_s:.0f} s"
        acc = f"hacc {st.pos_horiz_sigma_m:5.2f} m vacc {st.pos_vert_sigma_m:5.2f} m" if st and st.aligned else "hacc   -"
        rej = sum(p.rejections().values())
        t = (p.now_us - p.first_us) / 1e6 if p.first_us is not None else 0.0
        line = (f"t {t:7.1f} s  in {rin:6.0f}/s  out {rout:5.0f}/s  {mode:<10} {acc}  "
                f"fixes {p.counts['fix_accepted'] + p.counts['fix_downweighted']}/"
                f"{p.counts['fix_rejected']} rejected  bad {rej}  {p.decoder.selection()}")
        if len(p.lanes) > 1:
            line += f"  imu {p.lead_imu} of {len(p.lanes)}"
        if p.note:
            line += "  " + p.note
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")


class _Stop:
    """SIGINT/SIGTERM ask the loop to stop; the loop closes the log and prints the counts."""

    def __init__(self):
        self.requested = False
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread (tests): no handlers, nothing to restore
                pass
        return self

    def _handle(self, signum, frame):
        self.requested = True

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _scenario_length(scenario: str, duration_s: float | None) -> tuple[float | None, str | None]:
    """The emitter's run length for ``--duration``, and a note when the scenario is shorter."""
    from sitl.scenario import load_scenario
    length = load_scenario(scenario).duration_s
    if duration_s is not None and duration_s > length:
        return length, (f"--duration {duration_s:g} s is longer than scenario {scenario} "
                        f"({length:g} s): running {length:g} s")
    return duration_s, None


def _warm_up(config: ServiceConfig, quiet: bool, logging: bool):
    """Load the kernels before any link opens (no stall at alignment), and what the log makes
    once per message type. Where the cache lacks one (a first run on an install), they compile
    in a child process while the run navigates on their plain Python: returned (to close at the
    end of the run), else None."""
    from .warmup import compile_in_background, load_cached
    background = None
    if not load_cached(config.filter):
        say = None if quiet else (lambda line: print(line, file=sys.stderr))
        if say:
            say("navsvc: compiling the filter's kernels in the background (a first run on this install: "
                "a minute or two); navigating meanwhile on their plain Python; `navsvc warm-up` does it "
                "ahead of time")
        background = compile_in_background(config.filter, say)
    if logging:
        from .io.mcaplog import warm_up as warm_up_log
        warm_up_log()
    return background


def run(config: ServiceConfig, *, source: str = "sim", scenario: str = "survey", seed: int = 1,
        outputs: Iterable[str] = (), log: str | None = "logs", duration_s: float | None = None,
        fast: bool = False, quiet: bool = False, overrides: Iterable[str] = (),
        out_links=None, in_link=None, baud: int | None = None, foxglove: str | None = None,
        live=None, clock=time.monotonic, sleep=time.sleep, explicit: Iterable[str] = (),
        config_path: str | None = None) -> dict:
    """Run the service until the source ends, ``duration_s`` of data passed, or a stop signal.

    ``foxglove`` (``HOST:PORT``, ``""`` for 127.0.0.1:8765) serves the log's topics live
    over the Foxglove WebSocket protocol, even with no log written; ``live`` (a
    :class:`~navsvc.io.foxglove_live.FoxgloveLive`) replaces it.
    ``baud`` is the serial links' bit rate where their connection strings give none.
    ``out_links`` / ``in_link`` (Link objects) replace ``outputs`` / a connection ``source``
    (the in-memory seam tests use). A live source link also carries our output (the
    vehicle's autopilot and whoever it forwards to), and an output with the source's
    connection string is that same link. ``config_path``: the ``--config`` file, where a
    ground station's PARAM_SET is saved (:mod:`navsvc.io.mavparams`). ``explicit``: the
    configuration keys the user gave (``filter.gps.latency_s``), which the vehicle's
    parameters do not override.
    ``clock`` is the wall clock (monotonic seconds) of the live loop: receive times, silence
    and the status line (tests pass a fake one), and ``sleep`` its naps between outputs.
    Returns the summary.
    """
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise UsageError(f"--duration {duration_s}: must be a positive number of seconds")
    info = {"source": source, "overrides": list(overrides) or None}
    notes: list[str] = []
    # a wrong scenario or file is said before the kernels are prepared, which can take a minute
    frames, duration_s = _frames_source(in_link, source, scenario, seed, duration_s, quiet, info, notes)
    outputs = list(outputs)
    if in_link is None and out_links is None:
        _check_baud(baud, [*([] if frames is not None else [source]), *outputs])
    kernels = _warm_up(config, quiet, log is not None or foxglove is not None or live is not None)
    link, links, peers, live, logger, pipe, vehicle = _start(
        config, kernels, source, baud, in_link, frames, out_links, outputs, log, foxglove, live, quiet, info, explicit,
        clock, config_path, notes)
    status = StatusLine(pipe, enabled=not quiet, clock=clock)
    pacer = None if fast else Pacer()
    # everything built so far lives for the whole run: out of the collector's sight, a full
    # collection no longer walks it (measured here: 115-160 ms pauses, in the middle of IMU processing)
    gc.freeze()
    holdups = Holdups()
    naps = Coalescer(config.codec.coalesce_margin_ms * 1e-3)
    try:
        with _Stop() as stop:
            if frames is not None:
                _play(pipe, frames, pacer, status, stop, duration_s, vehicle, peers)
            else:
                with _loop_scheduling(config.codec, notes, quiet):
                    _live(pipe, link, logger, status, stop, duration_s, clock, vehicle, peers, naps, sleep, holdups)
    finally:
        summary = _run_summary(pipe, vehicle, status, link, logger, notes, naps, holdups)
        for closing in (*links, link, live, kernels):
            if closing is not None:
                closing.close()
    if log is None:
        summary.pop("log", None)
    return summary


def _start(config: ServiceConfig, kernels, source: str, baud: int | None, in_link, frames, out_links, outputs: list[str],
           log: str | None, foxglove: str | None, live, quiet: bool, info: dict, explicit: Iterable[str], clock,
           config_path: str | None, notes: list[str]) -> tuple:
    """What :func:`run` opens once its kernels are ready: (the source link, the output links, the
    peers, the live view, the logger, the pipeline, the vehicle client). A start refused here (an
    output link's port 0) closes what it opened, the background compile (``kernels``) first: its
    swap of every kernel for its plain Python would otherwise outlive the run in this process."""
    with contextlib.ExitStack() as unwind:
        _close_on_failure(unwind, kernels)
        link = open_link(source, baud) if in_link is None and frames is None else in_link
        _close_on_failure(unwind, link)
        if link is not None:
            _live_link(link, info, notes, quiet)
        links, peers = _output_links(link, out_links, outputs, source, baud, unwind)
        live, logger = _open_log(config, log, foxglove, live, quiet, info)
        _close_on_failure(unwind, live, logger)
        pipe, vehicle = _pipeline(config, logger, links, link, info.get("date"), explicit, clock, config_path)
        unwind.pop_all()
    return link, links, peers, live, logger, pipe, vehicle


@contextlib.contextmanager
def _loop_scheduling(codec, notes: list[str], quiet: bool):
    """A live loop's scheduling, as it was again afterwards: Python's switch interval
    (``codec.switch_interval_ms``) and, with ``codec.realtime_priority``, this thread under
    SCHED_FIFO at that priority (the threads it starts from now on inherit it: the log's
    writer); where that is not permitted, a note (and a line unless ``quiet``), the policy left."""
    switch_s = sys.getswitchinterval()
    sys.setswitchinterval(codec.switch_interval_ms * 1e-3)
    before = None
    if codec.realtime_priority:
        try:
            before = os.sched_getscheduler(0), os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(codec.realtime_priority))
        except (OSError, AttributeError) as exc:  # (AttributeError: no such call off Linux)
            before = None
            notes.append(f"codec.realtime_priority {codec.realtime_priority}: not applied "
                         f"({getattr(exc, 'strerror', None) or exc}; needs CAP_SYS_NICE): the normal policy")
            if not quiet:
                print(f"navsvc: {notes[-1]}", file=sys.stderr)
    try:
        yield
    finally:
        sys.setswitchinterval(switch_s)
        if before is not None:
            os.sched_setscheduler(0, before[0], before[1])


def _live_link(link, info: dict, notes: list[str], quiet: bool) -> None:
    """What a run on ``link`` logs of itself (:func:`_live_info`), and the note that the kernel
    granted its socket less buffer than asked, said at once."""
    info.update(_live_info())
    note = link.rcvbuf_note() if hasattr(link, "rcvbuf_note") else None
    if note:
        notes.append(note)
        if not quiet:
            print(f"navsvc: {note}", file=sys.stderr)


def _live_info() -> dict:
    """What a run on a link logs of itself: raw frames carry their receive time as MCAP publish
    time (the frames dropped too), and a live vehicle flies today, the magnetic model's date (a
    file or the emitter has its own date, or its own field), so that the replay computes the same
    numbers."""
    return {"rx_times": "publish_time", "date": time.strftime("%Y-%m-%d", time.gmtime())}


def _pipeline(config: ServiceConfig, logger, links: list, link, date: str | None, explicit: Iterable[str], clock,
              config_path: str | None):
    """The run's Pipeline, sending to every link in ``links``, and the client of the vehicle on
    the source ``link`` (None: nothing to ask) with its parameter server."""
    from .io.vehicle import VehicleClient

    def send(frame: bytes) -> None:
        for lk in links:
            lk.send(frame)

    pipe = Pipeline(config, logger, send if links else None)
    if date is not None:
        pipe.set_date(decimal_year(date))
    vehicle = VehicleClient(pipe, link.send if link is not None else None, explicit, clock)
    vehicle.param_server = _param_server(config, pipe, config_path)
    if link is not None:
        pipe.listener = vehicle.on_decoded
        pipe.hold = vehicle.hold
    # signed output must carry timestamps near the peers' clocks; the filter never sees this
    pipe.encoder.unix_offset_us = time.time_ns() // 1000
    return pipe, vehicle


def _frames_source(link, source: str, scenario: str, seed: int, duration_s: float | None, quiet: bool,
                   info: dict, notes: list[str]) -> tuple[Iterator[tuple[int, bytes]] | None, float | None]:
    """The frames of a source that is not a link (the emitter's ``scenario``, or a file), None
    for a link; and the run's length (a scenario's own where none is given). What the emitter
    says of its run goes into ``info``, a note on the length into ``notes``."""
    if link is None and source == "sim":
        duration_s, note = _scenario_length(scenario, duration_s)
        if note:
            notes.append(note)
            if not quiet:
                print(f"navsvc: {note}", file=sys.stderr)
        frames, extra = sim_frames(scenario, seed)
        info.update(extra)
        return frames, duration_s
    if link is None and _is_file_source(source):
        return file_frames(source), duration_s
    return None, duration_s


def _close_on_failure(unwind: contextlib.ExitStack, *opened) -> None:
    """Have ``unwind`` close each of ``opened`` (None: nothing opened) if the run's start fails."""
    for thing in opened:
        if thing is not None:
            unwind.callback(thing.close)


def _output_links(link, out_links, outputs: list[str], source: str, baud: int | None, unwind) -> tuple[list, list]:
    """Every link the output goes to (the source's link first, if it is one), and the output
    links whose requests we answer (a write-only one, such as a test's recorder, has none). An
    output with the source's connection string is the source's link. Each link opened here is
    closed by ``unwind`` (an ExitStack) if the start fails."""
    if out_links is not None:
        links = list(out_links)
    else:
        links = []
        for o in dict.fromkeys(outputs):
            links.append(link if link is not None and o == source else open_link(o, baud))
            if links[-1] is not link:
                _close_on_failure(unwind, links[-1])
    peers = [lk for lk in links if lk is not link and hasattr(lk, "recv")]
    if link is not None and link not in links:
        links.insert(0, link)
    return links, peers


def _open_log(config: ServiceConfig, log: str | None, foxglove: str | None, live, quiet: bool, info: dict):
    """The Foxglove live view (``live``, or one served at ``foxglove``) and the logger, each None
    where not asked for; the live view is fed by the logger, which without a log writes to nowhere."""
    if live is None and foxglove is not None:
        from .io.foxglove_live import FoxgloveLive, parse_address
        live = FoxgloveLive(*parse_address(foxglove), quiet=quiet)
        if not quiet:
            print(f"navsvc: Foxglove live view on {live.url} (Foxglove: Open connection, Foxglove WebSocket)",
                  file=sys.stderr)
    logger = None
    if log is not None or live is not None:
        meta = run_metadata(to_dict(config), **info)
        logger = McapLogger.from_config(log if log is not None else os.devnull, config.log, meta, mirror=live)
        if not quiet:
            print(f"navsvc {__version__}: logging to {logger.path}", file=sys.stderr)
    return live, logger


def _play(pipe: Pipeline, frames, pacer, status: StatusLine, stop: _Stop, duration_s: float | None,
          vehicle, peers) -> None:
    """Feed a file's or the emitter's frames (paced unless ``pacer`` is None) until they end,
    ``duration_s`` of data passed, or a stop; the output links' requests answered every 20 ms."""
    end_us = None
    next_peer_poll = 0.0
    for t, frame in frames:
        if pacer is not None:
            pacer.wait(t)
        pipe.feed(frame, "in")
        status.tick()
        if peers and time.monotonic() >= next_peer_poll:
            next_peer_poll = time.monotonic() + 0.02
            _poll_peers(peers, vehicle)
        if end_us is None and duration_s is not None and pipe.first_us is not None:
            end_us = pipe.first_us + int(duration_s * 1e6)
        if stop.requested or (end_us is not None and pipe.now_us >= end_us):
            break


def _run_summary(pipe: Pipeline, vehicle, status: StatusLine, link, logger, notes: list[str],
                 naps: Coalescer, holdups: Holdups) -> dict:
    """The end of a run: the samples still held for the vehicle's parameters fed (not lost), the
    last status line, and the summary, with the source link's rejections, the notes, the naps, what
    held the loop up and the log's figures; written to the log as ``/navsvc/summary``, and the log
    closed."""
    holdups.close()
    vehicle.finish()
    status.tick(force=True)
    status.end()
    summary = pipe.summary()
    if link is not None:
        drops = link.socket_drops() if hasattr(link, "socket_drops") else None
        if drops:
            link.counts["socket_drops"] = max(drops, link.counts["socket_drops"])
        for k, v in getattr(link, "counts", {}).items():
            if k in LINK_REJECTIONS and v:
                summary["rejected"][f"link:{k}"] = v
        if getattr(link, "rcvbuf_bytes", None):
            summary["link"] = {"rcvbuf_bytes": link.rcvbuf_bytes, "batches": link.batches}
    if notes:
        summary["notes"] = notes
    if naps.naps:
        # (wall time the live loop slept between outputs, the frames left in the link)
        summary["naps"] = {"count": naps.naps, "s": round(naps.napped_s, 3)}
    summary.update(holdups.summary())  # (wall time: the loop's collections and slowest turns)
    if logger is not None:
        # how long logging held the loop up at worst (wall time; a live run's own figure)
        summary["log_chunk_close_max_ms"] = round(logger.chunk_close_max_ms, 3)
        logger.json("/navsvc/summary", pipe.now_us, summary, "navsvc.Summary", {"type": "object"})
        logger.close()
        summary["log_failures"] = logger.failures
        if logger.dropped_messages:
            summary["log_dropped_messages"] = logger.dropped_messages
        if logger.stopped:
            summary["log_stopped"] = logger.last_error or "stopped"
    return summary


def _param_server(config: ServiceConfig, pipe: Pipeline, config_path: str | None):
    """navsvc's own MAVLink parameters for a run: echoes to every link, texts as the pipeline's."""
    from .io.mavparams import ParamServer

    def say(name: str, text: str, severity: int) -> None:
        pipe.text(f"param {name}", severity, text, pipe.now_us)
    return ParamServer(config, pipe.encoder, path=config_path, send_all=lambda f: pipe._emit([f]), say=say)


# link counts that are input lost (shown with the rejections)
LINK_REJECTIONS = ("socket_drops", "truncated_datagrams")


def _live(pipe: Pipeline, link, logger, status: StatusLine, stop: _Stop, duration_s: float | None,
          clock, vehicle, peers, naps: Coalescer, sleep, holdups: Holdups) -> None:
    """The loop on a link: every chunk stamped with its receive time (the kernel's, where the
    link gives it on this loop's clock; else when it was read), the vehicle client's requests,
    the peers' requests answered, and health by the wall clock while the vehicle is silent.
    Between outputs it naps and reads what came meanwhile together."""
    start = last_flush = last_data = clock()
    samples = -1
    datagrams = getattr(link, "datagrams", False)
    name = link.name
    # a link's receive times are time.monotonic's: a loop on another clock (a test's) keeps its own
    kernel_times = clock is time.monotonic and hasattr(link, "rx_times")
    guard = _flood_guard(pipe, link) if datagrams else None
    filtered = guard is not None and not getattr(link, "batches", False)  # else the link asks it per batch
    if logger is not None:
        logger.defer()  # the log's chunk closes wait until what a frame caused has been sent
    while not stop.requested and not link.eof:
        chunks = link.recv(0.02 if peers else 0.1)
        now = clock()
        turn = holdups.turn_start()
        rx_us = int(now * 1e6)
        stamps = [int(t * 1e6) for t in link.rx_times] if kernel_times and len(link.rx_times) == len(chunks) \
            else [rx_us] * len(chunks)
        if filtered and chunks:
            chunks, stamps = guard.chunks(chunks, stamps)
        for i, chunk in enumerate(chunks):
            pipe.feed(chunk, name, stamps[i])
            if datagrams:
                # a datagram is whole: its tail is garbage, never the start of the next one's frame
                pipe.decoder.flush(name)
        vehicle.poll()
        _poll_peers(peers, vehicle)
        if pipe.counts["samples"] != samples:
            samples, last_data = pipe.counts["samples"], now
        silent = now - last_data
        pipe.idle(int(silent * 1e6))
        status.silent_s = silent
        status.tick()
        if logger is not None:
            if now - last_flush > 1.0:
                # log time stands still while the source is silent: flush by wall time
                logger.flush()
                last_flush = now
            else:
                logger.idle()
        holdups.turn_end(turn, None if pipe.first_us is None else pipe.now_us - pipe.first_us)
        if duration_s is not None and pipe.first_us is not None and \
                pipe.now_us - pipe.first_us >= duration_s * 1e6:
            break
        # a source silent for as long as the run was to last has ended it (or one that never started)
        if duration_s is not None and (pipe.first_us is None and now - start > duration_s
                                       or pipe.first_us is not None and silent > max(5.0, duration_s)):
            break
        if chunks and pipe.first_us is not None:
            before = clock()
            nap = naps.nap_s(before, pipe.now_us, pipe.next_output_us())
            if nap:
                sleep(nap)
                naps.woke(max(0.0, clock() - before - nap))


def _flood_guard(pipe: Pipeline, link):
    """The budgets of the senders on a datagram ``link`` (:mod:`navsvc.io.floodguard`), given to the
    link where it reads in batches; the loop's to apply otherwise."""
    from .io.floodguard import FloodGuard
    codec = pipe.config.codec
    guard = FloodGuard(pipe.decoder, codec.flood_rate_hz, codec.flood_burst_s,
                       lambda kind, text: pipe.text(kind, _WARNING, text, pipe.now_us), codec.flood_other_rate_hz)
    if getattr(link, "batches", False):
        link.admit = guard.admit
    return guard


def _poll_peers(peers, vehicle) -> None:
    """Requests that came by the output links, answered there."""
    for lk in peers:
        for chunk in lk.recv(0.0):
            vehicle.peer_frames(chunk, lk)


def run_command(args) -> int:
    # --sysid/--compid are codec.own_sysid/own_compid, --log-max-mb log.max_mb; a --set of those still wins
    ids = [f"codec.own_{k}={v}" for k, v in (("sysid", getattr(args, "sysid", None)),
                                            ("compid", getattr(args, "compid", None))) if v is not None]
    if getattr(args, "log_max_mb", None) is not None:
        ids.append(f"log.max_mb={args.log_max_mb}")
    overrides = [*ids, *args.set]
    config = load_config(args.config, overrides)
    log = None if args.no_log else args.log
    summary = run(config, source=args.source, scenario=args.scenario, seed=args.seed, outputs=args.out,
                  log=log, duration_s=args.duration, fast=args.fast, quiet=args.quiet, overrides=overrides,
                  baud=getattr(args, "baudrate", None), foxglove=getattr(args, "foxglove", None),
                  explicit=explicit_keys(args.config, overrides), config_path=args.config)
    print(format_summary(summary))
    if summary.get("log_stopped"):
        print(f"navsvc: the log stopped ({summary['log_stopped']}): navigation ran on, the log is "
              "cut short", file=sys.stderr)
        return 1
    if summary["messages_in"] == 0 and args.source != "sim":
        print(f"navsvc: {args.source}: {_nothing_received(args.source, args.duration)}", file=sys.stderr)
        return 1
    return 0


def _nothing_received(source: str, duration_s: float | None) -> str:
    """What a run that received nothing says of its source: a file held no frames, a link sent none."""
    if _is_file_source(source):
        return "no MAVLink frames in it"
    return "no MAVLink frames received" + (f" in {duration_s:g} s" if duration_s else "") + \
        " (is the vehicle sending to this address, and is it the right one?)"


def config_command(args) -> int:
    """Print the configuration in force (the defaults, a file or a run's log, with overrides) as
    commented TOML, once every check has passed."""
    from .config import to_toml
    path, base = args.config, None
    if path and Path(path).suffix.lower() == ".mcap" and Path(path).is_file():
        from .settings import recorded_config
        path, base = None, recorded_config(Path(args.config))
        if base is None:
            raise UsageError(f"{args.config}: holds no recorded configuration")
    print(to_toml(ServiceConfig, load_config(path, args.set, base=base)), end="")
    return 0
