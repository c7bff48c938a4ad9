"""Cost of importing a DataFlash log (a benchmark, not a test: run it by hand).

    python tests/io/bench_dataflash.py [LOG.BIN ...] [--repeat 7]

For each log (default: the shared ArduPilot SITL logs) prints the medians of:
opening it with :func:`navsvc.io.dataflash.open_dataflash` (index + column
decoding), iterating its samples and references, and, for comparison, reading
the same message types record by record through pymavlink's DFReader
(``recv_match`` + ``to_dict``), which is what a straightforward importer does.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from pymavlink import DFReader

from navsvc.bench.table import print_table
from navsvc.io.dataflash import USED_TYPES, open_dataflash
from navsvc.bench.real import data_folder

DATA = data_folder() / "ardupilot-sitl"


def _median_s(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def _dfreader(path: Path) -> int:
    r = DFReader.DFReader_binary(str(path))
    n = 0
    while (m := r.recv_match(type=list(USED_TYPES), strict=True)) is not None:
        m.to_dict()
        n += 1
    r.close()
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path, default=sorted(DATA.glob("*.BIN")))
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    rows = []
    for p in args.logs:
        t_open, log = _median_s(lambda: open_dataflash(p), args.repeat)
        t_iter, n = _median_s(lambda: sum(1 for _ in log.samples()) + len(log.references()), args.repeat)
        t_df, records = _median_s(lambda: _dfreader(p), max(1, args.repeat // 2))
        flight_s = (log.report.end_us - log.report.start_us) / 1e6
        rows.append([p.name, round(flight_s), n, 1e3 * t_open, 1e3 * t_iter, records, 1e3 * t_df,
                     t_df / (t_open + t_iter)])
    print_table(["log", "flight_s", "samples+refs", "open_ms", "iterate_ms", "dfreader_records",
                 "dfreader_ms", "speedup"], rows)


if __name__ == "__main__":
    main()
