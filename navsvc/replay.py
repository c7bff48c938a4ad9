"""Replay: re-run the filter on a recorded log, as fast as possible or in real time.

The input is an MCAP log of navsvc (its raw MAVLink frames, with the
configuration it recorded), a telemetry log (.tlog), an ArduPilot
DataFlash log (.BIN, through :mod:`navsvc.io.dataflash`) or a PX4 ULog
(.ulg, through :mod:`navsvc.io.ulog`). Replaying an MCAP
log with the configuration it was recorded with gives the same solution,
byte for byte: the pipeline reads no clock.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from .config import apply_overrides, format_override, to_dict
from .errors import ConfigError, UsageError
from .gnss_attacks import parse_attack
from .io.mcaplog import McapLogger, run_metadata
from .io.mcapread import LogReader
from .types import TruthSample
from .io.pacing import Pacer
from .smoothing import Smoothing
from .geomag import decimal_year
from .service import Pipeline, file_frames, format_summary, mcap_frames, open_link
from .settings import ServiceConfig, load_config, recorded_config


# the log types replay() reads (lower case): `navsvc batch` picks its inputs by these
LOG_TYPES = (".mcap", ".tlog", ".bin", ".ulg")


def parse_outage(text: str) -> tuple[float, float]:
    """``START:END`` in seconds from the start of the log."""
    a, sep, b = text.partition(":")
    try:
        start, end = float(a), float(b)
    except ValueError:
        raise ConfigError(f"--gps-outage {text!r}: expected START:END in seconds") from None
    if not sep or end <= start or start < 0:
        raise ConfigError(f"--gps-outage {text!r}: expected 0 <= START < END (seconds)")
    return start, end


def recorded_vehicle_settings(path: Path) -> dict:
    """What a live run took from its vehicle's parameters (``/navsvc/vehicle``'s ``applied``,
    dotted keys): the run applied them before its first sample, so its replay does too."""
    reader = LogReader(path)
    if reader.complete and not reader.damaged and "/navsvc/vehicle" not in reader.topics():
        return {}  # (the summary's counts say so: no pass over the file)
    for _t, _topic, rec in reader.messages(["/navsvc/vehicle"]):
        return dict(rec.get("applied") or {})
    return {}


class _Progress:
    """A progress bar on a terminal, by log time (``by="time"``) or by bytes of a file read.

    A navsvc MCAP holds far more than the raw frames fed back (compressed, with
    solutions and status), so its bytes say little: its log time does.
    """

    def __init__(self, start: int | None, end: int | None, enabled: bool, by: str = "time",
                 stream=None):
        self.stream = stream or sys.stderr
        self.lo, self.hi, self.by = start or 0, end or 0, by
        self.enabled = enabled and self.stream.isatty() and self.hi > self.lo
        self._last = 0.0
        self.pos = self.lo

    def tick(self, pos: int) -> None:
        self.pos = pos
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.2:
            return
        self._last = now
        self._draw()

    def _draw(self) -> None:
        frac = min(1.0, max(0.0, (self.pos - self.lo) / (self.hi - self.lo)))
        bar = "#" * int(frac * 30)
        where = (f" {(self.pos - self.lo) / 1e6:.1f}/{(self.hi - self.lo) / 1e6:.1f} s"
                 if self.by == "time" else "")
        self.stream.write(f"\rreplay [{bar:<30}] {frac * 100:5.1f}%{where}")
        self.stream.flush()

    def end(self) -> None:
        if self.enabled:
            self._draw()  # where it ended: 100 % unless the log stopped short of its span
            self.stream.write("\r" + " " * 64 + "\r")
            self.stream.flush()


def open_imported(p: Path):
    """A ``.BIN`` or ``.ulg`` log imported as samples (DataflashLog, UlogLog), or None for MAVLink logs."""
    suffix = p.suffix.lower()
    if suffix == ".bin":
        from .io.dataflash import open_dataflash
        return open_dataflash(p)
    if suffix == ".ulg":
        from .io.ulog import open_ulog
        return open_ulog(p)
    return None


def replay(path: str | Path, *, output: str | Path | None = None, config_file: str | None = None,
           overrides=(), gps_outages=(), gps_spoofs=(), realtime: bool = False, outs=(), quiet: bool = False,
           out_links=None, smooth: bool = False) -> dict:
    """Replay ``path``; returns the summary (also written to the output log). ``smooth``: the
    run smoothed too (:mod:`navsvc.smoothing`), logged and compared beside the real-time one."""
    p = _log_path(path)
    imported = open_imported(p)
    config = _replay_config(p, imported, config_file, overrides)
    outages = [parse_outage(o) if isinstance(o, str) else tuple(o) for o in gps_outages]
    attacks = [parse_attack(a) if isinstance(a, str) else a for a in gps_spoofs]
    if output is None:
        output = Path("logs") / f"{p.stem}-replay.mcap"
    links = list(out_links) if out_links is not None else [open_link(o) for o in outs]

    def send(frame: bytes) -> None:
        for lk in links:
            lk.send(frame)

    meta = run_metadata(to_dict(config), source=str(p), replay_of=p.name, overrides=list(overrides) or None,
                        gps_outages=[list(o) for o in outages] or None,
                        gps_attacks=[dataclasses.asdict(a) for a in attacks] or None)
    pacer = Pacer() if realtime else None
    # at full speed nothing follows the output as it grows and a kill loses nothing the input
    # does not hold: its chunks close when full
    with McapLogger.from_config(output, config.log, meta, timed_flush=realtime) as logger:
        pipe = Pipeline(config, logger, send if links else None, gps_outages_s=outages, gps_attacks=attacks)
        pipe.track = []
        smoothing = Smoothing(pipe) if smooth else None
        truth: list = []
        reader = _feed_log(pipe, p, imported, pacer, quiet, truth)
        summary = pipe.summary()
        refs, notes = _references(p, imported, logger, truth)
        if refs or truth:
            summary["comparison"] = _compare(pipe.track, refs, truth)
        if smoothing is not None:
            smoothing.finish(logger, summary, refs, truth)
        notes = [*_import_notes(p, imported, reader, pipe), *notes]
        if notes:
            summary["import"] = notes
        logger.json("/navsvc/summary", pipe.now_us, summary, "navsvc.Summary", {"type": "object"})
    for lk in links:
        lk.close()
    if summary["messages_in"] == 0 and summary["samples"] == 0:
        Path(logger.path).unlink(missing_ok=True)  # nothing was replayed: no output log of nothing
        summary.pop("log", None)
    else:
        summary["log"] = str(logger.path)
    return summary


def _log_path(path: str | Path) -> Path:
    """``path`` as a log to replay; a UsageError where it is none (missing, a folder, not a type
    replay reads)."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{p}: no such file")
    if p.is_dir():
        raise UsageError(f"{p}: is a directory, not a log")
    if p.suffix.lower() not in LOG_TYPES:
        raise UsageError(f"{p}: unknown log type (expected .mcap, .tlog, .BIN or .ulg)")
    return p


def _replay_config(p: Path, imported, config_file: str | None, overrides) -> ServiceConfig:
    """The configuration a replay of ``p`` runs with: the one an MCAP log recorded and what its
    run took from the vehicle, or what an imported log says of itself (GPS latency,
    declination...), then the user's file and ``--set`` on top. The input's frames are in the
    input log already: the output holds what the filter made."""
    mcap = p.suffix.lower() == ".mcap"
    base = recorded_config(p) if mcap else None
    told = ["output.log_raw=false", "output.log_decoded=false"]
    if mcap:
        told += [format_override(k, v) for k, v in recorded_vehicle_settings(p).items()]
    if imported is not None:
        told += [format_override(f"filter.{k}", v) for k, v in imported.filter_settings().items()]
    return load_config(config_file, overrides, base=apply_overrides(base or {}, told))


def _feed_log(pipe: Pipeline, p: Path, imported, pacer, quiet: bool, truth: list):
    """Feed the log's frames (an MCAP's or a tlog's) or its imported samples to ``pipe``, the truth
    samples kept in ``truth``; the MCAP reader, or None."""
    if p.suffix.lower() == ".mcap":
        reader = LogReader(p)
        prog = _Progress(reader.start_time_us, reader.end_time_us, not quiet)
        date = reader.metadata.get("navsvc", {}).get("date")
        if date:  # a live run's magnetic model date
            pipe.set_date(decimal_year(date))
        if reader.metadata.get("navsvc", {}).get("rx_times") == "publish_time":
            # a live run's log: the receive times it decided with go to the decoder again
            for rx, link, frame in reader.raw_frames_rx():
                if link != "out":
                    pipe.feed(frame, "in", rx)
        else:
            _replay_frames(pipe, mcap_frames(reader), pacer, prog)
        return reader
    if imported is None:
        # a tlog is its frames, each after an 8-byte time: its bytes count them
        _replay_frames(pipe, file_frames(str(p)), pacer, _Progress(0, p.stat().st_size, not quiet, by="bytes"))
        return None
    date = getattr(imported.report, "start_date", None)
    if date:  # the flight's own date, from its GPS time: the magnetic model's, as a live run's today
        pipe.set_date(decimal_year(date))
    prog = _Progress(imported.report.start_us, imported.report.end_us, not quiet)
    for s in imported.samples(lanes=True):
        if pacer is not None:
            pacer.wait(s.time_us)
        pipe.on_sample(s)
        prog.tick(s.time_us)
        if isinstance(s, TruthSample):
            truth.append(s)
    prog.end()
    return None


def _import_notes(p: Path, imported, reader, pipe: Pipeline) -> list[str]:
    """What the summary says of the input itself: the importer's report, a damaged MCAP's
    recovery, or why nothing was replayed."""
    notes = []
    if imported is not None:
        notes.append(imported.report.summary())
    elif reader is not None and (not reader.complete or reader.damaged or reader.orphaned):
        notes.append(f"{p}: {reader.recovered}")
    if imported is None and pipe.counts["in"] == 0:
        if p.suffix.lower() == ".mcap":
            why = "a replay's own output log holds none: replay the log it was made from"
        else:
            why = "rejected: " + (", ".join(f"{k} {v}" for k, v in sorted(pipe.rejections().items()))
                                  or "nothing, it is empty")
        notes.insert(0, f"{p}: no MAVLink frames received in it to replay ({why})")
    return notes


def _references(p: Path, imported, logger, truth: list) -> tuple[dict, list[str]]:
    """The log's reference solutions by source (written to the output log); a tlog's truth is
    added to ``truth``."""
    from .io.convert import log_reference
    refs: dict[str, list] = {}
    notes: list[str] = []
    if imported is not None:
        for r in imported.references():
            refs.setdefault(r.source, []).append(r)
    elif p.suffix.lower() == ".tlog":
        from .io.tlogref import references_from_tlog
        found = references_from_tlog(p)
        for r in found.references:
            refs.setdefault(r.source, []).append(r)
        truth.extend(found.truth)
        notes = list(found.notes)
    for rs in refs.values():
        for r in rs:
            log_reference(logger, r)
    return refs, notes


def _compare(track: list, refs: dict, truth: list) -> dict:
    from .analysis.compare import side_by_side, track_of
    return side_by_side(track_of(track), {k: track_of(v) for k, v in refs.items()},
                        track_of(truth) if truth else None)


def _replay_frames(pipe: Pipeline, frames, pacer, prog: _Progress | None = None) -> None:
    """Feed recorded frames, paced by ``pacer`` if given, moving ``prog`` along."""
    by_bytes = prog is not None and prog.by == "bytes"
    if pacer is not None:
        fed = 0
        for t, frame in frames:
            pacer.wait(t)
            pipe.feed(frame, "in")
            if prog is not None:
                fed += len(frame) + 8
                prog.tick(fed if by_bytes else t)
        if prog is not None:
            prog.end()
        return
    fed = 0
    batch: list[bytes] = []
    t = 0
    for t, frame in frames:
        batch.append(frame)
        if len(batch) == _BATCH:
            pipe.feed_frames(batch)
            if prog is not None:
                fed += sum(map(len, batch)) + 8 * _BATCH
                prog.tick(fed if by_bytes else t)
            batch = []
    pipe.feed_frames(batch)
    if prog is not None:
        prog.tick(prog.hi if by_bytes else t)
        prog.end()


# frames fed at a time: enough that the per-call costs vanish, few enough that the
# progress bar moves
_BATCH = 1024


def replay_command(args) -> int:
    summary = replay(args.log, output=args.output, config_file=args.config, overrides=args.set,
                     gps_outages=args.gps_outage, gps_spoofs=args.gps_spoof, realtime=args.realtime, outs=args.out,
                     quiet=args.quiet, smooth=args.smooth)
    why = nothing_to_navigate(summary, args.log)
    if summary["messages_in"] == 0 and summary["samples"] == 0:
        # nothing in it at all: the note says what, once, and the run failed (no summary of nothing)
        print(f"navsvc: {why}", file=sys.stderr)
        return 1
    print(format_summary(summary))
    if why:  # what it held is in the summary; that it cannot be navigated, in one line
        print(f"navsvc: {why}", file=sys.stderr)
        return 1
    return 0


def nothing_to_navigate(summary: dict, log) -> str | None:
    """Why a replay's log gave the filter nothing to navigate with (one line), or None.

    Nothing in it at all (the import note says what), no IMU sample (nothing to
    propagate) or no GPS fix (an INS alone is never aligned): no solution to give.
    The summary still says what the log held."""
    if summary["messages_in"] == 0 and summary["samples"] == 0:
        why = next((n.strip().removeprefix(f"{log}: ") for n in summary.get("import", ())
                    if "\n" not in n.strip()), "no IMU or GNSS samples")
        return f"{log}: nothing in it to navigate with: {why}"
    if "imu" not in summary:  # the pipeline makes its IMU lanes at their first sample
        return f"{log}: no IMU samples in it: nothing to navigate with"
    if not summary["fixes"]:
        return f"{log}: no GPS fixes in it: nothing to navigate with"
    return None
