"""A router that pulls the vehicle's rates down behind navsvc's back (issue 27), on a fake clock:
GIVEN a played flight whose ArduPilot-like vehicle obeys stream requests, WHEN a router beside it
sends REQUEST_DATA_STREAM(ALL, 4 Hz) every 15 s (MAVProxy's own, unless --streamrate=-1),
THEN navsvc asks for its IMU again at the first step in the samples, says so, and navigates as
it does without the router."""

import pytest

from navsvc.io.mcapread import LogReader
from navsvc.service import load_config, run
from sitl.autopilot import Autopilot

from playedlink import PlayedLink, Recorder, Wall
from test_live_vehicle import flight

SECONDS = 77


def _run(router_every_s, log=None):
    played = flight(SECONDS)
    ap = Autopilot(played.params, "ardupilot")
    wall = Wall()
    link = PlayedLink(played, ap, wall, router_every_s=router_every_s)
    rec = Recorder(wall)
    s = run(load_config(overrides=["codec.request_imu_hz=200"]), in_link=link, out_links=[rec], log=log,
            quiet=True, fast=True, clock=wall, sleep=wall.sleep)
    return s, link, rec


@pytest.fixture(scope="module")
def direct():
    return _run(None)[0]


def test_a_router_pulling_the_imu_down_is_answered_at_once(direct, tmp_path):
    s, link, rec = _run(15.0, log=str(tmp_path / "live.mcap"))
    assert link.router_requests == 5
    # THEN each pull is seen and answered (counted, told), and what is lost is the first step's
    assert s["stream_reasserted"] == link.router_requests
    texts = [m.text for _, m in rec.messages() if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("RAW_IMU step ") and t.endswith("asked 200 Hz again") for t in texts), texts
    assert s["received"]["RAW_IMU"] >= 0.98 * direct["received"]["RAW_IMU"]
    # AND the navigation is within 1.1x of the direct run's, no reset, no time in prediction
    assert s["fixes"]["accepted"] >= 0.95 * direct["fixes"]["accepted"]
    assert "reset" not in s["fixes"] and "rejected" not in s["fixes"]
    assert "PREDICTION" not in s["mode_time_s"]
    assert s["vs_truth"]["horiz_rms_m"] <= 1.1 * direct["vs_truth"]["horiz_rms_m"]
    logged = [m for _, _, m in LogReader(tmp_path / "live.mcap").messages(["/log"])]
    assert sum("asked 200 Hz again" in m["message"] for m in logged) == link.router_requests
