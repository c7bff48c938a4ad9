"""``navsvc bench fuzz``: damaged files through every importer, as a user's command would meet them.

Small seed logs of each kind navsvc reads (a PX4 ULog cut from the shared SITL log, the
shared ULog with appended data, the shortest shared ArduPilot ``.BIN``, a ``.tlog`` and the
golden ``.mcap``) are damaged at random (:func:`damage`), then put through ``replay``,
``convert`` or ``report`` exactly as the command line runs them. Every case must end in one of

- ``ok``: exit 0 (what was readable, replayed, converted or reported);
- ``refused``: exit 1 with one line on stderr (what the file lacks or why it is not one);

and is a defect otherwise: ``traceback`` (an exception escaped), ``bad exit`` (another exit
code, or more than one line), ``hang`` (over its CPU limit, or blocked using no CPU) or
``died`` (the worker process was killed, e.g. out of memory). Cases run in a worker process
with a memory limit, one at a time, so a hang or a crash is caught and the worker replaced.

The command line's entry point (:func:`navsvc.cli.main`) is handed in by the caller (``main``):
the command line dispatches to this bench, which drives it in turn.
"""

from __future__ import annotations

import contextlib
import io
import random
import signal
import struct
import sys
import tempfile
import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ..io.framing import frame_length, header

COMMANDS = ("replay", "convert", "report")
KINDS = ("cut", "flip", "zeros", "repeat", "magic", "huge", "empty")
DEFECTS = ("traceback", "bad exit", "hang", "died")
# the command of each case, by weight: a report draws its figures (5-10 s a case, a replay 0.2-1 s)
MIX = {"replay": 30, "convert": 15, "report": 1}
# the limit of a case, in CPU seconds of its worker (a loaded machine stretches wall time, not
# this); a worker blocked without using CPU is cut once it has used none for STALL_S of wall
# time. A wall limit alone (it was 300 s) calls a slow case a hang on a machine whose cores other
# processes hold: two `report`s of a 10,000-case run were cut so while the suite ran beside it
TIME_LIMIT_S = 30.0
STALL_S = 60.0
STALL_CPU_S = 0.02  # CPU seconds a worker that is working uses in STALL_S, at the least
MEMORY_LIMIT_BYTES = 3 << 30

ULOG_HEADER = 16  # magic (7), version (1), timestamp (8)
_SEED_TOPICS = ("sensor_combined", "vehicle_gps_position", "vehicle_magnetometer", "vehicle_local_position",
                "vehicle_global_position", "vehicle_attitude", "vehicle_status", "telemetry_status", "vehicle_imu")


# -- seeds -------------------------------------------------------------------------------------

def make_seeds(data: Path, folder: Path, seconds: float = 2.0, *, main) -> dict[str, Path]:
    """Small clean logs of each kind, written into ``folder``: ``seconds`` of the shared SITL
    ULog (``ulg``), the shared ULog with appended data (``ulg-appended``), the shortest shared
    ArduPilot log (``bin``), and ``seconds`` of the emitter's survey as navsvc's MCAP (``mcap``)
    and as a tlog (``tlog``). Those whose shared source is missing are left out."""
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    px4 = data / "px4-sitl" / "sample_px4_events.ulg"
    if px4.exists():
        out["ulg"] = _ulog_seed(px4, folder / "seed.ulg", seconds)
    appended = data / "px4-sitl" / "sample_appended_multiple.ulg"
    if appended.exists():
        out["ulg-appended"] = folder / "appended.ulg"
        out["ulg-appended"].write_bytes(appended.read_bytes())
    binlog = data / "ardupilot-sitl" / "00000003.BIN"
    if binlog.exists():
        out["bin"] = folder / "seed.BIN"
        out["bin"].write_bytes(binlog.read_bytes())
    mcap = folder / "seed.mcap"
    _quiet_main(main, ["sim", "--duration", f"{seconds}", "--fast", "--quiet", "--out", str(mcap)])
    out["mcap"] = mcap
    out["tlog"] = _tlog_seed(mcap, folder / "seed.tlog", seconds)
    return out


def _ulog_seed(src: Path, dst: Path, seconds: float) -> Path:
    """``seconds`` of the used topics (and one multi-instance topic) once EKF2 has a global
    position, with the log's parameters and text, written by pyulog."""
    from pyulog import ULog
    import numpy as np
    u = ULog(str(src))
    start = int(u.start_timestamp + 10e6)
    end = start + int(seconds * 1e6)
    keep = []
    for d in u.data_list:
        if d.name not in _SEED_TOPICS:
            continue
        t = d.data["timestamp"]
        rows = (t >= start) & (t < end)
        if rows.any():
            d.data = {k: np.asarray(v)[rows] for k, v in d.data.items()}
            keep.append(d)
    u._data_list = keep
    u.write_ulog(str(dst))
    return dst


def _tlog_seed(mcap: Path, dst: Path, seconds: float) -> Path:
    """The first ``seconds`` of an MCAP log's received frames as a tlog (UNIX time stamps)."""
    from ..io.mcapread import LogReader
    from ..service import mcap_frames
    frames = list(mcap_frames(LogReader(mcap)))
    t0 = frames[0][0]
    base = 1_700_000_000_000_000
    with dst.open("wb") as f:
        for t, frame in frames:
            if t - t0 > seconds * 1e6:
                break
            f.write(struct.pack(">Q", base + t - t0) + frame)
    return dst


def _quiet_main(main, argv: list[str]) -> None:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        if main(argv):
            raise RuntimeError(f"navsvc {' '.join(argv)} failed")


# -- damage ------------------------------------------------------------------------------------

def damage(data: bytes, kind_of_file: str, rng: random.Random, kind: str | None = None) -> tuple[str, bytes]:
    """``data`` (a clean log of ``kind_of_file``: ulg, bin, tlog, mcap) damaged one way; returns
    the way (one of :data:`KINDS`) and the bytes. ``empty`` removes every record of one
    topic or message type (a zero-row topic); for an MCAP, whose records the reader indexes
    by chunk, it is a repeated block instead."""
    kind = kind or rng.choice(KINDS)
    b = bytearray(data)
    n = len(b)
    if kind == "cut":
        del b[rng.randrange(n):]
    elif kind == "flip":
        for _ in range(rng.randint(1, 40)):
            b[rng.randrange(n)] ^= 1 << rng.randrange(8)
    elif kind == "zeros":
        a = rng.randrange(n)
        k = min(rng.randint(1, 20_000), n - a)
        b[a:a + k] = bytes(k)
    elif kind == "repeat":
        a, c, k = rng.randrange(n), rng.randrange(n), rng.randint(1, 5000)
        block = bytes(b[c:c + k])
        if rng.random() < 0.5:
            b[a:a + len(block)] = block  # copied over
        else:
            b[a:a] = block  # copied in
    elif kind == "magic":
        for i in rng.sample(range(min(8, n)), rng.randint(1, 3)):
            b[i] = rng.randrange(256)
    elif kind == "huge":
        b = _huge(b, kind_of_file, rng)
    elif kind == "empty":
        if kind_of_file == "mcap":
            return damage(data, kind_of_file, rng, "repeat")
        b = _empty(b, kind_of_file, rng)
    else:
        raise ValueError(kind)
    return kind, bytes(b)


def _ulog_messages(b: bytes) -> list[tuple[int, int, int]]:
    """(offset, size, type) of every ULog message after the header, up to the first that does not fit."""
    out, i = [], ULOG_HEADER
    while i + 3 <= len(b):
        size, typ = struct.unpack_from("<HB", b, i)
        if i + 3 + size > len(b):
            break
        out.append((i, size, typ))
        i += 3 + size
    return out


def _dataflash_records(b: bytes) -> list[tuple[int, int, int]]:
    """(offset, length, type) of every DataFlash record, the lengths from the log's own FMT."""
    lengths, out, i = {0x80: 89}, [], 0
    while i + 3 <= len(b) and b[i] == 0xA3 and b[i + 1] == 0x95 and b[i + 2] in lengths:
        typ = b[i + 2]
        if typ == 0x80 and i + 5 <= len(b):
            lengths[b[i + 3]] = b[i + 4]
        ln = lengths[typ]
        if ln < 3:
            break
        out.append((i, ln, typ))
        i += ln
    return out


def _tlog_entries(b: bytes) -> list[tuple[int, int, int]]:
    """(offset, length, message id) of every tlog entry (stamp + frame)."""
    out, i = [], 0
    while i + 11 <= len(b):
        ln = frame_length(b, i + 8, len(b))
        if ln <= 0:
            break
        h = header(b, i + 8, len(b))
        out.append((i, 8 + ln, h[6] if h[0] else -1))
        i += 8 + ln
    return out


def _mcap_records(b: bytes) -> list[tuple[int, int, int]]:
    """(offset, length, opcode) of every MCAP record after the magic."""
    out, i = [], 8
    while i + 9 <= len(b):
        op, ln = struct.unpack_from("<BQ", b, i)
        if i + 9 + ln > len(b):
            break
        out.append((i, ln, op))
        i += 9 + ln
    return out


def _huge(b: bytearray, kind_of_file: str, rng: random.Random) -> bytearray:
    """A length field declaring far more than the file holds."""
    if kind_of_file == "ulg":
        msgs = _ulog_messages(b)
        i, _size, typ = rng.choice(msgs)
        formats = [m for m in msgs if m[2] == ord("F")]
        if formats and rng.random() < 0.5:  # an array of a message format: "float[3]" -> "float[99999999]"
            i, size, _ = rng.choice(formats)
            text = bytes(b[i + 3:i + 3 + size])
            k, j = text.find(b"["), text.find(b"]")
            if 0 <= k < j:
                text = text[:k + 1] + str(rng.choice((99_999_999, 65_535, 0))).encode() + text[j:]
                b[i:i + 3 + size] = struct.pack("<HB", len(text), ord("F")) + text
            return b
        struct.pack_into("<H", b, i, 0xFFFF)
    elif kind_of_file == "bin":
        fmts = [r for r in _dataflash_records(b) if r[2] == 0x80]
        i = rng.choice(fmts)[0]
        b[i + 4] = rng.choice((0, 1, 255))
    elif kind_of_file == "tlog":
        i = rng.choice(_tlog_entries(b))[0]
        if rng.random() < 0.5:
            b[i + 9] = 255
        else:
            struct.pack_into(">Q", b, i, rng.randrange(1 << 63, 1 << 64))
    else:
        i = rng.choice(_mcap_records(b))[0]
        struct.pack_into("<Q", b, i + 1, rng.randrange(1 << 32, 1 << 64))
    return b


def _empty(b: bytearray, kind_of_file: str, rng: random.Random) -> bytearray:
    """Every record of one topic (ULog subscription) or message type removed."""
    if kind_of_file == "ulg":
        msgs = _ulog_messages(b)
        ids = sorted({struct.unpack_from("<H", b, i + 3)[0] for i, _s, t in msgs if t == ord("D")})
        gone = rng.choice(ids)
        drop = [(i, s) for i, s, t in msgs if t == ord("D") and struct.unpack_from("<H", b, i + 3)[0] == gone]
    elif kind_of_file == "bin":
        recs = _dataflash_records(b)
        gone = rng.choice(sorted({t for _i, _l, t in recs if t != 0x80}))
        drop = [(i, ln - 3) for i, ln, t in recs if t == gone]
    else:
        ents = _tlog_entries(b)
        gone = rng.choice(sorted({m for _i, _l, m in ents}))
        drop = [(i, ln - 3) for i, ln, m in ents if m == gone]
    for i, size in reversed(drop):
        del b[i:i + 3 + size]
    return b


# -- running a case ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Outcome:
    result: str  # ok, refused, or one of DEFECTS
    line: str  # the stderr line, or what went wrong


def run_command(main, command: str, path: Path, workdir: Path) -> Outcome:
    """``navsvc COMMAND path`` in this process, as the command line ``main`` runs it (output into
    ``workdir``)."""
    argv = {"replay": ["replay", str(path), "-o", str(workdir / "out.mcap"), "--quiet"],
            "convert": ["convert", str(path), "-o", str(workdir / "out.mcap")],
            "report": ["report", str(path), "-o", str(workdir / "report")]}[command]
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    except BaseException as exc:  # noqa: BLE001 - what the fuzz is looking for
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return Outcome("traceback", f"{type(exc).__name__}: {str(exc)[:160]} "
                                    f"({Path(where.filename).name}:{where.lineno})")
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    if rc == 0:
        return Outcome("ok", "")
    if rc == 1 and len(lines) == 1:
        return Outcome("refused", lines[0])
    return Outcome("bad exit", f"exit {rc}, {len(lines)} lines: {' | '.join(lines)[:200]}")


def read_all(path: Path) -> int:
    """Everything ``replay``, ``convert`` and ``report`` read of ``path`` without running the
    filter or drawing: the import, every sample and reference, a ULog's every topic, an MCAP's
    frames and report topics. Returns the items read; raises :class:`~navsvc.errors.NavsvcError`
    where the file is refused."""
    suffix = path.suffix.lower()
    if suffix in (".ulg", ".bin"):
        from ..replay import open_imported
        log = open_imported(path)
        n = sum(1 for _ in log.samples(lanes=True)) + len(log.references()) + len(log.report.summary())
        if suffix == ".ulg":
            from ..io.ulog import every_topic
            n += sum(1 for _ in every_topic(log.ulog))
        return n + len(log.filter_settings())
    if suffix == ".tlog":
        from ..io.convert import tlog_sensor_samples
        from ..io.tlogref import references_from_tlog
        from ..service import file_frames
        found = references_from_tlog(path)
        return (len(tlog_sensor_samples(path)[0]) + len(found.references) + len(found.truth)
                + sum(1 for _ in file_frames(str(path))))
    from ..analysis.report import analyse, load
    from ..io.mcapread import LogReader
    from ..replay import recorded_vehicle_settings
    from ..settings import recorded_config
    from ..service import mcap_frames
    recorded_config(path)
    recorded_vehicle_settings(path)
    n = sum(1 for _ in mcap_frames(LogReader(path)))
    return n + len(analyse(load(path)))


def _worker(conn, cpu_limit_s: float, main) -> None:
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
    import matplotlib
    matplotlib.use("Agg")
    while True:
        job = conn.recv()
        if job is None:
            return
        command, path, workdir = job
        # SIGXCPU (which ends the process) once this case has used cpu_limit_s
        used = resource.getrusage(resource.RUSAGE_SELF)
        soft = int(used.ru_utime + used.ru_stime + cpu_limit_s) + 1
        resource.setrlimit(resource.RLIMIT_CPU, (soft, resource.RLIM_INFINITY))
        conn.send(run_command(main, command, Path(path), Path(workdir)))


def _cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of process ``pid`` (Linux's /proc), or None where it cannot be read."""
    import os
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


class Runner:
    """Cases one at a time in a worker process; a hang or a death replaces the worker."""

    def __init__(self, main, time_limit_s: float = TIME_LIMIT_S, stall_s: float = STALL_S):
        self.main = main
        import multiprocessing
        self.ctx = multiprocessing.get_context("spawn")
        self.limit = time_limit_s
        self.stall_s = stall_s
        self.proc = None

    def _start(self):
        self.conn, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=_worker, args=(child, self.limit, self.main), daemon=True)
        self.proc.start()

    def run(self, command: str, path: Path, workdir: Path) -> Outcome:
        try:
            self._send((command, str(path), str(workdir)))
            if not self._answered():
                self.proc.kill()
                self.proc.join()
                self.proc = None
                return Outcome("hang", f"no CPU used for {self.stall_s:.0f} s of wall time (blocked)")
            return self.conn.recv()
        except (EOFError, OSError):  # the worker's end closed or reset: it died
            pass
        self.proc.join()
        code = self.proc.exitcode
        self.proc = None
        if code == -signal.SIGXCPU:
            return Outcome("hang", f"over {self.limit:.0f} s of CPU")
        return Outcome("died", f"worker exit code {code}")

    def _answered(self) -> bool:
        """Wait for the worker's answer while it uses CPU (its CPU limit ends a case that computes
        too long); False once it used none for ``stall_s`` of wall time."""
        used = _cpu_s(self.proc.pid)
        while not self.conn.poll(self.stall_s):
            now = _cpu_s(self.proc.pid)
            if now is None or used is None or now - used < STALL_CPU_S:
                return False
            used = now
        return True

    def _send(self, job: tuple) -> None:
        if self.proc is None or not self.proc.is_alive():
            self._start()
        try:
            self.conn.send(job)
        except OSError:  # it died after its last case was answered: a new one, once
            self.proc.join()
            self._start()
            self.conn.send(job)

    def close(self):
        if self.proc is not None and self.proc.is_alive():
            with contextlib.suppress(OSError):
                self.conn.send(None)
            self.proc.join(5)
            if self.proc.is_alive():
                self.proc.kill()


def commands_of(seed_name: str) -> tuple[str, ...]:
    """The commands a seed's kind of file goes through (convert reads flight logs, not MCAP)."""
    return tuple(c for c in COMMANDS if not (c == "convert" and file_kind(seed_name) == "mcap"))


def cases(seeds: dict[str, Path], n: int, seed: int) -> list[tuple[str, str, str]]:
    """``n`` cases (seed name, command, damage kind): every seed and kind in turn, the command
    drawn by :data:`MIX`; the same for the same ``seed``."""
    rng = random.Random(seed)
    names = sorted(seeds)
    out = []
    for k in range(n):
        name = names[k % len(names)]
        cmds = commands_of(name)
        out.append((name, rng.choices(cmds, [MIX[c] for c in cmds])[0], KINDS[(k // len(names)) % len(KINDS)]))
    return out


def file_kind(seed_name: str) -> str:
    return seed_name.split("-")[0]


def damaged_case(clean: bytes, seed_name: str, kind: str, seed: int, k: int) -> bytes:
    """Case ``k``'s damaged bytes: its own random stream, so cases can run in any order."""
    return damage(clean, file_kind(seed_name), random.Random(f"{seed}:{k}"), kind)[1]


def fuzz(seeds: dict[str, Path], n: int, seed: int, folder: Path, workers: int = 1,
         time_limit_s: float = TIME_LIMIT_S, progress=None, only: list[int] | None = None, *, main) -> list[dict]:
    """Run ``n`` damaged copies of the seeds through the commands, ``workers`` worker processes
    at once; one record per case (seed, command, kind, result, line, s), in case order.
    ``only`` runs just those case numbers (the same damaged bytes as in the whole run; the
    others are left out of the records). ``progress(records, record)`` is called, from the
    workers' threads, after each case."""
    import threading
    from concurrent.futures import ThreadPoolExecutor
    stop = threading.Event()  # set when the bench is interrupted: each lane ends after its case
    clean = {k: p.read_bytes() for k, p in seeds.items()}
    todo = cases(seeds, n, seed)
    out: list[dict | None] = [None] * n
    numbers = sorted(k for k in set(only) if 0 <= k < n) if only else list(range(n))

    def lane(w: int) -> None:
        runner = Runner(main, time_limit_s)
        case_dir = folder / f"worker{w}"
        case_dir.mkdir(parents=True, exist_ok=True)
        try:
            for k in numbers[w::workers]:
                if stop.is_set():
                    return
                name, command, kind = todo[k]
                path = case_dir / seeds[name].name
                path.write_bytes(damaged_case(clean[name], name, kind, seed, k))
                t0 = time.perf_counter()
                o = runner.run(command, path, case_dir)
                out[k] = {"case": k, "seed": name, "command": command, "kind": kind, "result": o.result,
                          "line": o.line, "s": round(time.perf_counter() - t0, 3)}
                if progress:
                    progress(out, out[k])
        finally:
            runner.close()

    with ThreadPoolExecutor(workers) as pool:
        try:
            list(pool.map(lane, range(workers)))
        except BaseException:
            stop.set()
            raise
    return [r for r in out if r is not None]


def tally(results: list[dict]) -> dict:
    """Counts by seed and command, and every defect."""
    by = Counter((r["seed"], r["command"], r["result"]) for r in results)
    rows = {}
    for (s, c, res), v in by.items():
        rows.setdefault((s, c), Counter())[res] += v
    return {"cases": len(results),
            "results": dict(Counter(r["result"] for r in results)),
            "by_seed_command": [{"seed": s, "command": c, **dict(v)} for (s, c), v in sorted(rows.items())],
            "defects": [r for r in results if r["result"] in DEFECTS],
            "refusals": dict(Counter(r["line"].split(": ", 2)[-1][:80] for r in results
                                     if r["result"] == "refused").most_common(12)),
            "median_case_s": {c: _median([r["s"] for r in results if r["command"] == c]) for c in COMMANDS}}


def _median(v: list[float]) -> float | None:
    return sorted(v)[len(v) // 2] if v else None


def _every(step: int, t0: float):
    """A progress callback printing the running counts every ``step`` cases, and each defect
    as it is found (a long run is worth reading before it ends)."""
    import threading
    lock = threading.Lock()
    calls = [0]

    def show(out: list, rec: dict) -> None:
        with lock:
            calls[0] += 1
            if rec["result"] in DEFECTS:
                print(f"  {_defect_line(rec)}", flush=True)
            if calls[0] % step == 0:
                done = [r for r in out if r is not None]
                counts = Counter(r["result"] for r in done)
                print(f"{calls[0]} cases, {time.perf_counter() - t0:.0f} s: "
                      + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())), flush=True)
    return show


def _defect_line(d: dict) -> str:
    return f"case {d['case']} {d['result']}: {d['seed']} {d['command']} {d['kind']}: {d['line']}"


def run(args, main) -> int:
    from .table import print_table, write_json
    from .real import data_folder
    n = 300 if args.quick else (args.cases or 10_000)
    # a SIGTERM ends the bench as an exception would: the workers are closed, not orphaned
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    with tempfile.TemporaryDirectory(prefix="navsvc-fuzz-") as tmp:
        seeds = make_seeds(Path(args.data) if args.data else data_folder(), Path(tmp) / "seeds", main=main)
        t0 = time.perf_counter()
        results = fuzz(seeds, n, seed=1, folder=Path(tmp), workers=args.workers or 1,
                       progress=None if args.quick else _every(500, t0), only=args.case, main=main)
        wall = time.perf_counter() - t0
    t = tally(results)
    headers = ["seed", "command", "cases", "ok", "refused", *DEFECTS]
    rows = [[r["seed"], r["command"], sum(r.get(k, 0) for k in ("ok", "refused", *DEFECTS)), r.get("ok", 0),
             r.get("refused", 0), *(r.get(d, 0) for d in DEFECTS)] for r in t["by_seed_command"]]
    print_table(headers, rows)
    med = ", ".join(f"{c} {v} s" for c, v in t["median_case_s"].items() if v is not None)
    print(f"{t['cases']} cases in {wall:.0f} s, {args.workers or 1} workers (median a case: {med}): "
          + ", ".join(f"{k} {v}" for k, v in sorted(t["results"].items())))
    for d in t["defects"][:20]:
        print(f"  {_defect_line(d)}")
    write_json(args.json, {"bench": "fuzz", "wall_s": round(wall, 1), **t})
    return 1 if t["defects"] else 0
