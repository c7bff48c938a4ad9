"""`navsvc batch` without Ray: the gathering, resuming, failure isolation and determinism, on an
in-process executor that runs the tasks in whatever order it is told.

GIVEN a folder of small logs (the golden 30 s survey log, copied), one of them not a log at all,
WHEN they are run as a batch, THEN every good log has its row and output MCAP, the bad one only
its error; a rerun skips what is done; and the numbers do not depend on the order tasks finish.
"""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from navsvc import batch
from navsvc.batch import LOG, Task, consistency, log_tasks, markdown, run_batch, seed_tasks, to_csv, to_json
from navsvc.cli import main
from navsvc.errors import UsageError
from navsvc.bench.real import data_folder

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "survey-30s.mcap"
SITL_LOG = data_folder() / "ardupilot-sitl" / "00000003.BIN"


class FakeExecutor:
    """Runs each task in this process, in the order ``order`` puts them; records what it ran."""

    def __init__(self, order=lambda tasks: tasks):
        self.order, self.ran = order, []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def run(self, fn, tasks, *args):
        for t in self.order(list(tasks)):
            self.ran.append(t.name)
            yield t, fn(t, *args)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Two vehicles' folders: a/flight.mcap, b/flight.mcap (same name, different vehicle) and
    b/broken.mcap, which is not an MCAP file."""
    root = tmp_path_factory.mktemp("fleet")
    for v in ("a", "b"):
        (root / v).mkdir()
        shutil.copy(GOLDEN, root / v / "flight.mcap")
    (root / "b" / "broken.mcap").write_bytes(b"\x00" * 4096)
    (root / "b" / "notes.txt").write_text("not a log")
    return root


def test_tasks_are_named_by_their_path_below_the_common_folder_and_skip_the_output(fleet, tmp_path):
    inside = tmp_path / "fleet"
    shutil.copytree(fleet, inside)
    out = inside / "out"
    out.mkdir()
    shutil.copy(GOLDEN, out / "a-previous-output.mcap")  # a batch's own output is not an input
    names = [t.name for t in log_tasks([inside], out)]
    assert names == ["a/flight.mcap", "b/broken.mcap", "b/flight.mcap"]
    assert [t.name for t in log_tasks([fleet / "a" / "flight.mcap"], tmp_path)] == ["flight.mcap"]
    with pytest.raises(UsageError, match="unknown log type"):
        log_tasks([fleet / "b" / "notes.txt"], tmp_path)
    with pytest.raises(UsageError, match="no such file"):
        log_tasks([fleet / "nope.BIN"], tmp_path)


def test_a_failing_log_costs_only_itself(fleet, tmp_path):
    b = run_batch(log_tasks([fleet], tmp_path), tmp_path, FakeExecutor(), progress=False)
    by = {r["name"]: r for r in b.results}
    assert [r["name"] for r in b.results] == sorted(by)
    assert by["b/broken.mcap"]["status"] == "failed" and "not an MCAP file" in by["b/broken.mcap"]["error"]
    for n in ("a/flight.mcap", "b/flight.mcap"):
        assert by[n]["status"] == "ok" and by[n]["row"]["duration_s"] == pytest.approx(30.0, abs=0.5)
        assert (tmp_path / f"{n}.mcap").stat().st_size > 10_000
        assert json.loads((tmp_path / f"{n}.json").read_text())["row"] == by[n]["row"]
    # the same log replayed for two vehicles: the same numbers
    assert by["a/flight.mcap"]["row"] == by["b/flight.mcap"]["row"]
    text = markdown(b)
    assert "| b/broken.mcap | failed |" in text and "3 logs: 2 ok, 1 failed" in text
    doc = to_json(b)
    assert doc["failed"] == 1 and [r["name"] for r in doc["rows"]] == sorted(by)
    assert to_csv(b).splitlines()[0].startswith("name,status,duration_s")


@pytest.mark.skipif(not SITL_LOG.exists(), reason=f"shared data not found at {SITL_LOG}")
def test_a_dataflash_log_is_scored_against_its_truth_and_references(tmp_path):
    b = run_batch(log_tasks([SITL_LOG], tmp_path), tmp_path, FakeExecutor(), progress=False)
    (r,) = b.results
    assert r["status"] == "ok", r.get("error")
    assert {"vs_truth_h_rms_m", "vs_XKF1_h_rms_m", "vs_POS_h_rms_m", "XKF1_vs_truth_h_rms_m"} <= set(r["row"])
    assert r["row"]["vs_truth_h_rms_m"] < 0.1
    head = markdown(b).splitlines()[0]
    assert "vs truth h RMS m" in head and "vs EKF3 h RMS m" in head and "EKF3 vs truth h RMS m" in head


def test_a_rerun_skips_what_is_done_and_retries_what_failed_or_changed(fleet, tmp_path):
    tasks = log_tasks([fleet], tmp_path)
    first = run_batch(tasks, tmp_path, FakeExecutor(), progress=False)
    again = FakeExecutor()
    second = run_batch(tasks, tmp_path, again, progress=False)
    assert again.ran == ["b/broken.mcap"] and second.reused == 2
    assert to_json(second) == to_json(first)
    # a result cut short (a killed run) or a missing output MCAP is not taken as done
    (tmp_path / "a" / "flight.mcap.json").write_text('{"name": "a/fli')
    (tmp_path / "b" / "flight.mcap.mcap").unlink()
    third = FakeExecutor()
    run_batch(tasks, tmp_path, third, progress=False)
    assert sorted(third.ran) == ["a/flight.mcap", "b/broken.mcap", "b/flight.mcap"]
    # other settings are other results
    changed = log_tasks([fleet / "a"], tmp_path, overrides=["filter.gps.latency_s=0.1"])
    fourth = FakeExecutor()
    run_batch(changed, tmp_path, fourth, progress=False)
    assert fourth.ran == ["flight.mcap"]


def test_the_numbers_do_not_depend_on_the_order_tasks_finish(fleet, tmp_path):
    tasks = log_tasks([fleet], tmp_path)
    forward = run_batch(tasks, tmp_path / "1", FakeExecutor(), progress=False)
    backward = run_batch(tasks, tmp_path / "2", FakeExecutor(lambda ts: ts[::-1]), progress=False)
    assert json.dumps(to_json(forward)) == json.dumps(to_json(backward))
    assert markdown(forward) == markdown(backward)


def test_a_task_whose_code_raises_is_a_row_not_a_crash(tmp_path, monkeypatch):
    def boom(task, out_dir):
        raise RuntimeError("worker ran out of luck\nsecond line")
    monkeypatch.setattr(batch, "_replay_log", boom)
    r = batch.run_task(Task("x.BIN", LOG, "x.BIN"), str(tmp_path))
    assert r["status"] == "failed" and r["error"] == "RuntimeError: worker ran out of luck"


def test_set_statistics_name_the_worst_log():
    results = [{"name": f"log{i}", "status": "ok", "row": {"vs_truth_h_rms_m": float(v)}}
               for i, v in enumerate([3.0, 1.0, 2.0, 10.0, 4.0])]
    results.append({"name": "log9", "status": "failed", "error": "x"})
    s = batch.set_stats(results)["vs_truth_h_rms_m"]
    assert s["n"] == 5 and s["median"] == 3.0 and s["worst"] == 10.0 and s["worst_name"] == "log3"
    assert s["p95"] == pytest.approx(np.percentile([3, 1, 2, 10, 4], 95))


def test_consistency_of_honest_and_overconfident_seeds():
    rng = np.random.default_rng(7)

    def seeds(scale):
        return [{"name": f"s{i}", "status": "ok",
                 "nees": {"dof": 6, "values": (scale * rng.chisquare(6, 300)).tolist()},
                 "nis_pos": {"dof": 2, "values": (scale * rng.chisquare(2, 300)).tolist()},
                 "nis_vel": {"dof": 2, "values": []}} for i in range(20)]
    honest = consistency(seeds(1.0))
    assert honest["nees"]["bounds"] == pytest.approx([1.237, 14.449], abs=1e-3)
    assert 93 < honest["nees"]["inside_pct"] < 97 and 93 < honest["nis_pos"]["inside_pct"] < 97
    assert honest["nees"]["ensemble"]["inside_pct"] > 90 and "nis_vel" not in honest
    # the 20-seed mean of chi-square(6): chi-square(120)/20
    assert honest["nees"]["ensemble"]["bounds"] == pytest.approx([91.57 / 20, 152.21 / 20], abs=1e-2)
    bad = consistency(seeds(4.0))
    assert bad["nees"]["ensemble"]["inside_pct"] < 5 and bad["nees"]["mean"] > 20


def test_chi2_bounds_for_large_dof_by_wilson_hilferty():
    lo, hi = batch.chi2_bounds(6000)
    assert lo == pytest.approx(5786.0, rel=1e-3) and hi == pytest.approx(6217.0, rel=1e-3)
    assert batch.chi2_bounds(300) == pytest.approx((253.9, 349.9), abs=0.1)


def test_a_seed_is_flown_and_scored(tmp_path):
    assert [t.name for t in seed_tasks("/x/my-survey.toml", 2)] == ["my-survey-seed-0001", "my-survey-seed-0002"]
    (t,) = seed_tasks("survey", 1, quick=True)
    r = batch.run_task(t, str(tmp_path))
    assert r["status"] == "ok", r.get("error")
    assert t.name == "survey-seed-0001" and 0 < r["row"]["h_rms_m"] < 10
    assert r["nees"]["dof"] == 6 and len(r["nees"]["values"]) > 100
    assert len(r["nis_pos"]["values"]) > 500 and r["row"]["nis_pos_mean"] > 0
    b = batch.BatchResult("seed", [r])
    assert "NEES per sample | 6 |" in markdown(b) and "consistency" in to_json(b)


def test_without_ray_the_command_says_how_to_install_it(monkeypatch, capsys, fleet):
    monkeypatch.setitem(sys.modules, "ray", None)
    assert main(["batch", str(fleet)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'navsvc[batch]'" in err[0]


@pytest.mark.parametrize("argv, says", [
    ([], "nothing to do"),
    (["FLEET", "--scenario", "survey"], "not both"),
    (["--scenario", "nope", "--seeds", "2"], "unknown scenario 'nope'"),
    (["--scenario", "survey", "--set", "gps.latency_s=1"], "only filter.* settings"),
    (["--scenario", "survey", "--gps-outage", "1:2"], "--gps-outage applies to logs"),
    (["FLEET", "--set", "filter.nope=1"], "nope"),
    (["FLEET", "--gps-outage", "5"], "START:END"),
    (["FLEET", "--workers", "0"], "--workers 0"),
    (["NOPE"], "no such file or folder"),
])
def test_usage_errors_exit_2_with_one_line(argv, says, capsys, fleet, tmp_path):
    argv = [str(fleet) if a == "FLEET" else str(tmp_path / "nope.BIN") if a == "NOPE" else a for a in argv]
    assert main(["batch", *argv, "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err


def test_bench_batch_tasks_are_the_shared_logs_times_four_outages_or_seeds(tmp_path):
    from navsvc.bench.batch import bench_tasks
    (tmp_path / "ardupilot-sitl").mkdir()
    for n in ("00000001.BIN", "00000004.BIN"):
        (tmp_path / "ardupilot-sitl" / n).write_bytes(b"x" * 10)
    what, tasks = bench_tasks(tmp_path)
    assert len(tasks) == 8 and len({t.name for t in tasks}) == 8 and what.startswith("2 SITL logs")
    assert {t.gps_outages for t in tasks} == {(), ((30.0, 50.0),), ((60.0, 80.0),), ((90.0, 110.0),)}
    what, tasks = bench_tasks(tmp_path / "nothing")
    assert len(tasks) == 20 and all(t.kind == "seed" and t.quick for t in tasks)
    # --quick: the first of them, every log once before any twice
    what, tasks = bench_tasks(tmp_path, limit=3)
    assert [t.gps_outages for t in tasks[:2]] == [(), ()] and len(tasks) == 3 and what.endswith("the first 3")


def test_bench_batch_on_the_work_itself_is_from_the_cpu_each_worker_used():
    from navsvc.bench.batch import on_the_work
    one = {"workers": 1, "tasks": 10, "task_cpu_s_total": 20.0, "busiest_worker_cpu_s": 20.0,
           "idle_or_overhead_per_task_s": 0.1}
    # an even split at the same CPU per task: the worker count, less the overhead's share
    even = {"workers": 2, "tasks": 10, "task_cpu_s_total": 20.0, "busiest_worker_cpu_s": 10.0}
    w = on_the_work(one, even)
    assert w["cpu_per_task"] == 1.0 and w["split"] == 1.0 and w["speedup"] == pytest.approx(21.0 / 10.5)
    # one worker with three quarters of the work, and each task 10 % dearer beside another
    uneven = {"workers": 2, "tasks": 10, "task_cpu_s_total": 22.0, "busiest_worker_cpu_s": 16.5}
    w = on_the_work(one, uneven)
    assert w["cpu_per_task"] == pytest.approx(1.1) and w["split"] == pytest.approx(1.5)
    assert w["speedup"] == pytest.approx(21.0 / 17.0)


def test_the_command_prints_the_table_writes_json_and_csv_and_exits_1_on_a_failed_log(fleet, tmp_path, monkeypatch,
                                                                                    capsys):
    monkeypatch.setattr(batch, "RayExecutor", lambda workers, address: FakeExecutor())
    argv = ["batch", str(fleet), "-o", str(tmp_path / "out"), "--json", str(tmp_path / "t.json"),
            "--csv", str(tmp_path / "t.csv"), "--quiet"]
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert out.startswith("| name | status |") and "3 logs: 2 ok, 1 failed" in out
    doc = json.loads((tmp_path / "t.json").read_text())
    assert [r["status"] for r in doc["rows"]] == ["ok", "failed", "ok"]
    assert len((tmp_path / "t.csv").read_text().splitlines()) == 4
    assert main(["batch", str(fleet / "a"), "-o", str(tmp_path / "out-a"), "--quiet"]) == 0


@pytest.mark.skipif(not SITL_LOG.exists(), reason=f"shared data not found at {SITL_LOG}")
def test_batch_smooth_adds_the_smoothed_columns(tmp_path):
    b = run_batch(log_tasks([SITL_LOG], tmp_path, smooth=True), tmp_path, FakeExecutor(), progress=False)
    (r,) = b.results
    assert r["status"] == "ok", r.get("error")
    assert {"smoothed_vs_truth_h_rms_m", "smoothed_vs_XKF1_h_rms_m", "vs_truth_h_rms_m"} <= set(r["row"])
    assert r["summary"]["smoother"]["epochs"] > 0 and r["spec"]["smooth"] is True
