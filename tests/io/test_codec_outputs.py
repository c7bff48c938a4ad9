"""Outputs an autopilot can fuse: ODOMETRY frames and reset_counter, GPS_INPUT, the origin repeated,
rates set by a peer."""

import dataclasses
import math

from navsvc.io.codec import CodecConfig, Encoder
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
    assert m.ignore_flags == 2 | 4  # no DOPs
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
