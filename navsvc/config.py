"""Typed configuration: every field has a default, a unit and limits.

Sections are frozen dataclasses whose fields are declared with :func:`param`
(or are nested sections). :func:`build` turns a TOML mapping into a section,
checking names, types and limits, and raises :class:`ConfigError` naming the
file and the dotted field. ``--set key=value`` overrides are applied to the
mapping before building, so they are checked the same way.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path
from typing import Any, get_type_hints

from .errors import ConfigError


def param(default: Any, *, unit: str = "", lo: float | None = None, hi: float | None = None,
          choices: tuple | None = None, doc: str = "") -> Any:
    """Declare a configuration field with its default, unit and limits."""
    meta = {"unit": unit, "lo": lo, "hi": hi, "choices": choices, "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def section(cls: type) -> Any:
    """Declare a nested configuration section, defaulting to its own defaults."""
    return dataclasses.field(default_factory=cls, metadata={"section": True})


def load_toml(path: str | Path) -> dict:
    p = Path(path)
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such configuration file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a TOML file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a TOML file (it is not UTF-8 text)") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: malformed TOML: {exc}") from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=value``; the value is read as TOML, else kept as a string."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected key=value")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return [k.strip() for k in key.split(".")], value


def format_override(key: str, value: Any) -> str:
    """``key=value`` with the value written as TOML: what :func:`parse_override` reads back."""
    def lit(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(lit(x) for x in v) + "]"
        if isinstance(v, str):
            return json.dumps(v)
        return repr(v)
    return f"{key}={lit(value)}"


def apply_overrides(mapping: dict, overrides: list[str]) -> dict:
    """Return a copy of ``mapping`` with each ``key=value`` override set."""
    out = _deep_copy(mapping)
    for text in overrides:
        keys, value = parse_override(text)
        node = out
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {text!r}: {k} is not a section")
        node[keys[-1]] = value
    return out


def _deep_copy(m: dict) -> dict:
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in m.items()}


def build(cls: type, mapping: dict | None = None, *, source: str = "config", prefix: str = "") -> Any:
    """Build section ``cls`` from ``mapping``, checking every field.

    Unknown keys, wrong types and values outside the limits raise
    :class:`ConfigError` with ``source: dotted.field = value: why``.
    """
    mapping = mapping or {}
    if not isinstance(mapping, dict):
        raise ConfigError(f"{source}: {prefix.rstrip('.') or 'top level'} must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(mapping) - set(fields))
    if unknown:
        name = prefix + unknown[0]
        known = ", ".join(sorted(fields))
        raise ConfigError(f"{source}: unknown field {name!r} (known here: {known})")
    hints = get_type_hints(cls)
    values = {}
    for name, f in fields.items():
        if name not in mapping:
            continue
        dotted = prefix + name
        raw = mapping[name]
        if f.metadata.get("section"):
            values[name] = build(hints[name], raw, source=source, prefix=dotted + ".")
        else:
            values[name] = _check(dotted, raw, f, hints[name], source)
    return cls(**values)


def _check(dotted: str, value: Any, f: dataclasses.Field, hint: Any, source: str) -> Any:
    meta = f.metadata
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    where = f"{source}: {dotted} = {value!r}"
    default = f.default
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false")
    elif isinstance(default, (int, float)) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: must be a number{unit}")
        if isinstance(default, int) and isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f"{where}: must be a whole number{unit}")
            value = int(value)
        if isinstance(default, float):
            value = float(value)
        _in_limits(where, value, meta, unit)
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where}: must be a string")
    elif isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(default) or \
                any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise ConfigError(f"{where}: must be a list of {len(default)} numbers{unit}")
        value = tuple(float(v) for v in value)
        for v in value:
            _in_limits(where, v, meta, unit)
    elif default is None:
        pass  # optional values: checked by the owner where they are used
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(str, choices))}")
    return value


UNBOUNDED = 1e6  # the limit of a number that declares none: finite, and nothing a product overflows on


def _in_limits(where: str, value: float, meta: Any, unit: str) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        lo, hi = -UNBOUNDED, UNBOUNDED
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]{unit}"
        raise ConfigError(f"{where}: out of range {rng}")


def to_dict(obj: Any) -> dict:
    """The configuration as a plain mapping (for logs and ``--set`` round trips)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        out[f.name] = to_dict(v) if dataclasses.is_dataclass(v) else (list(v) if isinstance(v, tuple) else v)
    return out


def describe(cls: type, prefix: str = "") -> list[tuple[str, Any, str, str]]:
    """(dotted name, default, unit and range, doc) for every field: for ``--help`` and the README."""
    rows = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("section"):
            rows += describe(hints[f.name], prefix + f.name + ".")
            continue
        m = f.metadata
        rng = ""
        if m.get("lo") is not None or m.get("hi") is not None:
            rng = f"[{m.get('lo', '')}, {m.get('hi', '')}]"
        if m.get("choices"):
            rng = "|".join(map(str, m["choices"]))
        rows.append((prefix + f.name, f.default, f"{m.get('unit', '')} {rng}".strip(), m.get("doc", "")))
    return rows


def from_flat(cls: type, flat: dict[str, str], *, source: str = "log metadata") -> Any:
    """Rebuild section ``cls`` from ``dotted.key -> str`` (a configuration recorded in a log).

    Each value is read as TOML (numbers, booleans, lists), except where the
    field is a string; keys the section no longer has are left out, so an old
    log still replays with today's defaults for what it did not record.
    """
    mapping: dict = {}
    for key, text in flat.items():
        keys = key.split(".")
        f = field_at(cls, keys)
        if f is None:
            continue
        if isinstance(f.default, str):
            value: Any = text
        else:
            try:
                value = tomllib.loads(f"v = {text}")["v"]
            except tomllib.TOMLDecodeError:
                value = text
        node = mapping
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
    return build(cls, mapping, source=source)


def field_at(cls: type, keys: list[str]) -> dataclasses.Field | None:
    """The field of section ``cls`` at dotted ``keys`` (``["gps", "latency_s"]``), None if none."""
    for i, k in enumerate(keys):
        fields = {f.name: f for f in dataclasses.fields(cls)}
        f = fields.get(k)
        if f is None:
            return None
        if f.metadata.get("section"):
            if i == len(keys) - 1:
                return None
            cls = get_type_hints(cls)[k]
        else:
            return f if i == len(keys) - 1 else None
    return None


def to_toml(cls: type, values: Any = None) -> str:
    """Section ``cls`` as a commented TOML file: its defaults, or the ``values`` of an instance."""
    lines: list[str] = []
    current = None
    for name, default, unit_range, doc in describe(cls):
        sect, _, key = name.rpartition(".")
        if values is not None:
            default = values
            for k in name.split("."):
                default = getattr(default, k)
        if sect != current:
            lines.append(f"\n[{sect}]" if sect else "")
            current = sect
        note = "; ".join(x for x in (unit_range, doc) if x)
        lines.append(f"{key} = {_toml_value(default)}" + (f"  # {note}" if note else ""))
    return "\n".join(lines).lstrip("\n") + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        return '""'
    return repr(v)
