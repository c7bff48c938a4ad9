"""JSON Schemas for every JSON topic of a navsvc MCAP log.

Three families, all JSON Schema draft 2020-12 (what Foxglove reads):

- MAVLink messages: generated from the pymavlink ``common`` dialect's own
  definition of each message (field names, C types, array lengths, units and
  enum names), so a plotted field carries its wire unit in its description.
- navsvc samples: generated from the frozen dataclasses of ``navsvc.types``
  (field names, Python type hints; units from the naming convention of the
  package, see ``navsvc``).
- Foxglove's well-known schemas (``foxglove.LocationFix``, ``foxglove.Log``,
  ``foxglove.PoseInFrame``, ``foxglove.FrameTransform``), written out here
  from Foxglove's published definitions so the map, 3-D and log panels
  recognise the topics by schema name.

Every generator is cached: a schema is built once per message type per process.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import types as _pytypes
import typing
from typing import Any, get_type_hints

DRAFT = "https://json-schema.org/draft/2020-12/schema"

# Non-finite floats are written as null (JSON has no NaN), hence number-or-null.
_NUMBER = {"type": ["number", "null"]}

_C_INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
    "uint8_t_mavlink_version": (0, 2**8 - 1),
}

# MAVLink header fields the logger adds to each decoded message.
MAVLINK_HEADER_FIELDS = ("_sysid", "_compid", "_seq")


# --------------------------------------------------------------------------- MAVLink

def _mavlink_field(ctype: str, length: int, unit: str, enum_name: str | None) -> dict:
    desc = []
    if unit:
        desc.append(f"unit: {unit}")
    if enum_name:
        desc.append(f"enum: {enum_name}")
    desc.append(f"MAVLink type: {ctype}{f'[{length}]' if length else ''}")
    if ctype == "char":
        out: dict[str, Any] = {"type": "string"}
        if length:
            out["maxLength"] = length
    else:
        if ctype in ("float", "double"):
            item: dict[str, Any] = dict(_NUMBER)
        else:
            lo, hi = _C_INT_RANGES[ctype]
            item = {"type": "integer", "minimum": lo, "maximum": hi}
        if length:
            out = {"type": "array", "items": item, "maxItems": length}
        else:
            out = item
    out["description"] = "; ".join(desc)
    return out


@functools.cache
def mavlink_schema(msg_type: str | type) -> dict:
    """JSON Schema of one decoded MAVLink message.

    Parameters
    ----------
    msg_type : str or type
        Message name as pymavlink spells it (``"GPS_RAW_INT"``, looked up in
        the MAVLink 2 ``common`` dialect), or a pymavlink message class of any
        dialect.

    Returns
    -------
    dict
        A JSON Schema object with one property per field (its unit, enum and
        C type in the description) and the ``_sysid``, ``_compid``, ``_seq``
        header fields.
    """
    cls = mavlink_class(msg_type) if isinstance(msg_type, str) else msg_type
    msg_type = cls.msgname
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    props: dict[str, Any] = {}
    for name, ctype in zip(cls.fieldnames, cls.fieldtypes):
        props[name] = _mavlink_field(ctype, lengths.get(name, 0), cls.fieldunits_by_name.get(name, ""),
                                     cls.fieldenums_by_name.get(name))
    props["_sysid"] = {"type": "integer", "minimum": 0, "maximum": 255, "description": "sender system id"}
    props["_compid"] = {"type": "integer", "minimum": 0, "maximum": 255, "description": "sender component id"}
    props["_seq"] = {"type": "integer", "minimum": 0, "maximum": 255, "description": "packet sequence number"}
    return {
        "$schema": DRAFT,
        "title": f"mavlink.{msg_type}",
        "description": f"MAVLink {msg_type} (id {cls.id}), decoded by pymavlink; units as on the wire",
        "type": "object",
        "properties": props,
        "required": list(cls.fieldnames),
    }


@functools.cache
def mavlink_class(msg_type: str) -> type:
    """The pymavlink class of ``msg_type`` in the MAVLink 2 ``common`` dialect."""
    from pymavlink.dialects.v20 import common as mavlink2

    cls = getattr(mavlink2, f"MAVLink_{msg_type.lower()}_message", None)
    if cls is None:
        raise KeyError(f"unknown MAVLink message type {msg_type!r}")
    return cls


# --------------------------------------------------------------------------- navsvc

# Units that the naming convention alone does not tell (the rest are SI by the
# package conventions; names ending in a unit say it).
_UNITS = {
    "time_us": "us", "time_since_fix_us": "us",
    "lat_rad": "rad", "lon_rad": "rad", "alt_m": "m", "yaw_rad": "rad",
    "pos_n": "m, NED", "vel_n": "m/s, NED", "vel_ne": "m/s, north and east", "vel_d": "m/s, down",
    "quat_nb": "unit quaternion (w, x, y, z), body FRD -> nav NED",
    "pos_sigma_m": "m, 1-sigma N, E, D", "vel_sigma_m_s": "m/s, 1-sigma N, E, D",
    "att_sigma_rad": "rad, 1-sigma roll, pitch, yaw",
    "gyro_bias_b": "rad/s, body FRD", "accel_bias_b": "m/s^2, body FRD",
    "gyro_b": "rad/s, body FRD", "accel_b": "m/s^2 specific force, body FRD", "mag_b": "gauss, body FRD",
    "h_acc_m": "m, 1-sigma", "v_acc_m": "m, 1-sigma", "vel_acc_m_s": "m/s, 1-sigma",
    "innovation": "pos N, E, D [m], vel N, E[, D] [m/s]",
    "innovation_var": "diagonal of H P H^T + R (R with its adaptive scale, as fused), m^2 and (m/s)^2",
    "pos_horiz_sigma_m": "m, 1-sigma", "pos_vert_sigma_m": "m, 1-sigma",
}


def _type_schema(hint: Any) -> dict:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, _pytypes.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        inner = _type_schema(args[0]) if len(args) == 1 else {"anyOf": [_type_schema(a) for a in args]}
        if "type" in inner:
            t = inner["type"]
            inner = {**inner, "type": sorted(set(t if isinstance(t, list) else [t]) | {"null"})}
            return inner
        return {"anyOf": [inner, {"type": "null"}]}
    if origin is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": "array", "items": _type_schema(args[0])}
        return {"type": "array", "prefixItems": [_type_schema(a) for a in args],
                "minItems": len(args), "maxItems": len(args)}
    if isinstance(hint, type) and issubclass(hint, enum.IntEnum):
        return {"type": "integer", "enum": [int(m) for m in hint],
                "description": ", ".join(f"{int(m)} {m.name}" for m in hint)}
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return {"type": "string", "enum": [m.value for m in hint]}
    if hint is bool:
        return {"type": "boolean"}
    if hint is int:
        return {"type": "integer"}
    if hint is float:
        return dict(_NUMBER)
    if hint is str:
        return {"type": "string"}
    raise TypeError(f"no JSON Schema for type {hint!r}")


def enum_name_fields(cls: type) -> tuple[str, ...]:
    """Fields of dataclass ``cls`` that are IntEnums: the log adds ``<field>_name`` beside each."""
    hints = get_type_hints(cls)
    return tuple(f.name for f in dataclasses.fields(cls)
                 if isinstance(hints[f.name], type) and issubclass(hints[f.name], enum.IntEnum))


@functools.cache
def dataclass_schema(cls: type) -> dict:
    """JSON Schema of a ``navsvc.types`` sample as the logger writes it.

    Tuples become arrays, IntEnums integers (and a ``<field>_name`` string
    beside each), Enums their string value, ``X | None`` allows null.
    """
    hints = get_type_hints(cls)
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        s = _type_schema(hints[f.name])
        unit = _UNITS.get(f.name)
        if unit:
            s["description"] = (s.get("description", "") + "; " if "description" in s else "") + f"unit: {unit}"
        props[f.name] = s
    names = enum_name_fields(cls)
    for name in names:
        props[f"{name}_name"] = {"type": "string", "enum": [m.name for m in hints[name]]}
    doc = (cls.__doc__ or "").strip().splitlines()
    return {
        "$schema": DRAFT,
        "title": f"navsvc.{cls.__name__}",
        "description": doc[0] if doc else cls.__name__,
        "type": "object",
        "properties": props,
        "required": [f.name for f in dataclasses.fields(cls)] + [f"{n}_name" for n in names],
    }


def object_schema(title: str, description: str, properties: dict[str, dict],
                  required: list[str] | None = None) -> dict:
    """A small JSON Schema object (for topics that are not a dataclass)."""
    return {"$schema": DRAFT, "title": title, "description": description, "type": "object",
            "properties": properties, "required": list(properties) if required is None else required}


def number_array(n: int | None = None, description: str = "") -> dict:
    """Schema of an array of numbers (``n`` long if given)."""
    out: dict[str, Any] = {"type": "array", "items": dict(_NUMBER)}
    if n is not None:
        out.update(minItems=n, maxItems=n)
    if description:
        out["description"] = description
    return out


# --------------------------------------------------------------------------- Foxglove

_TIME = {
    "type": "object", "title": "time", "description": "Timestamp of the message (service timeline)",
    "properties": {"sec": {"type": "integer", "minimum": 0},
                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
    "required": ["sec", "nsec"],
}
_VECTOR3 = {
    "type": "object", "title": "foxglove.Vector3",
    "properties": {k: {"type": "number"} for k in "xyz"}, "required": ["x", "y", "z"],
}
_QUATERNION = {
    "type": "object", "title": "foxglove.Quaternion",
    "properties": {k: {"type": "number"} for k in "xyzw"}, "required": ["x", "y", "z", "w"],
}

LOCATION_FIX = {
    "$schema": DRAFT,
    "title": "foxglove.LocationFix",
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string", "description": "Frame for the sensor"},
        "latitude": {"type": "number", "description": "Latitude in degrees"},
        "longitude": {"type": "number", "description": "Longitude in degrees"},
        "altitude": {"type": "number", "description": "Altitude in meters"},
        "position_covariance": {
            "type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9,
            "description": "Position covariance (m^2), ENU, row-major",
        },
        "position_covariance_type": {
            "type": "integer", "enum": [0, 1, 2, 3],
            "description": "0 UNKNOWN, 1 APPROXIMATED, 2 DIAGONAL_KNOWN, 3 KNOWN",
        },
    },
    "required": ["latitude", "longitude", "altitude", "position_covariance", "position_covariance_type"],
}

LOG = {
    "$schema": DRAFT,
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                  "description": "0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},
        "message": {"type": "string"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

POSE_IN_FRAME = {
    "$schema": DRAFT,
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "pose": {
            "type": "object", "title": "foxglove.Pose",
            "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
            "required": ["position", "orientation"],
        },
    },
    "required": ["timestamp", "frame_id", "pose"],
}

FRAME_TRANSFORM = {
    "$schema": DRAFT,
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}

FOXGLOVE = {s["title"]: s for s in (LOCATION_FIX, LOG, POSE_IN_FRAME, FRAME_TRANSFORM)}
