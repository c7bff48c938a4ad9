"""navsvc's own settings as MAVLink parameters: the table, and the parameter protocol.

A ground station lists, reads and sets them as it does an autopilot's
(QGroundControl's parameter page, MAVProxy's ``param fetch`` / ``param set``),
addressed to navsvc's component (``codec.own_sysid`` / ``own_compid``, or
component 0 = every component).

Each parameter is one field of the configuration (:data:`PARAMS`: name -> dotted key;
``navsvc config`` shows every field with its unit, limits and meaning), so a
value set here is checked exactly as ``--set key=value`` checks it, and the error
names the field. Values on the wire are floats, C-cast (ArduPilot's convention):
a number as itself, a boolean 0 or 1, a choice its index in the field's choices.
Types: MAV_PARAM_TYPE_REAL32 for numbers with a fraction, INT32 for whole
numbers, UINT8 for booleans and choices. Floats are kept to 7 significant
digits (a float32's), so 0.2 set is 0.2 saved.

The protocol
------------
PARAM_REQUEST_LIST
    Every parameter as PARAM_VALUE (``param_count``, ``param_index`` in table order).
PARAM_REQUEST_READ
    One, by name (``param_index`` -1) or by index; an unknown one is not answered.
FILE_TRANSFER_PROTOCOL
    Refused at once (NAK, unknown command): navsvc serves no files, and a ground
    station that first asks for the parameter file (MAVProxy) falls back to
    PARAM_REQUEST_LIST instead of waiting for a timeout.
PARAM_SET
    Checked, then (1) saved to the TOML file the service was started with
    (``--config``; :func:`navsvc.configfile.save_setting` keeps the file's other
    lines), (2) put in effect at once where that is safe (the output rates:
    ``live`` below), else used from the next start (the filter is built once, at
    the first sample: changing it in flight would restart navigation), and (3)
    echoed as PARAM_VALUE to every link, with a STATUSTEXT saying which of the two
    it was. Refused (a STATUSTEXT says why; PARAM_VALUE echoes the value in force
    to the sender): a value outside the field's limits or of the wrong kind; an
    unsigned sender while signing is on (``codec.signing_key``, even with
    ``accept_unsigned``); a parameter that only takes effect at the next start
    when there is no ``--config`` file to save it to.

A value read is the one the run was started with (file, then ``--set``) or set
since; settings taken from the vehicle's own parameters at start
(:mod:`navsvc.io.vehicleparams`) are not shown here. A ``--set`` given at the
next start still wins over the saved file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from ..config import apply_overrides, build, field_at, format_override, to_dict
from ..errors import ConfigError
from .codec import Decoded

REQUESTS = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "FILE_TRANSFER_PROTOCOL")
_FTP_NAK, _FTP_UNKNOWN_COMMAND = 129, 7  # MAVLink FTP: the NAK opcode, its "unknown command" error
NAME_MAX = 16  # PARAM_VALUE param_id: char[16]
_REAL32, _INT32, _UINT8 = (mavlink2.MAV_PARAM_TYPE_REAL32, mavlink2.MAV_PARAM_TYPE_INT32,
                           mavlink2.MAV_PARAM_TYPE_UINT8)
_INFO, _WARNING = mavlink2.MAV_SEVERITY_INFO, mavlink2.MAV_SEVERITY_WARNING


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter: its MAVLink name, the configuration field it is, and how it takes effect.

    ``index``: the element of a field that is a list (the lever arm's x, y, z).
    ``live``: the output whose rate it sets at once (:meth:`~navsvc.io.codec.Encoder.set_rate_hz`);
    None: it is used from the next start.
    """

    name: str
    key: str
    index: int | None = None
    live: str | None = None


PARAMS: tuple[Param, ...] = (
    # the GNSS receiver and its antenna
    Param("NS_GPS_LAG", "filter.gps.latency_s"),
    Param("NS_GPS_LAG_EST", "filter.gps.estimate_latency"),
    Param("NS_GPS_ARM_X", "filter.gps.lever_arm_b", 0),
    Param("NS_GPS_ARM_Y", "filter.gps.lever_arm_b", 1),
    Param("NS_GPS_ARM_Z", "filter.gps.lever_arm_b", 2),
    Param("NS_GPS_POS_SD", "filter.gps.pos_sigma_m"),
    Param("NS_GPS_ALT_SD", "filter.gps.alt_sigma_m"),
    Param("NS_GPS_VEL_SD", "filter.gps.vel_sigma_m_s"),
    Param("NS_GPS_TIMEOUT", "filter.gps.timeout_s"),
    Param("NS_GPS_MIN_FIX", "filter.gps.min_fix_type"),
    # the vehicle, the IMU, the aids
    Param("NS_VEHICLE", "filter.vehicle"),
    Param("NS_ACC_NOISE", "filter.imu.accel_noise"),
    Param("NS_GYR_NOISE", "filter.imu.gyro_noise"),
    Param("NS_MAG_USE", "filter.mag.enabled"),
    Param("NS_MAG_DECL", "filter.align.mag_declination_rad"),
    Param("NS_MAG_DECL_WMM", "filter.align.declination_from_model"),
    Param("NS_ZUPT", "filter.constraints.zupt"),
    Param("NS_NHC", "filter.constraints.nhc"),
    Param("NS_LANES", "filter.lanes.count"),
    # the vehicle's link
    Param("NS_VEH_SYSID", "codec.vehicle_sysid"),
    Param("NS_REQ_IMU_HZ", "codec.request_imu_hz"),
    Param("NS_REQ_GPS_HZ", "codec.request_gps_hz"),
    Param("NS_READ_PARAMS", "codec.read_params"),
    # what goes out
    Param("NS_LPOS_HZ", "codec.local_position_hz", live="LOCAL_POSITION_NED"),
    Param("NS_STAT_HZ", "codec.estimator_status_hz", live="ESTIMATOR_STATUS"),
    Param("NS_HB_HZ", "codec.heartbeat_hz", live="HEARTBEAT"),
    Param("NS_ATT_HZ", "codec.attitude_hz", live="ATTITUDE"),
    Param("NS_GPSIN_HZ", "codec.gps_input_hz", live="GPS_INPUT"),
    Param("NS_ORIGIN_S", "codec.origin_interval_s", live="GPS_GLOBAL_ORIGIN"),
    Param("NS_ODOM", "codec.odometry"),
    Param("NS_GPI", "codec.global_position_int"),
    Param("NS_GPSIN", "codec.gps_input"),
    Param("NS_LOG_SOL_HZ", "output.solution_log_hz"),
)
BY_NAME = {p.name: p for p in PARAMS}


def _service_config() -> type:
    from ..settings import ServiceConfig  # late: it imports the whole estimator, the table does not need it
    return ServiceConfig


def field_of(p: Param) -> dataclasses.Field:
    """The configuration field of parameter ``p``."""
    f = field_at(_service_config(), p.key.split("."))
    if f is None:
        raise KeyError(p.key)
    return f


def _kind(f: dataclasses.Field) -> str:
    d = f.default
    if isinstance(d, bool):
        return "bool"
    if f.metadata.get("choices"):
        return "choice"
    if isinstance(d, int):
        return "int"
    return "float"  # floats, and a list's elements


def wire_type(p: Param) -> int:
    """The parameter's MAV_PARAM_TYPE."""
    kind = _kind(field_of(p))
    return _REAL32 if kind == "float" else _INT32 if kind == "int" else _UINT8


def describe() -> list[tuple[str, str, str, str, str]]:
    """(name, configuration key, type, unit and range, how it takes effect) for every parameter:
    for the documentation."""
    rows = []
    for p in PARAMS:
        f = field_of(p)
        m = f.metadata
        kind = _kind(f)
        if kind == "choice":
            rng = ", ".join(f"{i} {c}" for i, c in enumerate(m["choices"]))
        elif kind == "bool":
            rng = "0, 1"
        else:
            lo, hi = m.get("lo"), m.get("hi")
            rng = f"{m.get('unit', '')} [{lo}, {hi}]".strip() if lo is not None or hi is not None else m.get("unit", "")
        key = p.key + (f"[{p.index}]" if p.index is not None else "")
        rows.append((p.name, key, {"float": "REAL32", "int": "INT32"}.get(kind, "UINT8"), rng,
                     "at once" if p.live else "next start"))
    return rows


def markdown_table() -> str:
    """Every parameter as a Markdown table row, with its field's meaning (docs/30.md holds it)."""
    rows = ["| name | field | type | unit, range | takes effect | meaning |", "|---|---|---|---|---|---|"]
    for (name, key, kind, rng, effect), p in zip(describe(), PARAMS):
        doc = field_of(p).metadata["doc"].replace("|", "/")
        rows.append(f"| {name} | {key} | {kind} | {rng} | {effect} | {doc} |")
    return "\n".join(rows) + "\n"


def value_of(p: Param, config) -> float:
    """The wire value of ``p`` in ``config`` (a ServiceConfig)."""
    v: Any = config
    for k in p.key.split("."):
        v = getattr(v, k)
    if p.index is not None:
        v = v[p.index]
    f = field_of(p)
    if _kind(f) == "choice":
        return float(f.metadata["choices"].index(v))
    return float(v)


def _from_wire(p: Param, value: float, config) -> Any:
    """The configuration value for wire value ``value`` (raises ConfigError naming ``p``)."""
    f = field_of(p)
    kind = _kind(f)
    where = f"PARAM_SET {p.name} = {value:g}"
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite")
    if kind == "bool":
        if value not in (0.0, 1.0):
            raise ConfigError(f"{where}: must be 0 or 1")
        return value == 1.0
    if kind == "choice":
        choices = f.metadata["choices"]
        if not value.is_integer() or not 0 <= value < len(choices):
            named = ", ".join(f"{i} {c}" for i, c in enumerate(choices))
            raise ConfigError(f"{where}: must be one of {named}")
        return choices[int(value)]
    v = float(f"{value:.7g}")  # a float32's digits: 0.2 set is 0.2, not 0.200000003
    if p.index is None:
        return v
    old: Any = config
    for k in p.key.split("."):
        old = getattr(old, k)
    new = list(old)
    new[p.index] = v
    return tuple(new)


def checked(config, key: str, value: Any, source: str):
    """``config`` with ``key`` set to ``value``, every check of ``--set`` passed (ConfigError)."""
    from ..settings import check_config
    override = format_override(key, list(value) if isinstance(value, tuple) else value)
    mapping = apply_overrides(to_dict(config), [override])
    new = build(_service_config(), mapping, source=source)
    check_config(new, mapping, source)
    return new


class ParamServer:
    """The parameter protocol of one run.

    Parameters
    ----------
    config : ServiceConfig
        The configuration the run started with: the values read until one is set.
    encoder : navsvc.io.codec.Encoder
        Builds the answers; its rates change for the ``live`` parameters.
    path : str, optional
        The ``--config`` file, where a value set is saved; None: nothing is saved.
    send_all : callable
        Sends a frame on every link (the echo of a value set).
    say : callable
        ``say(name, text, severity)``: a STATUSTEXT (and the log's line) about parameter ``name``.
    """

    def __init__(self, config, encoder, *, path: str | None, send_all: Callable[[bytes], None],
                 say: Callable[[str, str, int], None]):
        self.config = config
        self._enc = encoder
        self._path = path
        self._send_all = send_all
        self._say = say
        self._own = (config.codec.own_sysid, config.codec.own_compid)
        self._signed_only = config.codec.key_bytes() is not None
        self.sets = 0  # values set (and saved, where there is a file)

    def handle(self, d: Decoded, reply: Callable[[bytes], None]) -> None:
        """A PARAM_REQUEST_LIST, PARAM_REQUEST_READ or PARAM_SET; answers go to ``reply`` (the
        link it came by) except a set's echo, which goes to every link."""
        m = d.message()
        if m is None or m.target_system not in (0, self._own[0]) or m.target_component not in (0, self._own[1]):
            return
        if d.msg_type == "FILE_TRANSFER_PROTOCOL":
            if m.target_component == self._own[1] and m.payload[3] < _FTP_NAK - 1:  # a request, not a reply
                reply(self._ftp_nak(m.payload, d.sysid, d.compid))
            return
        if d.msg_type == "PARAM_REQUEST_LIST":
            for i, p in enumerate(PARAMS):
                reply(self._value(p, i))
            return
        if d.msg_type == "PARAM_REQUEST_READ" and m.param_index >= 0:
            p = PARAMS[m.param_index] if m.param_index < len(PARAMS) else None
        else:
            p = BY_NAME.get(m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else "")
        if p is None:
            return  # not ours (with component 0: another component's to answer)
        if d.msg_type == "PARAM_REQUEST_READ":
            reply(self._value(p))
            return
        refusal = self._set(p, float(m.param_value), d)
        if refusal:
            self._say(p.name, refusal, _WARNING)
            reply(self._value(p))

    def _ftp_nak(self, payload: list[int], sysid: int, compid: int) -> bytes:
        """MAVLink FTP refused at once: a ground station that asks for the parameter file first
        (MAVProxy's ``param fetch``) falls back to PARAM_REQUEST_LIST instead of timing out."""
        seq = (payload[0] | payload[1] << 8) + 1
        nak = [seq & 0xFF, (seq >> 8) & 0xFF, payload[2], _FTP_NAK, 1, payload[3], 0, 0, 0, 0, 0, 0,
               _FTP_UNKNOWN_COMMAND]
        return self._enc.pack_fields("FILE_TRANSFER_PROTOCOL", 0, target_network=0,
                                     target_system=sysid, target_component=compid,
                                     payload=nak + [0] * (251 - len(nak)))

    def _value(self, p: Param, index: int | None = None) -> bytes:
        return self._enc.pack_fields("PARAM_VALUE", 0, param_id=p.name, param_value=value_of(p, self.config),
                                     param_type=wire_type(p), param_count=len(PARAMS),
                                     param_index=PARAMS.index(p) if index is None else index)

    def _set(self, p: Param, value: float, d: Decoded) -> str | None:
        """Set ``p``; the refusal's text, or None when it was set."""
        if self._signed_only and not d.signed:
            return f"{p.name} not set: signing is on and {d.sysid}/{d.compid} did not sign"
        if p.live is None and self._path is None:
            return f"{p.name} not set: it applies at the next start, and no --config file holds it"
        try:
            v = _from_wire(p, value, self.config)
            new = checked(self.config, p.key, v, f"PARAM_SET {p.name}")
        except ConfigError as exc:
            return str(exc)
        self.config = new
        self.sets += 1
        saved = ""
        if self._path is not None:
            from ..configfile import save_setting
            try:
                save_setting(self._path, p.key, v)
                saved = " saved,"
            except ConfigError as exc:
                saved = f" not saved ({exc}),"
        if p.live is not None:
            self._enc.set_rate_hz(p.live, _live_rate(p, v))
            self._say(p.name, f"{p.name} = {value_of(p, new):g}{saved} in effect", _INFO)
        else:
            self._say(p.name, f"{p.name} = {value_of(p, new):g}{saved} used from the next start", _INFO)
        self._send_all(self._value(p))
        return None


def _live_rate(p: Param, v: float) -> float | None:
    """The output rate (Hz; None off) a live parameter's value means."""
    if p.live == "GPS_GLOBAL_ORIGIN":
        return 1.0 / v if v > 0 else None
    if p.live == "ATTITUDE":
        return v if v > 0 else None
    return v
