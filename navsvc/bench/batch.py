"""``navsvc bench batch``: how `navsvc batch` scales on the machine at hand.

The same tasks (every shared ArduPilot SITL log, each with no GPS outage and with three
different 20 s outages, 76 here; ``--quick`` the first 20; without ``../shared/data``, 20 seeds
of the emitter's ``survey`` at 240 s)
run through :func:`navsvc.batch.run_batch` on one local Ray with a CPU per core, at most 1, 2
and every CPU's worth of tasks in flight, each batch into a fresh folder. The worker counts take
turns over two rounds (one with ``--quick``) and each count's best round is the figure, so a
change in the machine's other load falls on every count. Reported:

- start-up, once per batch: ``ray.init``, and warming a worker per CPU (importing navsvc and
  loading its compiled kernels: what the first task on a fresh worker waits for);
- per run: wall time, throughput (tasks and seconds of log per wall second), speedup, the cores
  the tasks used (their CPU time over the wall time) and the machine's idle share;
- overhead per task: with one worker, the wall time less the time spent inside the tasks, per
  task (scheduling, handing over the task and its result, writing the result), as a fraction
  of what replaying a 60 s log takes inside a task;
- whether the JSON table is the same bytes for every count and round;
- a core's rate (seconds of log per CPU second in the tasks) and what a 10,000-log fleet of
  60 s logs would take at it.

The targets (issue 17): 2 workers >= 1.7x the throughput of 1; identical JSON; overhead under
10 % of a 60 s log's replay. On a machine with no idle time the speedup says more about the
other sessions than about the batch: the idle share and the cores used say when.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from .table import print_table, write_json

SHARED_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
OUTAGES = ((), ((30.0, 50.0),), ((60.0, 80.0),), ((90.0, 110.0),))
TARGET_SPEEDUP = 1.7
TARGET_OVERHEAD = 0.10
FLEET = 10_000


def bench_tasks(data: Path = SHARED_DATA, limit: int | None = None):
    """The shared SITL logs in ``data`` x 4 outage settings (the first ``limit`` of them, if
    given: each log once before any twice), or 20 emitter seeds."""
    from ..batch import LOG, Task, seed_tasks
    sitl = Path(data) / "ardupilot-sitl"
    logs = sorted(sitl.glob("*.BIN")) if sitl.is_dir() else []
    if not logs:
        return "survey seeds (240 s)", seed_tasks("survey", 20, quick=True)
    tasks = []
    for o in OUTAGES:
        tag = "no-outage" if not o else "outage-%g-%g" % o[0]
        tasks += [Task(f"{p.name}+{tag}", LOG, str(p), gps_outages=o, size=p.stat().st_size) for p in logs]
    what = f"{len(logs)} SITL logs x {len(OUTAGES)} outage settings"
    return (what if limit is None or limit >= len(tasks) else f"{what}, the first {limit}"), tasks[:limit]


def warm(log: str | None) -> int:
    """A worker's start-up: import the replay and run it once on ``log`` (the smallest of the
    bench's logs: its compiled kernels are then loaded); the worker's pid."""
    from ..replay import replay
    if log:
        with tempfile.TemporaryDirectory() as d:
            replay(log, output=Path(d) / "warm.mcap", quiet=True)
    time.sleep(0.5)  # long enough that each warm-up lands on its own worker
    return os.getpid()


def start_up(tasks, cpus: int) -> dict:
    """Start a local Ray with ``cpus`` CPUs and warm a worker per CPU; how long each took."""
    import ray

    from ..batch import RayExecutor
    t0 = time.perf_counter()
    ex = RayExecutor(cpus).__enter__()
    init_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    w = ray.remote(num_cpus=1)(warm)
    logs = [t for t in tasks if t.size]
    small = min(logs, key=lambda t: t.size).source if logs else None
    for _ in range(3):
        if len(set(ray.get([w.remote(small) for _ in range(cpus)]))) == cpus:
            break
    return {"executor": ex, "init_s": init_s, "warm_s": time.perf_counter() - t1}


def measure(tasks, workers: int, folder: Path) -> dict:
    """One batch of ``tasks`` with at most ``workers`` in flight, on the Ray already started."""
    from ..batch import RayExecutor, run_batch, to_json
    load = os.getloadavg()[0]
    before = _cpu_ticks()
    b = run_batch(tasks, folder, RayExecutor(workers), progress=False)
    after = _cpu_ticks()
    wall = b.timing["run_s"]
    inside = sum(r["timing"]["task_s"] for r in b.results)
    cpu = sum(r["timing"]["cpu_s"] for r in b.results)
    data_s = sum(r["row"]["duration_s"] or 0.0 for r in b.results if r["status"] == "ok")
    return {"workers": workers, "load_avg_1min": load, "wall_s": wall,
            "tasks": len(b.results), "failed": len(b.failed()), "task_s_total": inside, "task_cpu_s_total": cpu,
            "task_wall_per_cpu": inside / cpu if cpu else float("nan"), "cores_used": cpu / wall,
            "machine_idle_pct": _idle_pct(before, after), "data_s": data_s,
            "tasks_per_s": len(b.results) / wall, "data_s_per_s": data_s / wall,
            "idle_or_overhead_per_task_s": (workers * wall - inside) / len(b.results),
            "pids": len({r["timing"]["pid"] for r in b.results}),
            "busiest_worker_cpu_s": max(_cpu_by_worker(b.results).values()),
            "result_bytes_mean": sum(len(json.dumps(r)) for r in b.results) / len(b.results),
            "json": json.dumps(to_json(b), sort_keys=True)}


def _cpu_by_worker(results: list[dict]) -> dict[int, float]:
    """CPU seconds inside the tasks, by worker process."""
    out: dict[int, float] = {}
    for r in results:
        out[r["timing"]["pid"]] = out.get(r["timing"]["pid"], 0.0) + r["timing"]["cpu_s"]
    return out


def on_the_work(one: dict, run: dict) -> dict:
    """The speed-up of ``run`` over ``one`` on the work itself, from the CPU the tasks used
    rather than the wall time (which, on a machine other sessions share, says what the
    scheduler gave): ``cpu_per_task`` (``run``'s CPU per task over ``one``'s: above 1, the
    workers slow each other), ``split`` (the busiest worker's share of the CPU times the worker
    count: 1 is an even split), and ``speedup``: one worker's CPU over the busiest worker's,
    each with its overhead per task, what ``run`` would give with a free core per worker."""
    n = run["tasks"]
    cpu_per_task = (run["task_cpu_s_total"] / n) / (one["task_cpu_s_total"] / one["tasks"])
    overhead = max(one["idle_or_overhead_per_task_s"], 0.0)
    busiest = run["busiest_worker_cpu_s"]
    return {"cpu_per_task": cpu_per_task, "split": busiest * run["workers"] / run["task_cpu_s_total"],
            "speedup": (one["task_cpu_s_total"] + overhead * one["tasks"])
            / (busiest + overhead * n / run["workers"])}


def _cpu_ticks() -> list[int] | None:
    """The machine's CPU time so far by kind (the ``cpu`` line of /proc/stat), where there is one."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def _idle_pct(a, b) -> float:
    """The machine's idle share between two readings: near 0, every core was busy with
    someone, and more workers cannot go faster than the scheduler's share for this session."""
    if not a or not b:
        return float("nan")
    d = [y - x for x, y in zip(a, b)]
    return 100.0 * (d[3] + d[4]) / max(sum(d[:8]), 1)


def _rounds(tasks, cpus: int, counts: list[int], rounds: int) -> tuple[dict, list[dict]]:
    """The start-up of a local Ray with ``cpus`` workers, then ``rounds`` measurements of each
    worker count in ``counts``; the counts take turns, so a change in the machine's other load
    falls on each."""
    every = []
    with tempfile.TemporaryDirectory() as d:
        up = start_up(tasks, cpus)
        try:
            for k in range(rounds):
                for n in counts:
                    every.append({"round": k, **measure(tasks, n, Path(d) / f"r{k}-w{n}")})
        finally:
            up["executor"].__exit__(None, None, None)
    return up, every


def _print_runs(every: list[dict], cpus: int) -> None:
    """A row per measured run, and what its cores-used column means."""
    print_table(["workers", "round", "load before", "machine idle %", "wall s", "tasks/s", "log s per s",
                 "speedup", "cores used", "task CPU s", "worker pids", "failed", "JSON same as 1"],
                [[f"{r['workers']}{' (all)' if r['workers'] == cpus else ''}", r["round"], r["load_avg_1min"],
                  r["machine_idle_pct"], r["wall_s"], r["tasks_per_s"], r["data_s_per_s"], r["speedup"],
                  r["cores_used"], r["task_cpu_s_total"], r["pids"], r["failed"],
                  "yes" if r["json_identical"] else "NO"] for r in every])
    print("(cores used: the tasks' CPU time over the wall time, at most the worker count; below it the "
          "tasks waited for a core: on a shared machine with no idle time, other sessions' load)")


def _print_two(one: dict, two: dict, every: list[dict]) -> None:
    """2 workers against 1: in wall time, and on the work itself (into ``two["on_the_work"]``)."""
    work = on_the_work(one, two)
    two["on_the_work"] = work
    print(f"2 workers: {two['speedup']:.2f}x the throughput of 1 in wall time (best rounds; target >= "
          f"{TARGET_SPEEDUP}: {'met' if two['speedup'] >= TARGET_SPEEDUP else 'MISSED'}, the cores the tasks "
          f"were given {one['cores_used']:.2f} and {two['cores_used']:.2f}); on the work itself "
          f"{work['speedup']:.2f}x (the CPU per task {work['cpu_per_task']:.2f}x one worker's, the busiest "
          f"worker {work['split']:.2f}x an even share: what a free core per worker would give; target >= "
          f"{TARGET_SPEEDUP}: {'met' if work['speedup'] >= TARGET_SPEEDUP else 'MISSED'}); JSON identical "
          f"across worker counts and rounds: {'yes' if all(r['json_identical'] for r in every) else 'NO'}")


def run(args) -> int:
    try:
        import ray  # noqa: F401
    except ImportError:
        from ..batch import INSTALL_HINT
        from ..errors import ConfigError
        raise ConfigError(INSTALL_HINT) from None
    what, tasks = bench_tasks(  # the whole corpus in each pass (minutes per worker count); --quick: 20 tasks
        Path(args.data) if getattr(args, "data", None) else SHARED_DATA, limit=20 if args.quick else None)
    cpus = os.cpu_count() or 1
    counts = sorted({1, min(2, cpus), cpus})
    rounds = 1 if args.quick else 2
    up, every = _rounds(tasks, cpus, counts, rounds)
    # each count's best round: the one least slowed by other processes
    runs = [min((r for r in every if r["workers"] == n), key=lambda r: r["wall_s"]) for n in counts]
    one = runs[0]
    # a 60 s log's replay at the tasks' own rate (time inside the task per second of log)
    replay60_s = 60.0 * one["task_s_total"] / one["data_s"] if one["data_s"] else float("nan")
    overhead_s = one["idle_or_overhead_per_task_s"]
    for r in every:
        r["speedup"] = r["tasks_per_s"] / one["tasks_per_s"]
        r["json_identical"] = r["json"] == one["json"]
    print(f"bench batch: {len(tasks)} tasks ({what}), local Ray with {cpus} CPUs, best of {rounds} round(s) per "
          f"worker count; start-up {up['init_s']:.1f} s (ray.init) + {up['warm_s']:.1f} s (warming {cpus} workers)")
    _print_runs(every, cpus)
    two = next((r for r in runs if r["workers"] == 2), None)
    frac = overhead_s / replay60_s
    print(f"a 60 s log's replay takes {replay60_s:.2f} s inside a task; overhead per task (1 worker: wall less "
          f"time inside tasks) {overhead_s * 1e3:.1f} ms = {100 * frac:.1f} % of it (target < "
          f"{100 * TARGET_OVERHEAD:.0f} %: {'met' if frac < TARGET_OVERHEAD else 'MISSED'}); "
          f"results {one['result_bytes_mean'] / 1e3:.1f} kB each")
    startup_s = up["init_s"] + up["warm_s"]
    print(f"start-up, once per batch: {startup_s:.1f} s, {startup_s / len(tasks):.2f} s per task over these "
          f"{len(tasks)} = {100 * startup_s / len(tasks) / replay60_s:.0f} % of a 60 s log's replay (it vanishes "
          f"over a fleet: {100 * startup_s / FLEET / replay60_s:.2f} % over {FLEET:,} logs)")
    if two is not None:
        _print_two(one, two, every)
    # a core's rate: seconds of log per CPU second inside the tasks (a shared machine's wall
    # time would count other sessions' load), plus the measured overhead per task
    per_core = one["data_s"] / one["task_cpu_s_total"]
    per_core_wall = one["data_s"] / one["wall_s"]
    fleet_core_h = FLEET * (60.0 / per_core + overhead_s) / 3600.0
    print(f"per core: {per_core:.0f} s of log per CPU second ({per_core_wall:.0f} per wall second with 1 worker "
          f"here); {FLEET:,} logs of 60 s: {fleet_core_h:.1f} core-hours ({fleet_core_h / max(cpus, 1) * 60:.0f} min "
          f"on {cpus} free cores, {fleet_core_h / 64 * 60:.1f} min on 64), plus the start-up once per batch")
    for r in every:
        r.pop("json")
    write_json(args.json, {"benchmark": "batch", "tasks": len(tasks), "what": what, "cpu_count": cpus,
                           "replay_60s_log_s": replay60_s, "overhead_per_task_s": overhead_s,
                           "overhead_fraction_of_60s_replay": frac, "per_core_log_s_per_cpu_s": per_core,
                           "per_core_log_s_per_wall_s_1_worker": per_core_wall,
                           "fleet_10000x60s_core_hours": fleet_core_h,
                           "startup": {"init_s": up["init_s"], "warm_s": up["warm_s"],
                                       "fraction_of_60s_replay_per_task": startup_s / len(tasks) / replay60_s},
                           "rounds": rounds,
                           "targets": {"speedup_2_workers": TARGET_SPEEDUP, "overhead_fraction": TARGET_OVERHEAD},
                           "best": [{"workers": r["workers"], "round": r["round"], "speedup": r["speedup"],
                                     "on_the_work": r.get("on_the_work")} for r in runs],
                           "runs": every})
    return 0
