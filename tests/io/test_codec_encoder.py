"""The encoder's frames as pymavlink reads them."""

import dataclasses
import math

import pytest

from navsvc.io.codec import CodecConfig, Encoder, _utf8_chunks
from navsvc.rotation import euler_to_quat
from navsvc.types import EventKind, FilterStatus, NavEvent, NavMode, NavSolution

from mavref import parse

KEY = bytes(range(32))


def solution(t, mode=NavMode.AIDED, yaw=0.3):
    q = tuple(float(v) for v in euler_to_quat(0.05, -0.02, yaw))
    return NavSolution(t, mode, math.radians(44.8), math.radians(20.4), 120.5, (10.0, -5.0, -20.0),
                       (3.0, 4.0, -0.5), q, (0.5, 0.6, 1.0), (0.1, 0.1, 0.2), (0.01, 0.01, 0.05),
                       (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 100_000)


def status(t, mode=NavMode.AIDED, glitch=False):
    return FilterStatus(t, mode, True, glitch, 0, 0.3, 0.2, 0.1, 0.7, 1.1, 0.15, 1.0, 10, 1, 0)


def test_local_position_ned_at_50_hz_from_400_hz_samples():
    enc = Encoder(CodecConfig())
    frames = [f for k in range(400) for f in enc.solution(solution(1_000_000 + 2500 * k))]
    assert len(frames) == 50  # one second of 400 Hz samples
    msgs = parse(b"".join(frames))
    assert [m.get_type() for m in msgs] == ["LOCAL_POSITION_NED"] * 50
    m = msgs[1]
    assert m.time_boot_ms == 1020 and (m.x, m.y, m.z) == pytest.approx((10.0, -5.0, -20.0))
    assert (m.vx, m.vy, m.vz) == pytest.approx((3.0, 4.0, -0.5))
    assert m.get_srcSystem() == 1 and m.get_srcComponent() == 197
    assert [m.get_seq() for m in msgs[:3]] == [0, 1, 2]


def test_every_sample_with_rate_zero_and_nothing_while_aligning():
    enc = Encoder(CodecConfig(local_position_hz=0.0))
    assert all(len(enc.solution(solution(1000 * k))) == 1 for k in range(1, 20))
    assert enc.solution(solution(30_000, NavMode.ALIGNING)) == []


def test_odometry_and_global_position_int():
    enc = Encoder(CodecConfig(odometry=True, global_position_int=True))
    enc.origin(math.radians(44.8), math.radians(20.4), 100.0, 0)
    sol = solution(2_000_000)
    odo, gpi = parse(b"".join(enc.solution(sol)))[1:]
    assert odo.get_type() == "ODOMETRY" and odo.frame_id == 20 and odo.child_frame_id == 12  # LOCAL_FRD, BODY_FRD
    assert (odo.x, odo.y, odo.z) == pytest.approx(sol.pos_n)
    assert odo.q == pytest.approx(list(sol.quat_nb), abs=1e-6)
    assert odo.pose_covariance[0] == pytest.approx(0.25) and odo.pose_covariance[6] == pytest.approx(0.36)
    speed_b = math.sqrt(odo.vx ** 2 + odo.vy ** 2 + odo.vz ** 2)
    assert speed_b == pytest.approx(math.sqrt(9 + 16 + 0.25), rel=1e-6)  # rotated, same length
    assert odo.estimator_type == 5 and odo.quality == 100
    assert gpi.get_type() == "GLOBAL_POSITION_INT"
    assert gpi.lat == round(44.8e7) and gpi.lon == round(20.4e7) and gpi.alt == 120500
    assert gpi.relative_alt == 20500 and (gpi.vx, gpi.vy, gpi.vz) == (300, 400, -50)
    assert gpi.hdg == round(math.degrees(0.3) * 100)


def test_estimator_status_flags_rate_and_accuracies():
    enc = Encoder(CodecConfig())
    frames = [f for k in range(100) for f in enc.status(status(10_000 * k))]
    assert len(frames) == 5  # 5 Hz over one second
    m = parse(frames[0])[0]
    assert m.flags & 8 and m.flags & 16 and not m.flags & (1024 | 2048)
    assert (m.pos_horiz_ratio, m.vel_ratio, m.pos_vert_ratio) == pytest.approx((0.3, 0.2, 0.1))
    assert (m.pos_horiz_accuracy, m.pos_vert_accuracy) == pytest.approx((0.7, 1.1))
    enc = Encoder(CodecConfig(estimator_status_hz=0.0))
    pred = parse(enc.status(status(0, NavMode.PREDICTION, glitch=True))[0])[0]
    assert pred.flags & 256 and not pred.flags & (8 | 16) and pred.flags & 1024
    # an INS the filter suspects (frequent forced resets): ESTIMATOR_ACCEL_ERROR
    suspect = dataclasses.replace(status(0), ins_suspect=True)
    assert parse(enc.status(suspect)[0])[0].flags & 2048


def test_heartbeat_origin_statustext_ack():
    enc = Encoder(CodecConfig())
    hb = [f for k in range(30) for f in enc.heartbeat(100_000 * k)]
    assert len(hb) == 3
    m = parse(hb[0])[0]
    assert m.type == 18 and m.autopilot == 8 and m.mavlink_version == 3
    o = parse(enc.origin(math.radians(-33.5), math.radians(151.2), 57.25, 5_000_000))[0]
    assert (o.latitude, o.longitude, o.altitude, o.time_usec) == (round(-33.5e7), round(151.2e7), 57250, 5_000_000)
    short = parse(enc.event(NavEvent(6_000_000, EventKind.PREDICTION, "prediction mode"))[0])[0]
    assert (short.text, short.id, short.chunk_seq, short.severity) == ("prediction mode", 0, 0, 4)
    ack = parse(enc.command_ack(512, 0, 255, 190, 6_000_000))[0]
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (512, 0, 255, 190)


@pytest.mark.parametrize("n", [50, 51, 100, 130])
def test_a_long_statustext_goes_in_chunks_that_pymavlink_reads_back(n):
    enc = Encoder(CodecConfig())
    text = ("reset to gps: INS 12.3 m from the fix, heading -5.8 deg; " * 3)[:n]
    frames = enc.event(NavEvent(6_000_000, EventKind.RESET, text))
    msgs = [parse(f)[0] for f in frames]
    if n <= 50:
        assert len(msgs) == 1 and msgs[0].id == 0 and msgs[0].text == text
        return
    assert len({m.id for m in msgs}) == 1 and msgs[0].id != 0
    assert [m.chunk_seq for m in msgs] == list(range(len(msgs)))
    assert "".join(m.text for m in msgs) == text
    assert len(msgs[-1].text) < 50  # the reader knows it has the whole text
    again = [parse(f)[0] for f in enc.event(NavEvent(7_000_000, EventKind.RESET, text))]
    assert again[0].id != msgs[0].id


def test_statustext_chunks_do_not_split_a_character():
    text = "x" + "°" * 40  # 81 bytes: a cut at byte 50 would halve a character
    parts = _utf8_chunks(text, 50)
    assert [len(p) for p in parts] == [49, 32] and "".join(p.decode("utf-8") for p in parts) == text
    assert len(Encoder(CodecConfig()).event(NavEvent(1, EventKind.RESET, text))) == 2


def test_signed_output_verifies_with_pymavlink():
    unix0 = 1_700_000_000_000_000
    enc = Encoder(CodecConfig(signing_key=KEY.hex(), signing_link_id=3), unix_offset_us=unix0)
    frames = enc.solution(solution(1_000_000)) + enc.heartbeat(1_000_000) + enc.status(status(1_000_000))
    assert all(f[2] & 1 for f in frames)
    msgs = parse(b"".join(frames), key=KEY)
    assert [m.get_type() for m in msgs] == ["LOCAL_POSITION_NED", "HEARTBEAT", "ESTIMATOR_STATUS"]
    assert all(m.get_signed() and m.get_link_id() == 3 for m in msgs)
    ts = [int.from_bytes(f[-12:-6], "little") for f in frames]
    assert ts[0] == (unix0 + 1_000_000 - 1_420_070_400_000_000) // 10
    assert ts == sorted(set(ts))  # strictly increasing even within one sample time
    assert parse(b"".join(frames), key=bytes(32)) == []  # another key: pymavlink rejects them


def test_signing_timestamps_without_a_unix_offset_start_at_one_and_increase():
    enc = Encoder(CodecConfig(signing_key=KEY.hex()))
    frames = enc.heartbeat(0) + [enc.origin(0.1, 0.2, 3.0, 5)]
    assert [int.from_bytes(f[-12:-6], "little") for f in frames] == [1, 2]
    enc.unix_offset_us = 1_700_000_000_000_000  # set later by a live service
    (f,) = enc.heartbeat(2_000_000)
    assert int.from_bytes(f[-12:-6], "little") == (1_700_000_002_000_000 - 1_420_070_400_000_000) // 10


def test_odometry_velocity_and_its_covariance_are_in_the_body_frame():
    # GIVEN heading east (yaw 90 deg), moving east at 5 m/s, sigma N 0.1 / E 0.2 m/s
    q = tuple(float(v) for v in euler_to_quat(0.0, 0.0, math.pi / 2))
    sol = NavSolution(1_000_000, NavMode.PREDICTION, 0.7, 0.3, 10.0, (0.0, 0.0, 0.0), (0.0, 5.0, 0.0), q,
                      (1.0, 1.0, 1.0), (0.1, 0.2, 0.3), (0.01, 0.01, 0.01), (0.0, 0.0, 0.0),
                      (0.0, 0.0, 0.0), 2_000_000)
    enc = Encoder(CodecConfig(odometry=True, local_position_hz=0.0))
    odo = parse(enc.solution(sol)[1])[0]
    # THEN forward is east: vx = 5, and its variance is the east one
    assert (odo.vx, odo.vy, odo.vz) == pytest.approx((5.0, 0.0, 0.0), abs=1e-6)
    cov = odo.velocity_covariance  # upper triangle of 6x6: [0]=xx, [6]=yy, [11]=zz
    assert (cov[0], cov[6], cov[11]) == pytest.approx((0.04, 0.01, 0.09), abs=1e-7)
    assert cov[1] == pytest.approx(0.0, abs=1e-7)
    assert math.isnan(odo.rollspeed) and odo.quality == 50  # rates unknown; prediction mode
