"""Replay: re-run the filter on a recorded log, as fast as possible or in real time.

The input is an MCAP log of navsvc (its raw MAVLink frames, with the
configuration it recorded), a telemetry log (.tlog) or an ArduPilot
DataFlash log (.BIN, through :mod:`navsvc.io.dataflash`). Replaying an MCAP
log with the configuration it was recorded with gives the same solution,
byte for byte: the pipeline reads no clock.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .config import apply_overrides, from_flat, to_dict
from .errors import ConfigError, UsageError
from .io.mcaplog import McapLogger, run_metadata
from .io.mcapread import LogReader
from .types import TruthSample
from .io.pacing import Pacer
from .service import Pipeline, ServiceConfig, file_frames, format_summary, load_config, mcap_frames, open_link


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


def recorded_config(path: Path) -> dict | None:
    """The configuration an MCAP log was recorded with, as a nested mapping (None if absent)."""
    meta = LogReader(path).metadata.get("config")
    if not meta:
        return None
    return to_dict(from_flat(ServiceConfig, meta))


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled and sys.stderr.isatty() and total > 0
        self._last = 0.0

    def tick(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.2:
            return
        self._last = now
        frac = min(1.0, done / self.total)
        bar = "#" * int(frac * 30)
        sys.stderr.write(f"\rreplay [{bar:<30}] {frac * 100:5.1f}%")
        sys.stderr.flush()

    def end(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 50 + "\r")


def replay(path: str | Path, *, output: str | Path | None = None, config_file: str | None = None,
           overrides=(), gps_outages=(), realtime: bool = False, outs=(), quiet: bool = False,
           out_links=None) -> dict:
    """Replay ``path``; returns the summary (also written to the output log)."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{p}: no such file")
    if p.is_dir():
        raise UsageError(f"{p}: is a directory, not a log")
    suffix = p.suffix.lower()
    if suffix not in (".mcap", ".tlog", ".bin"):
        raise UsageError(f"{p}: unknown log type (expected .mcap, .tlog or .BIN)")
    base = recorded_config(p) if suffix == ".mcap" else None
    # the input's frames are in the input log already: the output holds what the filter made
    told = ["output.log_raw=false", "output.log_decoded=false"]
    dataflash = None
    if suffix == ".bin":
        from .io.dataflash import open_dataflash
        dataflash = open_dataflash(p)
        # what the log itself says (GPS latency, declination...); the user's --set still wins
        told += [f"filter.{k}={v!r}" for k, v in dataflash.filter_settings().items()]
    base = apply_overrides(base or {}, told)
    config = load_config(config_file, overrides, base=base)
    outages = [parse_outage(o) if isinstance(o, str) else tuple(o) for o in gps_outages]
    if output is None:
        output = Path("logs") / f"{p.stem}-replay.mcap"
    links = list(out_links) if out_links is not None else [open_link(o) for o in outs]

    def send(frame: bytes) -> None:
        for lk in links:
            lk.send(frame)

    meta = run_metadata(to_dict(config), source=str(p), replay_of=p.name, overrides=list(overrides) or None,
                        gps_outages=[list(o) for o in outages] or None)
    pacer = Pacer() if realtime else None
    with McapLogger.from_config(output, config.log, meta) as logger:
        pipe = Pipeline(config, logger, send if links else None, gps_outages_s=outages)
        pipe.track = []
        truth: list = []
        reader = None
        if suffix == ".mcap":
            reader = LogReader(p)
            if reader.metadata.get("navsvc", {}).get("rx_times") == "publish_time":
                # a live run's log: the receive times it decided with go to the decoder again
                for rx, link, frame in reader.raw_frames_rx():
                    if link != "out":
                        pipe.feed(frame, "in", rx)
            else:
                _replay_frames(pipe, mcap_frames(reader), pacer, quiet, p.stat().st_size)
        elif dataflash is None:
            _replay_frames(pipe, file_frames(str(p)), pacer, quiet, p.stat().st_size)
        else:
            for s in dataflash.samples():
                if pacer is not None:
                    pacer.wait(s.time_us)
                pipe.on_sample(s)
                if isinstance(s, TruthSample):
                    truth.append(s)
        summary = pipe.summary()
        refs, notes = _references(p, dataflash, logger, truth)
        if refs or truth:
            summary["comparison"] = _compare(pipe.track, refs, truth)
        if dataflash is not None:
            notes = [dataflash.report.summary(), *notes]
        elif reader is not None and (not reader.complete or reader.damaged or reader.orphaned):
            notes = [f"{p}: {reader.recovered}", *notes]
        if dataflash is None and pipe.counts["in"] == 0:
            notes = [f"{p}: no MAVLink frames received in it to replay (a replay's own output "
                     "log holds none: replay the log it was made from)", *notes]
        if notes:
            summary["import"] = notes
        logger.json("/navsvc/summary", pipe.now_us, summary, "navsvc.Summary", {"type": "object"})
    for lk in links:
        lk.close()
    summary["log"] = str(logger.path)
    return summary


def _references(p: Path, dataflash, logger, truth: list) -> tuple[dict, list[str]]:
    """The log's reference solutions by source (written to the output log); a tlog's truth is
    added to ``truth``."""
    from .io.convert import log_reference
    refs: dict[str, list] = {}
    notes: list[str] = []
    if dataflash is not None:
        for r in dataflash.references():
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
    from .compare import side_by_side, track_of
    return side_by_side(track_of(track), {k: track_of(v) for k, v in refs.items()},
                        track_of(truth) if truth else None)


def _replay_frames(pipe: Pipeline, frames, pacer, quiet: bool, size: int) -> None:
    # progress by message count is unknown up front; bytes fed against the file size is close
    prog = _Progress(size, not quiet)
    if pacer is not None:
        for t, frame in frames:
            pacer.wait(t)
            pipe.feed(frame, "in")
        return
    fed = 0
    batch: list[bytes] = []
    for _t, frame in frames:
        batch.append(frame)
        if len(batch) == _BATCH:
            pipe.feed_frames(batch)
            fed += sum(map(len, batch)) + 24 * _BATCH
            batch = []
            prog.tick(fed)
    pipe.feed_frames(batch)
    prog.end()


# frames fed at a time: enough that the per-call costs vanish, few enough that the
# progress bar moves
_BATCH = 1024


def replay_command(args) -> int:
    summary = replay(args.log, output=args.output, config_file=args.config, overrides=args.set,
                     gps_outages=args.gps_outage, realtime=args.realtime, outs=args.out, quiet=args.quiet)
    print(format_summary(summary))
    if summary["messages_in"] == 0 and summary["samples"] == 0:
        # nothing in it to replay: the summary's note says what, and the run failed
        note = (summary.get("import") or [f"{args.log}: nothing in it to replay"])[0]
        print(f"navsvc: {note.strip()}", file=sys.stderr)
        return 1
    return 0
