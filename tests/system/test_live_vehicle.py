"""navsvc run against a played flight over loopback UDP: it asks for the IMU (which an
ArduPilot-like vehicle sends only when asked), reads the vehicle's GPS lag before alignment, and
answers on the same port (GIVEN a vehicle WHEN navsvc runs on its link THEN ...)."""

import threading

import pytest

from navsvc.io.links import MavlinkLink
from navsvc.io.mcapread import LogReader
from navsvc.replay import replay
from navsvc.service import load_config, run
from sitl.autopilot import Autopilot, play
from sitl.emitter import Emitter
from sitl.fromlog import LogFlight
from sitl.scenario import load_scenario


def flight(seconds=25):
    em = Emitter(load_scenario("survey-latency", {"duration_s": seconds}), seed=3)
    from navsvc.io.codec import decode_message
    frames = [(t, decode_message(f).get_type(), f) for t, f in em.frames()]
    # the emitter's own HEARTBEAT says "generic": the autopilot sends its own
    frames = [f for f in frames if f[1] != "HEARTBEAT"]
    # what an ArduPilot SITL would say of this vehicle: its GPS lag and antenna position
    return LogFlight(frames, {"SIM_GPS_LAG_MS": 200.0, "SIM_GPS_POS_X": 0.5, "SIM_GPS_POS_Y": 0.0,
                              "SIM_GPS_POS_Z": -0.2, "GPS_DELAY_MS": 0.0}, "survey-latency")


def test_a_vehicle_that_streams_only_when_asked(tmp_path):
    source = MavlinkLink("udpin:127.0.0.1:0")
    port = source.local_port
    ap = Autopilot(flight().params, "ardupilot")
    done = threading.Event()
    vehicle = MavlinkLink(f"udpout:127.0.0.1:{port}")
    th = threading.Thread(target=lambda: play(flight(), vehicle, ap, speed=8.0, stop=done.is_set), daemon=True)
    th.start()
    try:
        summary = run(load_config(None, ["codec.request_imu_hz=200"]), source=f"udpin:127.0.0.1:{port}",
                      in_link=source, log=str(tmp_path / "live.mcap"), duration_s=8, quiet=True,
                      explicit=set())
    finally:
        done.set()
        th.join(5)
        vehicle.close()
    assert ap.imu_asked  # it asked, and the vehicle streamed
    assert summary["mode_time_s"].get("AIDED", 0) > 10
    assert summary["vs_truth"]["horiz_rms_m"] < 2.0
    records = [m for _, _, m in LogReader(tmp_path / "live.mcap").messages(["/navsvc/vehicle"])]
    assert records[0]["applied"]["filter.gps.latency_s"] == pytest.approx(0.2033)  # SIM_GPS_LAG_MS, and SITL_FIX_LATE_S
    assert records[0]["applied"]["filter.gps.lever_arm_b"] == pytest.approx([0.5, 0.0, -0.2])  # float32 on the wire
    assert ap.counts.get("PARAM_VALUE", 0) >= 4
    # AND its replay takes the settings the run took from the vehicle, and gives the run's solution
    again = replay(tmp_path / "live.mcap", output=tmp_path / "again.mcap", quiet=True)
    assert again["vs_truth"]["horiz_rms_m"] == pytest.approx(summary["vs_truth"]["horiz_rms_m"], rel=1e-6)
    assert again["fixes"] == summary["fixes"]
