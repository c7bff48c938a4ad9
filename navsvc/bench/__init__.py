"""Benchmarks: ``navsvc bench paper|scenarios|speed|log|real|batch|soak|live|smooth|spoof|simreal|fuzz|fromlog``. Each prints
a table and can write JSON."""

from __future__ import annotations

import json
from pathlib import Path

# what each benchmark measures, for ``navsvc bench --help`` (each module's docstring says how)
BENCHMARKS = {
    "paper": "Table 1 of the seed paper side by side, both error models (--seeds per row, default 20)",
    "scenarios": "a scorecard per emitter scenario: RMS, CEP, outage ends, NEES (--seeds each, default 5; "
                 "--profile)",
    "speed": "replay throughput against a pymavlink + filterpy pipeline, and memory over an hour",
    "log": "what logging costs a live run, per chunk compression, and its longest hold-up",
    "real": "every real dataset in the shared data through the live path, against its reference (--set)",
    "batch": "navsvc batch on 1, 2 and every core of a local Ray cluster: speed-up and efficiency (--data)",
    "soak": "a long survey at full speed: memory and NEES drift (--hours, default 24)",
    "live": "navsvc run on loopback UDP: RAW_IMU -> LOCAL_POSITION_NED latency against a bare echo, "
            "--repeats times (default 5), the worst repeat and where its stalls fell",
    "smooth": "replay and replay --smooth of a 400 Hz survey: peak memory and time (--hours, default 1)",
    "spoof": "GNSS attacks on the emitter and real logs: detection, time to detect, error against the same "
             "outage; false alarms per clean dataset",
    "simreal": "each real dataset's trajectory flown by the emitter with its calibrated profile: sim against real",
    "fromlog": "each shared ULog with GPS and two ArduPilot logs flown live (sim --from into navsvc run over "
               "UDP) against their replay: live / replay of the RMS against the log's reference",
    "fuzz": "damaged copies of every log kind through replay, convert and report: each ends cleanly or in one "
            "line (--cases, default 10,000; --workers)",
}


def print_table(headers: list[str], rows: list[list], file=None) -> None:
    """A plain fixed-width table on stdout."""
    cells = [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    line = "  ".join(h.rjust(w) for h, w in zip(headers, widths))
    print(line, file=file)
    print("  ".join("-" * w for w in widths), file=file)
    for r in cells:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths)), file=file)


def _fmt(c) -> str:
    if isinstance(c, float):
        return f"{c:.3g}" if abs(c) < 1000 else f"{c:,.0f}"
    if isinstance(c, (list, tuple)):
        return "/".join(_fmt(x) for x in c)
    return str(c)


def write_json(path: str | None, result: dict) -> None:
    if path:
        Path(path).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {path}")


def bench_command(args) -> int:
    if args.which == "paper":
        from .paper import run
    elif args.which == "scenarios":
        from .scenarios import run
    elif args.which == "log":
        from .log import run
    elif args.which == "real":
        from .real import run
    elif args.which == "batch":
        from .batch import run
    elif args.which == "soak":
        from .soak import run
    elif args.which == "live":
        from .live import run
    elif args.which == "smooth":
        from .smooth import run
    elif args.which == "spoof":
        from .spoof import run
    elif args.which == "simreal":
        from .simreal import run
    elif args.which == "fuzz":
        from .fuzz import run
    elif args.which == "fromlog":
        from .fromlog import run
    else:
        from .speed import run
    return run(args)
