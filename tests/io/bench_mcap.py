"""Costs of the MCAP logger and reader (a benchmark, not a test: run it by hand).

    python tests/io/bench_mcap.py [--seconds 60]

Writes a survey-like log (raw frames at 200 Hz IMU + 5 Hz GPS, decoded
RAW_IMU, solution at 50 Hz with its Foxglove topics), and prints per-record
write and read costs and the stall of the calls that closed a chunk.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import tempfile
import time
from pathlib import Path

from mcap.reader import NonSeekingReader, make_reader
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.io.mcaplog import McapLogger
from navsvc.io.mcapread import LogReader
from navsvc.types import NavMode, NavSolution, TruthSample


def _sol(t: int, k: int) -> NavSolution:
    return NavSolution(t, NavMode.AIDED, 0.78 + 1e-9 * k, 0.26 + 2e-9 * k, 100.0 + 1e-3 * k,
                       (0.1 * k, 0.05 * k, -0.001 * k), (12.345678, -3.21, 0.01), (0.99, 0.01, -0.02, 0.1),
                       (1.23, 1.19, 2.5), (0.11, 0.12, 0.2), (0.01, 0.011, 0.05),
                       (1.1e-5, -2.2e-5, 3.3e-5), (0.012, -0.021, 0.033), 120_000)


def _timed_chunk_close(log: McapLogger, stalls: list[float]) -> None:
    """Time every chunk close (compress + write + flush) of ``log``'s mcap Writer."""
    writer = log._writer
    finalize = writer._Writer__finalize_chunk

    def timed():
        t0, c0 = time.perf_counter(), time.thread_time()
        finalize()
        stalls.append((time.perf_counter() - t0, time.thread_time() - c0))

    writer._Writer__finalize_chunk = timed


def write_log(path: Path, seconds: float, compression: str, flush_interval_s: float,
              foxglove_rate_hz: float) -> dict:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    cost = {"raw": [], "mavlink": [], "solution": []}
    calls: list[float] = []
    stalls: list[float] = []
    clock = time.perf_counter
    with McapLogger(path, compression=compression, flush_interval_s=flush_interval_s,
                    foxglove_rate_hz=foxglove_rate_hz) as log:
        _timed_chunk_close(log, stalls)
        for k in range(int(seconds * 200)):
            t = 5000 * k
            msg = mavlink2.MAVLink_raw_imu_message(t, k % 100, 2, -1000, 1, 2, 3, 4, 5, 6)
            frame = bytes(msg.pack(mav))
            t0 = clock()
            log.raw(t, frame)
            t1 = clock()
            log.mavlink(t, msg)
            t2 = clock()
            cost["raw"].append(t1 - t0)
            cost["mavlink"].append(t2 - t1)
            calls += [t1 - t0, t2 - t1]
            if k % 4 == 0:
                sol = _sol(t, k)
                t0 = clock()
                log.solution(sol)
                dt = clock() - t0
                cost["solution"].append(dt)
                calls.append(dt)
        log_messages = log.messages_written
    return {"cost": cost, "calls": calls, "messages": log_messages, "stalls": stalls}


def block_costs(tmp: Path, n: int = 20000) -> dict[str, tuple[float, float]]:
    """Per-call cost of each logger method over a block of calls: (CPU us, wall us).

    CPU time (this thread only) is what the call costs; wall time adds what
    other processes took meanwhile on a shared machine. Chunk closes are
    included, amortised, as in a real run.
    """
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [mavlink2.MAVLink_raw_imu_message(5000 * k, k % 100, 2, -1000, 1, 2, 3, 4, 5, 6) for k in range(n)]
    frames = [bytes(m.pack(mav)) for m in msgs]
    sols = [_sol(20000 * k, k) for k in range(n)]
    truths = [TruthSample(20000 * k, 0.78 + 1e-9 * k, 0.26, 100.0, (1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
              for k in range(n)]
    cases = {
        "raw": lambda log: [log.raw(5000 * k, f) for k, f in enumerate(frames)],
        "mavlink": lambda log: [log.mavlink(5000 * k, m) for k, m in enumerate(msgs)],
        "solution (Foxglove topics at 10 Hz)": lambda log: [log.solution(x) for x in sols],
        "solution (Foxglove topics every time)": lambda log: [log.solution(x) for x in sols],
        "solution + live error (truth known)": lambda log: [(log.truth(t), log.solution(x))
                                                          for t, x in zip(truths, sols)],
    }
    out = {}
    for name, run in cases.items():
        rate = 0.0 if "every time" in name else 10.0
        with McapLogger(tmp / "block.mcap", foxglove_rate_hz=rate) as log:
            c0, w0 = time.thread_time(), time.perf_counter()
            run(log)
            out[name] = ((time.thread_time() - c0) / n * 1e6, (time.perf_counter() - w0) / n * 1e6)
    return out


def _per_record(fn, n: int) -> float:
    t0 = time.perf_counter()
    count = sum(1 for _ in fn())
    assert count == n, (count, n)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--flush-interval", type=float, default=1.0,
                    help="10 makes every chunk close a full 64 KiB one")
    ap.add_argument("--foxglove-rate", type=float, default=10.0, help="0: Foxglove topics with every solution")
    ap.add_argument("--freeze-gc", action="store_true",
                    help="gc.freeze() first, as a live service should: no full collection inside a write")
    args = ap.parse_args()
    if args.freeze_gc:
        gc.freeze()
    tmp = Path(tempfile.mkdtemp())
    print("per call, lz4, CPU time (wall time):")
    for name, (cpu, wall) in block_costs(tmp).items():
        print(f"  {name:40s} {cpu:6.1f} us ({wall:.1f} us)")
    print(f"log of {args.seconds:.0f} s: 200 Hz raw + RAW_IMU, 50 Hz solution "
          f"(+ fix, pose, tf at {args.foxglove_rate or 50:g} Hz)")
    for compression in ("zstd", "lz4", "none"):
        path = tmp / f"bench-{compression}.mcap"
        res = write_log(path, args.seconds, compression, args.flush_interval, args.foxglove_rate)
        med = {k: statistics.median(v) * 1e6 for k, v in res["cost"].items()}
        calls = sorted(res["calls"])
        n_chunks = LogReader(path).chunks
        stalls = sorted(w for w, _ in res["stalls"])
        cpu = sorted(c for _, c in res["stalls"])
        print(f"\n[{compression}] {path.stat().st_size / 1e6:.1f} MB, {res['messages']} messages, {n_chunks} chunks")
        print(f"  write median: raw {med['raw']:.1f} us, mavlink {med['mavlink']:.1f} us, "
              f"solution() {med['solution']:.1f} us (mean {statistics.fmean(res['cost']['solution']) * 1e6:.1f} us)")
        print(f"  chunk close ({len(stalls)}): median {statistics.median(stalls) * 1e3:.2f} ms, "
              f"p99 {stalls[int(0.99 * len(stalls))] * 1e3:.2f} ms, max {stalls[-1] * 1e3:.2f} ms "
              f"(CPU time: median {statistics.median(cpu) * 1e3:.2f}, max {cpu[-1] * 1e3:.2f} ms); "
              f"all write calls: p99.9 {calls[int(0.999 * len(calls))] * 1e6:.1f} us, max {calls[-1] * 1e3:.2f} ms")
        n = res["messages"]
        n_raw = int(args.seconds * 200)
        n_sol = len(res["cost"]["solution"])
        r = LogReader(path)
        print(f"  read (ours): records {_per_record(r.records, n):.2f} us/rec, "
              f"raw_frames {_per_record(r.raw_frames, n_raw):.2f} us/frame (of all records: "
              f"{_per_record(r.raw_frames, n_raw) * n_raw / n:.2f} us/rec), "
              f"messages(solution) {_per_record(lambda: r.messages(['/navsvc/solution']), n_sol):.2f} us/msg, "
              f"messages(all) {_per_record(r.messages, n - n_raw):.2f} us/msg")

        def seeking(order):
            with open(path, "rb") as f:
                yield from make_reader(f).iter_messages(log_time_order=order)

        def nonseeking():
            with open(path, "rb") as f:
                yield from NonSeekingReader(f).iter_messages()

        print(f"  read (mcap): iter_messages time-ordered {_per_record(lambda: seeking(True), n):.2f}, "
              f"log_time_order=False {_per_record(lambda: seeking(False), n):.2f}, "
              f"NonSeekingReader {_per_record(nonseeking, n):.2f} us/rec")


if __name__ == "__main__":
    main()
