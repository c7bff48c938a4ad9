"""A file fuzz of every importer: damaged ULog, DataFlash, tlog and MCAP files are read or refused.

GIVEN small clean logs of each kind (navsvc.bench.fuzz's seeds) damaged every way the bench
damages them (cut, bits flipped, blocks zeroed or repeated, the magic changed, a length
declaring far more than the file holds, every record of one topic removed), WHEN everything
``replay``, ``convert`` and ``report`` read of them is read, THEN it is read or refused with a
navsvc error, never another exception, within a time limit; and a sample of the cases through
the commands themselves ends in exit 0, or exit 1 with one line. ``navsvc bench fuzz`` runs
10,000 of the latter.
"""

from __future__ import annotations

import contextlib
import random
import signal

import pytest

pytest.importorskip("pyulog", reason="the ULog seed is written by pyulog (a base dependency)")

from navsvc.bench import fuzz  # noqa: E402
from navsvc.cli import main  # noqa: E402
from navsvc.bench.real import data_folder  # noqa: E402
from navsvc.errors import NavsvcError  # noqa: E402

SEEDS = ("ulg", "ulg-appended", "bin", "tlog", "mcap")
PER_KIND = 6  # damaged copies of each seed for each kind: 5 x 7 x 6 = 210 import cases
LIMIT_S = 60  # wall seconds: a case takes well under 1 s of CPU


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    found = fuzz.make_seeds(data_folder(), tmp_path_factory.mktemp("seeds"), seconds=1.5, main=main)
    if set(found) != set(SEEDS):
        pytest.skip(f"shared data not found at {data_folder()}")
    return {k: (p, p.read_bytes()) for k, p in found.items()}


@contextlib.contextmanager
def _time_limit(seconds: int):
    def hang(*_):
        raise TimeoutError(f"over {seconds} s")
    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_the_damage_is_what_it_says():
    clean = bytes(range(256)) * 40
    rng = random.Random(3)
    assert len(fuzz.damage(clean, "tlog", rng, "cut")[1]) < len(clean)
    flipped = fuzz.damage(clean, "tlog", rng, "flip")[1]
    assert len(flipped) == len(clean) and flipped != clean
    assert fuzz.damage(clean, "tlog", rng, "magic")[1][8:] == clean[8:]


@pytest.mark.parametrize("seed_name", SEEDS)
@pytest.mark.parametrize("kind", fuzz.KINDS)
def test_every_damaged_file_is_read_or_refused(seeds, tmp_path, seed_name, kind):
    path, clean = seeds[seed_name]
    assert fuzz.read_all(path) > 0  # the clean seed reads
    for k in range(PER_KIND):
        bad = tmp_path / path.name
        bad.write_bytes(fuzz.damaged_case(clean, seed_name, kind, 7, k))
        try:
            with _time_limit(LIMIT_S):
                fuzz.read_all(bad)
        except NavsvcError as exc:
            assert "\n" not in str(exc), str(exc)  # one line


def test_damaged_files_through_the_commands_end_in_exit_0_or_one_line(seeds, tmp_path):
    # GIVEN 24 damaged copies, every seed and kind in turn (the bench's first 24 cases)
    files = {k: p for k, (p, _) in seeds.items()}
    # WHEN each goes through its command in a worker process with a time limit
    results = fuzz.fuzz(files, 24, seed=5, folder=tmp_path, main=main)
    # THEN none is a defect, and some were refused and some replayed
    assert [r for r in results if r["result"] in fuzz.DEFECTS] == []
    assert {r["result"] for r in results} == {"ok", "refused"}


def test_a_worker_that_dies_is_a_died_case_and_the_next_one_runs(tmp_path, monkeypatch):
    # GIVEN a runner whose worker process exits at once (as one that fails to start does)
    import os
    runner = fuzz.Runner(main, 5.0)
    real_start = runner._start

    def dying_start():
        runner.conn, child = runner.ctx.Pipe()
        runner.proc = runner.ctx.Process(target=os._exit, args=(3,), daemon=True)
        runner.proc.start()
        runner.proc.join()
        child.close()
    monkeypatch.setattr(runner, "_start", dying_start)
    # WHEN a case is sent to it
    out = runner.run("replay", tmp_path / "x.ulg", tmp_path)
    # THEN the case is counted 'died' with the worker's exit code, not a crash of the bench (its
    # pipe reset: ConnectionResetError, or a broken pipe), and the next case gets a worker
    assert (out.result, out.line) == ("died", "worker exit code 3")
    monkeypatch.setattr(runner, "_start", real_start)
    (tmp_path / "x.ulg").write_bytes(b"not a ulog")
    assert runner.run("replay", tmp_path / "x.ulg", tmp_path).result == "refused"
    runner.close()


def test_a_worker_is_a_hang_once_it_stops_using_cpu_not_while_it_computes_slowly():
    import threading
    import time
    runner = fuzz.Runner(main, stall_s=0.5)
    runner.conn, _other = runner.ctx.Pipe()
    # GIVEN a worker blocked without using CPU: a hang within a few stall windows
    runner.proc = runner.ctx.Process(target=time.sleep, args=(60,), daemon=True)
    runner.proc.start()
    t0 = time.monotonic()
    assert runner._answered() is False and time.monotonic() - t0 < 10
    runner.proc.kill()
    runner.proc.join()
    # GIVEN one computing (its CPU limit, not the wall clock, ends it): still waited for
    runner.proc = runner.ctx.Process(target=sum, args=(range(10**11),), daemon=True)
    runner.proc.start()
    said = []
    waiting = threading.Thread(target=lambda: said.append(runner._answered()), daemon=True)
    waiting.start()
    waiting.join(3.0)
    assert said == []
    runner.proc.kill()  # and once it stops, it is one
    runner.proc.join()
    waiting.join(10)
    assert said == [False]
