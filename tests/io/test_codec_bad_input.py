"""Bad input never raises: every rejection is counted by reason, and parsing resynchronises."""

import math
import random
import struct

import pytest

from navsvc.io.codec import CodecConfig, Decoder
from navsvc.types import GnssFix

from mavref import gps_raw_int, mav, raw_imu, scaled_imu, sim_state

KEY = bytes(range(32))


def imu_frames(n, rng, t0=1_000_000, m=None):
    m = m or mav()
    out = []
    for k in range(n):
        msg = raw_imu(rng, t0 + 2500 * k)
        msg.id = 0
        out.append(msg.pack(m))
    return out


def test_garbage_between_frames_is_skipped_and_counted():
    rng = random.Random(20)
    frames = imu_frames(200, rng)
    stream = bytearray()
    junk_total = 0
    for f in frames:
        junk = bytes(rng.randrange(256) for _ in range(rng.randint(0, 30)))
        stream += junk + f
        junk_total += len(junk)
    dec = Decoder()
    got = []
    i = 0
    while i < len(stream):
        n = rng.randint(1, 300)
        got += dec.feed(bytes(stream[i:i + n]))
        i += n
    # every real frame survives: noise can only cost a frame if it fakes a whole valid one
    assert [d.frame for d in got] == frames
    assert dec.counts["RAW_IMU"] == 200
    assert 0 < dec.counts["garbage"] <= junk_total


def test_seeded_fuzz_never_raises():
    rng = random.Random(21)
    good = b"".join(imu_frames(50, rng))
    dec = Decoder()
    for _ in range(300):
        blob = bytearray(good[:rng.randint(0, len(good))])
        for _ in range(rng.randint(0, 20)):  # flip, insert, delete
            if not blob:
                break
            p = rng.randrange(len(blob))
            op = rng.randrange(3)
            if op == 0:
                blob[p] = rng.randrange(256)
            elif op == 1:
                blob.insert(p, rng.choice([0xFD, 0xFE, rng.randrange(256)]))
            else:
                del blob[p]
        for d in dec.feed(bytes(blob), link=str(rng.randrange(3))):
            assert d.msg_type in ("RAW_IMU",) or d.sample is None
    assert dec.counts["bad_crc"] > 0 and dec.counts["garbage"] > 0


def test_bad_crc_resyncs_on_next_frame():
    rng = random.Random(22)
    a, b = imu_frames(2, rng)
    bad = bytearray(a)
    bad[15] ^= 0x40
    dec = Decoder()
    out = dec.feed(bytes(bad) + b)
    assert [d.frame for d in out] == [b] and dec.counts["bad_crc"] == 1


def test_truncated_frame_then_next_datagram():
    rng = random.Random(23)
    a, b = imu_frames(2, rng)
    dec = Decoder()
    assert dec.feed(a[:-5]) == []
    assert [d.frame for d in dec.feed(b)] == [b]  # the truncated one fails its CRC, b is found
    assert dec.counts["bad_crc"] >= 1
    dec.feed(b[:9])
    dec.flush()
    assert dec.counts["truncated"] == 1


def test_unknown_message_id_is_skipped():
    rng = random.Random(24)
    (a,) = imu_frames(1, rng)
    unknown = bytes((0xFD, 4, 0, 0, 0, 1, 1, 0x10, 0x27, 0x00)) + b"abcd" + b"\x00\x00"  # id 10000
    dec = Decoder()
    out = dec.feed(unknown + a)
    assert [d.frame for d in out] == [a] and dec.counts["unknown_msgid"] == 1


def test_bad_incompat_flags():
    rng = random.Random(25)
    (a,) = imu_frames(1, rng)
    bad = bytearray(a)
    bad[2] = 0x80
    dec = Decoder()
    assert dec.feed(bytes(bad) + a)[0].frame == a
    assert dec.counts["bad_header"] == 1


@pytest.mark.parametrize("field,value", [("xacc", 32000), ("xgyro", 32767), ("zgyro", -32768), ("yacc", 16000)])
def test_out_of_range_imu(field, value):
    rng = random.Random(26)
    msg = raw_imu(rng, 1000)
    msg.id = 0
    setattr(msg, field, value)
    dec = Decoder()
    assert dec.feed(msg.pack(mav())) == []
    assert dec.counts["out_of_range:RAW_IMU"] == 1 and dec.counts["RAW_IMU"] == 0


def test_out_of_range_and_nan_gnss():
    rng = random.Random(27)
    dec = Decoder()
    for lat, lon, alt in [(910_000_000, 0, 0), (0, 1_810_000_000, 0), (0, 0, -2_000_000), (0, 0, 60_000_000)]:
        msg = gps_raw_int(rng, 1000 + len(dec.counts))
        msg.lat, msg.lon, msg.alt = lat, lon, alt
        assert dec.feed(msg.pack(mav())) == []
    assert dec.counts["out_of_range:GPS_RAW_INT"] == 4
    s = sim_state(rng)
    s.vn = math.nan
    assert dec.feed(s.pack(mav())) == []
    s = sim_state(rng)
    s.q1, s.q2, s.q3, s.q4 = 0.0, 0.0, 0.0, 0.0  # not a rotation
    assert dec.feed(s.pack(mav())) == []
    s = sim_state(rng)
    s.lat_int, s.lon_int, s.lat = 0, 0, math.inf
    assert dec.feed(s.pack(mav())) == []
    assert dec.counts["out_of_range:SIM_STATE"] == 3
    g = gps_raw_int(rng, 10_000_000)
    g.lat = g.lon = g.alt = 0
    g.vel, g.cog = 65000, 0  # 650 m/s over ground
    assert dec.feed(g.pack(mav())) == [] and dec.counts["out_of_range:GPS_RAW_INT"] == 5


def test_nan_highres_imu():
    from mavref import highres_imu
    msg = highres_imu(random.Random(28), 1000)
    msg.ygyro = math.inf
    dec = Decoder()
    assert dec.feed(msg.pack(mav())) == [] and dec.counts["out_of_range:HIGHRES_IMU"] == 1


def test_vehicle_selection_and_own_messages():
    rng = random.Random(29)
    dec = Decoder(CodecConfig(own_sysid=1, own_compid=197))
    a = imu_frames(1, rng, 1_000_000, mav(1, 1))[0]
    other = imu_frames(1, rng, 1_000_000, mav(2, 1))[0]
    ours = imu_frames(1, rng, 1_000_000, mav(1, 197))[0]
    gcs = mav(255, 190)
    hb = gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs)
    assert len(dec.feed(hb)) == 1  # a GCS heartbeat does not pick the vehicle
    assert len(dec.feed(a)) == 1
    assert dec.feed(other) == [] and dec.counts["other_vehicle"] == 1
    assert dec.feed(ours) == [] and dec.counts["own_message"] == 1
    fixed = Decoder(CodecConfig(vehicle_sysid=2))
    assert fixed.feed(a) == [] and len(fixed.feed(other)) == 1


def test_one_imu_stream_per_instance_is_selected():
    rng = random.Random(30)
    m = mav()
    dec = Decoder()

    def raw(sensor_id):
        msg = raw_imu(rng, 1000)
        msg.id = sensor_id
        return msg.pack(m)

    # GIVEN IMU 1 heard first, then IMU 0 and 2 (the filter's lanes), then a fourth
    assert dec.feed(raw(1))[0].sample.sensor_id == 1 and dec.imu_sensor == 1
    assert dec.feed(raw(0))[0].sample.sensor_id == 0 and dec.feed(raw(2))[0].sample.sensor_id == 2
    (d,) = dec.feed(raw(3))
    # THEN the fourth is not given, counted; nor a second stream of an instance already given
    assert d.sample is None and dec.counts["unselected:RAW_IMU"] == 1
    again = scaled_imu(rng, 1000).pack(m)  # SCALED_IMU: instance 0, given by RAW_IMU already
    assert dec.feed(again)[0].sample is None and dec.counts["unselected:SCALED_IMU"] == 1


def test_duplicate_gps_raw_int_is_dropped():
    rng = random.Random(31)
    msg = gps_raw_int(rng, 5_000_000)
    msg.lat = msg.lon = msg.alt = 0
    dec = Decoder()
    assert isinstance(dec.feed(msg.pack(mav()))[0].sample, GnssFix)
    assert dec.feed(msg.pack(mav())) == []
    assert dec.counts["duplicate"] == 1


# --- signing -------------------------------------------------------------------------------

def signed_cfg(**kw):
    return CodecConfig(signing_key=KEY.hex(), **kw)


def test_signed_input_from_pymavlink_is_accepted():
    rng = random.Random(32)
    m = mav(key=KEY, link_id=1, timestamp=1000)
    frames = imu_frames(5, rng, m=m)
    dec = Decoder(signed_cfg())
    out = [d for f in frames for d in dec.feed(f)]
    assert len(out) == 5 and all(d.signed for d in out)


def test_unsigned_and_forged_input_is_rejected():
    rng = random.Random(33)
    dec = Decoder(signed_cfg())
    gps = gps_raw_int(rng, 2_000_000)
    gps.lat = gps.lon = gps.alt = 0
    assert dec.feed(gps.pack(mav())) == [] and dec.counts["unsigned"] == 1
    forged = gps.pack(mav(key=bytes(32), timestamp=10**9))  # signed with the wrong key
    assert dec.feed(forged) == [] and dec.counts["bad_signature"] == 1
    tampered = bytearray(gps.pack(mav(key=KEY, timestamp=10**9)))
    tampered[-1] ^= 1
    assert dec.feed(bytes(tampered)) == [] and dec.counts["bad_signature"] == 2
    assert dec.counts["GPS_RAW_INT"] == 0  # nothing reached the filter


def test_replayed_signed_frame_is_rejected():
    rng = random.Random(34)
    m = mav(key=KEY, timestamp=5000)
    (f,) = imu_frames(1, rng, m=m)
    dec = Decoder(signed_cfg())
    assert len(dec.feed(f)) == 1
    assert dec.feed(f) == [] and dec.counts["signature_replay"] == 1


def test_accept_unsigned_option():
    rng = random.Random(35)
    (f,) = imu_frames(1, rng)
    dec = Decoder(signed_cfg(accept_unsigned=True))
    assert len(dec.feed(f)) == 1 and not dec.feed(f + b"")  # second is a duplicate time
    assert dec.counts["duplicate"] == 1


def test_bad_key_is_a_config_error():
    from navsvc.errors import ConfigError
    with pytest.raises(ConfigError, match="signing_key"):
        Decoder(CodecConfig(signing_key="abc"))


def test_rejected_view_lists_reasons_only():
    rng = random.Random(36)
    (a,) = imu_frames(1, rng)
    dec = Decoder()
    dec.feed(b"\x01\x02\x03" + a)
    assert dec.rejected() == {"garbage": 3}
    assert dec.counts["RAW_IMU"] == 1


def test_signature_length_respected_when_unsigned_config():
    # without a key, signed frames are accepted (the signature is skipped, not checked)
    rng = random.Random(37)
    (f,) = imu_frames(1, rng, m=mav(key=KEY, timestamp=7))
    (d,) = Decoder().feed(f + struct.pack("<B", 0))
    assert d.signed and d.frame == f


def test_any_payload_with_a_valid_crc_never_raises():
    # random payload bytes, correctly framed and checksummed, for every message we act on
    from pymavlink.generator.mavcrc import x25crc
    from navsvc.io.codec import SPECS

    rng = random.Random(38)
    dec = Decoder()
    for msgid in (27, 26, 105, 24, 232, 108, 115, 76, 2, 0):
        spec = SPECS[msgid]
        for k in range(150):
            payload = bytes(rng.randrange(256) for _ in range(rng.randint(1, spec.size)))
            if k % 3 == 0:  # plenty of NaN / inf floats and saturated ints
                payload = bytes(rng.choice([0x7F, 0xFF, 0x80, 0x00, 0xC0]) for _ in payload)
            hdr = bytes((0xFD, len(payload), 0, 0, k & 0xFF, 1, 1, msgid & 0xFF, msgid >> 8, 0))
            crc = x25crc(hdr[1:] + payload)
            crc.accumulate(spec.crc_extra)
            frame = hdr + payload + struct.pack("<H", crc.crc)
            for d in dec.feed(frame):
                assert d.frame == frame
                d.fields()  # and pymavlink's view of it can be asked for
    assert dec.counts["bad_crc"] == 0


@pytest.mark.parametrize("p1", [math.nan, math.inf, -1e30, 49.5])
def test_request_message_with_a_strange_param_is_no_request(p1):
    gcs = mav(255, 190)
    (d,) = Decoder().feed(gcs.command_long_encode(0, 0, 512, 0, p1, 0, 0, 0, 0, 0, 0).pack(gcs))
    assert d.request is None


def test_an_old_signed_capture_on_a_new_stream_is_a_replay():
    rng = random.Random(39)
    t_now = 10**11  # signature time units (10 us)
    old = imu_frames(1, rng, 1_000_000, m=mav(key=KEY, link_id=2, timestamp=t_now - 7_000_000))[0]
    fresh = imu_frames(1, rng, 2_000_000, m=mav(key=KEY, link_id=1, timestamp=t_now))[0]
    recent = imu_frames(1, rng, 3_000_000, m=mav(key=KEY, link_id=3, timestamp=t_now - 100_000))[0]
    dec = Decoder(signed_cfg())
    assert len(dec.feed(fresh)) == 1
    assert dec.feed(old) == [] and dec.counts["signature_replay"] == 1  # 70 s behind: refused
    assert len(dec.feed(recent)) == 1  # 1 s behind on another link: fine
