"""The played flight's autopilot: parameters, message intervals, REQUEST_MESSAGE, and the IMU only
when asked (as ArduPilot)."""

from pymavlink.dialects.v20 import common as mavlink2

from sitl.autopilot import Autopilot


def parse(data):
    m = mavlink2.MAVLink(None)
    return [x for x in (m.parse_buffer(bytes(data)) or []) if x.get_type() != "BAD_DATA"]


def gcs(*msgs):
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    out = b""
    for m in msgs:
        out += m.pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return out


def command(cmd, p1, p2=0.0):
    return mavlink2.MAVLink_command_long_message(1, 1, cmd, 0, float(p1), float(p2), 0, 0, 0, 0, 0)


def test_parameters_by_name_index_and_list_unknown_names_unanswered():
    ap = Autopilot({"GPS_DELAY_MS": 120.0, "COMPASS_DEC": 0.2}, "ardupilot")
    by_name = parse(b"".join(ap.handle(gcs(mavlink2.MAVLink_param_request_read_message(1, 1, b"GPS_DELAY_MS", -1)))))
    assert [(m.param_id, m.param_value, m.param_index, m.param_count) for m in by_name] == [("GPS_DELAY_MS", 120.0, 1, 2)]
    assert ap.handle(gcs(mavlink2.MAVLink_param_request_read_message(1, 1, b"NO_SUCH", -1))) == []
    by_index = parse(b"".join(ap.handle(gcs(mavlink2.MAVLink_param_request_read_message(1, 1, b"", 0)))))
    assert by_index[0].param_id == "COMPASS_DEC"
    assert len(ap.handle(gcs(mavlink2.MAVLink_param_request_list_message(1, 1)))) == 2
    assert ap.handle(gcs(mavlink2.MAVLink_param_request_read_message(2, 1, b"GPS_DELAY_MS", -1))) == []  # not us


def test_ardupilot_streams_no_imu_until_asked_then_at_the_rate_asked():
    ap = Autopilot({}, "ardupilot")
    assert not ap.imu_asked and not ap.wants("RAW_IMU", 0) and ap.wants("GPS_RAW_INT", 0)
    ack = parse(b"".join(ap.handle(gcs(command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 27, 20_000)))))
    assert (ack[0].get_type(), ack[0].result, ack[0].target_system) == ("COMMAND_ACK", 0, 255)
    sent = [t for t in range(0, 1_000_000, 2_500) if ap.wants("RAW_IMU", t)]  # a 400 Hz log asked at 50 Hz
    assert len(sent) == 50
    ap.handle(gcs(command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 27, -1)))
    assert not ap.wants("RAW_IMU", 2_000_000)
    ap.handle(gcs(mavlink2.MAVLink_request_data_stream_message(1, 1, mavlink2.MAV_DATA_STREAM_RAW_SENSORS, 10, 1)))
    assert ap.imu_asked and ap.intervals["RAW_IMU"] == 100_000
    assert Autopilot({}, "px4").wants("HIGHRES_IMU", 0)


def test_a_rate_between_the_logs_is_kept_on_average_as_a_stream_scheduler_keeps_it():
    # GIVEN a PX4 log's IMU at 250 Hz (every 4 ms) asked for at 200 Hz (5 ms, between two of its periods)
    ap = Autopilot({}, "px4")
    ap.handle(gcs(command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 105, 5_000)))
    sent = [t for t in range(0, 1_000_000, 4_000) if ap.wants("HIGHRES_IMU", t)]
    # THEN 200 a second go out (from the last one sent, every second frame would: 125 Hz)
    assert len(sent) == 200
    assert max(b - a for a, b in zip(sent, sent[1:])) == 8_000
    # and after a gap in the log the schedule starts again at the next frame (no burst to catch up)
    after = [t for t in range(3_000_000, 3_100_000, 4_000) if ap.wants("HIGHRES_IMU", t)]
    assert len(after) == 20 and after[0] == 3_000_000
    # and a rate asked again starts at once, not when the slower rate's next frame would have been due
    ap.handle(gcs(command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 105, 250_000)))
    assert ap.wants("HIGHRES_IMU", 4_000_000) and not ap.wants("HIGHRES_IMU", 4_004_000)
    ap.handle(gcs(command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 105, 5_000)))
    assert ap.wants("HIGHRES_IMU", 4_008_000)


def test_request_message_autopilot_version():
    ap = Autopilot({}, "px4")
    ack, version = parse(b"".join(ap.handle(gcs(command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148)))))
    assert ack.result == 0 and version.get_type() == "AUTOPILOT_VERSION"
    assert version.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    hb = parse(ap.heartbeat())[0]
    assert hb.autopilot == mavlink2.MAV_AUTOPILOT_PX4
    assert parse(b"".join(ap.handle(gcs(command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 30)))))[0].result == \
        mavlink2.MAV_RESULT_UNSUPPORTED
