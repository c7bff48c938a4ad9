"""`navsvc batch --address` against a Ray cluster of two nodes.

GIVEN a Ray cluster started here with two nodes of one CPU each (a head and a second raylet, as
`ray start --head` and `ray start --address HEAD` make them; both on this machine, so they share
its files and its Python, as a cluster's nodes must share the logs' folder and navsvc), WHEN
`navsvc batch` is run as a user runs it, in a process of its own, with `--address` of the head,
THEN it joins that cluster instead of starting one, every task succeeds, the two tasks ran on the
two nodes (each the only CPU of its node), the same log gave the same numbers on both, and the
table says how many nodes took part.

What this does not show: nodes on separate hosts (a network between them, a shared folder that
is a network mount, navsvc installed on each). Needs the [batch] extra (Ray); skipped without it.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray", reason="the [batch] extra (Ray) is not installed")
from ray.cluster_utils import Cluster  # noqa: E402

from navsvc.batch import output_paths  # noqa: E402

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "survey-30s.mcap"


@pytest.fixture(scope="module")
def two_nodes():
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        yield cluster.address
    finally:
        cluster.shutdown()


def test_batch_with_address_runs_on_every_node_of_the_cluster(two_nodes, tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("a.mcap", "b.mcap"):
        shutil.copy(GOLDEN, logs / name)
    out = subprocess.run([sys.executable, "-m", "navsvc", "batch", str(logs), "-o", str(tmp_path / "out"),
                          "--address", two_nodes, "--json", str(tmp_path / "batch.json"), "--quiet"],
                         capture_output=True, text=True, timeout=600, env={**os.environ, "RAY_ADDRESS": ""})
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "batch.json").read_text())
    assert doc["tasks"] == 2 and doc["failed"] == 0
    names = [row["name"] for row in doc["rows"]]
    results = [json.loads(output_paths(tmp_path / "out", n)[0].read_text()) for n in names]
    assert len({r["timing"]["node"] for r in results}) == 2  # one task on each node
    assert all(output_paths(tmp_path / "out", n)[1].exists() for n in names)
    a, b = ({k: v for k, v in row.items() if k != "name"} for row in doc["rows"])
    assert a == b  # one log, the same numbers on either node
    assert "2 logs: 2 ok, 0 failed, on 2 Ray nodes" in out.stdout
