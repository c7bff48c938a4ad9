"""``navsvc bench log``: what logging costs a live run, and how long it holds the loop up.

The live run's pipeline and log (``navsvc run``'s defaults: every frame raw and decoded, the
solution, the Foxglove topics, the filter's inside) are fed the emitter's `survey` frames one
by one, as fast as they go, once per chunk compression. For each:

- the calls that closed a chunk (compress, index, write; at the 1 s flush also the OS write):
  how many, median, p99 and longest, in wall and in CPU time. Issue 5's target: a chunk close
  holds IMU processing up for at most 2 ms;
- every frame's ``feed`` (decode, filter, outputs, log): median, p99.9 and longest;
- seconds of data per CPU second, and the log's size per minute of data.

Wall times on a shared machine include other processes' time; the CPU times are what the
logging itself costs. As in a live run, what was built before the loop is frozen out of the
garbage collector's sight.
"""

from __future__ import annotations

import gc
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .table import print_table, write_json

TARGET_MS = 2.0
COMPRESSIONS = ("lz4", "zstd", "none")


def survey_frames(minutes: float, seed: int = 1) -> list[bytes]:
    """The emitter's `survey` frames for ``minutes`` of flight (made before any timing)."""
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    em = Emitter(load_scenario("survey", {"duration_s": minutes * 60.0}), seed=seed)
    return [f for _, f in em.frames()]


def time_live_log(frames: list[bytes], compression: str, folder: Path) -> dict:
    """Feed ``frames`` to a live run's pipeline logging with ``compression``; the figures."""
    from ..io.mcaplog import McapLogger
    from ..service import Pipeline, load_config
    cfg = load_config(overrides=[f"log.compression={compression}"])
    path = folder / f"live-{compression}.mcap"
    feed_s = np.empty(len(frames))
    with McapLogger.from_config(path, cfg.log, {"navsvc": {"bench": "log"}}) as log:
        pipe = Pipeline(cfg, log)
        gc.collect()
        gc.freeze()
        try:
            clock = time.perf_counter
            c0 = time.process_time()
            for k, f in enumerate(frames):
                t0 = clock()
                pipe.feed(f, "in")
                feed_s[k] = clock() - t0
            cpu_s = time.process_time() - c0
        finally:
            gc.unfreeze()
        closes = np.array(log.chunk_close_s, dtype=float).reshape(-1, 2) * 1e3
        close_max_ms = log.chunk_close_max_ms
        data_s = (pipe.now_us - (pipe.first_us or 0)) * 1e-6
    feed_us = feed_s * 1e6
    return {
        "compression": compression, "data_s": data_s, "frames": len(frames), "cpu_s": cpu_s,
        "realtime_factor": data_s / cpu_s, "mb_per_min": path.stat().st_size / 1e6 / (data_s / 60.0),
        "chunk_closes": int(closes.shape[0]),
        "close_wall_ms": {"median": float(np.median(closes[:, 0])), "p99": float(np.percentile(closes[:, 0], 99)),
                          "max": close_max_ms},
        "close_cpu_ms": {"median": float(np.median(closes[:, 1])), "p99": float(np.percentile(closes[:, 1], 99)),
                         "max": float(closes[:, 1].max())},
        "feed_us": {"median": float(np.median(feed_us)), "p99.9": float(np.percentile(feed_us, 99.9)),
                    "max": float(feed_us.max())},
    }


def run(args) -> int:
    minutes = 1.0 if args.quick else 3.0
    frames = survey_frames(minutes)
    with tempfile.TemporaryDirectory() as d:
        # not timed: the first quarter once, so that every kernel is loaded (at start a live run
        # waits for that once) and every compressor has run
        for c in COMPRESSIONS:
            time_live_log(frames[:len(frames) // 4], c, Path(d))
        results = [time_live_log(frames, c, Path(d)) for c in COMPRESSIONS]
    print(f"bench log: a live run's pipeline and log (navsvc run's defaults), survey {minutes:g} min, "
          f"{len(frames)} frames fed one by one as fast as they go")
    print_table(["compression", "MB/min", "x real time", "chunk closes", "close ms median/p99/max (wall)",
                 "(CPU)", "feed us median/p99.9/max"],
                [[r["compression"], r["mb_per_min"], r["realtime_factor"], r["chunk_closes"],
                  [r["close_wall_ms"][k] for k in ("median", "p99", "max")],
                  [r["close_cpu_ms"][k] for k in ("median", "p99", "max")],
                  [r["feed_us"][k] for k in ("median", "p99.9", "max")]] for r in results])
    default = results[0]
    verdict = "met" if default["close_wall_ms"]["max"] <= TARGET_MS else "MISSED"
    print(f"target: a chunk close holds the loop up <= {TARGET_MS:g} ms; lz4 (the default): longest "
          f"{default['close_wall_ms']['max']:.2f} ms wall, {default['close_cpu_ms']['max']:.2f} ms CPU: {verdict}")
    write_json(args.json, {"benchmark": "log", "minutes": minutes, "target_close_ms": TARGET_MS,
                           "cpu_count": os.cpu_count(), "results": results})
    return 0
