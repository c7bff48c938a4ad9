"""The answering side of a played flight: a small autopilot that a companion can talk to.

:class:`Autopilot` answers what navsvc (or a ground station) asks a vehicle:

- PARAM_REQUEST_READ (by name or index) and PARAM_REQUEST_LIST with the log's
  parameters as PARAM_VALUE (REAL32); an unknown name gets no answer, as
  from ArduPilot;
- MAV_CMD_SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM (RAW_SENSORS: the IMU
  messages; EXTENDED_STATUS: GPS_RAW_INT; ALL: both): a message is then sent
  at most at that rate (the log's rate is the most it has), -1 / stop turns
  it off, 0 back to the log's rate; COMMAND_ACK accepted;
- MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION (and HEARTBEAT).

``kind`` is what it pretends to be in its HEARTBEAT: ``ardupilot``
(MAV_AUTOPILOT_ARDUPILOTMEGA) streams no IMU message until one is asked for,
as ArduPilot does not by default, and its flight starts when it is; ``px4``
and ``generic`` stream everything the log has from the start.

:func:`play` runs a :class:`~sitl.fromlog.LogFlight` on a link: the log's
timeline paced in real time (``speed`` times faster), or as fast as
possible, with HEARTBEAT every wall second and requests answered as they come.
"""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as mavlink2

_IMU_NAMES = ("RAW_IMU", "HIGHRES_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")
_STREAMS = {mavlink2.MAV_DATA_STREAM_RAW_SENSORS: _IMU_NAMES,
            mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS: ("GPS_RAW_INT",),
            mavlink2.MAV_DATA_STREAM_ALL: (*_IMU_NAMES, "GPS_RAW_INT")}
_AUTOPILOT = {"ardupilot": mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": mavlink2.MAV_AUTOPILOT_PX4,
              "generic": mavlink2.MAV_AUTOPILOT_GENERIC}
_NAME_BY_ID = {cls.id: cls.msgname for cls in mavlink2.mavlink_map.values()}
_OFF = -1


class Autopilot:
    """Answers requests; decides which of the log's frames go out."""

    def __init__(self, params: dict[str, float], kind: str = "generic", sysid: int = 1, compid: int = 1):
        if kind not in _AUTOPILOT:
            raise ValueError(f"autopilot kind {kind!r}: one of {', '.join(_AUTOPILOT)}")
        self.kind = kind
        self.sysid, self.compid = sysid, compid
        self._names = sorted(params)
        self._params = params
        self._mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        # message name -> interval in us (_OFF: not sent; absent: the log's rate)
        self.intervals: dict[str, int] = {n: _OFF for n in _IMU_NAMES} if kind == "ardupilot" else {}
        self._due: dict[str, tuple[int, int]] = {}  # message name -> (its next frame's time, for which interval)
        self.counts: dict[str, int] = {}

    @property
    def imu_asked(self) -> bool:
        """Whether an IMU message is streamed (an ArduPilot starts none by itself)."""
        return any(self.intervals.get(n, 0) != _OFF for n in _IMU_NAMES)

    def wants(self, name: str, time_us: int) -> bool:
        """Whether the log's ``name`` frame at ``time_us`` goes out (the rates asked)."""
        iv = self.intervals.get(name)
        if iv is None or iv == 0:
            return True
        if iv == _OFF:
            return False
        # each frame is due one interval after the last one was due, not after it was sent, as an
        # autopilot's stream scheduler keeps its rate: a log at 250 Hz asked for 200 Hz sends four
        # frames in five (from the last sent, every second one: 125 Hz); a 10 % slack keeps a log
        # rate just at the rate asked from being halved by jitter; after a gap, or once another
        # rate is asked, the schedule starts again at the next frame
        due, for_iv = self._due.get(name, (None, None))
        if for_iv != iv:
            due = None
        if due is not None and time_us < due - iv // 10:
            return False
        self._due[name] = (time_us + iv if due is None or time_us - due >= iv else due + iv, iv)
        return True

    def _pack(self, msg) -> bytes:
        frame = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) % 256
        self.counts[msg.get_type()] = self.counts.get(msg.get_type(), 0) + 1
        return frame

    def heartbeat(self) -> bytes:
        return self._pack(mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, _AUTOPILOT[self.kind], 0, 0, mavlink2.MAV_STATE_ACTIVE, 3))

    def handle(self, data: bytes) -> list[bytes]:
        """Bytes from a peer: the frames that answer them."""
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed input even when robust
            return []
        out: list[bytes] = []
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA" or getattr(m, "target_system", self.sysid) not in (0, self.sysid):
                continue
            if getattr(m, "target_component", self.compid) not in (0, self.compid):
                continue
            if t == "PARAM_REQUEST_READ":
                out += self._param_read(m)
            elif t == "PARAM_REQUEST_LIST":
                out += [self._param_value(i) for i in range(len(self._names))]
            elif t == "REQUEST_DATA_STREAM":
                for name in _STREAMS.get(m.req_stream_id, ()):
                    self.intervals[name] = int(1e6 / m.req_message_rate) if m.start_stop and m.req_message_rate \
                        else _OFF
            elif t == "COMMAND_LONG":
                out += self._command(m)
        return out

    def _param_read(self, m) -> list[bytes]:
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
        if m.param_index >= 0:
            return [self._param_value(m.param_index)] if m.param_index < len(self._names) else []
        if name not in self._params:
            return []
        return [self._param_value(self._names.index(name))]

    def _param_value(self, index: int) -> bytes:
        name = self._names[index]
        return self._pack(mavlink2.MAVLink_param_value_message(
            name.encode(), float(self._params[name]), mavlink2.MAV_PARAM_TYPE_REAL32, len(self._names), index))

    def _command(self, m) -> list[bytes]:
        cmd = m.command
        if cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _NAME_BY_ID.get(int(m.param1))
            if name is None:
                return [self._ack(cmd, mavlink2.MAV_RESULT_DENIED, m)]
            iv = int(m.param2)
            if iv == 0:
                self.intervals.pop(name, None)
                if self.kind == "ardupilot" and name in _IMU_NAMES:
                    self.intervals[name] = _OFF
            else:
                self.intervals[name] = _OFF if iv < 0 else iv
            return [self._ack(cmd, mavlink2.MAV_RESULT_ACCEPTED, m)]
        if cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            wanted = int(m.param1)
            if wanted == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                caps = mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                version = self._pack(mavlink2.MAVLink_autopilot_version_message(
                    caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18))
                return [self._ack(cmd, mavlink2.MAV_RESULT_ACCEPTED, m), version]
            if wanted == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
                return [self._ack(cmd, mavlink2.MAV_RESULT_ACCEPTED, m), self.heartbeat()]
            return [self._ack(cmd, mavlink2.MAV_RESULT_UNSUPPORTED, m)]
        if m.target_component == self.compid:
            return [self._ack(cmd, mavlink2.MAV_RESULT_UNSUPPORTED, m)]
        return []

    def _ack(self, cmd: int, result: int, m) -> bytes:
        return self._pack(mavlink2.MAVLink_command_ack_message(cmd, result, 0, 0, m.get_srcSystem(),
                                                               m.get_srcComponent()))


def play(flight, link, autopilot: Autopilot, *, speed: float = 1.0, fast: bool = False,
         duration_s: float | None = None, own_heartbeat: bool = True, stop=lambda: False,
         clock=time.monotonic) -> int:
    """Play ``flight`` (a :class:`~sitl.fromlog.LogFlight`) on ``link``, answering requests.

    Returns the number of the log's frames sent. An ArduPilot's flight starts when
    its IMU is first asked for.
    """
    frames = flight.frames
    n = len(frames)
    sent = 0
    i = 0
    hb_next = 0.0
    t0 = w0 = None
    end_us = None

    def serve(wait_s: float) -> None:
        nonlocal hb_next
        for chunk in link.recv(wait_s):
            for reply in autopilot.handle(chunk):
                link.send(reply)
        now = clock()
        if own_heartbeat and now >= hb_next:
            hb_next = now + 1.0
            link.send(autopilot.heartbeat())

    while i < n and not stop():
        if autopilot.kind == "ardupilot" and not autopilot.imu_asked and t0 is None:
            serve(0.05)
            continue
        t, name, frame = frames[i]
        if t0 is None:
            t0, w0 = t, clock()
            end_us = None if duration_s is None else t0 + int(duration_s * 1e6)
        if end_us is not None and t > end_us:
            break
        if not fast:
            ahead = w0 + (t - t0) / 1e6 / speed - clock()
            if ahead > 0.0005:
                serve(min(ahead, 0.05))
                continue
        serve(0.0)
        if autopilot.wants(name, t):
            link.send(frame)
            sent += 1
        i += 1
    return sent
