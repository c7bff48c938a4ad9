"""The MCAP logger: everything the service sees and computes, crash-safe.

Topics and encodings
--------------------
=============================  ============  ===========================  =====================
topic                          encoding      schema                       written by
=============================  ============  ===========================  =====================
``/mavlink/raw/<link>``        ``mavlink``   none (the frame bytes)       :meth:`McapLogger.raw`
``/mavlink/<dir>/<MSG_TYPE>``  json          ``mavlink.<MSG_TYPE>``       :meth:`McapLogger.mavlink`
``/navsvc/solution``           json          ``navsvc.NavSolution``       :meth:`McapLogger.solution`
``/navsvc/solution/fix``       json          ``foxglove.LocationFix``     :meth:`McapLogger.solution`
``/navsvc/pose``               json          ``foxglove.PoseInFrame``     :meth:`McapLogger.solution`
``/navsvc/smoothed``           json          ``navsvc.NavSolution``       :meth:`McapLogger.smoothed`
``/navsvc/smoothed/fix``       json          ``foxglove.LocationFix``     :meth:`McapLogger.smoothed`
``/navsvc/smoothed/pose``      json          ``foxglove.PoseInFrame``     :meth:`McapLogger.smoothed`
``/tf``                        json          ``foxglove.FrameTransform``  :meth:`McapLogger.solution`
``/navsvc/fix_report``         json          ``navsvc.FixReport``         :meth:`McapLogger.fix_report`
``/gnss``, ``/gnss/fix``       json          ``navsvc.GnssFix``, LocFix   :meth:`McapLogger.gnss`
``/imu``                       json          ``navsvc.ImuSample``         :meth:`McapLogger.imu`
``/truth``, ``/truth/fix``     json          ``navsvc.TruthSample``, Loc  :meth:`McapLogger.truth`
``/truth/biases``              json          ``navsvc.TruthBiases``       :meth:`McapLogger.truth_biases`
``/navsvc/error``              json          ``navsvc.LiveError``         ``solution`` when truth is known
``/navsvc/filter``             json          ``navsvc.FilterInside``      :meth:`McapLogger.filter_inside`
``/navsvc/status``             json          ``navsvc.FilterStatus``      :meth:`McapLogger.status`
``/navsvc/event``              json          ``navsvc.NavEvent``          :meth:`McapLogger.event`
``/log``                       json          ``foxglove.Log``             ``event``, ``text``
=============================  ============  ===========================  =====================

Raw frames are the received bytes exactly (one MAVLink frame per message),
on a channel without schema whose message encoding is ``mavlink``: cheap to
write (no JSON), exact to replay; Foxglove skips channels it cannot decode.
JSON messages have no NaN or infinity (JSON has none): non-finite floats are
written as ``null``. Enum fields are integers with a ``<field>_name`` beside.

Time: MCAP ``log_time`` and ``publish_time`` are the sample's ``time_us * 1000``
(nanoseconds on the service timeline, not the Unix epoch). Foxglove
``timestamp`` fields are the same instant.

Opening a log in Foxglove: the map and 3-D panels find the well-known
schemas by themselves; ``foxglove/navsvc-layout.json`` (import it as a
layout) adds the error, sigma and gate plots and the log panel.

Frames for Foxglove: ``/navsvc/pose`` and ``/tf`` give the solution in the
frame ``enu``, a local East-North-Up frame at the navigation origin, with
the body as ``base_link`` Forward-Left-Up, because Foxglove's 3-D panel
assumes ROS conventions (REP 103). Position ``(x, y, z) = (E, N, -D)``;
orientation ``q_enu_flu = q_enu_ned * quat_nb * q_frd_flu`` with
``q_enu_ned = (0, 1/sqrt2, 1/sqrt2, 0)`` and ``q_frd_flu = (0, 1, 0, 0)``.
``LocationFix`` covariances are ENU, diagonal, from the 1-sigma values.

The Foxglove-only topics (``/navsvc/solution/fix``, ``/navsvc/pose``,
``/tf``, ``/navsvc/error``, ``/truth/fix``) come at ``foxglove_rate_hz``
(10 Hz) of log time, enough for a map and a 3-D view and a quarter of the
cost of writing them with every 50 Hz solution.

``/navsvc/error`` is for Foxglove's plots only: the solution minus the two latest
truth samples by :func:`navsvc.truth.error_at` (the pairing rule the summary and
the report use), which carries the latest along its velocity at most
``_TRUTH_REACH_US`` ahead; ``navsvc report`` computes its errors from the
logged truth, not from this topic.

Crash safety: chunks of ``chunk_size`` bytes (64 KiB), and the chunk in
progress is closed and flushed to the OS whenever ``flush_interval_s`` of
log time has passed since the last flush (log time keeps a replay's file
identical to the run's and needs no clock; a service that goes idle calls
:meth:`McapLogger.flush`). A replay at full speed (``flush_interval_s`` None)
closes its chunks only when full: its input survives a kill, and 0.1 s of
log time is a few milliseconds of its wall time (a chunk closed that often
was the largest cost of its log). A live loop has the closes wait
(:meth:`McapLogger.defer`) until what a frame caused has been sent
(:meth:`McapLogger.idle`). After ``kill -9`` the file holds everything up to
the last flush; :class:`navsvc.io.mcapread.LogReader` reads such a file.
There is no fsync: a kill loses nothing the OS has, a power cut may.

Size: with ``max_mb`` (``--log-max-mb``) the log is cut into segments:
once a file holds that much (checked where a chunk closes) it is finished
(summary and all) and the next is begun beside it, ``FILE-001.mcap``,
``FILE-002.mcap``..., each with the run's metadata (configuration
included) and its own schemas and channels, so each opens and replays on
its own. Records written once (``/navsvc/vehicle``) are in the segment of
their time. Old segments are not deleted: that is for log rotation outside.

Write-behind: a live loop's closed chunks are compressed and written by a thread of their own
(``write_behind`` chunks may wait for it; :meth:`McapWriter.write_behind`): a chunk that finds
them full is dropped, counted in ``dropped_messages``, warned about on the ``navsvc.log``
logger and said on ``/log`` (its time the last flush's), never silent and never holding up
the loop. A replay writes its own chunks, so that its file is the same every time.

Failures: a log that cannot be created or written at open raises
:class:`LogError`; a write failure later is counted in ``failures``, warned
about once on the ``navsvc.log`` logger, and stops logging; the caller is
never interrupted.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import json
import logging
import math
import struct
import subprocess
import typing
from pathlib import Path
from typing import Any, BinaryIO

import orjson
from mcap.well_known import MessageEncoding, SchemaEncoding
from pymavlink.dialects.v20 import common as _MAVLINK2

from .. import __version__
from ..config import param
from ..errors import LogError
from ..schedule import Every
from ..truth import error_at
from ..types import FilterStatus, FixReport, GnssFix, ImuSample, NavEvent, NavMode, NavSolution, TruthSample
from . import schemas
from .framing import header
from .mcapwrite import McapWriter

_log = logging.getLogger("navsvc.log")

RAW_ENCODING = "mavlink"  # message encoding of the raw-frame channels: the frame bytes as received

# foxglove.Log levels
DEBUG, INFO, WARNING, ERROR, FATAL = 1, 2, 3, 4, 5
_LEVEL_NAMES = {"debug": DEBUG, "info": INFO, "warning": WARNING, "warn": WARNING, "error": ERROR, "fatal": FATAL}

_COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": ""}

_S = math.sqrt(0.5)
_TRUTH_REACH_US = 200_000
_POSITIONED = (NavMode.AIDED, NavMode.PREDICTION)
_RAD2DEG = 180.0 / math.pi


@dataclasses.dataclass(frozen=True, slots=True)
class LogConfig:
    """How the MCAP log is written (section ``log``)."""

    chunk_size: int = param(64 * 1024, unit="B", lo=4096, hi=16 * 2**20,
                            doc="chunk size; closing a 64 KiB one holds the writer up 0.2-0.5 ms (lz4, navsvc bench log)")
    flush_interval_s: float = param(0.1, unit="s", lo=0.01, hi=10.0,
                                    doc="close and flush the chunk in progress after this much log time: at most "
                                        "this much data is lost to kill -9")
    compression: str = param("lz4", choices=("lz4", "zstd", "none"),
                             doc="chunk compression; lz4 closes a chunk in 2/3 of zstd's time, zstd's files are 1/3 smaller")
    imu_every: int = param(1, lo=1, hi=10000, doc="log every n-th IMU sample on /imu (raw frames keep all)")
    foxglove_rate_hz: float = param(10.0, unit="Hz", lo=0.0, hi=1000.0,
                                    doc="rate of the Foxglove-only topics (solution fix, pose, tf, live error, "
                                        "truth fix) in log time; 0 writes them with every sample "
                                        "(they cost ~30 us per solution)")
    write_behind: int = param(0, lo=0, hi=4096,
                              doc="a live run's closed chunks wait for a writer thread of their own, at most this "
                                  "many (one per flush_interval_s of data); a chunk that finds them full is dropped "
                                  "and counted; 0 (the default: bench live saw no clear gain, and a run faster "
                                  "than real time outpaced the writer): the live loop compresses and writes each "
                                  "chunk itself")
    max_mb: float = param(0.0, unit="MB", lo=0.0, hi=1e7,
                          doc="once a log file holds this much it is closed and the next one begun "
                              "(FILE-001.mcap, ...), each a whole MCAP with the run's metadata; 0 = one file")


def _default(o: Any) -> Any:
    # Only reached for types json does not know; the common ones are listed first.
    if hasattr(o, "value") and hasattr(o, "name"):  # Enum that is not an IntEnum
        return o.value
    if isinstance(o, (bytes, bytearray)):
        return bytes(o).decode("latin-1")
    if hasattr(o, "tolist"):  # numpy arrays and scalars
        return o.tolist()
    if dataclasses.is_dataclass(o):
        return {f.name: getattr(o, f.name) for f in dataclasses.fields(o)}
    raise TypeError(f"cannot log a {type(o).__name__} as JSON")


# orjson writes NaN and infinity as null (what JSON readers of these logs need) and made a whole
# replay 20 % faster than json.dumps here (48 against 61 us per IMU message, best of 4).
_ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def encode_json(obj: Any) -> bytes:
    """Compact JSON bytes of ``obj``, with non-finite floats as null."""
    return orjson.dumps(obj, default=_default, option=_ORJSON_OPTIONS)


class _SampleEncoder:
    """Encodes one dataclass type fast: orjson's own dataclass path, plus ``<enum>_name``
    fields appended (their bytes made once per member)."""

    __slots__ = ("enums",)

    def __init__(self, cls: type):
        hints = typing.get_type_hints(cls)
        self.enums = tuple((n, {m: f',"{n}_name":"{m.name}"'.encode() for m in hints[n]})
                           for n in schemas.enum_name_fields(cls))

    def encode(self, obj: Any) -> bytes:
        data = encode_json(obj)
        if not self.enums:
            return data
        # the object's closing brace gives way to the name fields
        return b"".join([data[:-1], *(names[getattr(obj, n)] for n, names in self.enums), b"}"])


@functools.cache
def _sample_encoder(cls: type) -> _SampleEncoder:
    return _SampleEncoder(cls)


_TYPED = (NavSolution, FixReport, GnssFix, ImuSample, TruthSample, FilterStatus, NavEvent)


def warm_up() -> None:
    """Make, before a live run's links open, what the log makes once per message type: the
    typed samples' encoders and schemas, and every MAVLink message's row maker and schema.
    Made at a type's first message instead, they held the first IMU frame, the first fix and the
    alignment up 2-4 ms more each (in-process, here); made here, all of them take about 45 ms."""
    for cls in _TYPED:
        _sample_encoder(cls)
        schemas.dataclass_schema(cls)
    for cls in _MAVLINK2.mavlink_map.values():
        _row_maker(cls)
        schemas.mavlink_schema(cls)


@functools.cache
def _row_maker(cls: type):
    """A function from the values a pymavlink message class's struct unpacks (wire order) to the
    fields its ``decode`` gives, as a dict in ``fieldnames`` order: arrays as lists, ``char[]`` as
    text cut at the first NUL and decoded as ASCII with replacement (as its ``__init__`` does).

    Made once per class, as one dict display (compiled, as :mod:`dataclasses` makes its methods):
    a loop over the fields per frame cost as much as the pymavlink decode it replaces.
    """
    zeros = cls.unpacker.unpack(bytes(cls.unpacker.size))
    items = []
    for i, name in enumerate(cls.fieldnames):
        order = cls.orders[i]
        n = cls.lengths[order]
        tip = sum(cls.lengths[:order])
        if isinstance(zeros[tip], bytes):  # char[N]: one bytes value
            expr = f"t[{tip}].split(b'\\x00', 1)[0].decode('ascii', errors='replace')"
        elif n == 1:
            expr = f"t[{tip}]"
        else:
            expr = f"list(t[{tip}:{tip + n}])"
        items.append(f"{name!r}: {expr}")
    return eval(f"lambda t: {{{', '.join(items)}}}")  # noqa: S307 (built from the dialect's own names)


def _stamp(time_us: int) -> dict:
    sec, us = divmod(time_us, 1_000_000)
    return {"sec": sec, "nsec": us * 1000}


def _location_fix(time_us: int, frame_id: str, lat_rad: float, lon_rad: float, alt_m: float,
                  sigma_ned: tuple | None) -> dict:
    if sigma_ned is None:
        cov, kind = [0.0] * 9, 0
    else:
        n, e, d = sigma_ned
        cov, kind = [e * e, 0.0, 0.0, 0.0, n * n, 0.0, 0.0, 0.0, d * d], 2
    return {"timestamp": _stamp(time_us), "frame_id": frame_id, "latitude": lat_rad * _RAD2DEG,
            "longitude": lon_rad * _RAD2DEG, "altitude": alt_m, "position_covariance": cov,
            "position_covariance_type": kind}


def quat_enu_flu(quat_nb: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Attitude as Foxglove wants it: body FLU -> local ENU, ``(w, x, y, z)``.

    ``q_enu_ned * quat_nb * q_frd_flu``, with ``q_enu_ned = (0, s, s, 0)``,
    ``s = 1/sqrt(2)`` and ``q_frd_flu = (0, 1, 0, 0)``, multiplied out.
    """
    w, x, y, z = quat_nb
    # q_enu_ned * q: (0, s, s, 0) * (w, x, y, z)
    aw, ax, ay, az = _S * (-x - y), _S * (w + z), _S * (w - z), _S * (y - x)
    # (...) * (0, 1, 0, 0)
    return (-ax, aw, az, -ay)


def _close_quietly(f: BinaryIO) -> None:
    try:
        f.close()  # flushes the buffer, which fails again when the disk is full
    except OSError:
        pass


def flatten(mapping: dict, prefix: str = "") -> dict[str, str]:
    """A nested mapping as ``dotted.key -> str`` (the form MCAP metadata takes)."""
    out: dict[str, str] = {}
    for k, v in mapping.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = json.dumps(v) if isinstance(v, (list, tuple, bool)) or v is None else str(v)
    return out


@functools.lru_cache(maxsize=1)
def git_revision() -> str | None:
    """The git revision of the navsvc source tree, or None when it is not a checkout.

    Only a checkout whose top level holds this very package counts (an installed
    copy inside some other repository, e.g. a venv in a checkout, does not). Asked
    once per process (the code running is what was imported): two ``git`` processes
    per log were a batch task's largest fixed cost (about 0.1 s on a busy machine).
    """
    package = Path(__file__).resolve().parents[1]

    def git(*cmd: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(package), *cmd], capture_output=True, text=True,
                                 timeout=5, check=True)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip() or None

    top = git("rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() / package.name != package:
        return None
    return git("describe", "--always", "--dirty")


def run_metadata(config: dict | None = None, **info: Any) -> dict[str, dict[str, str]]:
    """The metadata a run writes: ``navsvc`` (version, git, ``info``) and ``config`` (flattened).

    Parameters
    ----------
    config : dict, optional
        The configuration in force as a nested mapping (``navsvc.config.to_dict``).
    **info
        Anything else worth recording: ``scenario``, ``seed``, ``source``, ``overrides`` ...
        ``None`` values are left out.
    """
    nav = {"version": __version__}
    rev = git_revision()
    if rev:
        nav["git_revision"] = rev
    nav.update({k: (json.dumps(v) if isinstance(v, (list, tuple)) else str(v))
                for k, v in info.items() if v is not None})
    out = {"navsvc": nav}
    if config is not None:
        out["config"] = flatten(config)
    return out


def resolve_path(path: str | Path) -> Path:
    """The log file for ``path``: itself, or a new timestamped file when it names a folder.

    A folder is an existing directory or a name without a suffix; folders
    (and a file's missing parent folders) are created.
    """
    p = Path(path)
    if p.is_dir() or (not p.exists() and not p.suffix):
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LogError(f"cannot create log folder {p}: {exc.strerror or exc}") from None
        stem = datetime.datetime.now().strftime("navsvc-%Y%m%d-%H%M%S")
        candidate, n = p / f"{stem}.mcap", 1
        while candidate.exists():
            candidate, n = p / f"{stem}-{n}.mcap", n + 1
        return candidate
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogError(f"cannot create log folder {p.parent}: {exc.strerror or exc}") from None
    return p


class McapLogger:
    """Write one navsvc MCAP log; a context manager.

    Parameters
    ----------
    path : str or Path
        ``FILE.mcap``, or a folder (``logs/`` by convention) in which a file
        ``navsvc-YYYYmmdd-HHMMSS.mcap`` is created.
    metadata : dict of str to dict of str to str, optional
        Metadata records written at open, e.g. :func:`run_metadata`.
    chunk_size : int
        Chunk size in bytes.
    flush_interval_s : float or None
        Log time after which the chunk in progress is closed and flushed; None: chunks close
        only when full (a replay at full speed).
    compression : {"lz4", "zstd", "none"}
    imu_every : int
        Write every n-th IMU sample on ``/imu``.
    foxglove_rate_hz : float
        Rate of the Foxglove-only topics in log time (0: with every sample).
    mirror : optional
        Also gets every channel (``mirror.channel(topic, encoding, schema_name, schema)``)
        and message (``mirror.write(handle, time_us, data)``): the live Foxglove view,
        :class:`navsvc.io.foxglove_live.FoxgloveLive`.

    Raises
    ------
    LogError
        The file cannot be created or written (one line naming the file).
    """

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 chunk_size: int = 64 * 1024, flush_interval_s: float | None = 0.1, compression: str = "lz4",
                 imu_every: int = 1, foxglove_rate_hz: float = 10.0, mirror=None, max_bytes: int = 0,
                 write_behind: int = 0):
        if compression not in _COMPRESSION:
            raise LogError(f"log compression {compression!r}: must be one of {', '.join(_COMPRESSION)}")
        self.path: Path = resolve_path(path)
        self.paths: list[Path] = [self.path]  # every segment written (max_bytes)
        self._max_bytes = max_bytes
        self._metadata = metadata or {}
        self._chunk_size, self._compression = chunk_size, _COMPRESSION[compression]
        self.failures = 0
        self.messages_written = 0
        self.last_error: str | None = None
        self.stopped = False
        self._flush_ns = None if flush_interval_s is None else int(flush_interval_s * 1e9)
        self._last_flush_ns: int | None = None
        self._deferred = False  # closes and flushes left to idle()
        self._write_behind = write_behind  # with _deferred: chunks written by a thread (McapWriter.write_behind)
        self._dropped_before = 0  # messages the write-behind dropped in earlier segments
        self._dropped_said = 0
        self._flush_due = False
        self._imu_every = imu_every
        self._imu_count = 0
        # per group of Foxglove topics, on the outputs' grid of sample time (a run's own: follow())
        self._fox_solution = Every(foxglove_rate_hz)
        self._fox_truth = Every(foxglove_rate_hz)
        self._fox_smoothed = Every(foxglove_rate_hz)
        self._truth: tuple[TruthSample | None, TruthSample | None] = (None, None)  # previous, latest
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._encoders: dict[type, _SampleEncoder] = {}
        self._mav_kinds: dict[tuple[str, int], tuple | bool] = {}  # (direction, msgid) -> see _mav_kind
        self._closed = False
        self._mirror = mirror
        self._mirrored: dict[int, object] = {}  # channel id -> the mirror's handle
        self._mirror_topics: dict[str, object] = {}  # topic -> the mirror's handle (kept across segments)
        self._open()

    def _open(self) -> None:
        """Create ``self.path`` and start its MCAP with the metadata (raises LogError)."""
        try:
            self._file: BinaryIO = open(self.path, "wb")
        except OSError as exc:
            raise LogError(f"cannot create log {self.path}: {exc.strerror or exc}") from None
        try:
            self._writer = McapWriter(self._file, chunk_size=self._chunk_size, compression=self._compression)
            self._writer.defer_close = self._deferred
            if self._deferred and self._write_behind:
                self._writer.write_behind(self._write_behind)
            self._writer.start(profile="", library=f"navsvc {__version__}")
            for name, data in self._metadata.items():
                self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
            self._file.flush()
        except OSError as exc:
            _close_quietly(self._file)
            raise LogError(f"cannot write log {self.path}: {exc.strerror or exc}") from None

    def _segment_full(self) -> None:
        """After a chunk closed: with ``max_bytes``, a file that holds that much is finished and
        the next segment begun (its channels registered again as they are written)."""
        if not self._max_bytes or self._file.tell() < self._max_bytes:
            return
        self._writer.finish()
        self._file.close()
        self._dropped_before += self._writer.dropped_messages
        first = self.paths[0]
        self.path = first.with_name(f"{first.stem}-{len(self.paths):03d}{first.suffix}")
        self.paths.append(self.path)
        self._channels.clear()
        self._schemas.clear()
        self._mav_kinds.clear()
        self._mirrored.clear()
        try:
            self._open()
        except LogError as exc:
            self._failed("rotate", exc, stop=True)

    @classmethod
    def from_config(cls, path: str | Path, cfg: LogConfig, metadata: dict[str, dict[str, str]] | None = None,
                    mirror=None, timed_flush: bool = True) -> McapLogger:
        """A logger configured by a :class:`LogConfig` section (``timed_flush`` False: chunks
        close only when full, whatever ``flush_interval_s``)."""
        return cls(path, metadata, chunk_size=cfg.chunk_size,
                   flush_interval_s=cfg.flush_interval_s if timed_flush else None,
                   compression=cfg.compression, imu_every=cfg.imu_every,
                   foxglove_rate_hz=cfg.foxglove_rate_hz, mirror=mirror, max_bytes=int(cfg.max_mb * 1e6),
                   write_behind=cfg.write_behind)

    def follow(self, plan) -> None:
        """Write the Foxglove topics at the rates of a run's :class:`~navsvc.schedule.OutputPlan`
        (its ``log.foxglove_rate_hz``), which owns them from now on."""
        self._fox_solution, self._fox_truth, self._fox_smoothed = plan.fox_solution, plan.fox_truth, plan.fox_smoothed

    # ------------------------------------------------------------------ plumbing

    def __enter__(self) -> McapLogger:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def channel(self, topic: str, schema_name: str, schema: dict | None,
                encoding: str = MessageEncoding.JSON) -> int:
        """The channel id of ``topic``, registering it (and its schema) the first time."""
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        if self._closed:
            return 0
        sid = 0
        try:
            if schema is not None:
                sid = self._schemas.get(schema_name, 0)
                if not sid:
                    sid = self._writer.register_schema(schema_name, SchemaEncoding.JSONSchema,
                                                       json.dumps(schema, separators=(",", ":")).encode())
                    self._schemas[schema_name] = sid
            cid = self._writer.register_channel(topic, encoding, sid)
        except OSError as exc:  # a registration can close a chunk, and so write
            self._failed("write", exc, stop=True)
            return 0
        self._channels[topic] = cid
        if self._mirror is not None:
            if topic not in self._mirror_topics:
                self._mirror_topics[topic] = self._mirror.channel(topic, encoding, schema_name, schema)
            handle = self._mirror_topics[topic]
            if handle is not None:
                self._mirrored[cid] = handle
        return cid

    def _failed(self, what: str, exc: BaseException, stop: bool) -> None:
        self.failures += 1
        if stop or self.last_error is None:  # the first dropped message, and the stop (once)
            _log.warning("navsvc: log %s: %s failed (%s)%s", self.path, what, exc,
                         "; logging stopped, navigation continues" if stop else "; message dropped")
        self.last_error = f"{what}: {exc}"
        if stop:
            self.stopped = True
            _close_quietly(self._file)  # what was flushed stays readable; the rest is lost

    def write(self, cid: int, time_us: int, data: bytes, publish_us: int | None = None) -> None:
        """Write one message on channel ``cid`` (``publish_us``: its publish time, else its log
        time); never raises (a no-op once closed or stopped)."""
        if self.stopped or self._closed:
            return
        if time_us < 0:  # MCAP times are unsigned: a negative one would corrupt the chunk
            self._failed("write", ValueError(f"negative time_us {time_us}"), stop=False)
            return
        t = time_us * 1000
        if self._mirrored:
            handle = self._mirrored.get(cid)
            if handle is not None:
                self._mirror.write(handle, time_us, data)
        try:
            self._writer.add_message(cid, t, data, None if publish_us is None else publish_us * 1000)
            self.messages_written += 1
            if self._flush_ns is None:  # closed when full (by the writer): a segment may be full
                if self._max_bytes:
                    self._segment_full()
            elif self._last_flush_ns is None:
                self._last_flush_ns = t
            elif t - self._last_flush_ns >= self._flush_ns:
                self._last_flush_ns = t
                if self._deferred:
                    self._flush_due = True
                else:
                    self._writer.flush()
                    self._segment_full()
        except OSError as exc:
            self._failed("write", exc, stop=True)

    def defer(self) -> None:
        """From now on, chunks are closed and flushed only in :meth:`idle` (a live loop's: once a
        frame's outputs have gone out), never in the middle of a frame's handling."""
        self._deferred = True
        self._writer.defer_close = True
        if self._write_behind:
            self._writer.write_behind(self._write_behind)

    @property
    def dropped_messages(self) -> int:
        """Messages the write-behind dropped (its queue full: the disk fell behind)."""
        return self._dropped_before + self._writer.dropped_messages

    def idle(self) -> None:
        """Close the chunk in progress if full, flush if due (see :meth:`defer`); say what the
        write-behind dropped since last said, and stop on its failure."""
        if self.stopped or self._closed:
            return
        try:
            if self._flush_due:
                self._flush_due = False
                self._writer.flush()
            else:
                self._writer.close_full()
            self._segment_full()
        except OSError as exc:
            self._failed("write", exc, stop=True)
            return
        if self._writer.write_error is not None:
            self._failed("write", self._writer.write_error, stop=True)
        elif self.dropped_messages != self._dropped_said:
            self._said_dropped()

    def _said_dropped(self) -> None:
        n, self._dropped_said = self.dropped_messages - self._dropped_said, self.dropped_messages
        if n == self._dropped_said:  # the first: the console too (the rest are in the summary)
            _log.warning("navsvc: log %s: the disk fell behind: %d messages dropped (counted; navigation "
                         "continues)", self.path, n)
        self.text((self._last_flush_ns or 0) // 1000, WARNING,
                  f"log: {n} messages dropped here (the disk fell behind the writer)")

    @property
    def chunk_close_max_ms(self) -> float:
        """The longest a write or flush that closed a chunk took (wall time, ms): how long
        logging held up the loop at worst."""
        return self._writer.chunk_close_max_s * 1e3

    @property
    def chunk_close_s(self):
        """(wall s, CPU s) of the most recent calls that closed a chunk (up to 4096)."""
        return self._writer.chunk_close_s

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS."""
        if self.stopped or self._closed:
            return
        try:
            self._writer.flush()
            self._segment_full()
        except OSError as exc:
            self._failed("flush", exc, stop=True)

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.stopped:
            return
        try:
            self._writer.finish()
            self._file.close()
        except OSError as exc:
            self._failed("close", exc, stop=True)

    def _json(self, topic: str, schema_name: str, schema: dict, time_us: int, obj: Any) -> None:
        if self.stopped or self._closed:
            return
        self._put(self.channel(topic, schema_name, schema), topic, time_us, obj)

    def _put(self, cid: int, topic: str, time_us: int, obj: Any) -> None:
        try:
            data = encode_json(obj)
        except (TypeError, ValueError) as exc:
            self._failed(f"encode {topic}", exc, stop=False)
            return
        self.write(cid, time_us, data)

    def _typed(self, topic: str, cls: type, obj: Any) -> None:
        if self.stopped or self._closed:
            return
        enc = self._encoders.get(cls)
        if enc is None:
            enc = self._encoders[cls] = _sample_encoder(cls)
        cid = self._channels.get(topic)
        if cid is None:  # the first of its kind: register it
            cid = self.channel(topic, f"navsvc.{cls.__name__}", schemas.dataclass_schema(cls))
        try:
            data = enc.encode(obj)
        except (TypeError, ValueError, KeyError) as exc:
            self._failed(f"encode {topic}", exc, stop=False)
            return
        self.write(cid, obj.time_us, data)

    # ------------------------------------------------------------------ topics

    def raw(self, time_us: int, frame: bytes, link: str = "in", rx_us: int | None = None) -> None:
        """One MAVLink frame exactly as received (or sent) on ``link``: ``/mavlink/raw/<link>``;
        ``rx_us``, when it was received (the live loop's monotonic clock), is its publish time."""
        cid = self._channels.get(f"/mavlink/raw/{link}")
        if cid is None:
            if self.stopped or self._closed:
                return
            cid = self.channel(f"/mavlink/raw/{link}", "", None, encoding=RAW_ENCODING)
        self.write(cid, time_us, bytes(frame), rx_us)

    def mavlink(self, time_us: int, frame: bytes, direction: str = "in") -> None:
        """One whole MAVLink frame (its CRC already checked) as JSON on
        ``/mavlink/<direction>/<MSG_TYPE>``: the fields pymavlink's decode gives, in its order, and
        ``_sysid``, ``_compid``, ``_seq``.

        Made from the frame's bytes with the dialect's own struct and one dict per message type
        (:func:`_row_maker`), not by decoding the frame again with pymavlink (its CRC check, header
        parse and message object: a RAW_IMU's JSON took 23 us that way, 4.2 us this way, here).
        A message the dialect does not know is left to the raw topic.
        """
        if self.stopped or self._closed:
            return
        hlen, plen, _iflags, seq, sysid, compid, msgid = header(frame, 0, len(frame))
        key = (direction, msgid)
        kind = self._mav_kinds.get(key)
        if kind is None:
            kind = self._mav_kinds[key] = self._mav_kind(direction, msgid)
        if not kind:
            return
        cid, unpacker, row = kind
        size = unpacker.size
        try:
            if plen < size:  # MAVLink 2 truncates trailing zeros (and MAVLink 1 has no extensions)
                values = unpacker.unpack(frame[hlen:hlen + plen] + bytes(size - plen))
            else:
                values = unpacker.unpack_from(frame, hlen)
            d = row(values)
            d["_sysid"] = sysid
            d["_compid"] = compid
            d["_seq"] = seq
            data = encode_json(d)
        except (struct.error, TypeError, ValueError) as exc:
            self._failed(f"encode /mavlink/{direction}/{msgid}", exc, stop=False)
            return
        self.write(cid, time_us, data)

    def _mav_kind(self, direction: str, msgid: int) -> tuple | bool:
        """(channel id, unpacker, row maker) of a message id's topic, registering it; False for an id
        the dialect does not know."""
        cls = _MAVLINK2.mavlink_map.get(msgid)
        if cls is None:
            return False
        name = cls.msgname
        cid = self.channel(f"/mavlink/{direction}/{name}", f"mavlink.{name}", schemas.mavlink_schema(cls))
        return cid, cls.unpacker, _row_maker(cls)

    def solution(self, sol: NavSolution) -> None:
        """The solution on ``/navsvc/solution``, and for Foxglove ``/navsvc/solution/fix``,
        ``/navsvc/pose``, ``/tf`` and (with truth) ``/navsvc/error`` at ``foxglove_rate_hz``."""
        self._typed("/navsvc/solution", NavSolution, sol)
        t = sol.time_us
        if not self._fox_solution.due(t):
            return
        if self._truth[1] is not None and sol.mode in _POSITIONED:
            self._live_error(sol)
        stamp, pos, rot = self._fix_and_pose(sol, "/navsvc/solution/fix", "navsvc", "/navsvc/pose")
        self._json("/tf", "foxglove.FrameTransform", schemas.FRAME_TRANSFORM, t,
                   {"timestamp": stamp, "parent_frame_id": "enu", "child_frame_id": "base_link",
                    "translation": pos, "rotation": rot})

    def smoothed(self, sol: NavSolution) -> None:
        """A smoothed solution (:mod:`navsvc.smoother`, written after the run, beside the real-time
        one) on ``/navsvc/smoothed``, and for Foxglove ``/navsvc/smoothed/fix`` and
        ``/navsvc/smoothed/pose`` at ``foxglove_rate_hz``."""
        self._typed("/navsvc/smoothed", NavSolution, sol)
        if self._fox_smoothed.due(sol.time_us):
            self._fix_and_pose(sol, "/navsvc/smoothed/fix", "navsvc_smoothed", "/navsvc/smoothed/pose")

    def _fix_and_pose(self, sol: NavSolution, fix_topic: str, fix_frame: str, pose_topic: str) -> tuple:
        """A solution as a Foxglove LocationFix (with its 1-sigma) and a pose in ``enu``; the
        pose's (stamp, position, rotation)."""
        t = sol.time_us
        self._json(fix_topic, "foxglove.LocationFix", schemas.LOCATION_FIX, t,
                   _location_fix(t, fix_frame, sol.lat_rad, sol.lon_rad, sol.alt_m, sol.pos_sigma_m))
        n, e, d = sol.pos_n
        w, x, y, z = quat_enu_flu(sol.quat_nb)
        stamp = _stamp(t)
        pos = {"x": e, "y": n, "z": -d}
        rot = {"x": x, "y": y, "z": z, "w": w}
        self._json(pose_topic, "foxglove.PoseInFrame", schemas.POSE_IN_FRAME, t,
                   {"timestamp": stamp, "frame_id": "enu", "pose": {"position": pos, "orientation": rot}})
        return stamp, pos, rot

    def _live_error(self, sol: NavSolution) -> None:
        prev, last = self._truth
        pair = (last,) if prev is None else (prev, last)
        # the truth of an epoch comes after its solution: the last one is carried along its velocity
        e = error_at(sol.time_us, (sol.lat_rad, sol.lon_rad, sol.alt_m), [s.time_us for s in pair],
                     [(s.lat_rad, s.lon_rad, s.alt_m) for s in pair], [s.vel_n for s in pair],
                     reach_us=_TRUTH_REACH_US)
        if e is None:
            return
        pos_err, vel = e
        vel_err = tuple(a - b for a, b in zip(sol.vel_n, vel))
        t = sol.time_us
        self._json("/navsvc/error", "navsvc.LiveError", LIVE_ERROR, t, {
            "time_us": t, "pos_err_ned_m": pos_err, "horiz_err_m": math.hypot(pos_err[0], pos_err[1]),
            "vel_err_ned_m_s": vel_err,
            "pos_3sigma_m": tuple(3.0 * x for x in sol.pos_sigma_m),
            "vel_3sigma_m_s": tuple(3.0 * x for x in sol.vel_sigma_m_s)})

    def fix_report(self, rep: FixReport) -> None:
        """The outcome of one GNSS fix on ``/navsvc/fix_report``."""
        self._typed("/navsvc/fix_report", FixReport, rep)

    def gnss(self, fix: GnssFix) -> None:
        """A GNSS fix on ``/gnss`` and as a LocationFix on ``/gnss/fix``."""
        self._typed("/gnss", GnssFix, fix)
        sigma = None
        if fix.h_acc_m is not None:
            v = fix.v_acc_m if fix.v_acc_m is not None else 0.0
            sigma = (fix.h_acc_m, fix.h_acc_m, v)
        self._json("/gnss/fix", "foxglove.LocationFix", schemas.LOCATION_FIX, fix.time_us,
                   _location_fix(fix.time_us, "gnss", fix.lat_rad, fix.lon_rad, fix.alt_m, sigma))

    def imu(self, s: ImuSample) -> None:
        """An IMU sample on ``/imu`` (every ``imu_every``-th)."""
        self._imu_count += 1
        if (self._imu_count - 1) % self._imu_every == 0:
            self._typed("/imu", ImuSample, s)

    def truth(self, t: TruthSample) -> None:
        """Ground truth on ``/truth``, and as a LocationFix on ``/truth/fix`` at ``foxglove_rate_hz``."""
        self._typed("/truth", TruthSample, t)
        self._truth = (self._truth[1], t)
        if self._fox_truth.due(t.time_us):
            self._json("/truth/fix", "foxglove.LocationFix", schemas.LOCATION_FIX, t.time_us,
                       _location_fix(t.time_us, "truth", t.lat_rad, t.lon_rad, t.alt_m, None))

    def truth_biases(self, time_us: int, gyro_bias_b: tuple, accel_bias_b: tuple) -> None:
        """The simulator's true sensor biases on ``/truth/biases`` (for the report's bias figure)."""
        self._json("/truth/biases", "navsvc.TruthBiases", TRUTH_BIASES, time_us,
                   {"time_us": time_us, "gyro_bias_b": gyro_bias_b, "accel_bias_b": accel_bias_b})

    def filter_inside(self, time_us: int, inside: dict) -> None:
        """The filter's inside (states, covariance diagonal, innovations ...) on ``/navsvc/filter``.

        ``inside`` is any JSON-able mapping (numpy arrays allowed); ``time_us`` is added.
        """
        self._json("/navsvc/filter", "navsvc.FilterInside", FILTER_INSIDE, time_us,
                   {"time_us": time_us, **inside})

    def status(self, st: FilterStatus) -> None:
        """The filter's health on ``/navsvc/status``."""
        self._typed("/navsvc/status", FilterStatus, st)

    def event(self, ev: NavEvent) -> None:
        """A mode change on ``/navsvc/event`` and as a line on ``/log``."""
        self._typed("/navsvc/event", NavEvent, ev)
        level = INFO if ev.kind.name in ("ALIGNED", "GPS_BACK") else WARNING
        self.text(ev.time_us, level, ev.text or ev.kind.value)

    def text(self, time_us: int, level: int | str, text: str, name: str = "navsvc") -> None:
        """A line for Foxglove's log panel on ``/log`` (``level`` 1-5 or debug/info/warning/error/fatal)."""
        if isinstance(level, str):
            level = _LEVEL_NAMES.get(level.lower(), 0)
        self._json("/log", "foxglove.Log", schemas.LOG, time_us,
                   {"timestamp": _stamp(time_us), "level": level, "message": text, "name": name,
                    "file": "", "line": 0})

    def json(self, topic: str, time_us: int, obj: dict, schema_name: str, schema: dict) -> None:
        """Any JSON object on ``topic`` with its JSON Schema (registered once per name)."""
        self._json(topic, schema_name, schema, time_us, obj)


LIVE_ERROR = schemas.object_schema(
    "navsvc.LiveError", "Solution minus truth at the solution time, for live plots",
    {"time_us": {"type": "integer", "description": "unit: us"},
     "pos_err_ned_m": schemas.number_array(3, "unit: m, NED"),
     "horiz_err_m": {"type": ["number", "null"], "description": "unit: m"},
     "vel_err_ned_m_s": schemas.number_array(3, "unit: m/s, NED"),
     "pos_3sigma_m": schemas.number_array(3, "unit: m, 3 x the solution's 1-sigma, N, E, D"),
     "vel_3sigma_m_s": schemas.number_array(3, "unit: m/s, 3 x the solution's 1-sigma, N, E, D")},
)

TRUTH_BIASES = schemas.object_schema(
    "navsvc.TruthBiases", "The true sensor biases of a simulation",
    {"time_us": {"type": "integer", "description": "unit: us"},
     "gyro_bias_b": schemas.number_array(3, "unit: rad/s, body FRD"),
     "accel_bias_b": schemas.number_array(3, "unit: m/s^2, body FRD")},
)

FILTER_INSIDE = schemas.object_schema(
    "navsvc.FilterInside",
    "The filter's inside at one epoch: state estimates (incl. sensor biases), covariance "
    "diagonal, innovations, test ratios, adaptive R scale; fields as the filter reports them",
    {"time_us": {"type": "integer", "description": "unit: us"}},
)
