"""``navsvc sim --from``: a recorded flight as the MAVLink a live vehicle sends (the shared
ArduPilot and PX4 logs), and a PX4 one played into ``navsvc run`` over loopback UDP."""

import math
import threading

import pytest

from navsvc.errors import InputError
from navsvc.io.codec import decode_message
from navsvc.io.links import MavlinkLink
from navsvc.io.timeline import UNIX_MIN_US
from navsvc.io.ulog import open_ulog
from navsvc.service import load_config, run
from sitl.autopilot import Autopilot, play
from sitl.fromlog import load_flight
from navsvc.bench.real import data_folder

DATA = data_folder()
ULOG = DATA / "px4-sitl" / "sample_px4_events.ulg"
BIN = DATA / "ardupilot-sitl" / "00000003.BIN"
needs = pytest.mark.skipif(not (ULOG.exists() and BIN.exists()), reason=f"shared logs not at {DATA}")


@needs
def test_a_ulog_plays_as_px4_sends_it_on_boot_time():
    # GIVEN the PX4 ULog (its samples on UNIX time, as the importer gives them)
    flight = load_flight(ULOG)
    names = {n for _, n, _ in flight.frames}
    # THEN HIGHRES_IMU (PX4's own), GPS_RAW_INT and SYSTEM_TIME go out, every time on boot time,
    # and SYSTEM_TIME ties it to the log's UNIX time
    assert {"HIGHRES_IMU", "GPS_RAW_INT", "SYSTEM_TIME"} <= names and "RAW_IMU" not in names
    assert all(0 < t < UNIX_MIN_US for t, _, _ in flight.frames)
    first_unix = next(open_ulog(ULOG).samples()).time_us
    st = decode_message(next(f for _, n, f in flight.frames if n == "SYSTEM_TIME"))
    assert st.time_unix_usec - st.time_boot_ms * 1000 == pytest.approx(first_unix - 1_000_000, abs=1000)
    assert flight.params["EKF2_GPS_DELAY"] == pytest.approx(110.0)


@needs
def test_a_bin_plays_raw_imu_by_default_and_other_files_are_refused(tmp_path):
    names = {n for _, n, _ in load_flight(BIN).frames}
    assert "RAW_IMU" in names and "HIGHRES_IMU" not in names
    assert "HIGHRES_IMU" in {n for _, n, _ in load_flight(BIN, imu="highres").frames}
    other = tmp_path / "flight.csv"
    other.write_text("1,2\n")
    with pytest.raises(InputError, match=r"plays \.BIN, \.ulg and \.tlog"):
        load_flight(other)


@needs
def test_navsvc_runs_on_a_played_px4_flight_and_takes_its_gps_lag(tmp_path):
    # GIVEN the ULog played as a PX4 vehicle at 8x over loopback UDP
    source = MavlinkLink("udpin:127.0.0.1:0")
    port = source.local_port
    flight = load_flight(ULOG)
    ap = Autopilot(flight.params, "px4")
    done = threading.Event()
    vehicle = MavlinkLink(f"udpout:127.0.0.1:{port}")
    th = threading.Thread(target=lambda: play(flight, vehicle, ap, speed=8.0, stop=done.is_set), daemon=True)
    th.start()
    try:
        # WHEN navsvc runs on it with no settings
        summary = run(load_config(None, []), source=f"udpin:127.0.0.1:{port}", in_link=source,
                      log=str(tmp_path / "px4.mcap"), duration_s=25, quiet=True, explicit=set())
    finally:
        done.set()
        th.join(5)
        vehicle.close()
    # THEN it read EKF2_GPS_DELAY (110 ms) and used it, and navigated aided
    from navsvc.io.mcapread import LogReader
    rec = next(m for _, _, m in LogReader(tmp_path / "px4.mcap").messages(["/navsvc/vehicle"]))
    assert rec["applied"]["filter.gps.latency_s"] == pytest.approx(0.11)
    # and EKF2_MAG_DECL (3.323 deg), as a replay of the log takes it
    assert rec["applied"]["filter.align.mag_declination_rad"] == pytest.approx(math.radians(3.323), abs=1e-5)
    assert summary["mode_time_s"].get("AIDED", 0) > 10 and summary["fixes"]["accepted"] > 50
