"""The MAVLink codec: where MAVLink frames become typed samples, and samples frames.

(The log readers beside it make samples from their own formats; io/tlogref.py
reads a tlog's autopilot solution and SIMSTATE into references and truth.)

Decoding is done here by hand for every message the dialect knows: framing
(MAVLink 1 and 2, zero-truncated payloads, extension fields) and the CRC with
the message's CRC_EXTRA (their rules in :mod:`navsvc.io.framing`), the MAVLink 2
signature, then ``struct`` on the payload, or for the IMU messages the one IMU
decoder (:mod:`navsvc.io.imurun`). Only the sensor messages become samples;
pymavlink is used lazily, to give a decoded message object for logging
(:meth:`Decoded.message`), and for the dialect's tables (ids, CRC_EXTRA, layouts).

Nothing here raises on bad input: every frame dropped is counted by reason
in :attr:`Decoder.counts` and the parser resynchronises on the next magic
byte.

Messages in, and how they map (units in, SI out)
-------------------------------------------------
RAW_IMU        int16 accel/gyro/mag x ``raw_imu_*_scale`` (default ArduPilot's
               mG, mrad/s, mgauss); time_usec; ``id`` is the sensor id.
SCALED_IMU     mG, mrad/s, mgauss (fixed by the spec); time_boot_ms. SCALED_IMU2
               and SCALED_IMU3 likewise, as sensors 1 and 2.
HIGHRES_IMU    SI floats; time_usec; accel and gyro must both be flagged in
               ``fields_updated`` (else the frame carries no sample, counted
               ``partial:HIGHRES_IMU``); mag only when flagged.
GPS_RAW_INT    degE7, alt mm AMSL, vel cm/s + cog cdeg -> vel_ne; h_acc/v_acc mm
               and vel_acc mm/s when non-zero, else h/v accuracy = DOP x
               ``gnss_uere_m`` (eph/epv are HDOP/VDOP x 100) and
               ``acc_from_dop``; yaw cdeg (0 = unknown, 36000 = north);
               UINT16_MAX / 255 sentinels mean unknown, and so does a DOP of 0.
               GPS2_RAW likewise, as sensor 1.
GPS_INPUT      ignore_flags honoured (an ignored altitude drops the fix, counted
               ``no_altitude:GPS_INPUT``: GnssFix needs one); vn/ve/vd m/s;
               accuracies m, else from hdop/vdop like GPS_RAW_INT.
SIM_STATE      truth (no timestamp: takes the latest service time); lat_int /
               lon_int degE7 when set, else the float degrees.
HIL_STATE_QUATERNION  truth; time_usec.
A mag vector of exact zeros means "no magnetometer" (ArduPilot fills zeros).

Sample limits (``CodecConfig``): non-finite values, |accel| above
``max_accel_m_s2``, |gyro| above ``max_gyro_rad_s``, latitude/longitude out of
range, altitude outside [``min_alt_m``, ``max_alt_m``], ground speed above
``max_speed_m_s``, an int16 IMU axis at +-32767 or -32768 (saturated): the frame is
dropped and counted ``out_of_range:<TYPE>``.

Choosing the vehicle
--------------------
Sensor messages come from one system: ``vehicle_sysid`` (0 = auto) and
``vehicle_compid`` (0 = any component of it); others are counted
``other_vehicle``. Our own (``own_sysid``, ``own_compid``) frames are counted
``own_message``. Auto: the first system heard sending a sensor message is
used; a system whose HEARTBEAT names an autopilot (not a GCS) takes over at
its first sensor frame from one whose HEARTBEAT did not; another autopilot
takes over from a vehicle that fell silent, counted ``vehicle_switch``.
Silence is measured in time where frames have receive times (a live link,
the log of one): no sensor frame from the vehicle for ``switch_silent_s``,
so that no flood of another sender, however fast, moves the vehicle; without
them (a file), in frames: ``switch_frames`` sensor frames of the other in a
row. A sender whose HEARTBEAT names no autopilot never takes over. Only one IMU
stream and one GNSS stream (message type + sensor id) give samples: the ones
configured, or the first heard, replaced (auto only, ``imu_switch`` /
``gnss_switch``) by another of the kind that sends ``switch_frames`` frames
in a row while the selected one sends none; frames of the others are
delivered with ``sample=None`` and counted ``unselected:<TYPE>``. Every
choice, and a second vehicle heard, is queued in :attr:`Decoder.notices`.

SYSTEM_TIME from the vehicle ties its UNIX clock to its boot clock, so GNSS
stamped in UNIX time lands correctly beside IMU stamped in boot time.

Requests
--------
A COMMAND_LONG MAV_CMD_REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN) addressed to us (or
broadcast) is delivered with ``Decoded.request == "GPS_GLOBAL_ORIGIN"``; the
service answers with :meth:`Encoder.command_ack` and :meth:`Encoder.origin`.

Signing (MAVLink 2)
-------------------
With ``signing_key`` set, input must be signed with it: unsigned frames are
counted ``unsigned`` (unless ``accept_unsigned``), a wrong signature
``bad_signature``, and a timestamp not above its stream's last (link id,
system, component), or a new stream starting more than a minute behind the
newest timestamp seen, ``signature_replay``. Without a key, signed input is
accepted unchecked. Output is signed with ``signing_link_id`` and timestamps
from the sample times (see :class:`Encoder`).

Counts
------
``Decoder.counts`` holds accepted frames by message name (upper case) and
everything else by reason (lower case): rejections (:meth:`Decoder.rejected`;
``garbage`` counts bytes, the rest frames; ``implausible:<TYPE>`` is a truth sample
further from the last than its speed allows, unless the next confirms the jump)
and clock events from the timeline (``clock_reboot``, ``clock_jump``,
``clock_gap``, ``clock_sync``), the choices (``vehicle_switch``, ...) and
``unselected:<TYPE>``. With :attr:`Decoder.keep_dropped`, whole frames that
are dropped after their CRC passed are delivered too, marked ``dropped``
(for the raw log).

Messages out (:class:`Encoder`, MAVLink 2, ``own_sysid``/``own_compid``, default
1/197 = MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY: a companion on the vehicle's system)
----------------------------------------------------------------------------------
LOCAL_POSITION_NED at ``local_position_hz`` (0 = every solution), plus
ODOMETRY (pose and body-frame velocity covariance) and GLOBAL_POSITION_INT
if enabled; ATTITUDE and ATTITUDE_QUATERNION at ``attitude_hz`` (off by default); GPS_INPUT at
``gps_input_hz`` if enabled; ESTIMATOR_STATUS at ``estimator_status_hz``; HEARTBEAT at
``heartbeat_hz`` (custom_mode = NavMode); GPS_GLOBAL_ORIGIN; STATUSTEXT per
event; COMMAND_ACK.
"""

from __future__ import annotations

import hashlib
import math
import re
import struct
from collections import Counter
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink2

from ..config import param, section
from ..earth import radii
from ..errors import ConfigError
from ..rotation import quat_to_dcm, quat_to_euler
from ..schedule import OutputPlan
from ..types import (EventKind, FilterStatus, GnssFix, ImuSample, NavEvent, NavMode, NavSolution, SpeedSample,
                     TruthSample)
from . import framing, imurun
from .framing import frame_at, header
from .timeline import Stream, Timeline, TimelineConfig

G0 = 9.80665
UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF
_DEG = math.pi / 180.0
_SIGN_EPOCH_US = 1_420_070_400_000_000  # 2015-01-01T00:00:00Z, the MAVLink signing epoch

MAGIC_V1 = framing.MAGIC_V1
MAGIC_V2 = framing.MAGIC_V2
_IFLAG_SIGNED = framing.IFLAG_SIGNED
_SIGN_NEW_STREAM_SLACK = 6_000_000  # one minute in the signature's 10 us units


@dataclass(frozen=True, slots=True)
class CodecConfig:
    """MAVLink ingress/egress settings (the ``[codec]`` section)."""

    raw_imu_accel_scale: float = param(G0 * 1e-3, unit="m/s^2 per count", lo=1e-9, hi=1.0,
                                       doc="RAW_IMU accel count -> m/s^2 (ArduPilot: mG)")
    raw_imu_gyro_scale: float = param(1e-3, unit="rad/s per count", lo=1e-9, hi=1.0,
                                      doc="RAW_IMU gyro count -> rad/s (ArduPilot: mrad/s)")
    raw_imu_mag_scale: float = param(1e-3, unit="gauss per count", lo=1e-9, hi=1.0,
                                     doc="RAW_IMU mag count -> gauss (ArduPilot: mgauss)")
    vehicle_sysid: int = param(0, lo=0, hi=255, doc="system whose sensors are used; 0 = first heard")
    vehicle_compid: int = param(0, lo=0, hi=255, doc="its component; 0 = any")
    switch_frames: int = param(400, lo=1, hi=10**7,
                               doc="auto vehicle or stream: frames another sends in a row, none from "
                                   "the chosen one, before it takes over (the vehicle: without receive "
                                   "times only)")
    switch_silent_s: float = param(2.0, unit="s", lo=0.05, hi=3600.0,
                                   doc="auto vehicle, with receive times (a live link, its log): how long the "
                                       "vehicle must have sent no sensor frame before another autopilot takes "
                                       "over")
    flood_rate_hz: float = param(5000.0, unit="frames/s", lo=10.0, hi=1e6,
                                 doc="UDP links: frames a second the vehicle may send (a budget refilled at this "
                                     "rate, flood_burst_s of it at once); beyond it its frames are judged on their "
                                     "header bytes before any decode, in bulk: the vehicle's sensor frames newer "
                                     "than its last taken pass, the rest are dropped unread (counted flood)")
    flood_other_rate_hz: float = param(500.0, unit="frames/s", lo=10.0, hi=1e6,
                                       doc="the same budget for any system but the vehicle (a ground station, a "
                                           "second vehicle: beyond it their frames are dropped unread)")
    flood_burst_s: float = param(1.0, unit="s", lo=0.01, hi=60.0, doc="the flood budgets' depth, in seconds of them")
    own_sysid: int = param(1, lo=1, hi=255, doc="our system id (the vehicle's, as a companion)")
    own_compid: int = param(197, lo=1, hi=255,
                            doc="our component id (197 = MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)")
    imu_stream: str = param("auto", choices=("auto", "RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3",
                                             "HIGHRES_IMU"),
                            doc="IMU message used; auto = first heard")
    imu_sensor_id: int = param(-1, lo=-1, hi=255, doc="IMU sensor id used; -1 = first heard")
    imu_instances: int = param(3, lo=1, hi=3, doc="IMU instances given as samples: the one used, then the first "
                                                  "heard of other sensor ids (the filter's lanes, filter.lanes)")
    gnss_stream: str = param("auto", choices=("auto", "GPS_RAW_INT", "GPS2_RAW", "GPS_INPUT"),
                             doc="GNSS message used; auto = first heard")
    gnss_sensor_id: int = param(-1, lo=-1, hi=255, doc="GNSS sensor id used; -1 = first heard")
    gnss_uere_m: float = param(4.0, unit="m", lo=0.1, hi=100.0,
                               doc="user equivalent range error: accuracy = DOP x UERE when a "
                                   "receiver gives only DOPs")
    max_accel_m_s2: float = param(16 * G0, unit="m/s^2", lo=1.0, hi=1000.0,
                                  doc="IMU samples with a larger |specific force| are dropped")
    max_gyro_rad_s: float = param(40.0, unit="rad/s", lo=0.1, hi=1000.0,
                                  doc="IMU samples with a larger |rate| are dropped")
    min_alt_m: float = param(-1000.0, unit="m", lo=-1e5, hi=0.0, doc="lowest plausible altitude")
    max_alt_m: float = param(50000.0, unit="m", lo=0.0, hi=1e7, doc="highest plausible altitude")
    max_speed_m_s: float = param(600.0, unit="m/s", lo=1.0, hi=1e5, doc="highest plausible GNSS speed")
    signing_key: str = param("", doc="MAVLink 2 signing key, 64 hex digits; empty = signing off")
    accept_unsigned: bool = param(False, doc="with a key: still accept unsigned input")
    signing_link_id: int = param(0, lo=0, hi=255, doc="link id in our signatures")
    local_position_hz: float = param(50.0, unit="Hz", lo=0.0, hi=10000.0,
                                     doc="LOCAL_POSITION_NED rate; 0 = every IMU sample")
    estimator_status_hz: float = param(5.0, unit="Hz", lo=0.0, hi=1000.0,
                                       doc="ESTIMATOR_STATUS rate; 0 = every call")
    heartbeat_hz: float = param(1.0, unit="Hz", lo=0.01, hi=100.0, doc="HEARTBEAT rate")
    odometry: bool = param(False, doc="also send ODOMETRY (with covariance) at the position rate")
    global_position_int: bool = param(False, doc="also send GLOBAL_POSITION_INT at the position rate")
    odometry_frame: str = param("local_frd", choices=("local_frd", "local_ned"),
                                doc="ODOMETRY frame_id (the numbers are NED about the origin either way): "
                                    "local_frd, the only one ArduPilot takes, or local_ned (PX4 takes both)")
    attitude_hz: float = param(0.0, unit="Hz", lo=0.0, hi=1000.0,
                               doc="ATTITUDE and ATTITUDE_QUATERNION rate; 0 = off (the autopilot sends its own: "
                                   "two attitudes of one system make a ground station's horizon flicker; "
                                   "answered to REQUEST_MESSAGE either way)")
    spoof_command: int = param(31010, lo=0, hi=65535,
                               doc="COMMAND_LONG sent to the vehicle when GPS spoofing is suspected (param1 1) and "
                                   "when it ends (param1 0), param2 the GPS instance: 31010 is MAV_CMD_USER_1, as "
                                   "ArduPilot's pull request 33167 proposes; 0: none (STATUSTEXT and "
                                   "ESTIMATOR_STATUS's GPS_GLITCH say it to any autopilot)")
    gps_input: bool = param(False, doc="also send the solution as GPS_INPUT (navsvc as the autopilot's GPS)")
    gps_input_hz: float = param(5.0, unit="Hz", lo=0.1, hi=100.0, doc="GPS_INPUT rate")
    gps_input_id: int = param(0, lo=0, hi=255, doc="GPS_INPUT gps_id (the autopilot's GPS instance)")
    gps_input_max_hacc_m: float = param(10.0, unit="m", lo=0.1, hi=10000.0,
                                        doc="GPS_INPUT says 3D fix while the horizontal accuracy is at most this "
                                            "(also in prediction mode), no fix beyond it")
    origin_interval_s: float = param(10.0, unit="s", lo=0.0, hi=3600.0,
                                     doc="GPS_GLOBAL_ORIGIN again this often once set (a late ground station can "
                                         "place the vehicle); 0 = once, and on request")
    request_streams: bool = param(True, doc="live links: ask the vehicle for its IMU message and GPS_RAW_INT at "
                                            "request_imu_hz / request_gps_hz until they come (files: never)")
    request_imu_hz: float = param(200.0, unit="Hz", lo=1.0, hi=10000.0, doc="IMU rate asked for")
    request_gps_hz: float = param(5.0, unit="Hz", lo=0.1, hi=100.0, doc="GPS_RAW_INT rate asked for")
    coalesce_margin_ms: float = param(3.0, unit="ms", lo=0.0, hi=50.0,
                                      doc="live links: between outputs, sleep and read the frames that came "
                                          "meanwhile together, waking this long before the next output's frame "
                                          "should arrive, plus the recent worst lateness of a wake-up (less "
                                          "CPU; on a loaded machine a wake-up later than that delays the "
                                          "output; 0 = wake for every frame)")
    switch_interval_ms: float = param(5.0, unit="ms", lo=0.1, hi=1000.0,
                                      doc="live links: Python's thread switch interval while the loop runs (how "
                                          "long the log's writer thread waits for the interpreter before it "
                                          "makes the loop give it up)")
    realtime_priority: int = param(0, lo=0, hi=99,
                                   doc="live links: run the loop's thread (and the log's writer) under the "
                                       "real-time policy SCHED_FIFO at this priority, so that other processes on "
                                       "a busy computer do not hold a sample up (Linux; needs CAP_SYS_NICE, or "
                                       "systemd's CPUSchedulingPolicy; where not permitted, said and run as usual); "
                                       "0 = the normal policy")
    stream_control: str = param("vehicle_and_outputs",
                                choices=("vehicle_and_outputs", "vehicle", "outputs", "anyone", "nobody"),
                                doc="who may change our output rates (SET_MESSAGE_INTERVAL): the vehicle (its "
                                    "autopilot, on its link) and peers on the output links (ground stations), "
                                    "one of them, anyone, nobody; with signing_key set, only signed senders")
    read_params: bool = param(True, doc="live links: read the vehicle's GPS lag, antenna and IMU positions "
                                        "(PARAM_REQUEST_READ) and use them from alignment on; a setting of "
                                        "yours (--set, --config) wins")
    param_wait_s: float = param(3.0, unit="s", lo=0.1, hi=60.0,
                                doc="how long after asking the parameter answers are awaited")
    timeline: TimelineConfig = section(TimelineConfig)

    def key_bytes(self) -> bytes | None:
        """The signing key as 32 bytes, or None when signing is off."""
        if not self.signing_key:
            return None
        try:
            key = bytes.fromhex(self.signing_key)
        except ValueError:
            key = b""
        if len(key) != 32:
            raise ConfigError("codec.signing_key: must be 64 hex digits (32 bytes)")
        return key


# --- the dialect's tables -------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class _Spec:
    msgid: int
    name: str
    crc_extra: bytes  # one byte, ready to feed the CRC
    size: int  # full payload length including extensions
    unpacker: struct.Struct


def _specs() -> dict[int, _Spec]:
    return {msgid: _Spec(msgid, cls.msgname, bytes((cls.crc_extra,)), cls.unpacker.size, cls.unpacker)
            for msgid, cls in mavlink2.mavlink_map.items()}


SPECS = _specs()
_BY_NAME = {s.name: s for s in SPECS.values()}
_MAGIC = re.compile(b"[\xfd\xfe]")

# GPS_INPUT ignore_flags (GPS_INPUT_IGNORE_FLAGS)
_GI_ALT, _GI_HDOP, _GI_VDOP, _GI_VEL_H, _GI_VEL_V, _GI_SPD_ACC, _GI_H_ACC, _GI_V_ACC = (
    1, 2, 4, 8, 16, 32, 64, 128)

_REJECTIONS = ("garbage", "bad_crc", "bad_header", "unknown_msgid", "truncated", "unsigned",
               "bad_signature", "signature_replay", "own_message", "other_vehicle", "duplicate",
               "stale", "clock_jump_held", "bad_timestamp", "no_timestamp", "flood")
_NO_RIVAL = (None, 0)
_REJECTION_PREFIXES = ("out_of_range:", "partial:", "no_altitude:", "implausible:")


# HEARTBEAT type (MAV_TYPE) -> the kind of vehicle the filter knows (FilterConfig.vehicle)
_VEHICLE_KINDS = {1: "plane", 2: "multirotor", 3: "multirotor", 4: "multirotor", 10: "car", 13: "multirotor",
                  14: "multirotor", 15: "multirotor", 16: "plane", 19: "plane", 20: "plane", 21: "plane",
                  22: "plane", 29: "multirotor"}


# ... and back: the type a vehicle of each kind sends (GENERIC for a walker: MAVLink has no type for one)
MAV_TYPE_OF_VEHICLE = {"plane": 1, "multirotor": 2, "car": 10, "pedestrian": 0}


def vehicle_kind(mav_type) -> str | None:
    """The kind of vehicle a HEARTBEAT's ``type`` says (None: a kind the filter has no rules for,
    a ground station, or a component)."""
    return _VEHICLE_KINDS.get(mav_type)


class Decoded(NamedTuple):
    """One complete, accepted frame.

    ``sample`` is the typed sample (time already on the service timeline) for
    the selected sensor streams, else None. ``request`` names a message a
    ground station asked us for ("GPS_GLOBAL_ORIGIN"), else None.
    (A NamedTuple rather than a frozen dataclass: it is built once per frame,
    and costs a third as much.)
    """

    frame: bytes
    msg_type: str
    msgid: int
    sysid: int
    compid: int
    sample: ImuSample | GnssFix | TruthSample | None = None
    link: str = ""
    signed: bool = False
    request: str | None = None
    dropped: bool = False  # a whole, CRC-valid frame the decoder dropped (``keep_dropped`` only)

    def message(self):
        """The pymavlink message object for this frame (decoded on demand, for logging), or None."""
        return decode_message(self.frame)

    def fields(self) -> dict:
        """The message's fields in wire units, by name (decoded on demand); {} if pymavlink cannot."""
        msg = self.message()
        if msg is None:
            return {}
        d = msg.to_dict()
        d.pop("mavpackettype", None)
        return d


_PYMAV = []


def _pymav():
    if not _PYMAV:
        _PYMAV.append(mavlink2.MAVLink(None))
    return _PYMAV[0]


def _next_valid(buf: bytes, i: int, n: int) -> int:
    """Start of the first whole valid frame at or after ``i``, or -1.

    Asked only when the frame at hand is incomplete: if a later frame is whole
    and valid, the incomplete one was a magic byte in noise, and waiting for
    its "rest" would hold up good frames until the next chunk.
    """
    while True:
        m = _MAGIC.search(buf, i)
        if m is None:
            return -1
        i = m.start()
        if frame_at(buf, i, n)[0] == framing.GOOD:
            return i
        i += 1


class Decoder:
    """Bytes in any chunking -> accepted frames with typed samples.

    Parameters
    ----------
    config : CodecConfig
    timeline : Timeline, optional
        Shared with others who stamp samples; by default the decoder's own.
    """

    def __init__(self, config: CodecConfig | None = None, timeline: Timeline | None = None):
        self.config = cfg = config or CodecConfig()
        self.counts: Counter = Counter()
        self.timeline = timeline or Timeline(cfg.timeline, self.counts)
        self._key = cfg.key_bytes()
        self._own = (cfg.own_sysid, cfg.own_compid)
        self._vehicle = cfg.vehicle_sysid or None
        self._vehicle_compid = cfg.vehicle_compid
        self._imu_sel = None if cfg.imu_stream == "auto" else cfg.imu_stream
        self._imu_id = None if cfg.imu_sensor_id < 0 else cfg.imu_sensor_id
        self._imu_others: set[int] = set()  # sensor ids of the other IMU instances given
        self._gnss_sel = None if cfg.gnss_stream == "auto" else cfg.gnss_stream
        self._gnss_id = None if cfg.gnss_sensor_id < 0 else cfg.gnss_sensor_id
        # what may be switched when its sender or stream falls silent (auto choices only)
        self._auto = {"vehicle": not cfg.vehicle_sysid,
                      "imu": cfg.imu_stream == "auto" and cfg.imu_sensor_id < 0,
                      "gnss": cfg.gnss_stream == "auto" and cfg.gnss_sensor_id < 0}
        self._autopilots: set[int] = set()  # systems whose HEARTBEAT names an autopilot
        self._warned: set[int] = set()
        # frames in a row from one system other than the vehicle / one unselected stream of a kind
        self._rival = _NO_RIVAL
        self._rival_imu = self._rival_gnss = _NO_RIVAL
        # what the service should tell, (kind, text): the vehicle chosen or switched, a second one
        self.notices: list[tuple[str, str]] = []
        self._min_alt, self._max_alt = cfg.min_alt_m, cfg.max_alt_m
        self._speed2 = cfg.max_speed_m_s ** 2
        # the IMU decoder's limits and scales (imurun.RAW_ACCEL2...): the RAW_IMU limits in counts
        # squared (the check is integer arithmetic), its scales, the SI limits squared
        self._imu_fp = np.array([(cfg.max_accel_m_s2 / cfg.raw_imu_accel_scale) ** 2,
                                 (cfg.max_gyro_rad_s / cfg.raw_imu_gyro_scale) ** 2, cfg.raw_imu_accel_scale,
                                 cfg.raw_imu_gyro_scale, cfg.raw_imu_mag_scale, cfg.max_accel_m_s2 ** 2,
                                 cfg.max_gyro_rad_s ** 2])
        self._bufs: dict[str, bytes] = {}
        self._sig_ts: dict[tuple, int] = {}  # (link id, sysid, compid) -> last signature timestamp
        self._sig_newest = 0
        self._streams, self._taken = {}, {}  # (name, sysid, compid, sensor) -> selected?; (msgid, sysid, compid) -> them
        # per truth stream: the last sample passed on, and one held back as implausible after it
        self._truth_last: dict[tuple, tuple] = {}
        self._truth_held: dict[tuple, tuple] = {}
        # the sensor messages; the IMU ones (imurun.ROWS) are decoded by imurun, frame and all
        self._handlers = {
            **{msgid: None for msgid in imurun.ROWS},
            124: self._gps2_raw,
            24: self._gps_raw_int,
            232: self._gps_input,
            108: self._sim_state,
            115: self._hil_state_quaternion,
            9000: self._wheel_distance,
        }
        self._wheel_last: dict[tuple, tuple[int, float]] = {}  # (sysid, compid) -> (raw time, distance)
        self._rx_us: int | None = None
        self._vehicle_rx: int | None = None  # receive time of the vehicle's latest sensor frame
        # hand on the whole frames dropped too (marked ``dropped``), so a log of a live run holds
        # every frame that could move the decoder's state, and its replay decides the same
        self.keep_dropped = False
        # the IMU stream last accepted one by one, for imu_run: its Stream, and (imurun.H_*) its row
        # in imurun.TABLE, system, component and sensor id
        self._hot: Stream | None = None
        self._hot_byte = b""  # the low byte of its message id (imu_run_id_byte)
        self._hot_id = np.zeros(imurun.N_HOT, np.int64)

    # --- framing ---------------------------------------------------------------------------

    def feed(self, data: bytes, link: str = "", rx_time_us: int | None = None) -> list[Decoded]:
        """Parse ``data`` (any chunk of a byte stream) and return the complete, accepted frames:
        :meth:`frames`, then :meth:`accept` on each.

        Parameters
        ----------
        data : bytes
            A datagram, a serial chunk, a tlog frame...
        link : str
            Which link it came from: each link has its own reassembly buffer.
        rx_time_us : int, optional
            When it was received (a monotonic us clock: the live loop's, or the
            one a live run logged); used only to measure gaps across reboots
            and silences, and to bound how far a source clock may run ahead
            (see timeline.py).
        """
        out: list[Decoded] = []
        for frame in self.frames(data, link, rx_time_us):
            d = self.accept(frame, link)
            if d is not None:
                out.append(d)
        return out

    def frames(self, data: bytes, link: str = "", rx_time_us: int | None = None) -> list[bytes]:
        """The whole frames (good CRC) in ``data``, after what ``link`` left over, in order: the
        framing's rejections counted, an incomplete frame at the end kept for the next call. As
        :meth:`feed`, which takes them on to :meth:`accept`; ``rx_time_us`` holds for them all."""
        pending = self._bufs.pop(link, None)
        buf = pending + data if pending else data
        self._rx_us = rx_time_us
        out: list[bytes] = []
        n = len(buf)
        i = 0
        counts = self.counts
        while i < n:
            c = buf[i]
            if c != MAGIC_V2 and c != MAGIC_V1:
                m = _MAGIC.search(buf, i)
                j = m.start() if m else n
                counts["garbage"] += j - i
                i = j
                continue
            # the framing's rules are framing.frame_at's; here, what each answer means for the stream
            what, flen, hlen, plen, msgid, iflags = frame_at(buf, i, n)
            if what != framing.GOOD:
                if what == framing.SHORT_HEADER:
                    break
                if what == framing.BAD_HEADER:
                    counts["bad_header"] += 1
                    i += 1
                elif what == framing.INCOMPLETE:
                    k = _next_valid(buf, i + 1, n)
                    if k < 0:
                        break
                    counts["garbage"] += k - i  # a later frame is whole: this magic was noise
                    i = k
                elif what == framing.UNKNOWN:
                    # A whole frame of a message we do not know, if the next byte starts a frame;
                    # otherwise the magic was noise.
                    if i + flen == n or buf[i + flen] in (MAGIC_V1, MAGIC_V2):
                        counts["unknown_msgid"] += 1
                        i += flen
                    else:
                        counts["garbage"] += 1
                        i += 1
                else:
                    counts["bad_crc"] += 1
                    i += 1
                continue
            out.append(buf if flen == n and type(buf) is bytes else bytes(buf[i:i + flen]))
            i += flen
        if i < n:
            self._bufs[link] = bytes(buf[i:])
        return out

    def accept(self, frame: bytes, link: str = "") -> Decoded | None:
        """One whole frame of :meth:`frames` (received at the time given there), decoded and
        checked; None where dropped (a Decoded marked ``dropped`` with ``keep_dropped``)."""
        hlen, plen, iflags, _seq, _sysid, _compid, msgid = header(frame, 0, len(frame))
        spec = SPECS[msgid]
        d = self._accept(frame, spec, hlen, plen, iflags, link)
        if d is None and self.keep_dropped:
            return Decoded(frame, spec.name, spec.msgid, 0, 0, None, link, False, None, True)
        return d

    def decoded(self, frame: bytes, sample: ImuSample, link: str = "") -> Decoded:
        """What :meth:`accept` gives for a frame :meth:`imu_run` took, with its ``sample``."""
        _hlen, _plen, iflags, _seq, sysid, compid, msgid = header(frame, 0, len(frame))
        return Decoded(frame, SPECS[msgid].name, msgid, sysid, compid, sample, link, bool(iflags))

    def pending(self, link: str = "") -> bool:
        """Whether ``link`` left the start of a frame over (the next bytes are joined to it)."""
        return link in self._bufs

    def imu_run(self, buf: np.ndarray, starts: np.ndarray, lens: np.ndarray, start: int, stop: int, link: str,
                out: tuple) -> int:
        """Decode frames ``start``.. of a block (one whole frame each: ``buf[starts[i]:][:lens[i]]``)
        for as long as each is a frame of the IMU stream already selected (RAW_IMU, HIGHRES_IMU or SCALED_IMU/2/3)
        that :meth:`feed` would accept without a second look (see :mod:`navsvc.io.imurun`).

        Returns the index of the first frame not taken; give it to :meth:`feed`. ``out`` is
        (time_us int64, gyro_b, accel_b, mag_b (n, 3) float64, NaN when absent), filled for
        the frames taken, as received at the time :meth:`frames` was given (None: a log's, with
        none); not where ``link`` left the start of a frame over (:meth:`pending`: the caller's to
        ask, for whole frames of :meth:`frames` come before it).
        """
        st = self._hot
        if st is None or self._key is not None:
            return start
        state = st.run_state()  # the timeline's own state arrays, moved on by its rules in the run
        if state is None:
            return start
        # any frame not taken goes to feed, which decodes it alone in the same decoder and acts on
        # why it was not
        rx = self._rx_us
        j, _why = imurun.imu_run(buf, starts, lens, start, stop, self._hot_id, self._imu_fp, *state, *out,
                                 0 if rx is None else rx, rx is not None)
        if j > start:
            self.counts[imurun.NAMES[self._hot_id[imurun.H_ROW]]] += j - start
            self._rival = self._rival_imu = _NO_RIVAL
            self._vehicle_rx = rx
        return j

    def last_taken_raw_us(self, msgid: int, sysid: int, compid: int) -> int | None:
        """The oldest of the last raw times (us, the sender's clock) taken from the selected IMU
        or GNSS streams of message ``msgid`` from (``sysid``, ``compid``); None before any."""
        times = [t for st in self._taken.get((msgid, sysid, compid), ()) if (t := st._last_raw) is not None]
        return min(times) if times else None

    @property
    def vehicle(self) -> tuple[int, int]:
        """The vehicle's (system, component) whose sensors are used (0: none heard yet / any)."""
        return self._vehicle or 0, self._vehicle_compid

    @property
    def imu_sensor(self) -> int | None:
        """The sensor id of the IMU used (the others' samples feed the filter's lanes)."""
        return self._imu_id

    @property
    def imu_run_sensor(self) -> int:
        """The sensor id of the samples :meth:`imu_run` decodes."""
        return int(self._hot_id[imurun.H_SENSOR])

    @property
    def imu_run_id_byte(self) -> bytes:
        """The low byte of the message id :meth:`imu_run` decodes (b"" before the first)."""
        return self._hot_byte

    def flush(self, link: str = "") -> None:
        """Drop what is buffered for ``link`` (end of a file or stream), counting it ``truncated``."""
        if self._bufs.pop(link, None):
            self.counts["truncated"] += 1

    def rejected(self) -> dict[str, int]:
        """The rejection counts alone (reason -> frames; for ``garbage``, bytes skipped)."""
        return {k: v for k, v in self.counts.items()
                if k in _REJECTIONS or k.startswith(_REJECTION_PREFIXES)}

    # --- one checked frame -----------------------------------------------------------------

    def _accept(self, frame: bytes, spec: _Spec, hlen: int, plen: int, iflags: int,
                link: str) -> Decoded | None:
        sysid, compid = header(frame, 0, len(frame))[4:6]
        own = self._own
        if sysid == own[0] and compid == own[1]:
            self.counts["own_message"] += 1
            return None
        if self._key is not None:
            if not iflags:
                if not self.config.accept_unsigned:
                    self.counts["unsigned"] += 1
                    return None
            elif not self._signature_ok(frame, sysid, compid):
                return None
        sample = None
        if spec.msgid in self._handlers:
            handler = self._handlers[spec.msgid]
            if sysid != self._vehicle and not self._pick(sysid):
                return None
            if self._vehicle_compid and compid != self._vehicle_compid:
                self.counts["other_vehicle"] += 1
                return None
            self._rival = _NO_RIVAL
            self._vehicle_rx = self._rx_us
            if handler is None:  # an IMU message
                sample = self._imu(frame, hlen, plen, sysid, compid, imurun.ROWS[spec.msgid])
            else:
                if plen < spec.size:
                    fields = spec.unpacker.unpack(frame[hlen:hlen + plen] + bytes(spec.size - plen))
                else:
                    fields = spec.unpacker.unpack_from(frame, hlen)
                sample = handler(fields, sysid, compid)
            if sample is False:  # rejected; the handler counted why
                return None
        self.counts[spec.name] += 1
        if spec.msgid == 0:  # HEARTBEAT: an autopilot's (not a GCS's, not a companion's) confirms a vehicle
            payload = frame[hlen:hlen + plen] + bytes(max(0, 9 - plen))
            if payload[5] != mavlink2.MAV_AUTOPILOT_INVALID and payload[4] != mavlink2.MAV_TYPE_GCS:
                self._autopilots.add(sysid)
        elif spec.msgid == 2 and sysid == self._vehicle:  # SYSTEM_TIME: ties UNIX to boot time
            unix_us, boot_ms = spec.unpacker.unpack(frame[hlen:hlen + plen] + bytes(max(0, spec.size - plen)))
            self.timeline.relate((sysid, compid), unix_us, boot_ms * 1000)
        elif spec.msgid == 76:  # COMMAND_LONG
            return Decoded(frame, spec.name, 76, sysid, compid, None, link, bool(iflags),
                           self._request(frame, spec, hlen, plen))
        return Decoded(frame, spec.name, spec.msgid, sysid, compid, sample, link, bool(iflags))

    def _signature_ok(self, frame: bytes, sysid: int, compid: int) -> bool:
        if hashlib.sha256(self._key + frame[:-6]).digest()[:6] != frame[-6:]:
            self.counts["bad_signature"] += 1
            return False
        # checked after the signature, so a forged frame cannot advance the stream's timestamp
        skey = (frame[-13], sysid, compid)
        ts = int.from_bytes(frame[-12:-6], "little")
        last = self._sig_ts.get(skey)
        # a stream's timestamps must increase; a new stream may not start more than a minute
        # behind the newest timestamp seen (the spec's rule, against the traffic, not a wall clock)
        if (ts <= last) if last is not None else (ts + _SIGN_NEW_STREAM_SLACK < self._sig_newest):
            self.counts["signature_replay"] += 1
            return False
        self._sig_ts[skey] = ts
        if ts > self._sig_newest:
            self._sig_newest = ts
        return True

    def _request(self, frame: bytes, spec: _Spec, hlen: int, plen: int) -> str | None:
        payload = frame[hlen:hlen + plen] + bytes(max(0, spec.size - plen))
        p1, _p2, _p3, _p4, _p5, _p6, _p7, command, tsys, tcomp, _conf = spec.unpacker.unpack_from(payload)
        if command != mavlink2.MAV_CMD_REQUEST_MESSAGE:
            return None
        if tsys not in (0, self._own[0]) or tcomp not in (0, self._own[1]):
            return None
        if p1 == mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:  # a float on the wire (NaN-safe compare)
            return "GPS_GLOBAL_ORIGIN"
        return None

    # --- vehicle and stream selection -------------------------------------------------------

    def _pick(self, sysid: int) -> bool:
        """Whether a sensor frame of ``sysid`` (not the vehicle) is taken: it becomes the vehicle.

        The first sender heard is chosen at once; an autopilot (its HEARTBEAT says so) takes over
        from a sender that is not one at its first frame, and from a vehicle that fell silent
        (:meth:`_vehicle_silent`).
        """
        vehicle = self._vehicle
        if vehicle is None:
            self._vehicle = sysid
            self.notices.append(("vehicle", f"vehicle: sysid {sysid}"))
            return True
        rival, n = self._rival
        n = n + 1 if rival == sysid else 1
        self._rival = (sysid, n)
        if self._auto["vehicle"]:
            why = None
            if sysid in self._autopilots and vehicle not in self._autopilots:
                why = "not an autopilot"
            elif sysid in self._autopilots and self._vehicle_silent(n):
                why = "silent"
            if why is not None:
                self._vehicle = sysid
                self._rival = _NO_RIVAL
                self.counts["vehicle_switch"] += 1
                self.notices.append(("vehicle switch", f"vehicle: sysid {vehicle} {why}, switched to {sysid}"))
                return True
        if sysid not in self._warned:
            self._warned.add(sysid)
            self.notices.append(("second vehicle", f"second vehicle: sysid {sysid} ignored, using {vehicle}"))
        self.counts["other_vehicle"] += 1
        return False

    def _vehicle_silent(self, rival_frames: int) -> bool:
        """Whether the vehicle has fallen silent: in receive time when the frames have one, else
        after ``rival_frames`` frames of another in a row reach ``switch_frames``."""
        rx, last = self._rx_us, self._vehicle_rx
        if rx is not None and last is not None:
            return rx - last >= self.config.switch_silent_s * 1e6
        return rival_frames >= self.config.switch_frames

    def selection(self) -> str:
        """The vehicle and streams in use, for the status line and the log."""
        if self._vehicle is None:
            return "vehicle -"
        imu = f"{self._imu_sel}:{self._imu_id}" if self._imu_sel is not None else "-"
        gnss = f"{self._gnss_sel}:{self._gnss_id}" if self._gnss_sel is not None else "-"
        return f"vehicle {self._vehicle} {imu} {gnss}"

    def _rival_frame(self, kind: str, key: tuple) -> bool:
        """An unselected stream's frame: True if it takes over (it carried on while the
        selected stream of its kind fell silent)."""
        rival, n = getattr(self, "_rival_" + kind)
        n = n + 1 if rival == key else 1
        setattr(self, "_rival_" + kind, (key, n))
        if not self._auto[kind] or n < self.config.switch_frames:
            return False
        name, _sysid, _compid, sensor_id = key
        old = f"{self._imu_sel}:{self._imu_id}" if kind == "imu" else f"{self._gnss_sel}:{self._gnss_id}"
        if kind == "imu":
            self._imu_sel, self._imu_id = name, sensor_id
        else:
            self._gnss_sel, self._gnss_id = name, sensor_id
        for k in [k for k in self._streams if self._kind_of(k[0]) == kind]:
            st = self._streams.pop(k)  # chosen again on their next frame
            for taken in self._taken.values():
                if st in taken:
                    taken.remove(st)
        setattr(self, "_rival_" + kind, _NO_RIVAL)
        if kind == "imu":
            self._hot, self._hot_byte = None, b""
        self.counts[f"{kind}_switch"] += 1
        self.notices.append((f"{kind} switch", f"{kind}: {old} silent, switched to {name}:{sensor_id}"))
        return True

    @staticmethod
    def _kind_of(name: str) -> str:
        return "gnss" if name in ("GPS_RAW_INT", "GPS2_RAW", "GPS_INPUT") else \
            "truth" if name in ("SIM_STATE", "HIL_STATE_QUATERNION") else "imu"


    def _stream(self, kind: str, key: tuple) -> Stream | None:
        """The timeline stream of a selected sensor stream, None if not selected (counted).

        ``key`` is (message name, sysid, compid, sensor id); the choice is made once per key.
        """
        if key in self._streams:
            st = self._streams[key]
        else:
            st = self._streams[key] = self._select(kind, *key)
        if st is None:
            if kind != "truth" and self._rival_frame(kind, key):
                st = self._streams[key] = self._select(kind, *key)
            else:
                self.counts["unselected:" + key[0]] += 1
        elif kind == "gnss":
            self._rival_gnss = _NO_RIVAL
        return st

    def _select(self, kind: str, name: str, sysid: int, compid: int, sensor_id: int) -> Stream | None:
        if kind == "imu":
            if self._imu_sel is None:
                self._imu_sel = name
            if self._imu_id is None:
                self._imu_id = sensor_id
            ok = name == self._imu_sel and sensor_id == self._imu_id
            if not ok and sensor_id != self._imu_id and sensor_id not in self._imu_others \
                    and len(self._imu_others) < self.config.imu_instances - 1:
                self._imu_others.add(sensor_id)
                ok = True
        elif kind == "gnss":
            if self._gnss_sel is None:
                self._gnss_sel = name
            if self._gnss_id is None:
                self._gnss_id = sensor_id
            ok = name == self._gnss_sel and sensor_id == self._gnss_id
        else:
            ok = True
        if not ok:
            return None
        st = self.timeline.stream((sysid, compid), f"{name}:{sensor_id}", untimed=name == "SIM_STATE")
        if kind != "truth":
            taken = self._taken.setdefault((_BY_NAME[name].msgid, sysid, compid), [])
            if st not in taken:
                taken.append(st)
        return st

    # --- sensor messages -> samples ----------------------------------------------------------
    # Each returns the sample, None (frame delivered without one) or False (dropped, counted).

    def _imu(self, frame: bytes, hlen: int, plen: int, sysid: int, compid: int, row: int):
        """An IMU frame, decoded alone by the one IMU decoder (imurun), which says what it found."""
        r = imurun.imu_one(frame, hlen, plen, row, self._imu_fp)
        why, sid, raw_us = r[0], r[1], r[2]
        name = imurun.NAMES[row]
        if why != imurun.OK:
            if why == imurun.PARTIAL:  # the frame carries no sample
                self.counts["partial:" + name] += 1
                return None
            self.counts["out_of_range:" + name] += 1
            return False
        key = (name, sysid, compid, sid)
        st = self._streams.get(key)
        if st is None:
            st = self._stream("imu", key)
            if st is None:
                return None
        t = st.map(raw_us, self._rx_us)
        if t is None:
            return False
        self._rival_imu = _NO_RIVAL
        if st is not self._hot:
            self._hot = st
            self._hot_id[:] = (row, sysid, compid, sid)
            self._hot_byte = bytes((int(imurun.TABLE[row, imurun.MSGID]) & 0xFF,))
        return ImuSample(t, r[3:6], r[6:9], None if math.isnan(r[9]) else r[9:12], sid)

    def _fix_ok(self, name: str, lat_deg: float, lon_deg: float, alt_m: float, speed2: float) -> bool:
        # comparisons with NaN are False, so these range tests reject non-finite values too
        if (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0
                and self._min_alt <= alt_m <= self._max_alt and speed2 <= self._speed2):
            return True
        self.counts["out_of_range:" + name] += 1
        return False

    def _gps_raw_int(self, f: tuple, sysid: int, compid: int):
        (t, lat, lon, alt, eph, epv, vel, cog, fix_type, sats, _alt_ell,
         h_acc, v_acc, vel_acc, _hdg_acc, yaw) = f
        return self._gps_raw("GPS_RAW_INT", 0, sysid, compid, t, lat, lon, alt, eph, epv, vel, cog,
                             fix_type, sats, h_acc, v_acc, vel_acc, yaw)

    def _gps2_raw(self, f: tuple, sysid: int, compid: int):
        (t, lat, lon, alt, _dgps_age, eph, epv, vel, cog, fix_type, sats, _dgps_numch, yaw,
         _alt_ell, h_acc, v_acc, vel_acc, _hdg_acc) = f
        return self._gps_raw("GPS2_RAW", 1, sysid, compid, t, lat, lon, alt, eph, epv, vel, cog,
                             fix_type, sats, h_acc, v_acc, vel_acc, yaw)

    def _gps_raw(self, name: str, sensor_id: int, sysid: int, compid: int, t: int, lat: int, lon: int,
                 alt: int, eph: int, epv: int, vel: int, cog: int, fix_type: int, sats: int,
                 h_acc: int, v_acc: int, vel_acc: int, yaw: int):
        lat_deg, lon_deg, alt_m = lat * 1e-7, lon * 1e-7, alt * 1e-3
        vel_ne = None
        if vel != UINT16_MAX:
            speed = vel * 0.01
            if cog != UINT16_MAX:
                c = cog * 0.01 * _DEG
                vel_ne = (speed * math.cos(c), speed * math.sin(c))
            elif vel == 0:
                vel_ne = (0.0, 0.0)
        if not self._fix_ok(name, lat_deg, lon_deg, alt_m, speed * speed if vel_ne else 0.0):
            return False
        uere = self.config.gnss_uere_m
        from_dop = False
        h = v = None
        # a DOP of 0 is no DOP (it would claim a perfect fix): unknown, like UINT16_MAX
        if h_acc:
            h = h_acc * 1e-3
        elif eph and eph != UINT16_MAX:
            h, from_dop = eph * 0.01 * uere, True
        if v_acc:
            v = v_acc * 1e-3
        elif epv and epv != UINT16_MAX:
            v, from_dop = epv * 0.01 * uere, True
        yaw_rad = None if yaw in (0, UINT16_MAX) else (yaw % 36000) * 0.01 * _DEG
        st = self._stream("gnss", (name, sysid, compid, sensor_id))
        if st is None:
            return None
        tt = st.map(t, self._rx_us)
        if tt is None:
            return False
        return GnssFix(tt, fix_type, lat_deg * _DEG, lon_deg * _DEG, alt_m, vel_ne, None,
                       h, v, vel_acc * 1e-3 if vel_acc else None, None if sats == 255 else sats,
                       yaw_rad, from_dop, sensor_id)

    def _gps_input(self, f: tuple, sysid: int, compid: int):
        (t, _week_ms, lat, lon, alt, hdop, vdop, vn, ve, vd, spd_acc, h_acc, v_acc,
         ign, _week, gps_id, fix_type, sats, yaw) = f
        if ign & _GI_ALT:
            self.counts["no_altitude:GPS_INPUT"] += 1
            return False
        vel_ne = None if ign & _GI_VEL_H else (vn, ve)
        vel_d = None if ign & _GI_VEL_V else vd
        lat_deg, lon_deg = lat * 1e-7, lon * 1e-7
        speed2 = (0.0 if vel_ne is None else vn * vn + ve * ve) + (0.0 if vel_d is None else vd * vd)
        if not self._fix_ok("GPS_INPUT", lat_deg, lon_deg, alt, speed2):
            return False
        uere = self.config.gnss_uere_m
        from_dop = False
        h = v = None
        if not ign & _GI_H_ACC and h_acc > 0 and math.isfinite(h_acc):
            h = h_acc
        elif not ign & _GI_HDOP and hdop > 0 and math.isfinite(hdop):
            h, from_dop = hdop * uere, True
        if not ign & _GI_V_ACC and v_acc > 0 and math.isfinite(v_acc):
            v = v_acc
        elif not ign & _GI_VDOP and vdop > 0 and math.isfinite(vdop):
            v, from_dop = vdop * uere, True
        sa = None
        if not ign & _GI_SPD_ACC and spd_acc > 0 and math.isfinite(spd_acc):
            sa = spd_acc
        yaw_rad = None if yaw in (0, UINT16_MAX) else (yaw % 36000) * 0.01 * _DEG
        st = self._stream("gnss", ("GPS_INPUT", sysid, compid, gps_id))
        if st is None:
            return None
        tt = st.map(t, self._rx_us)
        if tt is None:
            return False
        return GnssFix(tt, fix_type, lat_deg * _DEG, lon_deg * _DEG, alt, vel_ne, vel_d,
                       h, v, sa, None if sats == 255 else sats, yaw_rad, from_dop, gps_id)

    def _wheel_distance(self, f: tuple, sysid: int, compid: int):
        """WHEEL_DISTANCE (cumulative metres per wheel) -> the mean wheel's speed since the last."""
        t, dist, count = f[0], f[1:17], f[17]
        if not 1 <= count <= 16 or t == 0:
            self.counts["out_of_range:WHEEL_DISTANCE"] += 1
            return False
        d = sum(dist[:count]) / count
        if not math.isfinite(d):
            self.counts["out_of_range:WHEEL_DISTANCE"] += 1
            return False
        key = (sysid, compid)
        last, self._wheel_last[key] = self._wheel_last.get(key), (t, d)
        if last is None or t <= last[0]:
            return None
        st = self._stream("odometer", ("WHEEL_DISTANCE", sysid, compid, 0))
        if st is None:
            return None
        tt = st.map(t, self._rx_us)
        if tt is None:
            return False
        return SpeedSample(tt, abs(d - last[1]) / ((t - last[0]) * 1e-6))

    def _truth(self, name: str, sysid: int, compid: int, raw_us: int, lat_deg: float,
               lon_deg: float, alt_m: float, vel: tuple, quat: tuple):
        vn, ve, vd = vel
        w, x, y, z = quat
        if not self._fix_ok(name, lat_deg, lon_deg, alt_m, vn * vn + ve * ve + vd * vd):
            return False
        if not 0.5 <= w * w + x * x + y * y + z * z <= 2.0:  # not a rotation (NaN fails too)
            self.counts["out_of_range:" + name] += 1
            return False
        key = (name, sysid, compid, 0)
        st = self._streams.get(key) or self._stream("truth", key)
        t = st.map(raw_us, self._rx_us)
        if t is None:
            return False
        now = (t, lat_deg, lon_deg, alt_m, math.sqrt(vn * vn + ve * ve + vd * vd))
        last = self._truth_last.get(key)
        if last is not None and not _truth_follows(last, now):
            # a corrupt frame, unless the next confirms the jump (a simulator moved the vehicle)
            held = self._truth_held.get(key)
            self._truth_held[key] = now
            if held is None or not _truth_follows(held, now):
                self.counts["implausible:" + name] += 1
                return False
        self._truth_last[key] = now
        self._truth_held.pop(key, None)
        return TruthSample(t, lat_deg * _DEG, lon_deg * _DEG, alt_m, vel, quat)

    def _sim_state(self, f: tuple, sysid: int, compid: int):
        (q1, q2, q3, q4, _r, _p, _y, _xa, _ya, _za, _xg, _yg, _zg, lat, lon, alt, _sh, _sv,
         vn, ve, vd, lat_int, lon_int) = f
        if lat_int or lon_int:
            lat, lon = lat_int * 1e-7, lon_int * 1e-7
        return self._truth("SIM_STATE", sysid, compid, 0, lat, lon, alt, (vn, ve, vd), (q1, q2, q3, q4))

    def _hil_state_quaternion(self, f: tuple, sysid: int, compid: int):
        t, qw, qx, qy, qz, _rs, _ps, _ys, lat, lon, alt, vx, vy, vz = f[:14]
        return self._truth("HIL_STATE_QUATERNION", sysid, compid, t, lat * 1e-7, lon * 1e-7,
                           alt * 1e-3, (vx * 0.01, vy * 0.01, vz * 0.01), (qw, qx, qy, qz))


def _truth_follows(a: tuple, b: tuple) -> bool:
    """Whether truth ``b`` (time_us, lat deg, lon deg, alt m, speed m/s) can follow ``a``: no
    further than the faster of their speeds (plus 50 m/s and 10 m) allows in between."""
    dt = abs(b[0] - a[0]) * 1e-6
    lat = math.radians(a[1])
    r_n, r_e = radii(lat)
    north = math.radians(b[1] - a[1]) * (r_n + a[3])
    east = math.radians(b[2] - a[2]) * (r_e + a[3]) * math.cos(lat)
    reach = (max(a[4], b[4]) + 50.0) * dt + 10.0
    return north * north + east * east + (b[3] - a[3]) ** 2 <= reach * reach


# --- egress --------------------------------------------------------------------------------

# ESTIMATOR_STATUS_FLAGS
EST_ATTITUDE = 1
EST_VELOCITY_HORIZ = 2
EST_VELOCITY_VERT = 4
EST_POS_HORIZ_REL = 8
EST_POS_HORIZ_ABS = 16
EST_POS_VERT_ABS = 32
EST_PRED_POS_HORIZ_REL = 256
EST_PRED_POS_HORIZ_ABS = 512
EST_GPS_GLITCH = 1024
EST_ACCEL_ERROR = 2048  # "bad accelerometer data": set while the INS is suspect

_MODE_FLAGS = {
    NavMode.WAITING: 0,
    NavMode.ALIGNING: 0,
    # Aided: everything good; the PRED flags say a position would survive losing GPS.
    NavMode.AIDED: (EST_ATTITUDE | EST_VELOCITY_HORIZ | EST_VELOCITY_VERT | EST_POS_HORIZ_REL
                    | EST_POS_HORIZ_ABS | EST_POS_VERT_ABS | EST_PRED_POS_HORIZ_REL
                    | EST_PRED_POS_HORIZ_ABS),
    # Prediction: the horizontal position is dead reckoning, so only the PRED flags.
    NavMode.PREDICTION: (EST_ATTITUDE | EST_VELOCITY_HORIZ | EST_VELOCITY_VERT
                         | EST_PRED_POS_HORIZ_REL | EST_PRED_POS_HORIZ_ABS),
}
_MODE_STATE = {NavMode.WAITING: mavlink2.MAV_STATE_BOOT, NavMode.ALIGNING: mavlink2.MAV_STATE_CALIBRATING,
               NavMode.AIDED: mavlink2.MAV_STATE_ACTIVE, NavMode.PREDICTION: mavlink2.MAV_STATE_CRITICAL}
_EVENT_SEVERITY = {EventKind.ALIGNED: mavlink2.MAV_SEVERITY_INFO,
                   EventKind.GPS_LOST: mavlink2.MAV_SEVERITY_WARNING,
                   EventKind.PREDICTION: mavlink2.MAV_SEVERITY_WARNING,
                   EventKind.GPS_BACK: mavlink2.MAV_SEVERITY_INFO,
                   EventKind.GLITCH: mavlink2.MAV_SEVERITY_WARNING,
                   EventKind.RESET: mavlink2.MAV_SEVERITY_NOTICE,
                   EventKind.INS_SUSPECT: mavlink2.MAV_SEVERITY_WARNING,
                   EventKind.SPOOFING: mavlink2.MAV_SEVERITY_CRITICAL,
                   EventKind.SPOOFING_END: mavlink2.MAV_SEVERITY_NOTICE,
                   EventKind.JAMMING: mavlink2.MAV_SEVERITY_WARNING}


_GPS_EPOCH_UNIX_US = 315_964_800_000_000  # 1980-01-06T00:00:00Z
_GPS_LEAP_US = 18_000_000  # GPS - UTC since 2017-01-01
_GPS_WEEK_US = 604_800_000_000


def _clamp_i16(v: float) -> int:
    return max(-INT16_MAX, min(INT16_MAX, int(round(v))))


def _upper_triangle(m: list[list[float]]) -> list[float]:
    return [m[r][c] for r in range(len(m)) for c in range(r, len(m))]


class Encoder:
    """Typed outputs -> MAVLink 2 frames, signed when a key is configured.

    Time-driven: every method takes the sample time; the encoder never reads
    the wall clock. Signing timestamps are ``(time_us + unix_offset_us -
    2015-01-01) / 10 us``, forced strictly increasing (at least 1). Peers that
    check a new stream's timestamp against their own clock (pymavlink, MAVProxy:
    within a minute) need ``unix_offset_us``, the UNIX time of service time 0:
    a live service sets it (attribute or argument) from its own clock once it
    knows its first sample time; a replay may leave it 0 (deterministic output).

    Parameters
    ----------
    config : CodecConfig
    unix_offset_us : int
        UNIX time in us of service time 0 (0 if the service timeline is UNIX time).
    count_only : bool
        Count the frames (``counts``) but build none: every method returns empty frames
        (a replay with no one to send to).
    plan : OutputPlan, optional
        The run's output plan, which owns the rates (:class:`navsvc.schedule.OutputPlan`); by
        default one of the encoder's own, from ``config``.
    """

    def __init__(self, config: CodecConfig | None = None, unix_offset_us: int = 0, count_only: bool = False,
                 plan: OutputPlan | None = None):
        self.config = cfg = config or CodecConfig()
        self._count_only = count_only
        self._key = cfg.key_bytes()
        self.unix_offset_us = unix_offset_us
        self._seq = 0
        self._text_id = 0  # the id of the last STATUSTEXT sent in chunks
        self._sign_ts = 0
        plan = plan if plan is not None else OutputPlan(cfg)
        self._pos_rate, self._status_rate, self._hb_rate = plan.local_position, plan.estimator_status, plan.heartbeat
        self._origin_rate, self._gps_input_rate, self._att_rate = plan.origin, plan.gps_input, plan.attitude
        self._last_sol: NavSolution | None = None  # the latest positioned one (REQUEST_MESSAGE(ATTITUDE))
        self._last_gyro_b = (0.0, 0.0, 0.0)
        self._odom_frame = (mavlink2.MAV_FRAME_LOCAL_FRD if cfg.odometry_frame == "local_frd"
                            else mavlink2.MAV_FRAME_LOCAL_NED)
        self._odometry = cfg.odometry
        self._gpi = cfg.global_position_int
        self._mode = NavMode.WAITING
        self._origin_alt_m: float | None = None
        self.resets = 0  # position/velocity resets seen (ODOMETRY reset_counter)
        self.satellites = 0  # of the last GNSS fix (GPS_INPUT)
        self.counts: Counter = Counter()
        self.last: dict[str, bytes] = {}  # the last frame of each periodic output (REQUEST_MESSAGE)

    # --- frames ----------------------------------------------------------------------------

    def pack(self, name: str, values: tuple, time_us: int) -> bytes:
        """One frame of message ``name`` from its field values in wire order."""
        if self._count_only:
            self.counts[name] += 1
            return b""
        spec = _BY_NAME[name]
        payload = spec.unpacker.pack(*values)
        plen = len(payload)
        while plen > 1 and payload[plen - 1] == 0:  # MAVLink 2 zero truncation (keep >= 1 byte)
            plen -= 1
        msgid = spec.msgid
        signed = self._key is not None
        header = bytes((MAGIC_V2, plen, _IFLAG_SIGNED if signed else 0, 0, self._seq,
                        self.config.own_sysid, self.config.own_compid,
                        msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16))
        self._seq = (self._seq + 1) & 0xFF
        body = header + payload[:plen]
        crc = mcrf4xx(spec.crc_extra, mcrf4xx(body[1:]))
        frame = body + struct.pack("<H", crc)
        if signed:
            ts = max(self._sign_ts + 1, (time_us + self.unix_offset_us - _SIGN_EPOCH_US) // 10, 1)
            self._sign_ts = ts
            frame += bytes((self.config.signing_link_id,)) + (ts & 0xFFFF_FFFF_FFFF).to_bytes(6, "little")
            frame += hashlib.sha256(self._key + frame).digest()[:6]
        self.counts[name] += 1
        return frame

    def pack_fields(self, name: str, time_us: int, **fields) -> bytes:
        """One frame of message ``name`` from named fields (missing ones 0; arrays as lists)."""
        cls = mavlink2.mavlink_map[_BY_NAME[name].msgid]
        values = []
        for fname, n in zip(cls.ordered_fieldnames, cls.array_lengths):
            v = fields.get(fname, 0)
            if n and not isinstance(v, (bytes, str)):
                values.extend(v if v != 0 else [0] * n)
            else:
                values.append(v.encode() if isinstance(v, str) else v)
        return self.pack(name, tuple(values), time_us)

    # --- messages --------------------------------------------------------------------------

    def solution(self, sol: NavSolution, gyro_b: tuple = (0.0, 0.0, 0.0)) -> list[bytes]:
        """LOCAL_POSITION_NED at its rate, plus ODOMETRY / GLOBAL_POSITION_INT if enabled, and
        ATTITUDE / ATTITUDE_QUATERNION and GPS_INPUT at their own rates if enabled. ``gyro_b``:
        the latest gyro sample (rad/s, FRD): the attitude messages' rates are it less the
        solution's gyro bias.

        Nothing while the solution has no position (waiting, aligning).
        """
        if sol.mode not in (NavMode.AIDED, NavMode.PREDICTION):
            return []
        gi = self.gps_input(sol) if self.config.gps_input else []
        self._last_sol, self._last_gyro_b = sol, gyro_b
        if self._att_rate.due(sol.time_us):
            gi = self.attitude(sol, gyro_b) + gi
        if not self._pos_rate.due(sol.time_us):
            return gi
        t = sol.time_us
        (x, y, z), (vx, vy, vz) = sol.pos_n, sol.vel_n
        out = [self.pack("LOCAL_POSITION_NED", ((t // 1000) & 0xFFFF_FFFF, x, y, z, vx, vy, vz), t)]
        self.last["LOCAL_POSITION_NED"] = out[0]
        if self._odometry:
            out.append(self._odometry_frame(sol))
            self.last["ODOMETRY"] = out[-1]
        if self._gpi:
            yaw = self._yaw(sol.quat_nb)
            hdg = int(round(math.degrees(yaw) * 100)) % 36000
            rel = -z if self._origin_alt_m is None else sol.alt_m - self._origin_alt_m
            out.append(self.pack("GLOBAL_POSITION_INT", (
                (t // 1000) & 0xFFFF_FFFF, int(round(math.degrees(sol.lat_rad) * 1e7)),
                int(round(math.degrees(sol.lon_rad) * 1e7)), int(round(sol.alt_m * 1000)),
                int(round(rel * 1000)), _clamp_i16(vx * 100), _clamp_i16(vy * 100),
                _clamp_i16(vz * 100), hdg), t))
        return out + gi

    @staticmethod
    def _yaw(q: tuple) -> float:
        w, x, y, z = q
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def _odometry_frame(self, sol: NavSolution) -> bytes:
        mat_nb = quat_to_dcm(sol.quat_nb)
        rows = [[float(mat_nb[r][c]) for c in range(3)] for r in range(3)]
        vel_b = [sum(rows[r][c] * sol.vel_n[r] for r in range(3)) for c in range(3)]
        pos_var = [s * s for s in sol.pos_sigma_m] + [s * s for s in sol.att_sigma_rad]
        pose = [[pos_var[r] if r == c else 0.0 for c in range(6)] for r in range(6)]
        vel_var_n = [s * s for s in sol.vel_sigma_m_s]
        # body-frame velocity covariance: C_bn diag C_nb
        cov_b = [[sum(rows[k][r] * vel_var_n[k] * rows[k][c] for k in range(3)) for c in range(3)]
                 for r in range(3)]
        nan = float("nan")  # angular rates are not estimated: unknown
        vel_cov = [[cov_b[r][c] if r < 3 and c < 3 else (nan if r == c else 0.0) for c in range(6)]
                   for r in range(6)]
        quality = 100 if sol.mode == NavMode.AIDED else 50
        t = sol.time_us
        return self.pack("ODOMETRY", (
            t, *sol.pos_n, *sol.quat_nb, *vel_b, nan, nan, nan,
            *_upper_triangle(pose), *_upper_triangle(vel_cov),
            self._odom_frame, mavlink2.MAV_FRAME_BODY_FRD, self.resets & 0xFF,
            mavlink2.MAV_ESTIMATOR_TYPE_GPS_INS, quality), t)

    def attitude(self, sol: NavSolution, gyro_b: tuple = (0.0, 0.0, 0.0)) -> list[bytes]:
        """ATTITUDE and ATTITUDE_QUATERNION of ``sol`` now, whatever their rate: roll, pitch, yaw
        of the body (FRD) in NED; its angular rate (rad/s) is ``gyro_b`` less the solution's gyro
        bias."""
        t = sol.time_us
        ms = (t // 1000) & 0xFFFF_FFFF
        roll, pitch, yaw = quat_to_euler(sol.quat_nb).tolist()
        bias = sol.gyro_bias_b
        p, q, r = gyro_b[0] - bias[0], gyro_b[1] - bias[1], gyro_b[2] - bias[2]
        out = [self.pack("ATTITUDE", (ms, roll, pitch, yaw, p, q, r), t),
               self.pack("ATTITUDE_QUATERNION", (ms, *sol.quat_nb, p, q, r, 0.0, 0.0, 0.0, 0.0), t)]
        self.last["ATTITUDE"], self.last["ATTITUDE_QUATERNION"] = out
        return out

    def latest(self, name: str) -> bytes | None:
        """The latest frame of periodic output ``name`` (an answer to REQUEST_MESSAGE), or None
        before there is one; the attitude messages are made of the latest positioned solution
        whether their stream is on or not."""
        if name in ("ATTITUDE", "ATTITUDE_QUATERNION") and self._last_sol is not None:
            att, quat = self.attitude(self._last_sol, self._last_gyro_b)
            return att if name == "ATTITUDE" else quat
        return self.last.get(name)

    def gps_input(self, sol: NavSolution) -> list[bytes]:
        """GPS_INPUT at its rate (``codec.gps_input``): the solution as a receiver's fix.

        Accuracies are the filter's 1-sigma: horizontal sqrt(sN^2 + sE^2), vertical sD,
        speed the largest velocity sigma. 3D fix while aided, and in prediction mode while
        the horizontal accuracy is within ``gps_input_max_hacc_m``; no fix otherwise (so the
        autopilot stops trusting it). HDOP and VDOP are the accuracies over ``gnss_uere_m`` (the
        decoder's DOP x UERE rule read backwards: the filter has no satellite geometry), so an
        autopilot's HDOP checks see the solution's quality. No yaw
        (0): ArduPilot takes a yaw in GPS_INPUT as a dual-antenna heading, which ours is not.
        GPS time from the UNIX time of the sample (``unix_offset_us``), when known.
        """
        if sol.mode not in (NavMode.AIDED, NavMode.PREDICTION) or not self._gps_input_rate.due(sol.time_us):
            return []
        t = sol.time_us
        sn, se, sd = sol.pos_sigma_m
        hacc = math.hypot(sn, se)
        fix = 3 if hacc <= self.config.gps_input_max_hacc_m else 1
        week = week_ms = 0
        if self.unix_offset_us:
            gps_us = t + self.unix_offset_us - _GPS_EPOCH_UNIX_US + _GPS_LEAP_US
            week, rem = divmod(gps_us, _GPS_WEEK_US)
            week_ms = rem // 1000
        frame = self.pack_fields(
            "GPS_INPUT", t, time_usec=t, gps_id=self.config.gps_input_id,
            time_week_ms=week_ms, time_week=week, fix_type=fix,
            lat=int(round(math.degrees(sol.lat_rad) * 1e7)), lon=int(round(math.degrees(sol.lon_rad) * 1e7)),
            hdop=self._dop(hacc), vdop=self._dop(sd),
            alt=sol.alt_m, vn=sol.vel_n[0], ve=sol.vel_n[1], vd=sol.vel_n[2],
            speed_accuracy=max(sol.vel_sigma_m_s), horiz_accuracy=hacc, vert_accuracy=sd,
            satellites_visible=min(self.satellites, 255))
        self.last["GPS_INPUT"] = frame
        return [frame]

    def _dop(self, acc_m: float) -> float:
        """A dilution of precision for accuracy ``acc_m``: ``acc_m / gnss_uere_m``, within
        [0.01, 99.99] (GPS_INPUT's DOPs are floats; ArduPilot keeps them in hundredths)."""
        return min(99.99, max(0.01, acc_m / self.config.gnss_uere_m))

    def status(self, st: FilterStatus, sol: NavSolution | None = None) -> list[bytes]:
        """ESTIMATOR_STATUS at its rate (flags, test ratios, 1-sigma accuracies).

        Everything it carries is in ``st``; ``sol`` is accepted so the service can
        hand both over as it has them, and is not needed.
        """
        self._mode = st.mode
        self.resets = max(self.resets, st.resets)
        if not self._status_rate.due(st.time_us):
            return []
        return [self.status_frame(st)]

    def status_frame(self, st: FilterStatus) -> bytes:
        """One ESTIMATOR_STATUS of ``st`` now, whatever its rate (before any sample, by the wall
        clock)."""
        flags = _MODE_FLAGS.get(st.mode, 0)
        if st.aligned:
            flags |= EST_ATTITUDE
        if st.gps_glitch:
            flags |= EST_GPS_GLITCH
        if st.ins_suspect:
            flags |= EST_ACCEL_ERROR
        frame = self.pack("ESTIMATOR_STATUS", (
            st.time_us, st.vel_test_ratio, st.pos_test_ratio, st.hgt_test_ratio, st.mag_test_ratio, 0.0, 0.0,
            st.pos_horiz_sigma_m, st.pos_vert_sigma_m, flags), st.time_us)
        self.last["ESTIMATOR_STATUS"] = frame
        return frame

    def origin(self, lat_rad: float, lon_rad: float, alt_m: float, time_us: int) -> bytes:
        """GPS_GLOBAL_ORIGIN (send once the origin is set, and on request)."""
        self._origin_alt_m = alt_m
        return self.pack("GPS_GLOBAL_ORIGIN", (
            int(round(math.degrees(lat_rad) * 1e7)), int(round(math.degrees(lon_rad) * 1e7)),
            int(round(alt_m * 1000)), time_us), time_us)

    def origin_due(self, time_us: int) -> bool:
        """Whether GPS_GLOBAL_ORIGIN is due again (``origin_interval_s``)."""
        return self._origin_rate.due(time_us)

    def set_interval(self, name: str, interval_us: int) -> bool:
        """A peer's SET_MESSAGE_INTERVAL for one of our outputs: ``interval_us`` > 0 that period,
        0 the configured default, -1 off (the position messages go off with
        LOCAL_POSITION_NED's rate). False for a message we do not send periodically."""
        cfg = self.config
        default = {"LOCAL_POSITION_NED": cfg.local_position_hz, "ODOMETRY": cfg.local_position_hz,
                   "ESTIMATOR_STATUS": cfg.estimator_status_hz, "HEARTBEAT": cfg.heartbeat_hz,
                   "GPS_INPUT": cfg.gps_input_hz, "GLOBAL_POSITION_INT": cfg.local_position_hz,
                   "GPS_GLOBAL_ORIGIN": 1.0 / cfg.origin_interval_s if cfg.origin_interval_s else 0.0,
                   "ATTITUDE": cfg.attitude_hz, "ATTITUDE_QUATERNION": cfg.attitude_hz}
        if name not in default:
            return False
        hz = default[name] if interval_us == 0 else (1e6 / interval_us if interval_us > 0 else -1.0)
        off = hz < 0 or (hz == 0 and name in ("GPS_GLOBAL_ORIGIN", "ATTITUDE", "ATTITUDE_QUATERNION"))
        self.set_rate_hz(name, None if off else hz)
        return True

    def set_rate_hz(self, name: str, rate: float | None) -> None:
        """Output ``name``'s rate in place (Hz; 0 every call; None off): the schedule that holds
        it sees the change. (ATTITUDE and ATTITUDE_QUATERNION share one rate, as the position
        messages do.)"""
        on = rate is not None
        if name in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ODOMETRY"):
            # they share one rate grid: a rate for one sets it, "off" turns that one off
            if name == "ODOMETRY":
                self._odometry = on
            elif name == "GLOBAL_POSITION_INT":
                self._gpi = on
            if on or name == "LOCAL_POSITION_NED":
                self._pos_rate.set_rate(rate)
        elif name == "ESTIMATOR_STATUS":
            self._status_rate.set_rate(rate)
        elif name == "HEARTBEAT":
            self._hb_rate.set_rate(rate)
        elif name == "GPS_INPUT":
            self._gps_input_rate.set_rate(rate)
        elif name in ("ATTITUDE", "ATTITUDE_QUATERNION"):
            self._att_rate.set_rate(rate)
        else:
            self._origin_rate.set_rate(rate)

    def statustext(self, text: str, severity: int, time_us: int) -> list[bytes]:
        """STATUSTEXT frames: one for a text of up to 50 bytes; a longer one in MAVLink 2 chunks
        of 50 sharing a non-zero ``id``, numbered by ``chunk_seq``, the last shorter than 50 (an
        empty one after a text that fills its last chunk), as QGroundControl and MAVProxy join
        them."""
        chunks = _utf8_chunks(text, 50)
        if len(chunks) == 1:
            return [self.pack("STATUSTEXT", (severity, chunks[0], 0, 0), time_us)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        self._text_id = self._text_id % 0xFFFF + 1
        return [self.pack("STATUSTEXT", (severity, c, self._text_id, k), time_us) for k, c in enumerate(chunks)]

    def heartbeat(self, time_us: int) -> list[bytes]:
        """HEARTBEAT at its rate; custom_mode carries the NavMode."""
        if not self._hb_rate.due(time_us):
            return []
        return [self.heartbeat_frame(time_us)]

    def heartbeat_frame(self, time_us: int) -> bytes:
        """One HEARTBEAT now, whatever its rate (an answer to REQUEST_MESSAGE)."""
        return self.pack("HEARTBEAT", (
            int(self._mode), mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0,
            _MODE_STATE.get(self._mode, mavlink2.MAV_STATE_STANDBY), 3), time_us)

    def event(self, ev: NavEvent) -> list[bytes]:
        """STATUSTEXT frames for a mode change (:meth:`statustext`)."""
        if ev.kind == EventKind.RESET:
            self.resets += 1
        # an event kind added later still goes out, as INFO
        return self.statustext(ev.text or ev.kind.value, _EVENT_SEVERITY.get(ev.kind, mavlink2.MAV_SEVERITY_INFO),
                               ev.time_us)

    def spoof_signal(self, spoofed: bool, gps_instance: int, target_sysid: int, target_compid: int,
                     time_us: int) -> list[bytes]:
        """The COMMAND_LONG ``codec.spoof_command`` telling the vehicle GPS ``gps_instance`` is
        (``spoofed``) or is no longer spoofed; none with the command 0."""
        cmd = self.config.spoof_command
        if not cmd:
            return []
        return [self.pack_fields("COMMAND_LONG", time_us, target_system=target_sysid, target_component=target_compid,
                                 command=cmd, confirmation=0, param1=1.0 if spoofed else 0.0,
                                 param2=float(gps_instance))]

    def command_ack(self, command: int, result: int, target_sysid: int, target_compid: int,
                    time_us: int) -> bytes:
        """COMMAND_ACK, e.g. for a MAV_CMD_REQUEST_MESSAGE we answered (result 0 = accepted)."""
        return self.pack("COMMAND_ACK", (command, result, 0, 0, target_sysid, target_compid), time_us)


def _utf8_chunks(text: str, size: int) -> list[bytes]:
    """``text`` as UTF-8 in pieces of at most ``size`` bytes, none splitting a character."""
    out, cur = [], b""
    for ch in text:
        b = ch.encode("utf-8", "replace")
        if len(cur) + len(b) > size:
            out.append(cur)
            cur = b""
        cur += b
    out.append(cur)
    return out


def warm_up() -> None:
    """Compile (first run) or load the decoder's kernels as a live link's frames call them -- the
    framing (framing.frame_at), the IMU decoder (imurun.imu_one), the timeline's rules
    (timeline.map_time, take), the run decoder a datagram's frames go to (imurun.imu_run) --
    before a live run opens its links (:func:`navsvc.warmup.warm_up`): on a fresh install each
    would be a compile of seconds at the first frame."""
    from .timeline import N_C, N_S, N_T, take
    enc = Encoder(CodecConfig(own_sysid=2, own_compid=1))
    dec = Decoder()
    frames = [enc.pack_fields("RAW_IMU", 0, time_usec=1000 + k, zacc=-1000) for k in range(3)]
    for k in range(2):
        dec.feed(frames[k], "warm", k)
    (last,) = dec.frames(frames[2], "warm", 2)
    dec.imu_run(np.frombuffer(last, np.uint8), np.zeros(1, np.int64), np.array([len(last)], np.int64), 0, 1, "warm",
                (np.zeros(1, np.int64), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3))))
    # (the held-run and clock-gap paths take a sample directly)
    take(np.zeros(N_S, np.int64), np.zeros(N_C, np.int64), np.zeros(N_T, np.int64), 1, 0, False, 0)


def decode_message(frame: bytes):
    """The pymavlink message object of one complete frame (for logging what we sent), or None."""
    try:
        return _pymav().decode(bytearray(frame))
    except Exception:  # pymavlink raises its own MAVError and others on frames it cannot decode
        return None
