"""Writing one setting back into a TOML configuration file, keeping the rest of it.

A setting changed while the service runs (a ground station's PARAM_SET,
:mod:`navsvc.io.mavparams`) is saved to the file the service was started with
(``--config``), so the next start uses it. The file is the user's: its other
lines, its comments and its order are kept. :func:`save_setting` edits the
one ``key = value`` line under its ``[table]`` header (or adds it), checks
that the edited text reads back as the old mapping with that one value
changed, and only if the file's layout defeats the edit (dotted keys, inline
tables) writes the whole mapping again, comments lost. The write is atomic:
a crash leaves the old file or the new one, never half of one.
"""

from __future__ import annotations

import os
import re
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from .config import format_override, load_toml
from .errors import ConfigError

_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\- ]+?)\s*\]\s*(#.*)?$")


def save_setting(path: str | Path, key: str, value: Any) -> bool:
    """Set dotted ``key`` to ``value`` in TOML file ``path``.

    Returns True when the file's own lines were kept (one line edited or added), False when it
    had to be rewritten whole. Raises :class:`ConfigError` (one line, naming the file) when it
    cannot be read or written.
    """
    p = Path(path)
    old = load_toml(p)
    text = p.read_text(encoding="utf-8")
    keys = key.split(".")
    want = _with(old, keys, value)
    line = format_override(keys[-1], value).replace("=", " = ", 1)
    edited = _edit(text, keys[:-1], keys[-1], line)
    kept = _reads_as(edited, want)
    _write(p, edited if kept else dump_toml(want))
    return kept


def _with(mapping: dict, keys: list[str], value: Any) -> dict:
    out = dict(mapping)
    node = out
    for k in keys[:-1]:
        child = node.get(k)
        node[k] = dict(child) if isinstance(child, dict) else {}
        node = node[k]
    node[keys[-1]] = list(value) if isinstance(value, tuple) else value
    return out


def _edit(text: str, table: list[str], name: str, line: str) -> str:
    """``text`` with ``name``'s line in ``[table]`` replaced by ``line`` (or added at the end of
    the table, or a new table at the end). A layout this does not follow (dotted keys, inline
    tables) gives a text the caller's read-back check refuses."""
    lines = text.splitlines()
    target = ".".join(table)
    inside = not table  # the top level is the lines before the first header
    start = 0 if not table else None
    end = None
    for i, raw in enumerate(lines):
        m = _HEADER.match(raw)
        if m:
            if inside:  # a table is defined once: its lines end at the next header
                end = i
                break
            if ".".join(part.strip().strip('"') for part in m.group(1).split(".")) == target:
                start, inside = i + 1, True
            continue
        if inside and re.match(rf"^\s*{re.escape(name)}\s*=", raw):
            lines[i] = line + _comment(raw)
            return "\n".join(lines) + "\n"
    if start is None:
        return "\n".join([*lines, "", f"[{target}]", line]).lstrip("\n") + "\n"
    end = len(lines) if end is None else end
    while end > start and not lines[end - 1].strip():
        end -= 1
    lines.insert(end, line)
    return "\n".join(lines) + "\n"


def _comment(raw: str) -> str:
    """The trailing ``# comment`` of a ``key = value`` line, where the value reads without it."""
    value = raw.partition("=")[2]
    hash_at = value.find("#")
    while hash_at >= 0:
        try:
            tomllib.loads("v = " + value[:hash_at])
            return "  " + value[hash_at:].strip()
        except tomllib.TOMLDecodeError:
            hash_at = value.find("#", hash_at + 1)
    return ""


def _reads_as(text: str, want: dict) -> bool:
    try:
        return tomllib.loads(text) == want
    except tomllib.TOMLDecodeError:
        return False


def dump_toml(mapping: dict) -> str:
    """A mapping of tables, numbers, booleans, strings and lists of numbers as TOML."""
    out: list[str] = []

    def table(prefix: str, m: dict) -> None:
        scalars = [(k, v) for k, v in m.items() if not isinstance(v, dict)]
        if scalars and prefix:
            out.append(f"\n[{prefix}]")
        for k, v in scalars:
            out.append(format_override(k, v).replace("=", " = ", 1))
        for k, v in m.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}" if prefix else k, v)
    table("", mapping)
    return "\n".join(out).lstrip("\n") + "\n"


def _write(p: Path, text: str) -> None:
    try:
        mode = p.stat().st_mode & 0o777
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
            os.replace(tmp, p)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError as exc:
        raise ConfigError(f"{p}: cannot write: {exc.strerror or exc}") from None
