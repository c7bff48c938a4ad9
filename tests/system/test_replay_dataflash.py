"""`navsvc replay FLIGHT.BIN`: the command path, with the log's own settings and references.

GIVEN a shared ArduCopter SITL log, WHEN it is replayed as a user would, THEN the summary
compares navsvc, EKF3 (XKF1) and the simulator truth side by side, and navsvc is at most
1.5x EKF3's horizontal RMS against the truth.
"""


import pytest

from navsvc.cli import main
from navsvc.io.mcapread import LogReader
from navsvc.replay import replay
from navsvc.bench.real import data_folder

DATA = data_folder() / "ardupilot-sitl"
LOG = DATA / "00000004.BIN"
pytestmark = pytest.mark.skipif(not LOG.exists(), reason=f"shared data not found at {DATA}")


def test_bin_replay_compares_with_ekf3_and_truth(tmp_path):
    s = replay(LOG, output=tmp_path / "out.mcap", quiet=True)
    c = s["comparison"]
    assert {"navsvc-truth", "XKF1-truth", "navsvc-XKF1"} <= set(c)
    assert c["navsvc-truth"]["n"] > 500
    assert c["navsvc-truth"]["h_rms_m"] <= 1.5 * c["XKF1-truth"]["h_rms_m"], c
    topics = LogReader(tmp_path / "out.mcap").topics()
    assert topics.get("/reference/XKF1", 0) > 500 and topics.get("/navsvc/solution", 0) > 1000


def test_the_users_set_wins_over_the_logs_settings(tmp_path):
    # without the log's 0.2 s GPS latency (and no estimate of it) the solution lags: much worse
    s = replay(LOG, output=tmp_path / "out.mcap", quiet=True,
               overrides=["filter.gps.latency_s=0.0", "filter.gps.estimate_latency=false"])
    assert s["comparison"]["navsvc-truth"]["h_rms_m"] > 0.6


def test_cli_replay_exits_0_and_a_missing_file_exits_2(tmp_path, capsys):
    assert main(["replay", str(LOG), "-o", str(tmp_path / "o.mcap"), "--quiet"]) == 0
    assert "navsvc-truth" in capsys.readouterr().out
    assert main(["replay", str(tmp_path / "nope.BIN")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_an_injected_30_s_outage_ends_inside_the_filters_3_sigma(tmp_path):
    s = replay(LOG, output=tmp_path / "out.mcap", quiet=True, gps_outages=["25:55"])
    ends = s["vs_truth"]["outage_ends"]
    assert len(ends) == 1 and ends[0]["length_s"] > 25
    assert ends[0]["inside_3sigma"], ends[0]
    assert 1.0 < ends[0]["horiz_err_m"] < 60.0
