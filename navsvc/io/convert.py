"""``navsvc convert``: an ArduPilot or PX4 log to an MCAP log, without running the filter.

The MCAP holds what the importer made of the log, on the logger's topics
(``/imu``, ``/gnss`` + ``/gnss/fix``, ``/truth`` + ``/truth/fix``), and the log's
reference solutions each on their own topics:

=============================  ===========================
``/reference/<SOURCE>``        ``navsvc.ReferenceSample``
``/reference/<SOURCE>/fix``    ``foxglove.LocationFix``
=============================  ===========================

``<SOURCE>`` is the message the reference came from (``XKF1``, ``POS``,
``GLOBAL_POSITION_INT``, ``LOCAL_POSITION_NED``), so Foxglove's map shows the
GPS, the truth and the autopilot's EKF side by side. The import report goes
into the ``import`` metadata record and, as text, on ``/log``.

A PX4 ``.ulg`` also has every topic of the log on ``/px4/<topic>`` (schema
``px4.<topic>``, arrays and structs nested as Foxglove's plots address them:
``/px4/sensor_combined.gyro_rad[0]``) and PX4's text on ``/px4/log``.

A ``.tlog``'s IMU and GNSS are decoded by :mod:`navsvc.io.codec` (as the live
service would decode them); its references and truth by
:mod:`navsvc.io.tlogref`, on the autopilot's boot timeline.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from pathlib import Path

from ..config import apply_overrides, build
from ..errors import UsageError
from ..types import GnssFix, ImuSample, ReferenceSample, TruthSample
from .dataflash import DataflashConfig, ImportReport, open_dataflash
from .mcaplog import McapLogger, flatten, run_metadata
from .schemas import LOCATION_FIX, LOG, dataclass_schema
from .tlogref import references_from_tlog

REFERENCE_TOPIC = "/reference/{source}"
REFERENCE_FIX_TOPIC = "/reference/{source}/fix"
DATAFLASH_SUFFIXES = (".bin",)
TLOG_SUFFIXES = (".tlog",)
ULOG_SUFFIXES = (".ulg",)
_UNTIMED_TRUTH = (108, 164)  # SIM_STATE, SIMSTATE
_FIELDS = tuple(f.name for f in dataclasses.fields(ReferenceSample))
_REFERENCE_SCHEMA = dataclass_schema(ReferenceSample)
# a log's own topics carry their fields as the log names them: no schema beyond "an object"
_LOG_TOPIC_SCHEMA = {"type": "object"}


def log_reference(logger: McapLogger, ref: ReferenceSample) -> None:
    """Write one reference solution on ``/reference/<source>`` and as a LocationFix beside it."""
    logger.json(REFERENCE_TOPIC.format(source=ref.source), ref.time_us,
                {k: getattr(ref, k) for k in _FIELDS}, "navsvc.ReferenceSample", _REFERENCE_SCHEMA)
    sec, us = divmod(ref.time_us, 1_000_000)
    fix = {"timestamp": {"sec": sec, "nsec": us * 1000}, "frame_id": ref.source.lower(),
           "latitude": math.degrees(ref.lat_rad), "longitude": math.degrees(ref.lon_rad),
           "altitude": ref.alt_m, "position_covariance": [0.0] * 9, "position_covariance_type": 0}
    logger.json(REFERENCE_FIX_TOPIC.format(source=ref.source), ref.time_us, fix, "foxglove.LocationFix",
                LOCATION_FIX)


def log_sample(logger: McapLogger, s: ImuSample | GnssFix | TruthSample) -> None:
    """Write one imported sample on the logger's topic for its type."""
    if isinstance(s, ImuSample):
        logger.imu(s)
    elif isinstance(s, GnssFix):
        logger.gnss(s)
    else:
        logger.truth(s)


def tlog_sensor_samples(path: str | Path) -> tuple[list, dict]:
    """The IMU and GNSS samples of a tlog, decoded by the codec as the live service would.

    Returns the samples (receive order) and the codec's counts. Truth is left to
    :func:`navsvc.io.tlogref.references_from_tlog`, which also reads SIMSTATE.
    """
    from .codec import Decoder
    from .framing import frame_msgid
    from .tlog import TlogReader

    reader = TlogReader(path)
    dec = Decoder()
    out = []
    for ts, frame in reader:
        if frame_msgid(frame) in _UNTIMED_TRUTH:
            # read by tlogref; fed to the codec first, an untimed message would pin its timeline at 0
            continue
        for d in dec.feed(frame, "tlog", rx_time_us=ts):
            if isinstance(d.sample, (ImuSample, GnssFix)):
                out.append(d.sample)
    counts = {k: v for k, v in (dec.counts + reader.counts).items() if v}
    return out, counts


def report_metadata(report: ImportReport) -> dict[str, str]:
    """The import report as an MCAP metadata record (flat string map)."""
    d = {f.name: getattr(report, f.name) for f in dataclasses.fields(report)}
    return flatten({k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()})


def convert(path: str | Path, output: str | Path, config: DataflashConfig | None = None,
            overrides: list[str] = ()) -> tuple[Path, str, int]:
    """Convert an ArduPilot ``.BIN`` or ``.tlog``, or a PX4 ``.ulg``, to MCAP.

    ``config`` says which instances of a ``.BIN`` to use; ``overrides``
    (``key=value``) configure the importer of the log's kind instead.

    Returns
    -------
    output : Path, the MCAP written
    summary : str, what was used and skipped
    messages : int, messages written
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if Path(output).suffix.lower() != ".mcap":
        raise UsageError(f"{output}: convert writes MCAP: name the output FILE.mcap")
    extra = iter(())
    if suffix in DATAFLASH_SUFFIXES:
        if config is None:
            config = build(DataflashConfig, apply_overrides({}, list(overrides)), source="--set")
        log = open_dataflash(path, config)
        samples, refs, summary = log.samples(lanes=True), log.references(), log.report.summary()
        meta = {"import": report_metadata(log.report)}
    elif suffix in ULOG_SUFFIXES:
        from .ulog import UlogConfig, every_topic, open_ulog
        log = open_ulog(path, build(UlogConfig, apply_overrides({}, list(overrides)), source="--set"))
        samples, refs, summary = log.samples(), log.references(), log.report.summary()
        topics = log.ulog.data_list
        summary += (f"\n  written as logged, read or not: {sum(len(d.data['timestamp']) for d in topics)} records "
                    f"of {len(topics)} topic instances on /px4/<topic>, {len(log.ulog.logged_messages)} "
                    "text lines on /px4/log")
        meta = {"import": report_metadata(log.report)}
        extra = every_topic(log.ulog)
    elif suffix in TLOG_SUFFIXES:
        found = references_from_tlog(path)
        sensors, counts = tlog_sensor_samples(path)
        samples = iter(sorted([*sensors, *found.truth], key=lambda s: s.time_us))
        refs = found.references
        decoded = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        summary = f"{path}\n  codec: {decoded or 'nothing'}\n{found.summary()}"
        meta = {"import": flatten({"path": str(path), "codec": dict(counts), "used": found.used,
                                   "notes": list(found.notes)})}
    else:
        raise UsageError(f"{path}: convert reads ArduPilot .BIN or .tlog and PX4 .ulg logs, "
                         f"not {path.suffix or 'this file'}")
    meta.update(run_metadata(command="convert", source=str(path)))
    with McapLogger(output, meta) as logger:
        _write_in_time_order(logger, samples, refs, extra, summary)
        return logger.path, summary, logger.messages_written


def _write_in_time_order(logger: McapLogger, samples, refs, extra, summary: str) -> None:
    """The samples, references and a log's own topics (``extra``: time, topic, schema name,
    message) merged in time order into the log, the import summary first as a text."""
    first = True
    ours = ((s.time_us, s) for s in heapq.merge(samples, refs, key=lambda s: s.time_us))
    for entry in heapq.merge(ours, extra, key=lambda x: x[0]):
        if first:
            logger.text(entry[0], "info", summary, name="navsvc.convert")
            first = False
        if len(entry) == 4:  # a log's topic as it is
            t, topic, schema_name, msg = entry
            logger.json(topic, t, msg, schema_name, _LOG_TOPIC_SCHEMA if topic != "/px4/log" else LOG)
        elif isinstance(entry[1], ReferenceSample):
            log_reference(logger, entry[1])
        else:
            log_sample(logger, entry[1])


def convert_command(args) -> int:
    """``navsvc convert LOG -o OUT.mcap``: print what was used and skipped, and the output."""
    out, summary, n = convert(args.log, args.output, overrides=args.set)
    print(summary)
    print(f"wrote {out}: {n} messages")
    return 0
