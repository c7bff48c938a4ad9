"""The decoder against pymavlink, field by field, on random messages."""

import math
import random

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.io.codec import CodecConfig, Decoder
from navsvc.types import GnssFix, ImuSample, TruthSample

from mavref import gps_input, gps_raw_int, highres_imu, mav, parse, raw_imu, scaled_imu, sim_state, v1_frame

G = 9.80665
DEG = math.pi / 180


def decode_one(frame, cfg=None):
    out = Decoder(cfg or CodecConfig()).feed(frame)
    assert len(out) == 1
    return out[0]


def test_raw_imu_field_by_field_random():
    rng = random.Random(1)
    m = mav()
    dec = Decoder(CodecConfig(imu_sensor_id=-1))
    for k in range(300):
        msg = raw_imu(rng, 1_000_000 + 2500 * k)
        msg.id = 0  # one sensor, so every sample is selected
        frame = msg.pack(m)
        (ref,) = parse(frame)
        (d,) = dec.feed(frame)
        s = d.sample
        assert isinstance(s, ImuSample) and d.msg_type == "RAW_IMU" and d.frame == frame
        assert s.accel_b == pytest.approx((ref.xacc * G * 1e-3, ref.yacc * G * 1e-3, ref.zacc * G * 1e-3))
        assert s.gyro_b == pytest.approx((ref.xgyro * 1e-3, ref.ygyro * 1e-3, ref.zgyro * 1e-3))
        if (ref.xmag, ref.ymag, ref.zmag) == (0, 0, 0):
            assert s.mag_b is None
        else:
            assert s.mag_b == pytest.approx((ref.xmag * 1e-3, ref.ymag * 1e-3, ref.zmag * 1e-3))
        assert s.time_us == ref.time_usec  # the first clock keeps its own numbers
        assert (d.sysid, d.compid) == (1, 1)
    assert dec.counts["RAW_IMU"] == 300


def test_raw_imu_scale_is_configurable():
    msg = raw_imu(random.Random(2), 10)
    cfg = CodecConfig(raw_imu_accel_scale=1e-3, raw_imu_gyro_scale=2e-3)
    s = decode_one(msg.pack(mav()), cfg).sample
    assert s.accel_b == pytest.approx((msg.xacc * 1e-3, msg.yacc * 1e-3, msg.zacc * 1e-3))
    assert s.gyro_b == pytest.approx((msg.xgyro * 2e-3, msg.ygyro * 2e-3, msg.zgyro * 2e-3))


def test_scaled_imu_field_by_field():
    rng = random.Random(3)
    dec = Decoder()
    for k in range(100):
        frame = scaled_imu(rng, 1000 + 5 * k).pack(mav())
        (ref,) = parse(frame)
        s = dec.feed(frame)[0].sample
        assert s.time_us == ref.time_boot_ms * 1000
        assert s.accel_b == pytest.approx((ref.xacc * G * 1e-3, ref.yacc * G * 1e-3, ref.zacc * G * 1e-3))
        assert s.gyro_b == pytest.approx((ref.xgyro * 1e-3, ref.ygyro * 1e-3, ref.zgyro * 1e-3))


def test_highres_imu_field_by_field_and_fields_updated():
    rng = random.Random(4)
    dec = Decoder(CodecConfig(max_accel_m_s2=1000.0))
    for k in range(100):
        msg = highres_imu(rng, 5_000_000 + 1000 * k, rng.choice([0x1FFF, 0x3F, 0x1C0 | 0x3F]))
        msg.id = 0
        frame = msg.pack(mav())
        (ref,) = parse(frame)
        s = dec.feed(frame)[0].sample
        assert s.accel_b == pytest.approx((ref.xacc, ref.yacc, ref.zacc), rel=1e-6)
        assert s.gyro_b == pytest.approx((ref.xgyro, ref.ygyro, ref.zgyro), rel=1e-6)
        if ref.fields_updated & 0x1C0 == 0x1C0:
            assert s.mag_b == pytest.approx((ref.xmag, ref.ymag, ref.zmag), rel=1e-6)
        else:
            assert s.mag_b is None
    # accel not updated: the frame is delivered without a sample
    msg = highres_imu(rng, 9_000_000, 0x38)
    (d,) = dec.feed(msg.pack(mav()))
    assert d.sample is None and dec.counts["partial:HIGHRES_IMU"] == 1


def expected_gps_raw_int(ref, uere=4.0):
    vel_ne = None
    if ref.vel != 65535:
        if ref.cog != 65535:
            c = ref.cog * 0.01 * DEG
            vel_ne = (ref.vel * 0.01 * math.cos(c), ref.vel * 0.01 * math.sin(c))
        elif ref.vel == 0:
            vel_ne = (0.0, 0.0)
    known = lambda dop: dop not in (0, 65535)  # noqa: E731
    h = ref.h_acc / 1000 if ref.h_acc else (ref.eph / 100 * uere if known(ref.eph) else None)
    v = ref.v_acc / 1000 if ref.v_acc else (ref.epv / 100 * uere if known(ref.epv) else None)
    from_dop = (not ref.h_acc and known(ref.eph)) or (not ref.v_acc and known(ref.epv))
    yaw = None if ref.yaw in (0, 65535) else (ref.yaw % 36000) * 0.01 * DEG
    return vel_ne, h, v, from_dop, yaw


@pytest.mark.parametrize("ext", [True, False])
def test_gps_raw_int_field_by_field_random(ext):
    rng = random.Random(5 + ext)
    dec = Decoder()
    truncated = 0
    for k in range(300):
        frame = gps_raw_int(rng, 2_000_000 + 200_000 * k, ext).pack(mav())
        truncated += frame[1] <= 30  # the base payload (or less): no extension bytes on the wire
        (ref,) = parse(frame)
        (d,) = dec.feed(frame)
        s = d.sample
        assert isinstance(s, GnssFix)
        vel_ne, h, v, from_dop, yaw = expected_gps_raw_int(ref)
        assert s.time_us == ref.time_usec and s.fix_type == ref.fix_type
        assert s.lat_rad == pytest.approx(ref.lat * 1e-7 * DEG, abs=1e-12)
        assert s.lon_rad == pytest.approx(ref.lon * 1e-7 * DEG, abs=1e-12)
        assert s.alt_m == pytest.approx(ref.alt * 1e-3)
        assert s.vel_ne == (None if vel_ne is None else pytest.approx(vel_ne))
        assert s.vel_d is None
        assert s.h_acc_m == (None if h is None else pytest.approx(h))
        assert s.v_acc_m == (None if v is None else pytest.approx(v))
        assert s.vel_acc_m_s == (pytest.approx(ref.vel_acc / 1000) if ref.vel_acc else None)
        assert s.acc_from_dop == from_dop
        assert s.yaw_rad == (None if yaw is None else pytest.approx(yaw))
        assert s.satellites == (None if ref.satellites_visible == 255 else ref.satellites_visible)
    assert dec.counts["GPS_RAW_INT"] == 300
    if not ext:  # zero extensions: pymavlink sends them truncated away, and they decode as absent
        assert truncated == 300


def test_gps_input_field_by_field_random_with_ignore_flags():
    rng = random.Random(7)
    dec = Decoder()
    seen = 0
    for k in range(300):
        msg = gps_input(rng, 3_000_000 + 100_000 * k)
        msg.gps_id = 0
        frame = msg.pack(mav())
        (ref,) = parse(frame)
        out = dec.feed(frame)
        ign = ref.ignore_flags
        if ign & 1:  # altitude ignored: no usable fix
            assert out == []
            continue
        seen += 1
        s = out[0].sample
        assert s.time_us == ref.time_usec and s.sensor_id == ref.gps_id
        assert s.alt_m == pytest.approx(ref.alt)
        assert s.vel_ne == (None if ign & 8 else pytest.approx((ref.vn, ref.ve)))
        assert s.vel_d == (None if ign & 16 else pytest.approx(ref.vd))
        h = ref.horiz_accuracy if not ign & 64 and ref.horiz_accuracy > 0 else (
            ref.hdop * 4.0 if not ign & 2 and ref.hdop > 0 else None)
        v = ref.vert_accuracy if not ign & 128 and ref.vert_accuracy > 0 else (
            ref.vdop * 4.0 if not ign & 4 and ref.vdop > 0 else None)
        assert s.h_acc_m == (None if h is None else pytest.approx(h))
        assert s.v_acc_m == (None if v is None else pytest.approx(v))
        sa = ref.speed_accuracy if not ign & 32 and ref.speed_accuracy > 0 else None
        assert s.vel_acc_m_s == (None if sa is None else pytest.approx(sa))
    assert seen > 100 and dec.counts["no_altitude:GPS_INPUT"] == 300 - seen


def test_sim_state_is_truth():
    rng = random.Random(8)
    dec = Decoder()
    dec.feed(raw_imu(rng, 7_000_000).pack(mav()))
    frame = sim_state(rng).pack(mav())
    (ref,) = parse(frame)
    s = dec.feed(frame)[0].sample
    assert isinstance(s, TruthSample)
    assert s.time_us == 7_000_000  # no timestamp of its own: the latest service time
    assert s.lat_rad == pytest.approx(ref.lat_int * 1e-7 * DEG)
    assert s.lon_rad == pytest.approx(ref.lon_int * 1e-7 * DEG)
    assert s.vel_n == pytest.approx((ref.vn, ref.ve, ref.vd))
    assert s.quat_nb == pytest.approx((ref.q1, ref.q2, ref.q3, ref.q4))


def _truth_at(lat_deg, lon_deg, alt_m=100.0, vn=20.0):
    return mavlink2.MAVLink_sim_state_message(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0,
                                              lat_deg, lon_deg, alt_m, 0.0, 0.0, vn, 0.0, 0.0,
                                              round(lat_deg * 1e7), round(lon_deg * 1e7))


def test_a_truth_sample_that_cannot_follow_the_last_is_dropped_unless_the_next_confirms_it():
    # GIVEN truth at 10 Hz of a vehicle flying north at 20 m/s (2 m per sample)
    rng = random.Random(10)
    m, dec = mav(), Decoder()
    lats = [44.8 + k * 2.0 / 111_320 for k in range(12)]
    out = []
    for k, lat in enumerate(lats):
        dec.feed(raw_imu(rng, 1_000_000 + 100_000 * k).pack(m))
        # WHEN one sample is corrupt (2,000 km off), and later the vehicle is moved 5 km for good
        lat = 26.8 if k == 4 else lat + (5000 / 111_320 if k >= 8 else 0.0)
        out += [d.sample for d in dec.feed(_truth_at(lat, 20.4).pack(m)) if isinstance(d.sample, TruthSample)]
    # THEN the corrupt one and the first after the move are dropped and counted; the second after
    # the move confirms it and the rest follow
    assert len(out) == 10 and dec.counts["implausible:SIM_STATE"] == 2
    assert "implausible:SIM_STATE" in dec.rejected()
    assert out[-1].lat_rad == pytest.approx(math.radians(lats[-1] + 5000 / 111_320))


def test_mavlink1_frames_without_extensions():
    rng = random.Random(9)
    dec = Decoder()
    imu = raw_imu(rng, 1_000_000)
    imu.id = 0
    (d,) = dec.feed(v1_frame(imu, 26))
    assert d.frame[0] == 0xFE
    assert d.sample.accel_b == pytest.approx((imu.xacc * G * 1e-3, imu.yacc * G * 1e-3, imu.zacc * G * 1e-3))
    gps = gps_raw_int(rng, 2_000_000)
    (d,) = dec.feed(v1_frame(gps, 30))
    s = d.sample
    assert s.lat_rad == pytest.approx(gps.lat * 1e-7 * DEG)
    assert s.h_acc_m == (None if gps.eph in (0, 65535) else pytest.approx(gps.eph / 100 * 4.0))  # no h_acc in v1
    assert s.vel_acc_m_s is None and s.yaw_rad is None


def test_any_chunking_gives_the_same_frames():
    rng = random.Random(10)
    m = mav()
    stream = b"".join(raw_imu(rng, 1_000_000 + 2500 * k).pack(m) for k in range(50))
    whole = [d.frame for d in Decoder().feed(stream)]
    dec = Decoder()
    pieces, i = [], 0
    while i < len(stream):
        n = rng.randint(1, 40)
        pieces += dec.feed(stream[i:i + n])
        i += n
    assert [d.frame for d in pieces] == whole and len(whole) == 50


def test_links_have_their_own_buffers():
    rng = random.Random(11)
    a = raw_imu(rng, 1_000_000).pack(mav())
    b = gps_raw_int(rng, 1_000_000).pack(mav())
    dec = Decoder()
    assert dec.feed(a[:10], "x") == [] and dec.feed(b[:7], "y") == []
    assert [d.msg_type for d in dec.feed(a[10:], "x")] == ["RAW_IMU"]
    assert [d.msg_type for d in dec.feed(b[7:], "y")] == ["GPS_RAW_INT"]


def test_other_messages_pass_with_pymavlink_object():
    frame = mav(255, 190).heartbeat_encode(6, 8, 0, 0, 4).pack(mav(255, 190))
    (d,) = Decoder().feed(frame)
    assert d.msg_type == "HEARTBEAT" and d.sample is None and (d.sysid, d.compid) == (255, 190)
    msg = d.message()
    assert msg.get_type() == "HEARTBEAT" and msg.type == 6 and msg.system_status == 4
    assert d.fields()["autopilot"] == 8 and "mavpackettype" not in d.fields()


def test_origin_request_is_flagged():
    gcs = mav(255, 190)
    frame = gcs.command_long_encode(1, 197, 512, 0, 49, 0, 0, 0, 0, 0, 0).pack(gcs)
    (d,) = Decoder().feed(frame)
    assert d.request == "GPS_GLOBAL_ORIGIN"
    other = gcs.command_long_encode(1, 1, 512, 0, 49, 0, 0, 0, 0, 0, 0).pack(gcs)  # to the autopilot
    assert Decoder().feed(other)[0].request is None
    not_origin = gcs.command_long_encode(0, 0, 512, 0, 33, 0, 0, 0, 0, 0, 0).pack(gcs)
    assert Decoder().feed(not_origin)[0].request is None


def test_hil_state_quaternion_is_truth():
    from pymavlink.dialects.v20 import common as mavlink2
    m = mav()
    msg = mavlink2.MAVLink_hil_state_quaternion_message(
        4_000_000, [0.9, 0.1, -0.2, 0.3], 0.1, 0.2, 0.3, 447_000_000, 204_000_000, 120_500,
        1234, -567, 89, 0, 0, 10, 20, -1000)
    s = Decoder().feed(msg.pack(m))[0].sample
    assert isinstance(s, TruthSample) and s.time_us == 4_000_000
    assert s.lat_rad == pytest.approx(44.7 * DEG) and s.alt_m == pytest.approx(120.5)
    assert s.vel_n == pytest.approx((12.34, -5.67, 0.89))
    assert s.quat_nb == pytest.approx((0.9, 0.1, -0.2, 0.3), abs=1e-7)


def test_scaled_imu2_imu3_and_gps2_raw_are_further_sensors():
    from pymavlink.dialects.v20 import common as mavlink2
    rng = random.Random(12)
    m = mav()
    base = scaled_imu(rng, 5000)
    args = (base.time_boot_ms, base.xacc, base.yacc, base.zacc, base.xgyro, base.ygyro, base.zgyro,
            base.xmag, base.ymag, base.zmag, base.temperature)
    imu2 = mavlink2.MAVLink_scaled_imu2_message(*args).pack(m)
    imu3 = mavlink2.MAVLink_scaled_imu3_message(*args).pack(m)
    s = decode_one(imu2, CodecConfig(imu_stream="SCALED_IMU2")).sample
    assert s.sensor_id == 1 and s.time_us == 5_000_000
    assert s.accel_b == pytest.approx((base.xacc * G * 1e-3, base.yacc * G * 1e-3, base.zacc * G * 1e-3))
    assert decode_one(imu3, CodecConfig(imu_stream="SCALED_IMU3")).sample.sensor_id == 2
    dec = Decoder()  # auto: the first heard is used, the other given for the filter's lanes
    assert dec.feed(imu2)[0].sample.sensor_id == 1 and dec.feed(imu3)[0].sample.sensor_id == 2
    assert dec.imu_sensor == 1
    one = Decoder(CodecConfig(imu_instances=1))  # one instance only: the other is not given, counted
    assert one.feed(imu2)[0].sample.sensor_id == 1 and one.feed(imu3)[0].sample is None
    assert one.counts["unselected:SCALED_IMU3"] == 1
    g = gps_raw_int(rng, 7_000_000)
    gps2 = mavlink2.MAVLink_gps2_raw_message(
        g.time_usec, g.fix_type, g.lat, g.lon, g.alt, g.eph, g.epv, g.vel, g.cog, g.satellites_visible,
        3, 100, g.yaw, g.alt_ellipsoid, g.h_acc, g.v_acc, g.vel_acc, g.hdg_acc).pack(m)
    f2 = decode_one(gps2).sample
    f1 = decode_one(g.pack(m)).sample
    assert f2.sensor_id == 1 and f1.sensor_id == 0
    assert (f2.lat_rad, f2.alt_m, f2.vel_ne, f2.h_acc_m, f2.yaw_rad) == (
        f1.lat_rad, f1.alt_m, f1.vel_ne, f1.h_acc_m, f1.yaw_rad)


def test_a_longer_payload_from_a_newer_dialect_still_decodes():
    # extension fields we do not know yet: the known part decodes, the rest is ignored
    import struct
    from pymavlink.generator.mavcrc import x25crc
    msg = raw_imu(random.Random(13), 3_000_000)
    msg.id, msg.temperature = 0, 1
    frame = msg.pack(mav())
    payload = frame[10:-2] + b"\x07\x08"
    hdr = bytes((0xFD, len(payload))) + frame[2:10]
    crc = x25crc(hdr[1:] + payload)
    crc.accumulate(bytes((msg.crc_extra,)))
    s = Decoder().feed(hdr + payload + struct.pack("<H", crc.crc))[0].sample
    assert s.time_us == 3_000_000 and s.accel_b[0] == pytest.approx(msg.xacc * G * 1e-3)
