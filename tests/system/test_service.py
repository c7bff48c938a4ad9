"""The whole service on the in-memory seam: emitter frames in, MAVLink out, an MCAP log written.

GIVEN the built-in emitter's `survey` scenario (seeded), WHEN its frames go through the service
on a MemoryLink, THEN the ground station sees the messages it expects, the solution tracks the
truth, and the log replays to the same solution bytes.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.io.links import MemoryLink
from navsvc.io.mcapread import LogReader
from navsvc.replay import replay
from navsvc.service import format_summary, load_config, run
from sitl.emitter import Emitter
from sitl.scenario import load_scenario

DURATION_S = 150.0


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    d = tmp_path_factory.mktemp("svc")
    em = Emitter(load_scenario("survey", {"duration_s": DURATION_S}), seed=3)
    inp = MemoryLink((f for _, f in em.frames()), batch=50)
    out = MemoryLink()
    summary = run(load_config(), in_link=inp, out_links=[out], log=str(d / "live.mcap"), quiet=True, fast=True)
    return d, summary, out


def _decode_all(frames: list[bytes]) -> list:
    mav = mavlink2.MAVLink(None)
    msgs = []
    for f in frames:
        msgs += mav.parse_buffer(f) or []
    return msgs


def test_ground_station_sees_position_status_heartbeat_origin(live):
    _, summary, out = live
    msgs = _decode_all(out.sent)
    types = {m.get_type() for m in msgs}
    assert {"LOCAL_POSITION_NED", "ESTIMATOR_STATUS", "HEARTBEAT", "GPS_GLOBAL_ORIGIN", "STATUSTEXT"} <= types
    lpos = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    # 50 Hz once aligned: at least 80 % of the run
    assert len(lpos) > 0.8 * 50 * DURATION_S
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert abs(len(hb) - DURATION_S) <= 3


def test_solution_tracks_truth(live):
    _, summary, _ = live
    acc = summary["vs_truth"]
    assert acc["n"] > 1000
    assert acc["horiz_rms_m"] < 3.0, acc
    assert acc["vert_rms_m"] < 5.0, acc
    assert summary["rejected"].get("bad_crc", 0) == 0


def test_log_holds_inputs_solution_and_config(live):
    d, summary, _ = live
    r = LogReader(d / "live.mcap")
    topics = r.topics()
    for t in ("/navsvc/solution", "/navsvc/fix_report", "/truth", "/gnss", "/navsvc/status"):
        assert topics.get(t, 0) > 0, t
    assert any(t.startswith("/mavlink/raw/") for t in topics)
    assert "filter.model" in r.metadata["config"]
    # the run says how long logging held it up at worst, in the log's summary too (its size is
    # the benchmark's to judge)
    logged = next(m for _, _, m in r.messages(["/navsvc/summary"]))
    assert logged["log_chunk_close_max_ms"] == summary["log_chunk_close_max_ms"] > 0
    assert "longest chunk close" in format_summary(summary)
    # and what held its loop up: garbage collection (a live loop makes objects: it collects) and
    # its slowest turns, with the CPU spent in them
    assert summary["gc"]["collections"] > 0 and summary["gc"]["max_ms"] > 0
    turns = summary["worst_turns"]
    assert turns and all(t["wall_ms"] >= 0 and t["cpu_ms"] >= 0 for t in turns)
    assert [t["wall_ms"] for t in turns] == sorted((t["wall_ms"] for t in turns), reverse=True)
    assert "garbage collections: " in format_summary(summary)
    assert "slowest loop turns (wall / CPU ms at s of data): " in format_summary(summary)


def test_replay_reproduces_the_solution_topic_exactly(live, tmp_path):
    d, _, _ = live
    replay(d / "live.mcap", output=tmp_path / "re.mcap", quiet=True)
    a = [m for _, _, m in LogReader(d / "live.mcap").records(["/navsvc/solution"])]
    b = [m for _, _, m in LogReader(tmp_path / "re.mcap").records(["/navsvc/solution"])]
    assert len(a) > 1000 and a == b
