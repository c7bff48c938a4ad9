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
    # (the vehicle sent less: nothing was lost on the way)
    assert "imu_lost_upstream" not in s
    # AND the navigation is within 1.1x of the direct run's, no reset, no time in prediction
    assert s["fixes"]["accepted"] >= 0.95 * direct["fixes"]["accepted"]
    assert "reset" not in s["fixes"] and "rejected" not in s["fixes"]
    assert "PREDICTION" not in s["mode_time_s"]
    assert s["vs_truth"]["horiz_rms_m"] <= 1.1 * direct["vs_truth"]["horiz_rms_m"]
    logged = [m for _, _, m in LogReader(tmp_path / "live.mcap").messages(["/log"])]
    assert sum("asked 200 Hz again" in m["message"] for m in logged) == link.router_requests


@pytest.fixture(scope="module")
def ardupilot_flight():
    from navsvc.bench.real import data_folder
    from sitl.fromlog import load_flight
    path = data_folder() / "ardupilot-sitl" / "00000004.BIN"
    if not path.exists():
        pytest.skip(f"shared logs not at {path.parent}")
    return load_flight(path)


def _played(flight, router_first_s=None, every_s=23.0, seconds=36):
    ap = Autopilot(flight.params, "ardupilot")
    wall = Wall()
    link = PlayedLink(flight, ap, wall, router_every_s=None if router_first_s is None else every_s,
                      router_first_s=router_first_s)
    s = run(load_config(overrides=["codec.request_imu_hz=25"]), in_link=link, out_links=[Recorder(wall)], log=None,
            quiet=True, fast=True, clock=wall, sleep=wall.sleep, duration_s=seconds)
    return s, link


def test_a_pull_down_across_a_roll_and_a_climb_is_bridged_without_a_reset(ardupilot_flight):
    # GIVEN ArduPilot SITL's 00000004 (25 Hz IMU) played by a vehicle that obeys the router,
    # whose 4 Hz pull-downs fall 9.08 s and 32.08 s into it: a 240 ms IMU gap across the peak
    # of a 100 deg/s roll (the INS misses 7 deg of it) and one at the start of a climb
    direct, _ = _played(ardupilot_flight)
    s, link = _played(ardupilot_flight, router_first_s=9.08)
    assert link.router_requests == 2 and s["stream_reasserted"] >= 2
    # THEN the fixes after each gap are taken: no reset, no time in prediction (before the
    # bridge's noise: 12 resets, 22 s in prediction, 2.8 m RMS), and the solution about the
    # direct run's (1.09x measured; at other phases of the roll up to 1.7x over these 36 s, the
    # tilt the gap left traded for accelerometer bias in the hover after it)
    assert "reset" not in s["fixes"] and "rejected" not in s["fixes"]
    assert "PREDICTION" not in s["mode_time_s"]
    assert s["vs_truth"]["horiz_rms_m"] <= 1.2 * direct["vs_truth"]["horiz_rms_m"]
