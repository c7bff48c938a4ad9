"""A live vehicle link: what navsvc asks the vehicle, and what it answers its peers.

:class:`VehicleClient` runs beside the :class:`~navsvc.service.Pipeline` in a
live run (never in a replay or on a file source: it reads the wall clock).
It sees every frame the pipeline accepted from the vehicle's link
(``Pipeline.listener``) and, from :meth:`VehicleClient.poll`, acts on the wall
clock:

Stream requests (``codec.request_streams``)
    Once the vehicle's autopilot is heard (a HEARTBEAT with an autopilot type),
    it is asked for its IMU message (the configured one; else HIGHRES_IMU from
    PX4 and RAW_IMU from others) and GPS_RAW_INT at ``codec.request_imu_hz`` /
    ``request_gps_hz`` with MAV_CMD_SET_MESSAGE_INTERVAL. A request the
    autopilot does not ACK as accepted within a second is followed by
    REQUEST_DATA_STREAM (RAW_SENSORS / EXTENDED_STATUS, older ArduPilot). The
    rates are measured over each second; while one is under 80 % of the rate
    asked the requests are repeated, every second for 5 s, then every 10 s,
    and a warning (STATUSTEXT, the status line, the log) says what came. No
    IMU for 2 s: a warning too. Once the IMU has come at its rate, a step in
    its own sample times of ``PULLED_STEPS`` periods asked means someone else
    pulled the rate down (a router's REQUEST_DATA_STREAM, as MAVProxy sends
    every 15 s unless ``--streamrate=-1``; ArduPilot obeys it) or frames were
    lost: the request is repeated at the next poll, counted
    ``stream_reasserted``, and a warning says so. The IMU's own sample times
    also tell a vehicle that sends less from frames lost on the way (a router
    that cannot keep up, such as MAVProxy on a busy computer, or a radio):
    their period (the steps of one period: the median of those within 1.5x
    the smallest) is the vehicle's rate; where it is the rate asked and fewer
    samples came, the difference is counted ``imu_lost_upstream`` and the
    warning names the path, not the vehicle.

Parameters (``codec.read_params``)
    PARAM_REQUEST_READ of every name :mod:`navsvc.io.vehicleparams` reads
    (the PX4 ones from PX4, the others from anyone else), unanswered names
    asked once more after a second. The filter's configuration is fixed when
    it is built, so until the answers are in the IMU and GNSS samples are held
    back from it (:meth:`VehicleClient.hold`), for a bounded time: all names
    answered; or, after the second ask, 0.3 s without a new answer (an
    autopilot does not answer a name it does not have); or
    ``codec.param_wait_s`` after asking (or after the first sample, when no
    autopilot has been heard by then). :func:`~navsvc.io.vehicleparams.filter_settings` then turns
    the answers (and the held IMU's rate) into filter settings, a setting
    given explicitly (``--set``, ``--config``) winning, each checked as ``--set``
    is (:func:`~navsvc.io.vehicleparams.checked`): one the configuration refuses
    (``COMPASS_DEC`` NaN) is left out, counted ``vehicle_param_refused`` and
    logged with the reason, never fatal; the filter is built
    with them and given the held samples in order, so it starts as if it had
    been told from the first sample. Answers after that are not used. What
    was read and what was applied go to the log (``/navsvc/vehicle``) and a
    STATUSTEXT. (A replay of the live log starts from the recorded
    configuration: give it the applied settings with ``--set``.)

Requests from peers (every link)
    Every COMMAND_LONG or COMMAND_INT addressed to us gets a COMMAND_ACK;
    one addressed to every component of our system only when it asks of a
    message we send. MAV_CMD_REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN, HEARTBEAT,
    LOCAL_POSITION_NED, ODOMETRY, ESTIMATOR_STATUS, GPS_INPUT (the latest
    one), ATTITUDE, ATTITUDE_QUATERNION (of the latest solution) is answered
    with COMMAND_ACK and the message;
    MAV_CMD_SET_MESSAGE_INTERVAL for one of our outputs sets its rate
    (:meth:`~navsvc.io.codec.Encoder.set_interval`) if its sender may
    (``codec.stream_control``: by default the vehicle's autopilot on its
    link and anyone on an output link; with ``signing_key``, only signed
    frames), else MAV_RESULT_DENIED, counted ``stream_control_refused`` and
    logged; HEARTBEAT cannot be turned off (DENIED). Any other command, or
    a message we do not send, MAV_RESULT_UNSUPPORTED. The answer goes back
    on the link the request came by. REQUEST_DATA_STREAM changes none of
    our rates (a router's periodic one is meant for the autopilot). (The vehicle link's GPS_GLOBAL_ORIGIN request
    is the pipeline's own: it is in the log, and a replay answers it too.)
    PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET go to navsvc's own
    parameters (:mod:`navsvc.io.mavparams`).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Iterable

from pymavlink.dialects.v20 import common as mavlink2

from ..types import GnssFix, ImuSample, TruthSample
from . import vehicleparams
from .codec import Decoded, Decoder
from .mavparams import REQUESTS as PARAM_REQUESTS

_SET_MESSAGE_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
_REQUEST_MESSAGE = mavlink2.MAV_CMD_REQUEST_MESSAGE
_ACCEPTED, _TEMP_REJECTED, _UNSUPPORTED = (mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED,
                                           mavlink2.MAV_RESULT_UNSUPPORTED)
_DENIED = mavlink2.MAV_RESULT_DENIED
_COMMANDS = ("COMMAND_LONG", "COMMAND_INT")
_WARNING, _INFO = mavlink2.MAV_SEVERITY_WARNING, mavlink2.MAV_SEVERITY_INFO
_IMU_NAMES = ("RAW_IMU", "HIGHRES_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")
# REQUEST_DATA_STREAM groups of ArduPilot's: RAW_IMU is in RAW_SENSORS, GPS_RAW_INT in EXTENDED_STATUS
_DATA_STREAM = {"RAW_IMU": mavlink2.MAV_DATA_STREAM_RAW_SENSORS, "SCALED_IMU": mavlink2.MAV_DATA_STREAM_RAW_SENSORS,
                "SCALED_IMU2": mavlink2.MAV_DATA_STREAM_RAW_SENSORS,
                "SCALED_IMU3": mavlink2.MAV_DATA_STREAM_RAW_SENSORS,
                "GPS_RAW_INT": mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS}
_NAME_BY_ID = {cls.id: cls.msgname for cls in mavlink2.mavlink_map.values()}
_ID_BY_NAME = {name: msgid for msgid, name in _NAME_BY_ID.items()}
_ANSWERABLE = ("HEARTBEAT", "GPS_GLOBAL_ORIGIN", "LOCAL_POSITION_NED", "ODOMETRY", "ESTIMATOR_STATUS", "GPS_INPUT",
               "GLOBAL_POSITION_INT", "ATTITUDE", "ATTITUDE_QUATERNION")

RATE_OK = 0.8  # a stream at this fraction of the rate asked has arrived
FAST_RETRIES_S = 5.0  # repeat requests every second this long, then every SLOW_RETRY_S
SLOW_RETRY_S = 10.0
NO_IMU_S = 2.0
PULLED_STEPS = 4  # an IMU step of this many periods asked: the rate was pulled down (or frames lost)
POLL_S = 0.02


class _Stream:
    """One stream asked of the vehicle: its message, rate, and how the asking goes."""

    def __init__(self, name: str, hz: float):
        self.name, self.hz = name, hz
        self.first_ask: float | None = None
        self.next_ask = 0.0
        self.acked = False  # SET_MESSAGE_INTERVAL accepted
        self.legacy_sent = False
        self.rate_hz = 0.0  # measured over the last second
        self.ok = False
        self.warned = False
        self.count0 = 0
        self.last_us: int | None = None  # sample time of its latest sample (the IMU's)
        self.step_us = 0  # a step in its samples that says the rate was pulled down (0: none)
        self.steps: list[int] = []  # the IMU's steps in its own times over the rate's second
        self.own_hz = 0.0  # the rate those times say the vehicle sends at (0: not known)


def own_rate_hz(steps: list[int]) -> float:
    """The rate a stream was sent at, from the steps between the samples received (us, in the
    sender's own times): one period is the median of the steps within 1.5x the smallest (frames
    lost on the way make steps of several periods; a sender's jitter, steps a little apart);
    0 where there are fewer than 2 steps."""
    if len(steps) < 2:
        return 0.0
    least = min(steps)
    if least <= 0:
        return 0.0
    return 1e6 / statistics.median([d for d in steps if d <= 1.5 * least])


class VehicleClient:
    """Stream requests, the parameter client and the request answerer of one live run.

    Parameters
    ----------
    pipe : navsvc.service.Pipeline
        The pipeline of the run (its encoder, filter, logger, counts).
    to_vehicle : callable or None
        Sends one frame on the vehicle's link; None when the source is not a link (the
        emitter, a file): then it only answers peers.
    explicit : iterable of str
        Configuration keys given explicitly (``filter.gps.latency_s``): the vehicle's
        parameters do not override them.
    clock : callable
        Wall clock in seconds (monotonic).
    """

    def __init__(self, pipe, to_vehicle: Callable[[bytes], None], explicit: Iterable[str] = (),
                 clock: Callable[[], float] = time.monotonic):
        self.pipe = pipe
        self.cfg = pipe.config.codec
        self._to_vehicle = to_vehicle
        self._explicit = set(explicit)
        self._clock = clock
        self._own = (self.cfg.own_sysid, self.cfg.own_compid)
        self.target: tuple[int, int] | None = None
        self.autopilot: int | None = None
        self.streams: list[_Stream] = []
        self._last_poll = -1.0
        self._last_window = None
        self._last_imu_wall: float | None = None
        self._imu_count = 0
        self._no_imu_warned = False
        self._start = clock()
        # parameters
        self.params: dict[str, float] = {}
        self._asked: tuple[str, ...] = ()
        self._param_first_ask: float | None = None
        self._param_retried = False
        self._last_answer = 0.0
        self.params_done = not self.cfg.read_params or to_vehicle is None  # no vehicle link: no one to ask
        self.applied: dict[str, object] | None = None
        self._held: list = []  # samples held back from the filter until the parameters are in
        self._first_held = 0.0
        self.notes: dict[str, str] = {}  # status-line notes by topic
        self._peer_decoder: Decoder | None = None
        self.answered = 0
        self.param_server = None  # navsvc's own parameters (navsvc.io.mavparams.ParamServer), set by the run

    # --- frames from the vehicle's link (Pipeline.listener) ---------------------------------

    def hold(self, s) -> bool:
        """Whether sample ``s`` is held back from the filter (Pipeline.hold): every sample while
        the vehicle's parameters are awaited (truth too: a sample let by would move the
        pipeline's time past the held ones)."""
        if self.params_done or not isinstance(s, (ImuSample, GnssFix, TruthSample)):
            return False
        if not self._held:
            self._first_held = self._clock()  # the wait for an autopilot counts from the first sample
        self._held.append(s)
        return True

    def on_decoded(self, d: Decoded) -> None:
        s = d.sample
        if s is not None:
            if isinstance(s, ImuSample):
                self._imu_count += 1
                self._last_imu_wall = None  # stamped at the next poll (one clock read per poll)
                if self.streams and d.msg_type == self.streams[0].name:
                    self._imu_step(self.streams[0], s)
            return
        t = d.msg_type
        if t == "HEARTBEAT" and self.target is None:
            self._heartbeat(d)
        elif t == "PARAM_VALUE":
            self._param_value(d)
        elif t == "COMMAND_ACK":
            self._command_ack(d)
        elif t in _COMMANDS and d.request is None:
            self.answer(d, None)
        elif t in PARAM_REQUESTS and self.param_server is not None:
            self.param_server.handle(d, self._send)

    def _heartbeat(self, d: Decoded) -> None:
        m = d.message()
        if m is None or m.autopilot == mavlink2.MAV_AUTOPILOT_INVALID or m.type == mavlink2.MAV_TYPE_GCS:
            return
        want = self.cfg.vehicle_sysid
        if (want and d.sysid != want) or (self.cfg.vehicle_compid and d.compid != self.cfg.vehicle_compid):
            return
        self.target = (d.sysid, d.compid)
        self.autopilot = m.autopilot
        px4 = m.autopilot == mavlink2.MAV_AUTOPILOT_PX4
        if self.cfg.request_streams:
            imu = self.cfg.imu_stream if self.cfg.imu_stream != "auto" else ("HIGHRES_IMU" if px4 else "RAW_IMU")
            self.streams = [_Stream(imu, self.cfg.request_imu_hz),
                            _Stream("GPS_RAW_INT", self.cfg.request_gps_hz)]
        if self.cfg.read_params:
            self._asked = tuple(n for n in vehicleparams.PARAM_NAMES if n.startswith("EKF2_") == px4)

    def _param_value(self, d: Decoded) -> None:
        if self.target is None or d.sysid != self.target[0]:
            return
        m = d.message()
        if m is None:
            return
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
        if name in self._asked and not self.params_done:
            self.params[name] = float(m.param_value)
            self._last_answer = self._clock()
            if all(n in self.params for n in self._asked):
                self._finish_params()

    def _command_ack(self, d: Decoded) -> None:
        m = d.message()
        if m is None or m.command != _SET_MESSAGE_INTERVAL or m.result != _ACCEPTED:
            return
        for st in self.streams:  # the ACK does not say which message: the first one waiting
            if not st.acked and st.first_ask is not None:
                st.acked = True
                break

    def finish(self) -> None:
        """The link has ended: whatever was read is used, and the held samples go to the filter."""
        if not self.params_done:
            self._finish_params()

    # --- the wall-clock side ---------------------------------------------------------------

    def poll(self) -> None:
        """Requests, rate checks, the parameter deadline: call often (it returns at once
        unless POLL_S has passed)."""
        now = self._clock()
        if now - self._last_poll < POLL_S:
            return
        self._last_poll = now
        if self._last_imu_wall is None and self._imu_count:
            self._last_imu_wall = now
        self._check_imu(now)
        if self.target is None:
            if not self.params_done and self._held and now - self._first_held >= self.cfg.param_wait_s:
                self._finish_params()  # samples, but no autopilot heard: nobody to ask
            return
        if self._last_window is None:
            self._last_window = now
            for st in self.streams:
                st.count0 = self._count(st.name)
        elif now - self._last_window >= 1.0:
            dt = now - self._last_window
            self._last_window = now
            for st in self.streams:
                c = self._count(st.name)
                st.rate_hz, st.count0 = (c - st.count0) / dt, c
                st.own_hz, st.steps = own_rate_hz(st.steps), []
                self._lost_upstream(st, dt)
                self._rate_checked(st, now)
        for st in self.streams:
            if st.step_us:
                self._reassert(st, now)
            if not st.ok and now >= st.next_ask:
                self._ask_stream(st, now)
        if not self.params_done:
            self._params(now)

    def _count(self, name: str) -> int:
        return self.pipe.decoder.counts[name]

    def _check_imu(self, now: float) -> None:
        last = self._last_imu_wall if self._last_imu_wall is not None else self._start
        if now - last >= NO_IMU_S:
            if not self._no_imu_warned:
                self._no_imu_warned = True
                what = f"no IMU data for {now - last:.0f} s"
                self.notes["imu"] = what
                self._say(what, _WARNING)
        elif self._no_imu_warned:
            self._no_imu_warned = False
            self.notes.pop("imu", None)
            self._say("IMU data back", _INFO)
        self.pipe.note = "  ".join(self.notes.values())

    def _imu_step(self, st: _Stream, s: ImuSample) -> None:
        """A step of ``PULLED_STEPS`` periods asked in the IMU's own times, once the stream had come
        at its rate: someone else (a router's REQUEST_DATA_STREAM) has pulled it down, or frames
        were lost. Asked again at the next poll, not at the end of the rate's second."""
        if s.sensor_id != self.pipe.decoder.imu_sensor:
            return
        last, st.last_us = st.last_us, s.time_us
        if last is not None:
            st.steps.append(s.time_us - last)
        if last is not None and st.ok and s.time_us - last > PULLED_STEPS * 1e6 / st.hz:
            st.ok = False
            st.step_us = s.time_us - last

    def _reassert(self, st: _Stream, now: float) -> None:
        """Ask again at once for a stream whose rate fell behind navsvc's back, and say so."""
        step_ms, st.step_us = st.step_us / 1000, 0
        st.first_ask, st.next_ask, st.acked, st.legacy_sent, st.warned = None, now, False, False, False
        self.pipe.counts["stream_reasserted"] += 1
        self._say(f"{st.name} step {step_ms:.0f} ms, asked {st.hz:g} Hz again", _WARNING)

    def _lost_upstream(self, st: _Stream, dt: float) -> None:
        """Samples of the second just ended that the vehicle sent at the rate asked but that did
        not come (its own times say the rate: see :func:`own_rate_hz`), counted."""
        if st.own_hz >= RATE_OK * st.hz and st.rate_hz < RATE_OK * st.own_hz:
            self.pipe.counts["imu_lost_upstream"] += round((st.own_hz - st.rate_hz) * dt)

    def _rate_checked(self, st: _Stream, now: float) -> None:
        ok = st.rate_hz >= RATE_OK * st.hz
        if ok and not st.ok and st.warned:
            self.notes.pop(st.name, None)
            self._say(f"{st.name} at {st.rate_hz:.0f} Hz as asked", _INFO)
        if not ok and st.ok:  # it stopped (an autopilot reboot): ask again
            st.first_ask, st.next_ask, st.acked, st.legacy_sent, st.warned = None, now, False, False, False
        st.ok = ok
        if ok:
            st.warned = False
        elif st.first_ask is not None and now - st.first_ask >= FAST_RETRIES_S and not st.warned:
            st.warned = True
            what = f"{st.name} {st.rate_hz:.0f} Hz, asked {st.hz:g}"
            if st.own_hz >= RATE_OK * st.hz:  # the vehicle sends as asked: the path loses them
                what += f": {1 - st.rate_hz / st.own_hz:.0%} lost on the way"
            self.notes[st.name] = what
            self._say(what, _WARNING)

    def _ask_stream(self, st: _Stream, now: float) -> None:
        sysid, compid = self.target
        if st.first_ask is None:
            st.first_ask = now
        msgid = _ID_BY_NAME[st.name]
        enc = self.pipe.encoder
        t = self.pipe.now_us
        self._send(enc.pack_fields("COMMAND_LONG", t, target_system=sysid, target_component=compid,
                                   command=_SET_MESSAGE_INTERVAL, param1=float(msgid),
                                   param2=float(round(1e6 / st.hz))))
        if st.legacy_sent or (not st.acked and now > st.first_ask and st.name in _DATA_STREAM):
            # no ACK to SET_MESSAGE_INTERVAL: an older firmware's stream groups
            st.legacy_sent = True
            self._send(enc.pack_fields("REQUEST_DATA_STREAM", t, target_system=sysid, target_component=compid,
                                       req_stream_id=_DATA_STREAM[st.name],
                                       req_message_rate=max(1, int(round(st.hz))), start_stop=1))
        waited = now - st.first_ask
        st.next_ask = now + (1.0 if waited < FAST_RETRIES_S else SLOW_RETRY_S)

    def _params(self, now: float) -> None:
        sysid, compid = self.target
        enc, t = self.pipe.encoder, self.pipe.now_us
        if self._param_first_ask is None:
            self._param_first_ask = now
            for name in self._asked:
                self._send(enc.pack_fields("PARAM_REQUEST_READ", t, target_system=sysid, target_component=compid,
                                           param_id=name, param_index=-1))
            return
        waited = now - self._param_first_ask
        missing = [n for n in self._asked if n not in self.params]
        if missing and waited >= 1.0 and not self._param_retried:
            self._param_retried = True
            self._last_answer = now
            for name in missing:
                self._send(enc.pack_fields("PARAM_REQUEST_READ", t, target_system=sysid, target_component=compid,
                                           param_id=name, param_index=-1))
            return
        quiet = self._param_retried and now - self._last_answer >= 0.3
        if quiet or waited >= self.cfg.param_wait_s:
            self._finish_params()

    # --- applying what the vehicle said ----------------------------------------------------

    def _imu_rate_hz(self) -> float | None:
        """The held IMU's rate, of its first sensor alone: a second IMU's samples at the same
        times (ArduPilot's two, one a lane each) are not a faster one."""
        imu = [s for s in self._held if isinstance(s, ImuSample)]
        times = [s.time_us for s in imu if s.sensor_id == imu[0].sensor_id] if imu else []
        steps = [b - a for a, b in zip(times, times[1:]) if b > a]
        if not steps:
            return None
        return 1e6 / statistics.median(steps)

    def _finish_params(self) -> None:
        """Build the filter with what the vehicle said, then give it the samples held back."""
        from ..config import format_override, to_dict
        from ..settings import load_config

        self.params_done = True
        pipe = self.pipe
        if pipe.hold == self.hold:
            pipe.hold = None  # nothing more to hold: no call per sample from here on
        said = vehicleparams.filter_settings(self.params, self._imu_rate_hz(), autopilot=self.autopilot)
        told = {f"filter.{k}": v for k, v in said.items()}
        settings = {k: v for k, v in told.items() if k not in self._explicit}
        kept_explicit = sorted(k for k in told if k in self._explicit)
        base = to_dict(pipe.config)
        settings, refused = vehicleparams.checked(settings, lambda o: load_config(None, o, base=base))
        self._refused(refused)
        if settings:
            config = load_config(None, [format_override(k, v) for k, v in settings.items()], base=base)
            pipe.config = config
            old = pipe.nav
            pipe.new_navigator(config.filter)  # it has seen no sample yet: they were held
            pipe.nav.set_vehicle(old.vehicle)  # what the source said it is, if anyone told the old one
        self.applied = settings
        held, self._held = self._held, []
        record = {"params": self.params, "asked": list(self._asked),
                  "settings": {k: _plain(v) for k, v in told.items()}, "explicit_kept": kept_explicit,
                  "applied": {k: _plain(v) for k, v in settings.items()}, "refused": refused,
                  "held_samples": len(held)}
        if pipe.logger is not None:
            pipe.logger.json("/navsvc/vehicle", pipe.now_us, record, "navsvc.Vehicle", {"type": "object"})
        if self._asked:
            lat, arm = (told.get(k) if k not in refused else None
                        for k in ("filter.gps.latency_s", "filter.gps.lever_arm_b"))
            said = [f"params {len(self.params)}/{len(self._asked)}:"]
            if lat is not None:
                said.append(f"lag {lat * 1000:.0f} ms")
            if arm is not None:
                said.append("arm " + ",".join(f"{a:.2g}" for a in arm))
            said.append("used" if settings else "nothing to use")
            self._say(" ".join(said), _INFO)  # 50 bytes at most: "params 20/23: lag 200 ms arm 0.2,0,-0.1 used"
            if refused:  # "params: 1 refused, align.mag_declination_rad"
                self._say(f"params: {len(refused)} refused, {next(iter(refused)).removeprefix('filter.')}",
                          _WARNING)
        latest = pipe.now_us
        for s in held:  # each on its own time, as it would have gone (status, HEARTBEAT grids)
            if pipe.first_us is None:  # the data began with the first held (duration, outage windows)
                pipe.first_us = s.time_us
            pipe.now_us = s.time_us
            pipe.on_sample(s)
        pipe.now_us = max(latest, pipe.now_us)

    def _refused(self, refused: dict[str, str]) -> None:
        """Settings the vehicle's parameters told that the configuration refuses: counted
        (``vehicle_param_refused``), each in the log with its reason; never fatal."""
        pipe = self.pipe
        for key, why in refused.items():
            pipe.counts["vehicle_param_refused"] += 1
            if pipe.logger is not None:
                pipe.logger.text(pipe.now_us, "WARNING", f"vehicle parameters: {key} refused ({why})")

    # --- answering peers -------------------------------------------------------------------

    def peer_frames(self, data: bytes, link) -> None:
        """Bytes from a peer on an output link: requests answered on that link."""
        if self._peer_decoder is None:
            self._peer_decoder = Decoder(self.pipe.config.codec)
        for d in self._peer_decoder.feed(data, link.name):
            pipe = self.pipe
            if pipe._log_decoded:
                pipe.logger.mavlink(pipe.now_us, d.frame, "in")
            if d.msg_type in _COMMANDS:
                self.answer(d, link)
            elif d.msg_type in PARAM_REQUESTS and self.param_server is not None:
                self.param_server.handle(d, lambda f: (link.send(f), self._counted(f)))

    def answer(self, d: Decoded, link) -> None:
        """A COMMAND_LONG or COMMAND_INT from a peer (``link`` None: the vehicle's link)."""
        m = d.message()
        if m is None:
            return
        if m.target_system not in (0, self._own[0]) or m.target_component not in (0, self._own[1]):
            return
        asks = m.command in (_REQUEST_MESSAGE, _SET_MESSAGE_INTERVAL)
        name = _NAME_BY_ID.get(int(m.param1)) if asks and math.isfinite(m.param1) else None
        ours = name in _ANSWERABLE
        if m.target_component == 0 and not ours:
            return  # for every component: the one that sends it answers
        enc, pipe, t = self.pipe.encoder, self.pipe, self.pipe.now_us
        frames = []
        if not asks:
            result = _UNSUPPORTED
        elif m.command == _SET_MESSAGE_INTERVAL:
            result = self._set_interval(d, link, name, m.param2) if ours else _UNSUPPORTED
        elif not ours:
            result = _UNSUPPORTED
        elif name == "HEARTBEAT":
            result, frames = _ACCEPTED, [enc.heartbeat_frame(t)]
        elif name == "GPS_GLOBAL_ORIGIN":
            if pipe.nav.origin is None:
                result = _TEMP_REJECTED
            else:
                result, frames = _ACCEPTED, [enc.origin(*pipe.nav.origin, t)]
        elif enc.latest(name) is not None:
            result, frames = _ACCEPTED, [enc.latest(name)]
        else:
            result = _TEMP_REJECTED  # not made yet (before alignment) or not enabled
        out = [enc.command_ack(m.command, result, d.sysid, d.compid, t), *frames]
        for f in out:
            if link is None:
                self._send(f)
            else:
                link.send(f)
                self._counted(f)
        self.answered += 1

    def may_control(self, d: Decoded, link) -> bool:
        """Whether the sender of ``d`` (by ``link``; None: the vehicle's) may change our output
        rates (``codec.stream_control``; with a signing key, a signed frame only)."""
        if self.cfg.signing_key and not d.signed:
            return False
        mode = self.cfg.stream_control
        vehicle = link is None and self.target is not None and d.sysid == self.target[0]
        return mode == "anyone" or (mode in ("vehicle", "vehicle_and_outputs") and vehicle) or \
            (mode in ("outputs", "vehicle_and_outputs") and link is not None)

    def _set_interval(self, d: Decoded, link, name: str, interval: float) -> int:
        """A SET_MESSAGE_INTERVAL for our output ``name``: its MAV_RESULT."""
        pipe = self.pipe
        us = int(interval) if math.isfinite(interval) and abs(interval) < 2**31 else None
        if us is None or (name == "HEARTBEAT" and us < 0) or not self.may_control(d, link):
            pipe.counts["stream_control_refused"] += 1
            if pipe.logger is not None:
                pipe.logger.text(pipe.now_us, "WARNING", f"{name} interval {interval:g} us from {d.sysid}/{d.compid} "
                                                         f"on {'the vehicle link' if link is None else link.name} "
                                                         "refused")
            return _DENIED
        if not pipe.encoder.set_interval(name, us):
            return _UNSUPPORTED
        if pipe.logger is not None:
            pipe.logger.text(pipe.now_us, "INFO", f"{name} interval set to {us} us by {d.sysid}/{d.compid}")
        return _ACCEPTED

    # --- sending ---------------------------------------------------------------------------

    def _send(self, frame: bytes) -> None:
        self._to_vehicle(frame)
        self._counted(frame)

    def _counted(self, frame: bytes) -> None:
        pipe = self.pipe
        pipe.counts["out"] += 1
        if pipe._log_raw:
            pipe.logger.raw(pipe.now_us, frame, "out")

    def _say(self, text: str, severity: int) -> None:
        """A STATUSTEXT to everyone (rate-limited as every text is), and the same line in the
        log; a warning is left to the pipeline's "no data from the vehicle" while the vehicle is
        silent altogether."""
        pipe = self.pipe
        if severity == _WARNING and pipe.first_us is not None and pipe.silent_us >= NO_IMU_S * 1e6:
            pipe.counts["statustext_suppressed"] += 1
            return
        pipe.text("vehicle: " + text.split(" ", 1)[0], severity, text, pipe.now_us)


def _plain(v):
    return list(v) if isinstance(v, tuple) else v
