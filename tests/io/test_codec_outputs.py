"""Outputs an autopilot can fuse: ODOMETRY frames and reset_counter, GPS_INPUT, the origin repeated,
rates set by a peer; the attitude a ground station's horizon shows."""

import dataclasses
import math

import pytest

from navsvc.io.codec import CodecConfig, Encoder
from navsvc.rotation import quat_to_euler
from navsvc.types import EventKind, NavEvent, NavMode

from mavref import parse
from test_codec_encoder import solution, status


def test_odometry_frames_for_each_autopilot_and_reset_counter_counts_resets():
    enc = Encoder(CodecConfig(odometry=True))
    odo = parse(b"".join(enc.solution(solution(1_000_000))))[1]
    assert (odo.frame_id, odo.child_frame_id, odo.reset_counter) == (20, 12, 0)  # ArduPilot's only pair
    enc.event(NavEvent(1_010_000, EventKind.RESET, "reset to gps"))
    enc.event(NavEvent(1_015_000, EventKind.GLITCH, "gps glitch"))
    odo = parse(b"".join(enc.solution(solution(1_020_000))))[1]
    assert odo.reset_counter == 1
    enc.status(dataclasses.replace(status(1_030_000), resets=3))  # the filter's own count, if it is ahead
    assert parse(b"".join(enc.solution(solution(1_040_000))))[1].reset_counter == 3
    ned = Encoder(CodecConfig(odometry=True, odometry_frame="local_ned"))
    assert parse(b"".join(ned.solution(solution(1_000_000))))[1].frame_id == 1


def test_gps_input_with_the_filter_accuracies_and_a_fix_type_that_ends():
    enc = Encoder(CodecConfig(gps_input=True, gps_input_max_hacc_m=5.0), unix_offset_us=1_767_225_600_000_000)
    enc.satellites = 12
    frames = [f for k in range(100) for f in enc.solution(solution(1_000_000 + 10_000 * k))]
    gi = [m for m in parse(b"".join(frames)) if m.get_type() == "GPS_INPUT"]
    assert len(gi) == 5  # 5 Hz over one second
    m = gi[0]
    assert m.fix_type == 3 and m.satellites_visible == 12
    assert m.lat == round(44.8e7) and m.lon == round(20.4e7) and m.alt == 120.5
    assert (m.vn, m.ve, m.vd) == (3.0, 4.0, -0.5)
    assert math.isclose(m.horiz_accuracy, math.hypot(0.5, 0.6), rel_tol=1e-6) and m.vert_accuracy == 1.0
    assert m.ignore_flags == 0
    # the DOPs are the accuracies over the UERE (4 m): what an autopilot's HDOP check reads
    assert m.hdop == pytest.approx(math.hypot(0.5, 0.6) / 4.0, rel=1e-6) and m.vdop == pytest.approx(0.25)
    assert m.yaw == 0  # not a receiver heading: ArduPilot would fuse it as one
    assert m.time_week > 2000 and 0 < m.time_week_ms < 604_800_000
    big = dataclasses.replace(solution(3_000_000, NavMode.PREDICTION), pos_sigma_m=(4.0, 4.0, 6.0))
    assert parse(b"".join(enc.solution(big)))[-1].fix_type == 1  # prediction beyond the bound: no fix
    assert enc.solution(solution(3_200_000, NavMode.ALIGNING)) == []


def test_a_peer_sets_our_rates():
    enc = Encoder(CodecConfig())
    assert enc.set_interval("LOCAL_POSITION_NED", 200_000)
    assert sum(len(enc.solution(solution(1_000_000 + 10_000 * k))) for k in range(100)) == 5
    assert enc.set_interval("LOCAL_POSITION_NED", -1)
    assert all(enc.solution(solution(3_000_000 + 10_000 * k)) == [] for k in range(100))
    assert enc.set_interval("LOCAL_POSITION_NED", 0)  # back to the configured 50 Hz
    assert sum(len(enc.solution(solution(5_000_000 + 10_000 * k))) for k in range(100)) == 50
    assert not enc.set_interval("RAW_IMU", 1000)  # not ours


def test_origin_repeated_every_ten_seconds_of_a_run():
    from navsvc.service import Pipeline, load_config, sim_frames

    sent = []
    pipe = Pipeline(load_config(None, ["codec.heartbeat_hz=0.1"]), None, sent.append)
    frames, _ = sim_frames("survey", 1)
    for t, frame in frames:
        pipe.feed(frame)
        if t > 45_000_000:
            break
    origins = [m for m in parse(b"".join(sent)) if m.get_type() == "GPS_GLOBAL_ORIGIN"]
    assert 4 <= len(origins) <= 5
    gaps = {round((b.time_usec - a.time_usec) / 1e6) for a, b in zip(origins[1:], origins[2:])}
    assert gaps == {10}


def test_attitude_at_its_rate_with_the_bias_corrected_rates():
    enc = Encoder(CodecConfig(attitude_hz=10.0, local_position_hz=1.0))
    sol = dataclasses.replace(solution(1_000_000), gyro_bias_b=(0.01, -0.02, 0.005))
    frames = [f for k in range(100) for f in enc.solution(dataclasses.replace(sol, time_us=1_000_000 + 10_000 * k),
                                                          (0.11, 0.18, -0.295))]
    msgs = parse(b"".join(frames))
    att = [m for m in msgs if m.get_type() == "ATTITUDE"]
    quat = [m for m in msgs if m.get_type() == "ATTITUDE_QUATERNION"]
    assert len(att) == len(quat) == 10  # 10 Hz over one second
    roll, pitch, yaw = quat_to_euler(sol.quat_nb)
    assert (att[0].roll, att[0].pitch, att[0].yaw) == pytest.approx((roll, pitch, yaw), abs=1e-6)
    assert (att[0].rollspeed, att[0].pitchspeed, att[0].yawspeed) == pytest.approx((0.1, 0.2, -0.3), abs=1e-6)
    assert (quat[0].q1, quat[0].q2, quat[0].q3, quat[0].q4) == pytest.approx(sol.quat_nb, abs=1e-6)
    assert att[1].time_boot_ms - att[0].time_boot_ms == 100


def test_attitude_off_by_default_yet_answered_and_a_peer_turns_it_on():
    enc = Encoder(CodecConfig())
    assert enc.latest("ATTITUDE") is None  # no solution yet: nothing to answer with
    out = enc.solution(solution(1_000_000), (0.0, 0.0, 0.1))
    assert {m.get_type() for m in parse(b"".join(out))} == {"LOCAL_POSITION_NED"}
    asked = parse(enc.latest("ATTITUDE_QUATERNION"))[0]
    assert asked.get_type() == "ATTITUDE_QUATERNION" and asked.yawspeed == pytest.approx(0.1)
    assert enc.set_interval("ATTITUDE", 500_000)  # 2 Hz
    frames = [f for k in range(100) for f in enc.solution(solution(2_000_000 + 10_000 * k))]
    assert sum(m.get_type() == "ATTITUDE" for m in parse(b"".join(frames))) == 2
    assert enc.set_interval("ATTITUDE_QUATERNION", 0)  # the configured rate: off
    assert not any(m.get_type() == "ATTITUDE" for m in parse(b"".join(enc.solution(solution(4_000_000)))))
