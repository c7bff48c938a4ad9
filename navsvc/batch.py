"""``navsvc batch``: a fleet's logs, or a scenario's seeds, one Ray task each, in one table.

Each task is a log replayed by :func:`navsvc.replay.replay` (its output MCAP, and with
``--report`` its figures, in the output folder) or one emitter seed flown and scored by
:mod:`navsvc.bench.scenarios`. The driver hands tasks to an executor (Ray here; an
in-process one in the tests), writes each result as it arrives to ``DIR/<name>.json``
(atomically), and gathers them into one table sorted by name.

Batch behaviour:

- a task that raises (or whose worker dies) is a row with its error, never the batch's end;
- a rerun into the same folder skips the tasks whose result is there with the same
  specification (input, size, settings), and reruns the failed ones;
- the numbers do not depend on the worker count or the order tasks finish in: each task
  reads only its own input and seed, the gathered table is sorted by name, and every
  result goes through its JSON form before it is used, so a reused result and a fresh one
  are the same numbers.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError, LinkError, NavsvcError, UsageError

INSTALL_HINT = "navsvc batch needs Ray: pip install 'navsvc[batch]' (or pip install -e '.[batch]' in a checkout)"
LOG = "log"
SEED = "seed"
# the chi-square interval a consistent filter's NEES or NIS samples fall in 95 % of the time
BOUNDS_PROB = (0.025, 0.975)


@dataclass(frozen=True)
class Task:
    """One unit of work: a log to replay or a seed of a scenario to fly.

    ``name`` is unique within a batch and names the task's files in the output folder.
    """

    name: str
    kind: str  # LOG or SEED
    source: str  # the log's path, or the scenario's name
    seed: int | None = None
    overrides: tuple[str, ...] = ()
    gps_outages: tuple[tuple[float, float], ...] = ()
    report: bool = False
    quick: bool = False
    smooth: bool = False  # replay --smooth: smoothed-* rows beside navsvc's
    size: int | None = None  # the log's size in bytes: a changed log is replayed again

    def spec(self) -> dict:
        """What the result is the result of: a stored result is reused only if this matches."""
        d = asdict(self)
        d["overrides"] = list(self.overrides)
        d["gps_outages"] = [list(o) for o in self.gps_outages]
        return d


def log_types() -> tuple[str, ...]:
    """The log types ``navsvc replay`` reads (lower-case suffixes)."""
    from .replay import LOG_TYPES
    return tuple(LOG_TYPES)


def log_tasks(inputs, out_dir, *, overrides=(), gps_outages=(), report=False, smooth=False) -> list[Task]:
    """A task per log in ``inputs`` (files, or folders searched recursively for the log types
    replay reads), named by its path below the inputs' common folder.

    A file named on the command line must exist and be of a known type; a folder contributes
    what it holds of those types, less anything under ``out_dir`` (a batch's own outputs)."""
    types = log_types()
    out = Path(out_dir).resolve()
    files: list[Path] = []
    for arg in inputs:
        p = Path(arg)
        if p.is_dir():
            found = sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in types
                           and not f.resolve().is_relative_to(out))
            files += found
        elif p.is_file():
            if p.suffix.lower() not in types:
                raise UsageError(f"{p}: unknown log type (navsvc replay reads {', '.join(types)})")
            files.append(p)
        else:
            raise UsageError(f"{p}: no such file or folder")
    resolved = sorted({f.resolve() for f in files})
    if not resolved:
        raise UsageError("no logs found in " + " ".join(map(str, inputs)) + f" (looked for {', '.join(types)})")
    root = Path(os.path.commonpath([f.parent for f in resolved]))
    return [Task(f.relative_to(root).as_posix(), LOG, str(f), overrides=tuple(overrides),
                 gps_outages=tuple(tuple(o) for o in gps_outages), report=report, size=f.stat().st_size,
                 smooth=smooth)
            for f in resolved]


def seed_tasks(scenario: str, seeds: int, *, overrides=(), quick=False) -> list[Task]:
    """A task per seed 1..``seeds`` of ``scenario``."""
    if seeds < 1:
        raise ConfigError(f"--seeds {seeds}: expected at least 1")
    width = max(4, len(str(seeds)))
    stem = Path(scenario).stem if scenario.endswith(".toml") else scenario  # a scenario file: its name
    return [Task(f"{stem}-seed-{s:0{width}d}", SEED, scenario, seed=s, overrides=tuple(overrides), quick=quick)
            for s in range(1, seeds + 1)]


# ------------------------------------------------------------------ the per-task work

def run_task(task: Task, out_dir: str) -> dict:
    """Do one task; its result as a JSON-ready mapping. Never raises for the task's own faults:
    they become ``{"status": "failed", "error": ...}``."""
    t0, c0 = time.perf_counter(), time.process_time()
    base = {"name": task.name, "kind": task.kind, "source": task.source}
    try:
        body = _replay_log(task, Path(out_dir)) if task.kind == LOG else _fly_seed(task)
        result = {**base, "status": "ok", **body}
    except Exception as exc:  # a failing task costs only itself
        result = {**base, "status": "failed", "error": _describe(exc)}
    result["spec"] = task.spec()
    result["timing"] = {"task_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "pid": os.getpid()}
    return _jsonable(result)


def _describe(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return msg if isinstance(exc, NavsvcError) else f"{type(exc).__name__}: {msg}".rstrip(": ")


def output_paths(out_dir: Path, name: str) -> tuple[Path, Path, Path]:
    """The task's result JSON, output MCAP and report folder."""
    return out_dir / f"{name}.json", out_dir / f"{name}.mcap", out_dir / f"{name}-report"


def _replay_log(task: Task, out_dir: Path) -> dict:
    from .replay import replay
    _, mcap, report_dir = output_paths(out_dir, task.name)
    mcap.parent.mkdir(parents=True, exist_ok=True)
    s = replay(task.source, output=mcap, overrides=list(task.overrides), gps_outages=list(task.gps_outages),
               quiet=True, smooth=task.smooth)
    row = log_row(s)
    out = {"row": row, "summary": s, "output": str(mcap)}
    if task.report:
        from .analysis.report import report
        report(mcap, report_dir)
        out["report"] = str(report_dir)
    return out


def log_row(s: dict) -> dict:
    """The table's figures for one replay summary: navsvc against the truth and each reference,
    each reference against the truth, outage ends, rejections and resets."""
    cmp_ = s.get("comparison", {})
    row: dict = {"duration_s": s.get("duration_s")}
    # navsvc against the truth, then against each reference, then each reference against the truth
    order = sorted(cmp_, key=lambda k: (not k.startswith("navsvc-"), not k.endswith("-truth"), k))
    for key in order:
        a, _, b = key.partition("-")
        prefix = f"vs_{b}" if a == "navsvc" else f"{a}_vs_{b}"
        c = cmp_[key]
        row[f"{prefix}_h_rms_m"] = c.get("h_rms_m")
        row[f"{prefix}_h_max_m"] = c.get("h_max_m")
        row[f"{prefix}_v_rms_m"] = c.get("v_rms_m")
    ends = (s.get("vs_truth") or {}).get("outage_ends") or []
    row["outages"] = len(ends)
    row["outage_end_max_m"] = max((e["horiz_err_m"] for e in ends), default=None)
    row["outage_end_in_3sigma"] = sum(bool(e["inside_3sigma"]) for e in ends) if ends else None
    fixes = s.get("fixes", {})
    row["fixes_rejected"] = fixes.get("rejected", 0)
    row["resets"] = fixes.get("reset", 0)
    row["data_rejected"] = sum(s.get("rejected", {}).values())
    return row


def _fly_seed(task: Task) -> dict:
    from sitl.emitter import Emitter

    from .bench import scenarios
    from .config import apply_overrides
    from .kalman import chi2_quantile
    from .types import FixOutcome

    sc = scenarios.load(task.source, task.quick)
    cfg = scenarios.operator_config(sc, apply_overrides({}, [_filter_key(o) for o in task.overrides]))
    em = Emitter(sc, seed=task.seed)
    fl = scenarios.fly(em, cfg)
    c = scenarios.card(fl, em.outage_windows, em.glitch_windows)
    # the filter's NIS of each gated fix: its test ratio times its gate's threshold
    gated = [(f, r) for f, r in fl.fixes if r.outcome in (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED,
                                                           FixOutcome.REJECTED)]
    g_pos = chi2_quantile(cfg.gate.gate_prob, 2)
    nis_pos = [r.test_ratio_pos * g_pos for _, r in gated]
    vel = [(f, r) for f, r in gated if f.vel_ne is not None]
    vel_dof = 3 if vel and cfg.gps.use_vel_d and vel[0][0].vel_d is not None else 2
    nis_vel = [r.test_ratio_vel * chi2_quantile(cfg.gate.gate_prob, vel_dof) for _, r in vel]
    ends = c.pop("outage_end_m")
    inside = c.pop("outage_end_3sigma")
    row = {"duration_s": float((fl.t_us[-1] - fl.t_us[0]) * 1e-6) if fl.t_us.size else 0.0, **c,
           "outages": len(ends), "outage_end_max_m": max(ends, default=None),
           "outage_end_in_3sigma": sum(inside) if ends else None,
           "nis_pos_mean": float(np.mean(nis_pos)) if nis_pos else None,
           "nis_vel_mean": float(np.mean(nis_vel)) if nis_vel else None}
    return {"row": row, "nees": {"dof": 6, "t_us": fl.nees_t_us.tolist(), "values": fl.nees.tolist()},
            "nis_pos": {"dof": 2, "values": nis_pos}, "nis_vel": {"dof": vel_dof, "values": nis_vel}}


def _filter_key(text: str) -> str:
    """A seed's ``--set``: filter settings only (the emitter's are the scenario's)."""
    if not text.startswith("filter."):
        raise ConfigError(f"--set {text!r}: with --scenario only filter.* settings apply")
    return text[len("filter."):]


def _jsonable(o):
    """``o`` as JSON has it: NaN and infinities become None, numpy scalars plain numbers."""
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    return o


# ------------------------------------------------------------------ executors

class RayExecutor:
    """Runs tasks as Ray tasks: a local Ray with ``workers`` CPUs, or the cluster at ``address``
    (then at most ``workers`` tasks at once, if given)."""

    def __init__(self, workers: int | None = None, address: str | None = None):
        if workers is not None and workers < 1:
            raise ConfigError(f"--workers {workers}: expected at least 1")
        try:
            import ray
        except ImportError:
            raise ConfigError(INSTALL_HINT) from None
        self.ray, self.workers, self.address = ray, workers, address
        self.started_here = False
        self.startup_s = None

    def __enter__(self):
        import logging
        ray = self.ray
        t0 = time.perf_counter()
        if not ray.is_initialized():
            kwargs = {"address": self.address} if self.address else {"num_cpus": self.workers or os.cpu_count()}
            try:
                ray.init(**kwargs, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                         configure_logging=True)
            except Exception as exc:  # no cluster there, versions differ, ray:// without ray[client]...
                where = f"the Ray cluster at {self.address}" if self.address else "a local Ray"
                raise LinkError(f"could not start {where}: {_describe(exc)}") from None
            self.started_here = True
        self.startup_s = time.perf_counter() - t0
        return self

    def __exit__(self, *exc):
        if self.started_here:
            self.ray.shutdown()

    def slots(self) -> int:
        cpus = int(self.ray.cluster_resources().get("CPU", 1))
        return max(1, min(self.workers, cpus) if self.workers else cpus)

    def run(self, fn, tasks, *args):
        """Yield ``(task, result)`` as tasks finish; at most :meth:`slots` run at once. A task
        whose worker dies yields a failed result (the exception's text)."""
        ray = self.ray
        remote = ray.remote(num_cpus=1, max_retries=0)(_on_node)
        queue, pending = deque(tasks), {}
        limit = self.slots()
        while queue or pending:
            while queue and len(pending) < limit:
                t = queue.popleft()
                pending[remote.remote(fn, t, *args)] = t
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                t = pending.pop(ref)
                try:
                    yield t, ray.get(ref)
                except ray.exceptions.RayError as exc:
                    yield t, _jsonable({"name": t.name, "kind": t.kind, "source": t.source, "status": "failed",
                                        "error": f"{type(exc).__name__}: {str(exc).strip().splitlines()[0]}",
                                        "spec": t.spec()})


def _on_node(fn, task, *args) -> dict:
    """``fn(task, *args)`` in a Ray worker, its result's timing told which node ran it (Ray's
    node id: a cluster's nodes may share a host name)."""
    import ray
    result = fn(task, *args)
    result.setdefault("timing", {})["node"] = ray.get_runtime_context().get_node_id()
    return result


def nodes(results: list[dict]) -> int:
    """How many Ray nodes ran the tasks of ``results`` (0: none said, a batch of reused results
    or of another executor)."""
    return len({r["timing"]["node"] for r in results if "node" in r.get("timing", {})})


# ------------------------------------------------------------------ the driver

@dataclass
class BatchResult:
    kind: str
    results: list[dict]  # one per task, sorted by name, in their JSON form
    reused: int = 0
    timing: dict = field(default_factory=dict)

    def failed(self) -> list[dict]:
        return [r for r in self.results if r["status"] != "ok"]


def stored(out_dir: Path, task: Task) -> dict | None:
    """The result already in ``out_dir`` for ``task`` if it is done: same specification,
    succeeded, and (for a log) its output MCAP still there."""
    result, mcap, _ = output_paths(out_dir, task.name)
    try:
        r = json.loads(result.read_text())
    except (OSError, ValueError):
        return None
    if r.get("spec") != _jsonable(task.spec()) or r.get("status") != "ok":
        return None
    if task.kind == LOG and not mcap.exists():
        return None
    return r


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` so that ``path`` is either the old file or the whole new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def run_batch(tasks: list[Task], out_dir, executor, *, progress: bool = True) -> BatchResult:
    """Run ``tasks`` on ``executor`` (a context manager with ``run(fn, tasks, out_dir)`` yielding
    ``(task, result)``), skipping those done in ``out_dir``; every result, sorted by name."""
    # absolute: a worker's working folder is not the driver's (another node, Ray's session folder)
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise ConfigError("two tasks share a name: " + ", ".join(sorted({n for n in names if names.count(n) > 1})))
    results: dict[str, dict] = {}
    todo = []
    for t in tasks:
        r = stored(out, t)
        if r is None:
            todo.append(t)
        else:
            results[t.name] = r
    reused = len(results)
    # the longest first: the last task to finish is then a short one (results are sorted anyway)
    todo.sort(key=lambda t: (-(t.size or 0), t.name))
    bar = _Bar(len(tasks), reused, progress)
    t0 = time.perf_counter()
    try:
        if todo:  # (all done: no Ray to start)
            with executor:
                for t, r in executor.run(run_task, todo, str(out)):
                    r = json.loads(json.dumps(r))
                    write_atomic(output_paths(out, t.name)[0], json.dumps(r, indent=1) + "\n")
                    results[t.name] = r
                    bar.update(r["status"] != "ok")
    finally:
        bar.end()
    wall = time.perf_counter() - t0
    kind = tasks[0].kind if tasks else LOG
    ordered = [results[n] for n in sorted(results)]
    return BatchResult(kind, ordered, reused, {"run_s": wall, "ran": len(todo)})


class _Bar:
    """A progress bar over tasks on stderr, drawn only on a terminal."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.failed = total, done, 0
        self.enabled = enabled and total > 0 and sys.stderr.isatty()
        self._draw()

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        frac = self.done / self.total
        bad = f", {self.failed} failed" if self.failed else ""
        sys.stderr.write(f"\rbatch [{'#' * int(frac * 30):<30}] {self.done}/{self.total}{bad}")
        sys.stderr.flush()

    def end(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 60 + "\r")
            sys.stderr.flush()


# ------------------------------------------------------------------ gathering

def percentile(values, q: float) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.percentile(v, q)) if v else None


def set_stats(results: list[dict]) -> dict:
    """Over the tasks that succeeded: median, p95 and the worst (largest) value of each error
    figure, with the task it came from (the first by name on a tie; none when all are equal)."""
    ok = [r for r in results if r["status"] == "ok"]
    keys = []
    for r in ok:
        keys += [k for k in r["row"] if k not in keys and _is_error_figure(k)]
    out = {}
    for k in keys:
        vals = [(r["row"].get(k), r["name"]) for r in ok if r["row"].get(k) is not None]
        if not vals:
            continue
        worst = max(vals, key=lambda vn: vn[0])
        same = len(vals) > 1 and worst[0] == min(v for v, _ in vals)  # no task is worse than another
        out[k] = {"n": len(vals), "median": percentile([v for v, _ in vals], 50),
                  "p95": percentile([v for v, _ in vals], 95), "worst": worst[0],
                  "worst_name": None if same else worst[1]}
    return out


def _is_error_figure(key: str) -> bool:
    return key.endswith("_m") or key in ("fixes_rejected", "resets", "rejected_good_pct", "nees6_mean",
                                         "nis_pos_mean", "nis_vel_mean", "glitch_recovery_s")


def chi2_bounds(dof: int, prob=BOUNDS_PROB) -> tuple[float, float]:
    """The two-sided chi-square interval for ``dof`` degrees of freedom (Wilson-Hilferty above
    300, where the series of :func:`navsvc.kalman.chi2_cdf` loses its range)."""
    from .kalman import chi2_quantile
    if dof <= 300:
        return tuple(chi2_quantile(p, dof) for p in prob)
    z = {0.025: -1.959963984540054, 0.975: 1.959963984540054}
    c = 2.0 / (9.0 * dof)
    return tuple(dof * (1.0 - c + z[p] * math.sqrt(c)) ** 3 for p in prob)


def consistency(results: list[dict]) -> dict:
    """NEES and NIS over seeds against their chi-square bounds.

    For each quantity: the pooled samples' mean, median and p95, the share inside the 95 %
    interval of one sample (chi-square with its dof), and for the NEES the classical N-run
    test: at each epoch the mean over the N seeds, against chi-square(N dof)/N, and the
    share of epochs inside."""
    ok = [r for r in results if r["status"] == "ok" and "nees" in r]
    out = {}
    for key in ("nees", "nis_pos", "nis_vel"):
        runs = [np.array([x for x in r[key]["values"] if x is not None], dtype=float) for r in ok if r.get(key)]
        runs = [x for x in runs if x.size]
        if not runs:
            continue
        dof = ok[0][key]["dof"]
        pooled = np.concatenate(runs)
        lo, hi = chi2_bounds(dof)
        d = {"dof": dof, "runs": len(runs), "samples": int(pooled.size), "mean": float(pooled.mean()),
             "median": float(np.median(pooled)), "p95": float(np.percentile(pooled, 95)),
             "bounds": [lo, hi], "inside_pct": float(100.0 * np.mean((pooled >= lo) & (pooled <= hi)))}
        if key == "nees":
            m = min(x.size for x in runs)
            avg = np.mean([x[:m] for x in runs], axis=0)
            n = len(runs)
            blo, bhi = chi2_bounds(dof * n)
            d["ensemble"] = {"epochs": m, "bounds": [blo / n, bhi / n], "mean": float(avg.mean()),
                             "inside_pct": float(100.0 * np.mean((avg >= blo / n) & (avg <= bhi / n)))}
        out[key] = d
    return out


def table_rows(results: list[dict]) -> tuple[list[str], list[dict]]:
    """Flat rows (name, status, the row's figures, error) and their columns, in a fixed order."""
    cols: list[str] = []
    for r in results:
        cols += [k for k in r.get("row", {}) if k not in cols]
    # logs with different references: the comparisons side by side (navsvc against the truth, then
    # against each reference, then each reference against the truth), the rest as they came
    metric = ("_h_rms_m", "_h_max_m", "_v_rms_m")
    cmp_cols = sorted((c for c in cols if _comparison(c)), key=lambda c: (
        not c.startswith("vs_truth_"), not c.startswith("vs_"), c.rsplit("_", 3)[0],
        next((i for i, m in enumerate(metric) if c.endswith(m)), len(metric)), c))
    rest = [c for c in cols if not _comparison(c)]
    cols = rest[:1] + cmp_cols + rest[1:] if rest[:1] == ["duration_s"] else cmp_cols + rest
    rows = [{"name": r["name"], "status": r["status"], **r.get("row", {}), "error": r.get("error", "")}
            for r in results]
    return ["name", "status", *cols, "error"], rows


def _comparison(col: str) -> bool:
    return col.startswith("vs_") or "_vs_" in col


def to_json(b: BatchResult) -> dict:
    """What ``--json`` writes: the same numbers whatever the worker count or the order."""
    cols, rows = table_rows(b.results)
    out = {"batch": b.kind, "tasks": len(b.results), "failed": len(b.failed()), "columns": cols, "rows": rows,
           "set": set_stats(b.results)}
    if b.kind == SEED:
        out["consistency"] = consistency(b.results)
    return _jsonable(out)


def to_csv(b: BatchResult) -> str:
    cols, rows = table_rows(b.results)
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r.get(k) is None else r.get(k) for k in cols})
    return buf.getvalue()


def _cell(v) -> str:
    if v is None or v == "":
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:,.0f}"
    return str(v).replace("|", "\\|")


# what the references in a log are, for the table's headings (the JSON keeps the log's names)
REFERENCE_NAMES = {"XKF1": "EKF3", "NKF1": "EKF2", "POS": "AP POS", "GLOBAL_POSITION_INT": "AP GPI",
                   "LOCAL_POSITION_NED": "AP LPN"}


def _head(col: str) -> str:
    for raw, nice in REFERENCE_NAMES.items():
        col = col.replace(f"vs_{raw}_", f"vs_{nice}_").replace(f"{raw}_vs_", f"{nice}_vs_")
    return col.replace("_h_rms_m", " h RMS m").replace("_h_max_m", " h max m").replace("_v_rms_m", " v RMS m") \
              .replace("_", " ")


def _shown(col: str) -> bool:
    """The Markdown table's columns: horizontal RMS against everything, navsvc's own maximum and
    vertical RMS against the truth; the rest stays in --json/--csv."""
    if col.endswith("_h_max_m") or col.endswith("_v_rms_m"):
        return col.startswith("vs_truth_")
    return True


def markdown(b: BatchResult) -> str:
    """The table, the set's statistics and (seeds) the NEES/NIS consistency, as Markdown."""
    cols, rows = table_rows(b.results)
    shown = [c for c in cols if _shown(c)]
    lines = ["| " + " | ".join(_head(c) for c in shown) + " |", "|" + "---|" * len(shown)]
    lines += ["| " + " | ".join(_cell(r.get(c)) for c in shown) + " |" for r in rows]
    n_ok = len(b.results) - len(b.failed())
    lines += ["", f"{len(b.results)} {'logs' if b.kind == LOG else 'seeds'}: {n_ok} ok, {len(b.failed())} failed"
              + (f" ({b.reused} reused from the output folder)" if b.reused else "")
              + (f", on {nodes(b.results)} Ray nodes" if nodes(b.results) > 1 else "")]
    stats = set_stats(b.results)
    if stats:
        lines += ["", "| over the set | n | median | p95 | worst | worst task |", "|---|---|---|---|---|---|"]
        lines += [f"| {_head(k)} | {s['n']} | {_cell(s['median'])} | {_cell(s['p95'])} | {_cell(s['worst'])} | "
                  f"{_cell(s['worst_name'])} |" for k, s in stats.items() if _shown(k)]
    if b.kind == SEED:
        cons = consistency(b.results)
        if cons:
            lines += ["", "| consistency | dof | samples | mean | median | p95 | 95 % bounds | inside % |",
                      "|---|---|---|---|---|---|---|---|"]
            for k, d in cons.items():
                lines.append(f"| {k.upper().replace('_', ' ')} per sample | {d['dof']} | {d['samples']} | "
                             f"{_cell(d['mean'])} | {_cell(d['median'])} | {_cell(d['p95'])} | "
                             f"{d['bounds'][0]:.3g}–{d['bounds'][1]:.3g} | {d['inside_pct']:.1f} |")
                e = d.get("ensemble")
                if e:
                    lines.append(f"| NEES mean of {d['runs']} seeds per epoch | {d['dof'] * d['runs']}/{d['runs']} | "
                                 f"{e['epochs']} | {_cell(e['mean'])} | | | {e['bounds'][0]:.3g}–{e['bounds'][1]:.3g}"
                                 f" | {e['inside_pct']:.1f} |")
    return "\n".join(lines)


# ------------------------------------------------------------------ the command

def batch_command(args) -> int:
    """``navsvc batch``. Exit 0 when every task succeeded, 1 when some failed (each one's error
    is in the table), 2 for bad usage or no Ray."""
    from .replay import parse_outage
    from .settings import load_config
    if args.scenario and args.logs:
        raise ConfigError("give logs or --scenario NAME --seeds N, not both")
    if not args.scenario and not args.logs:
        raise ConfigError("nothing to do: give logs (files or folders) or --scenario NAME --seeds N")
    out_dir = Path(args.output)
    if args.scenario:
        if args.gps_outage:
            raise ConfigError("--gps-outage applies to logs: a scenario's outages are part of it")
        if args.report:
            raise ConfigError("--report applies to logs (a seed writes no MCAP)")
        from .bench import scenarios
        from .config import apply_overrides
        from .filter import FilterConfig
        scenarios.load(args.scenario, args.quick)  # an unknown scenario: one line, exit 2
        FilterConfig.from_mapping(apply_overrides({}, [_filter_key(o) for o in args.set]), source="--set")
        tasks = seed_tasks(args.scenario, args.seeds or 10, overrides=args.set, quick=args.quick)
    else:
        load_config(None, args.set)  # a bad --set is the command's fault, not every log's
        if args.report:
            try:
                import matplotlib  # noqa: F401
            except ImportError:
                raise ConfigError("--report needs matplotlib: pip install 'navsvc[report]'") from None
        outages = [parse_outage(o) for o in args.gps_outage]
        tasks = log_tasks(args.logs, out_dir, overrides=args.set, gps_outages=outages, report=args.report,
                          smooth=args.smooth)
    executor = RayExecutor(args.workers, args.address)  # without Ray: the install line, exit 2
    b = run_batch(tasks, out_dir, executor, progress=not args.quiet)
    print(markdown(b))
    if args.json:
        write_atomic(Path(args.json), json.dumps(to_json(b), indent=1) + "\n")
    if args.csv:
        write_atomic(Path(args.csv), to_csv(b))
    return 1 if b.failed() else 0
