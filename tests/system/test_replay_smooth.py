"""`navsvc replay X --smooth` for every input replay takes (.mcap, .tlog, .BIN, .ulg).

GIVEN a log of each kind, WHEN it is replayed with --smooth, THEN the output log holds the
smoothed solution beside the real-time one (/navsvc/smoothed, its Foxglove LocationFix and pose),
the real-time solution is the bytes it is without --smooth, and the comparison has a smoothed
row for each reference (and the truth, where the log has one).
"""

import math

import pytest

from navsvc.bench.real import data_folder
from navsvc.cli import main
from navsvc.io.mcapread import LogReader
from navsvc.replay import replay

DATA = data_folder()
BIN = DATA / "ardupilot-sitl" / "00000003.BIN"
ULG = DATA / "px4-sitl" / "sample_px4_events.ulg"


@pytest.fixture(scope="module")
def sim_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    out = {}
    for ext in ("mcap", "tlog"):
        out[ext] = d / f"survey.{ext}"
        # 70 s: long enough for the lag estimate to settle (its 20-fix blocks count where the
        # velocity changes); unsettled, the smoothed sigma rightly carries a lag anywhere in 0-0.5 s
        assert main(["sim", "--scenario", "survey", "--duration", "70", "--set", "gnss.outages=[{start_s=20.0,end_s=28.0}]",
                     "--fast", "--quiet", "--out", str(out[ext])]) == 0
    return out


def _smoothed_log(path):
    r = LogReader(path)
    topics = r.topics()
    sols = [m for _t, _topic, m in r.messages(["/navsvc/smoothed"])]
    return topics, sols


def _check(s, out):
    topics, sols = _smoothed_log(out)
    sm = s["smoother"]
    assert sm["epochs"] > 100 and sm["segments"] >= 1
    assert topics["/navsvc/smoothed"] == len(sols) > 0.9 * sm["epochs"]
    assert topics["/navsvc/smoothed/fix"] > 0 and topics["/navsvc/smoothed/pose"] > 0
    assert all(math.isfinite(x) for m in sols[::50] for x in m["pos_sigma_m"])
    return sols


@pytest.mark.parametrize("ext", ["mcap", "tlog"])
def test_emitter_logs_smooth_beside_an_unchanged_real_time_solution(sim_logs, tmp_path, ext):
    plain = replay(sim_logs[ext], output=tmp_path / "plain.mcap", quiet=True)
    s = replay(sim_logs[ext], output=tmp_path / "smooth.mcap", quiet=True, smooth=True)
    sols = _check(s, tmp_path / "smooth.mcap")
    # the real-time solution is what it is without the smoother, record for record
    assert list(LogReader(tmp_path / "plain.mcap").records(["/navsvc/solution"])) == \
        list(LogReader(tmp_path / "smooth.mcap").records(["/navsvc/solution"]))
    assert s["fixes"] == plain["fixes"]
    # the real-time sigma peaks at the outage's end; the smoothed one stays far below that peak
    rt_peak = max(m["pos_sigma_m"][0] for _t, _tp, m in LogReader(tmp_path / "plain.mcap").messages(["/navsvc/solution"]))
    assert 0.0 < max(m["pos_sigma_m"][0] for m in sols) < 0.5 * rt_peak
    if ext == "tlog":  # a tlog from the emitter carries its truth: a smoothed-truth row
        c = s["comparison"]
        assert c["smoothed-truth"]["h_rms_m"] <= c["navsvc-truth"]["h_rms_m"]


@pytest.mark.skipif(not BIN.exists(), reason=f"shared data not found at {BIN}")
def test_dataflash_log_gets_a_smoothed_row_per_reference(tmp_path):
    s = replay(BIN, output=tmp_path / "o.mcap", quiet=True, smooth=True)
    _check(s, tmp_path / "o.mcap")
    c = s["comparison"]
    assert {"smoothed-truth", "smoothed-XKF1", "smoothed-POS"} <= set(c)
    assert c["smoothed-truth"]["h_rms_m"] <= c["navsvc-truth"]["h_rms_m"]


@pytest.mark.skipif(not ULG.exists(), reason=f"shared data not found at {ULG}")
def test_ulog_gets_a_smoothed_row_per_reference(tmp_path, capsys):
    assert main(["replay", str(ULG), "-o", str(tmp_path / "o.mcap"), "--quiet", "--smooth"]) == 0
    out = capsys.readouterr().out
    assert "smoothed-EKF2" in out and "smoothed-GPOS" in out and "smoothed:" in out
    topics, _ = _smoothed_log(tmp_path / "o.mcap")
    assert topics["/navsvc/smoothed"] > 100
