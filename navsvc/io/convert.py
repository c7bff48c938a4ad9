"""``navsvc convert``: an ArduPilot log to an MCAP log, without running the filter.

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
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from pathlib import Path

from ..errors import InputError
from ..types import GnssFix, ImuSample, ReferenceSample, TruthSample
from .dataflash import ImportReport, open_dataflash
from .mcaplog import McapLogger, flatten, run_metadata
from .schemas import LOCATION_FIX, dataclass_schema
from .tlogref import references_from_tlog

REFERENCE_TOPIC = "/reference/{source}"
REFERENCE_FIX_TOPIC = "/reference/{source}/fix"
DATAFLASH_SUFFIXES = (".bin",)
TLOG_SUFFIXES = (".tlog",)
_FIELDS = tuple(f.name for f in dataclasses.fields(ReferenceSample))
_REFERENCE_SCHEMA = dataclass_schema(ReferenceSample)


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


def report_metadata(report: ImportReport) -> dict[str, str]:
    """The import report as an MCAP metadata record (flat string map)."""
    d = {k: getattr(report, k) for k in ("path", "start_us", "end_us", "used", "dropped", "skipped",
                                         "missing", "instances", "chosen", "origin", "gps_epoch_us",
                                         "truncated_bytes", "notes")}
    return flatten({k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()})


def convert(path: str | Path, output: str | Path) -> tuple[Path, str, int]:
    """Convert an ArduPilot ``.BIN`` or ``.tlog`` to MCAP.

    Returns
    -------
    output : Path, the MCAP written
    summary : str, what was used and skipped
    messages : int, messages written
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if Path(output).suffix.lower() != ".mcap":
        raise InputError(f"{output}: convert writes MCAP: name the output FILE.mcap")
    if suffix in DATAFLASH_SUFFIXES:
        log = open_dataflash(path)
        samples, refs, summary = log.samples(), log.references(), log.report.summary()
        meta = {"import": report_metadata(log.report)}
    elif suffix in TLOG_SUFFIXES:
        found = references_from_tlog(path)
        samples, refs = iter(found.truth), found.references
        summary = (f"{path}\n{found.summary()}\n  note: IMU and GNSS of a tlog are not converted "
                   "(`navsvc replay` decodes them through the codec)")
        meta = {"import": flatten({"path": str(path), "used": found.used, "notes": list(found.notes)})}
    else:
        raise InputError(f"{path}: convert reads ArduPilot .BIN or .tlog logs, not {path.suffix or 'this file'}")
    meta.update(run_metadata(command="convert", source=str(path)))
    with McapLogger(output, meta) as logger:
        first = True
        for item in heapq.merge(samples, refs, key=lambda s: s.time_us):
            if first:
                logger.text(item.time_us, "info", summary, name="navsvc.convert")
                first = False
            if isinstance(item, ReferenceSample):
                log_reference(logger, item)
            else:
                log_sample(logger, item)
        return logger.path, summary, logger.messages_written


def convert_command(args) -> int:
    """``navsvc convert LOG -o OUT.mcap``: print what was used and skipped, and the output."""
    out, summary, n = convert(args.log, args.output)
    print(summary)
    print(f"wrote {out}: {n} messages")
    return 0
