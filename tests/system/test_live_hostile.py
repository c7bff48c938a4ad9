"""navsvc run over loopback UDP against a vehicle that says hostile things (issue 27): GIVEN a
played flight WHEN the vehicle's parameters hold values no configuration takes THEN the run goes
on with the others, the refusals counted and logged."""

import math
import threading

from navsvc.io.links import MavlinkLink
from navsvc.io.mcapread import LogReader
from navsvc.service import load_config, run
from sitl.autopilot import Autopilot, play

from test_live_vehicle import flight


def test_hostile_parameter_values_are_refused_one_by_one_and_the_run_goes_on(tmp_path):
    params = {"GPS_DELAY_MS": 200.0, "COMPASS_DEC": math.nan, "GPS_POS1_X": 1e30, "GPS_POS1_Y": 0.0,
              "GPS_POS1_Z": 0.0}
    source = MavlinkLink("udpin:127.0.0.1:0")
    port = source.local_port
    ap = Autopilot(params, "ardupilot")
    done = threading.Event()
    vehicle = MavlinkLink(f"udpout:127.0.0.1:{port}")
    played = flight()
    th = threading.Thread(target=lambda: play(played, vehicle, ap, speed=8.0, stop=done.is_set), daemon=True)
    th.start()
    try:
        summary = run(load_config(None, ["codec.request_imu_hz=200"]), source=f"udpin:127.0.0.1:{port}",
                      in_link=source, log=str(tmp_path / "live.mcap"), duration_s=8, quiet=True,
                      explicit=set())
    finally:
        done.set()
        th.join(5)
        vehicle.close()
    assert summary["vehicle_param_refused"] == 2
    assert summary["mode_time_s"].get("AIDED", 0) > 10
    records = [m for _, _, m in LogReader(tmp_path / "live.mcap").messages(["/navsvc/vehicle"])]
    assert records[0]["applied"] == {"filter.gps.latency_s": 0.2}
    assert set(records[0]["refused"]) == {"filter.align.mag_declination_rad", "filter.gps.lever_arm_b"}
    why = records[0]["refused"]
    assert why["filter.align.mag_declination_rad"].endswith("= nan: must be finite")
    assert "out of range" in why["filter.gps.lever_arm_b"]
