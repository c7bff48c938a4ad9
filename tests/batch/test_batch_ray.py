"""`navsvc batch` on a real local Ray, with 1 and 2 workers, on two small logs.

GIVEN the golden 30 s survey MCAP and a 20 s emitter telemetry log (.tlog), WHEN they run as Ray
tasks with one worker and with two, THEN the tasks ran in Ray's worker processes, the JSON table
is the same bytes both times, and a task whose worker dies is a failed row, not a failed batch.

Needs the [batch] extra (Ray); skipped without it. One Ray instance with 2 CPUs serves both
worker counts (``--workers`` caps the tasks in flight), so the test starts Ray once.
"""

import json
import os
import shutil
import sys
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="the [batch] extra (Ray) is not installed")

from navsvc.batch import RayExecutor, Task, log_tasks, run_batch, to_json  # noqa: E402
from navsvc.cli import main  # noqa: E402

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "survey-30s.mcap"


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="WARNING")
    # this module's functions go to the workers by value (tests/ is not on their path)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    shutil.copy(GOLDEN, d / "survey-30s.mcap")
    assert main(["sim", "--scenario", "multirotor", "--seed", "3", "--duration", "20", "--fast", "--quiet",
                 "--out", str(d / "multirotor-20s.tlog")]) == 0
    return d


def test_one_and_two_workers_give_the_same_json(local_ray, two_logs, tmp_path):
    tasks = log_tasks([two_logs], tmp_path)
    docs = {}
    for n in (1, 2):
        b = run_batch(tasks, tmp_path / f"w{n}", RayExecutor(workers=n), progress=False)
        assert [r["status"] for r in b.results] == ["ok", "ok"], [r.get("error") for r in b.results]
        assert all(r["timing"]["pid"] != os.getpid() for r in b.results)  # in Ray's workers
        assert all((tmp_path / f"w{n}" / f"{t.name}.mcap").exists() for t in tasks)
        docs[n] = json.dumps(to_json(b))
    assert docs[1] == docs[2]
    assert ray.is_initialized()  # the executor leaves a Ray it did not start running


def die(task, out_dir):
    if task.name == "dies":
        os._exit(3)
    return {"name": task.name, "kind": task.kind, "source": task.source, "status": "ok", "row": {},
            "spec": task.spec()}


def test_a_task_whose_worker_dies_is_a_failed_row(local_ray, tmp_path):
    ex = RayExecutor(workers=2)
    with ex:
        got = dict((t.name, r) for t, r in ex.run(die, [Task("dies", "log", "x"), Task("lives", "log", "y")],
                                                   str(tmp_path)))
    assert got["lives"]["status"] == "ok"
    assert got["dies"]["status"] == "failed" and "Worker" in got["dies"]["error"]
