"""`navsvc replay FLIGHT.ulg`: PX4's SITL log through the same path as a .BIN.

GIVEN the shared PX4 SITL log (a 2 m hop, no ground-truth topic), WHEN it is replayed as a
user would, THEN the summary compares navsvc with EKF2 (vehicle_local_position) and EKF2's
global position, and the two solutions agree to centimetres horizontally.
"""


import pytest

pytest.importorskip("pyulog", reason="reading ULog needs pyulog (a base dependency)")

from navsvc.cli import main  # noqa: E402
from navsvc.io.mcapread import LogReader  # noqa: E402
from navsvc.replay import replay  # noqa: E402
from navsvc.bench.real import data_folder  # noqa: E402

LOG = data_folder() / "px4-sitl" / "sample_px4_events.ulg"
pytestmark = pytest.mark.skipif(not LOG.exists(), reason=f"shared data not found at {LOG}")


def test_ulg_replay_compares_with_ekf2(tmp_path):
    s = replay(LOG, output=tmp_path / "out.mcap", quiet=True)
    c = s["comparison"]
    assert {"navsvc-EKF2", "navsvc-GPOS"} <= set(c) and "navsvc-truth" not in c
    assert c["navsvc-EKF2"]["n"] > 150
    assert c["navsvc-EKF2"]["h_rms_m"] < 0.05 and c["navsvc-EKF2"]["v_rms_m"] < 0.3, c
    assert s["fixes"]["accepted"] > 300
    topics = LogReader(tmp_path / "out.mcap").topics()
    assert topics.get("/reference/EKF2", 0) > 150 and topics.get("/navsvc/solution", 0) > 1000
    assert any("vehicle_global_position_groundtruth" in n for n in s["import"])


def test_cli_replay_prints_the_table(tmp_path, capsys):
    assert main(["replay", str(LOG), "-o", str(tmp_path / "o.mcap"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "navsvc-EKF2" in out and "sensor_combined 7783" in out
