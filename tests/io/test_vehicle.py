"""The live vehicle link: stream requests, the parameter client, answers to peers (a fake
clock and in-memory links; the vehicle's frames made by pymavlink)."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.io.links import MemoryLink
from navsvc.io.vehicle import VehicleClient
from navsvc.service import Pipeline, load_config

from mavref import parse


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def vehicle_frames(*msgs, sysid=1, compid=1):
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out = b""
    for m in msgs:
        out += m.pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return out


def heartbeat(autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA):
    return mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, autopilot, 0, 0, 4, 3)


def raw_imu(t_us):
    return mavlink2.MAVLink_raw_imu_message(t_us, 0, 0, -1000, 0, 0, 0, 200, 0, 400, 0, 0)


def setup(overrides=(), explicit=()):
    config = load_config(None, list(overrides))
    sent_all = []
    pipe = Pipeline(config, None, sent_all.append)
    to_vehicle = []
    clock = Clock()
    client = VehicleClient(pipe, to_vehicle.append, explicit, clock=clock)
    pipe.listener, pipe.hold = client.on_decoded, client.hold
    return pipe, client, clock, to_vehicle, sent_all


def step(client, clock, dt):
    clock.t += dt
    client.poll()


def test_streams_asked_at_the_configured_rates_then_the_old_way_then_a_warning():
    pipe, client, clock, to_vehicle, sent_all = setup(["codec.read_params=false"])
    pipe.feed(vehicle_frames(heartbeat()))
    step(client, clock, 0.05)
    asks = [m for m in parse(b"".join(to_vehicle)) if m.get_type() == "COMMAND_LONG"]
    assert {(int(m.param1), int(m.param2)) for m in asks} == {(27, 5000), (24, 200_000)}  # RAW_IMU 200 Hz, GPS 5 Hz
    assert all((m.target_system, m.target_component) == (1, 1) for m in asks)
    to_vehicle.clear()
    step(client, clock, 1.0)  # no COMMAND_ACK: older firmware's REQUEST_DATA_STREAM as well
    kinds = [m.get_type() for m in parse(b"".join(to_vehicle))]
    assert kinds.count("COMMAND_LONG") == 2 and kinds.count("REQUEST_DATA_STREAM") == 2
    for _ in range(60):
        step(client, clock, 0.1)
    texts = [m.text for m in parse(b"".join(sent_all)) if m.get_type() == "STATUSTEXT"]
    assert any("RAW_IMU 0 Hz, asked 200" in t for t in texts)
    assert "RAW_IMU 0 Hz" in pipe.note and "no IMU data" in pipe.note


def test_stream_at_its_rate_is_not_asked_again():
    pipe, client, clock, to_vehicle, _ = setup(["codec.read_params=false", "codec.request_imu_hz=100",
                                                "codec.request_gps_hz=1"])
    pipe.feed(vehicle_frames(heartbeat()))
    step(client, clock, 0.05)
    ack = mavlink2.MAVLink_command_ack_message(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0, 0, 1, 197)
    pipe.feed(vehicle_frames(ack))
    gps = mavlink2.MAVLink_gps_raw_int_message(0, 3, 448_000_000, 204_000_000, 100_000, 100, 100, 0, 0, 10)
    t_us = 1_000_000
    for k in range(30):  # three wall seconds of 100 Hz IMU, 1 Hz GPS
        frames = [raw_imu(t_us + 10_000 * i) for i in range(10)]
        if k % 10 == 0:
            gps.time_usec = t_us
            frames.append(gps)
        pipe.feed(vehicle_frames(*frames))
        t_us += 100_000
        to_vehicle.clear()
        step(client, clock, 0.1)
    assert [s.ok for s in client.streams] == [True, True]
    assert to_vehicle == []
    assert pipe.note == ""


def test_no_imu_for_two_seconds_says_so_once():
    pipe, client, clock, _, sent_all = setup(["codec.read_params=false"])
    for _ in range(50):
        step(client, clock, 0.1)
    texts = [m.text for m in parse(b"".join(sent_all)) if m.get_type() == "STATUSTEXT"]
    assert texts == ["no IMU data for 2 s"]


def param(name, value, index=0):
    return mavlink2.MAVLink_param_value_message(name.encode(), value, mavlink2.MAV_PARAM_TYPE_REAL32, 1000, index)


def test_parameters_are_asked_held_samples_wait_and_the_filter_gets_them():
    pipe, client, clock, to_vehicle, sent_all = setup(["codec.request_streams=false"],
                                                      explicit={"filter.align.mag_declination_rad"})
    pipe.feed(vehicle_frames(heartbeat()))
    pipe.feed(vehicle_frames(*[raw_imu(1_000_000 + 40_000 * i) for i in range(30)]))
    assert pipe.counts["samples"] == 0  # held back from the filter
    step(client, clock, 0.05)
    asked = {m.param_id for m in parse(b"".join(to_vehicle)) if m.get_type() == "PARAM_REQUEST_READ"}
    assert {"GPS_DELAY_MS", "GPS1_DELAY_MS", "GPS_POS1_X", "INS_POS1_X", "SIM_GPS_DELAY"} <= asked
    assert not any(n.startswith("EKF2_") for n in asked)
    pipe.feed(vehicle_frames(param("GPS_DELAY_MS", 120.0), param("GPS_POS1_X", 0.3), param("INS_POS1_X", 0.1),
                             param("COMPASS_DEC", 0.2)))
    step(client, clock, 1.0)  # the second ask, for the names not answered
    step(client, clock, 0.4)  # then quiet: done
    assert client.params_done
    cfg = pipe.nav.config
    assert cfg.gps.latency_s == pytest.approx(0.12)
    assert cfg.gps.lever_arm_b == pytest.approx((0.2, 0.0, 0.0))
    assert cfg.imu.gyro_bias_sigma == 5e-4  # a 25 Hz IMU, from the held samples
    assert cfg.align.mag_declination_rad == 0.0  # given explicitly: the user's stands
    assert pipe.counts["samples"] == 30  # the held samples, all given to the new filter
    texts = [m.text for m in parse(b"".join(sent_all)) if m.get_type() == "STATUSTEXT"]
    assert "params 4/24: lag 120 ms arm 0.2,0,0 used" in texts


@pytest.mark.parametrize("bad", [("COMPASS_DEC", math.nan), ("GPS_POS1_X", 1e30), ("GPS_DELAY_MS", math.inf),
                                 ("GPS_DELAY_MS", 1e12)])
def test_a_parameter_the_configuration_refuses_is_left_out_counted_and_logged_never_fatal(bad):
    # GIVEN the parameter wait WHEN the vehicle answers one hostile value beside good ones
    pipe, client, clock, _, sent_all = setup(["codec.request_streams=false"])
    pipe.feed(vehicle_frames(heartbeat()))
    pipe.feed(vehicle_frames(*[raw_imu(1_000_000 + 5_000 * i) for i in range(30)]))
    step(client, clock, 0.05)
    good = [("GPS_DELAY_MS", 120.0), ("COMPASS_DEC", 0.2), ("GPS_POS1_X", 0.3)]
    pipe.feed(vehicle_frames(*[param(n, v) for n, v in good if n != bad[0]], param(*bad)))
    step(client, clock, 1.0)
    step(client, clock, 0.4)
    # THEN the others are used, the refused one is counted, and the filter runs on the held samples
    assert client.params_done and pipe.counts["vehicle_param_refused"] == 1
    cfg = pipe.nav.config
    told = {"GPS_DELAY_MS": cfg.gps.latency_s == pytest.approx(0.12),
            "COMPASS_DEC": cfg.align.mag_declination_rad == pytest.approx(0.2),
            "GPS_POS1_X": cfg.gps.lever_arm_b == pytest.approx((0.3, 0.0, 0.0))}
    assert all(ok for name, ok in told.items() if name != bad[0]), told
    assert not told[bad[0]]
    assert pipe.counts["samples"] == 30
    # (and the IMU's delay of an ArduPilot's default filter, which the HEARTBEAT implies)
    assert len(client.applied) == 3 and "filter.imu.delay_s" in client.applied
    texts = [m.text for m in parse(b"".join(sent_all)) if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("params 3/24") and t.endswith(" used") for t in texts), texts
    assert any(t.startswith("params: 1 refused, ") for t in texts), texts
    assert pipe.summary()["vehicle_param_refused"] == 1


def test_px4_is_asked_its_own_names_and_no_autopilot_means_no_wait():
    pipe, client, clock, to_vehicle, _ = setup(["codec.request_streams=false"])
    pipe.feed(vehicle_frames(heartbeat(mavlink2.MAV_AUTOPILOT_PX4)))
    step(client, clock, 0.05)
    asked = {m.param_id for m in parse(b"".join(to_vehicle)) if m.get_type() == "PARAM_REQUEST_READ"}
    assert asked == {"EKF2_GPS_DELAY", "EKF2_MAG_DECL", *(f"EKF2_{w}_POS_{a}" for w in ("GPS", "IMU") for a in "XYZ")}
    pipe2, client2, clock2, _, _ = setup()
    step(client2, clock2, 10.0)  # a link silent for a while: nothing to wait for yet
    assert not client2.params_done
    pipe2.feed(vehicle_frames(raw_imu(1_000_000)))
    assert pipe2.counts["samples"] == 0
    step(client2, clock2, 2.9)
    assert not client2.params_done
    step(client2, clock2, 0.2)  # 3 s of samples and no autopilot heard: no more waiting
    assert client2.params_done and pipe2.counts["samples"] == 1


def request(command, p1, p2=0.0, target=(1, 197)):
    return mavlink2.MAVLink_command_long_message(*target, command, 0, float(p1), float(p2), 0, 0, 0, 0, 0)


def test_peer_requests_answered_on_their_link():
    pipe, client, clock, _, _ = setup(["codec.read_params=false"])
    gcs = MemoryLink(name="gcs")
    frames = vehicle_frames(request(mavlink2.MAV_CMD_REQUEST_MESSAGE, 49), sysid=255, compid=190)
    client.peer_frames(frames, gcs)
    ack = parse(b"".join(gcs.sent))
    assert [(m.get_type(), m.result) for m in ack] == [("COMMAND_ACK", 1)]  # no origin yet: try again later
    pipe.nav.origin = (math.radians(44.8), math.radians(20.4), 100.0)
    gcs.sent.clear()
    client.peer_frames(frames, gcs)
    ack, origin = parse(b"".join(gcs.sent))
    assert ack.result == 0 and ack.target_system == 255 and origin.get_type() == "GPS_GLOBAL_ORIGIN"
    assert origin.latitude == 448_000_000
    gcs.sent.clear()
    client.peer_frames(vehicle_frames(request(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 100_000), sysid=255), gcs)
    assert parse(b"".join(gcs.sent))[0].result == 0
    assert pipe.encoder._pos_rate.period_us == 100_000  # LOCAL_POSITION_NED at 10 Hz now
    gcs.sent.clear()
    client.peer_frames(vehicle_frames(request(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148), sysid=255), gcs)
    assert parse(b"".join(gcs.sent))[0].result == mavlink2.MAV_RESULT_UNSUPPORTED
    gcs.sent.clear()  # asked of every component, for a message we do not send: the autopilot's to answer
    client.peer_frames(vehicle_frames(request(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148, target=(1, 0)),
                                      sysid=255), gcs)
    assert gcs.sent == []


def test_samples_held_when_the_link_ends_still_reach_the_filter():
    pipe, client, clock, _, _ = setup(["codec.request_streams=false"])
    pipe.feed(vehicle_frames(heartbeat(), *[raw_imu(1_000_000 + 40_000 * i) for i in range(10)]))
    step(client, clock, 0.05)
    assert pipe.counts["samples"] == 0
    client.finish()
    assert client.params_done and pipe.counts["samples"] == 10


POS_OFF = (mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 32, -1)  # LOCAL_POSITION_NED off


def _results(link):
    return [(m.command, m.result) for m in parse(b"".join(link.sent)) if m.get_type() == "COMMAND_ACK"]


def test_an_unsigned_stranger_on_the_vehicle_link_cannot_switch_the_outputs_off():
    # GIVEN a run whose vehicle (sysid 1, an autopilot) is heard on its link
    pipe, client, clock, to_vehicle, _ = setup(["codec.read_params=false", "codec.request_streams=false"])
    pipe.feed(vehicle_frames(heartbeat()))
    period = pipe.encoder._pos_rate.period_us
    # WHEN sysid 255 asks there for LOCAL_POSITION_NED and HEARTBEAT off
    pipe.feed(vehicle_frames(request(*POS_OFF), request(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, -1), sysid=255))
    # THEN both are DENIED, counted, and the rates stand
    acks = [(m.command, m.result) for m in parse(b"".join(to_vehicle)) if m.get_type() == "COMMAND_ACK"]
    assert acks == [(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAV_RESULT_DENIED)] * 2
    assert pipe.counts["stream_control_refused"] == 2 and pipe.encoder._pos_rate.period_us == period
    # AND the vehicle itself may: its request is ACCEPTED
    pipe.feed(vehicle_frames(request(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 100_000)))
    assert pipe.encoder._pos_rate.period_us == 100_000


@pytest.mark.parametrize("mode,vehicle_ok,gcs_ok", [("vehicle", True, False), ("outputs", False, True),
                                                    ("nobody", False, False), ("anyone", True, True)])
def test_who_may_change_the_outputs_is_configurable(mode, vehicle_ok, gcs_ok):
    pipe, client, clock, to_vehicle, _ = setup(["codec.read_params=false", "codec.request_streams=false",
                                                f"codec.stream_control={mode}"])
    pipe.feed(vehicle_frames(heartbeat()))
    pipe.feed(vehicle_frames(request(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 100_000)))
    assert (pipe.encoder._pos_rate.period_us == 100_000) == vehicle_ok
    gcs = MemoryLink(name="gcs")
    client.peer_frames(vehicle_frames(request(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 50_000), sysid=255), gcs)
    assert (pipe.encoder._pos_rate.period_us == 50_000) == gcs_ok
    assert _results(gcs)[0][1] == (mavlink2.MAV_RESULT_ACCEPTED if gcs_ok else mavlink2.MAV_RESULT_DENIED)


def test_with_signing_only_signed_senders_change_the_outputs():
    from navsvc.io.codec import CodecConfig, Encoder
    key = "ab" * 32
    pipe, client, clock, _, _ = setup(["codec.read_params=false", "codec.request_streams=false",
                                       f"codec.signing_key={key}", "codec.accept_unsigned=true"])
    gcs = MemoryLink(name="gcs")
    client.peer_frames(vehicle_frames(request(*POS_OFF), sysid=255), gcs)  # unsigned
    signed = Encoder(CodecConfig(own_sysid=255, own_compid=190, signing_key=key))
    client.peer_frames(signed.pack_fields("COMMAND_LONG", 1_000_000, target_system=1, target_component=197,
                                          command=mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, param1=32.0,
                                          param2=100_000.0), gcs)
    assert [r for _, r in _results(gcs)] == [mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_ACCEPTED]
    assert pipe.encoder._pos_rate.period_us == 100_000


def test_every_command_addressed_to_us_gets_an_ack():
    # GIVEN commands we do not carry out: reboot, mode, calibration, set home (LONG and INT),
    # and one for the autopilot (component 1) and one for every component
    pipe, client, clock, _, _ = setup(["codec.read_params=false"])
    gcs = MemoryLink(name="gcs")
    cmds = (mavlink2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, mavlink2.MAV_CMD_DO_SET_MODE,
            mavlink2.MAV_CMD_PREFLIGHT_CALIBRATION, mavlink2.MAV_CMD_DO_SET_HOME)
    msgs = [request(c, 1) for c in cmds]
    msgs += [mavlink2.MAVLink_command_int_message(1, 197, 0, c, 0, 0, 1, 0, 0, 0, 0, 0, 0) for c in cmds]
    msgs += [request(mavlink2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, target=(1, 1)),
             request(mavlink2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, target=(1, 0))]
    client.peer_frames(vehicle_frames(*msgs, sysid=255, compid=190), gcs)
    # THEN each of ours is answered UNSUPPORTED, the others not at all
    assert _results(gcs) == [(c, mavlink2.MAV_RESULT_UNSUPPORTED) for c in cmds] * 2
