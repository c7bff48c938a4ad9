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
from .errors import ConfigError, InputError
from .io.mcaplog import McapLogger, run_metadata
from .service import Pacer, Pipeline, ServiceConfig, file_frames, format_summary, load_config, open_link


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
    from .io.mcapread import LogReader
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
        raise InputError(f"{p}: no such file")
    suffix = p.suffix.lower()
    base = recorded_config(p) if suffix == ".mcap" else None
    # the input's frames are in the input log already: the output holds what the filter made
    base = apply_overrides(base or {}, ["output.log_raw=false", "output.log_decoded=false"])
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
        if suffix in (".mcap", ".tlog"):
            _replay_frames(pipe, file_frames(str(p)), pacer, quiet, p.stat().st_size)
        elif suffix == ".bin":
            _replay_dataflash(pipe, p, pacer)
        else:
            raise InputError(f"{p}: unknown log type (expected .mcap, .tlog or .BIN)")
        summary = pipe.summary()
        logger.json("/navsvc/summary", pipe.now_us, summary, "navsvc.Summary", {"type": "object"})
    for lk in links:
        lk.close()
    summary["log"] = str(logger.path)
    return summary


def _replay_frames(pipe: Pipeline, frames, pacer, quiet: bool, size: int) -> None:
    # progress by message count is unknown up front; bytes fed against the file size is close
    prog = _Progress(size, not quiet)
    fed = 0
    for t, frame in frames:
        if pacer is not None:
            pacer.wait(t)
        pipe.feed(frame, "in")
        fed += len(frame) + 24
        if fed & 0xFFF < len(frame) + 24:
            prog.tick(fed)
    prog.end()


def _replay_dataflash(pipe: Pipeline, p: Path, pacer) -> None:
    from .io.dataflash import open_dataflash
    log = open_dataflash(p)
    for s in log.samples():
        if pacer is not None:
            pacer.wait(s.time_us)
        pipe.on_sample(s)
    pipe.import_report = log.report


def replay_command(args) -> int:
    summary = replay(args.log, output=args.output, config_file=args.config, overrides=args.set,
                     gps_outages=args.gps_outage, realtime=args.realtime, outs=args.out, quiet=args.quiet)
    print(format_summary(summary))
    return 0
