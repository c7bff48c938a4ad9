"""pymavlink as the reference on the other side of the codec tests."""

import random
import struct

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.generator.mavcrc import x25crc


def mav(sysid=1, compid=1, key=None, link_id=0, timestamp=1):
    """A pymavlink MAVLink object packing as (sysid, compid), signing if ``key``."""
    m = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m.robust_parsing = True
    if key is not None:
        m.signing.secret_key = key
        m.signing.link_id = link_id
        m.signing.timestamp = timestamp
        m.signing.sign_outgoing = True
    return m


def parse(data, key=None):
    """Every message pymavlink finds in ``data``."""
    m = mav(key=key)
    if key is not None:
        m.signing.timestamp = 0
        m.signing.allow_unsigned_callback = None
    return [x for x in (m.parse_buffer(bytes(data)) or []) if x.get_type() != "BAD_DATA"]


def v1_frame(msg, base_len, sysid=1, compid=1, seq=0):
    """A MAVLink 1 frame with the base payload only (no extensions), as a v1 sender makes it."""
    payload = msg.pack(mav(sysid, compid), force_mavlink1=True)[6:-2][:base_len]
    hdr = struct.pack("<BBBBBB", 0xFE, len(payload), seq, sysid, compid, msg.get_msgId())
    crc = x25crc(hdr[1:] + payload)
    crc.accumulate(bytes((msg.crc_extra,)))
    return hdr + payload + struct.pack("<H", crc.crc)


def i16(rng, lim=32767):
    return rng.randint(-lim, lim)


def raw_imu(rng: random.Random, t):
    return mavlink2.MAVLink_raw_imu_message(
        t, i16(rng, 9000), i16(rng, 9000), i16(rng, 9000), i16(rng, 20000), i16(rng, 20000),
        i16(rng, 20000), i16(rng, 600), i16(rng, 600), i16(rng, 600), rng.choice([0, 0, 1, 2]),
        i16(rng))


def scaled_imu(rng, t_ms):
    return mavlink2.MAVLink_scaled_imu_message(
        t_ms, i16(rng, 9000), i16(rng, 9000), i16(rng, 9000), i16(rng, 20000), i16(rng, 20000),
        i16(rng, 20000), i16(rng, 600), i16(rng, 600), i16(rng, 600), i16(rng))


def highres_imu(rng, t, fields_updated=0x1FFF):
    f = lambda lim: rng.uniform(-lim, lim)  # noqa: E731
    return mavlink2.MAVLink_highres_imu_message(
        t, f(80), f(80), f(80), f(20), f(20), f(20), f(0.6), f(0.6), f(0.6), f(1000), f(10),
        f(100), f(40), fields_updated, rng.choice([0, 0, 1]))


def gps_raw_int(rng, t, ext=True):
    u16 = lambda: rng.choice([rng.randint(0, 65534), 65535, 0])  # noqa: E731
    return mavlink2.MAVLink_gps_raw_int_message(
        t, rng.randint(0, 6), rng.randint(-900000000, 900000000), rng.randint(-1800000000, 1800000000),
        rng.randint(-500000, 20000000), u16(), u16(), rng.randint(0, 30000), u16(),
        rng.choice([rng.randint(0, 30), 255]),
        rng.randint(-500000, 20000000) if ext else 0,
        rng.choice([0, rng.randint(1, 50000)]) if ext else 0,
        rng.choice([0, rng.randint(1, 50000)]) if ext else 0,
        rng.choice([0, rng.randint(1, 5000)]) if ext else 0,
        rng.randint(0, 100000) if ext else 0,
        rng.choice([0, 36000, 65535, rng.randint(1, 35999)]) if ext else 0)


def gps_input(rng, t, ignore=None):
    f = lambda lo, hi: rng.uniform(lo, hi)  # noqa: E731
    return mavlink2.MAVLink_gps_input_message(
        t, rng.randint(0, 2), rng.randint(0, 255) if ignore is None else ignore,
        rng.randint(0, 604800000), rng.randint(0, 3000), rng.randint(0, 6),
        rng.randint(-900000000, 900000000), rng.randint(-1800000000, 1800000000),
        f(-500, 20000), f(0, 5), f(0, 5), f(-300, 300), f(-300, 300), f(-100, 100), f(0, 2),
        f(0, 10), f(0, 20), rng.randint(0, 30), rng.choice([0, 36000, rng.randint(1, 35999)]))


def sim_state(rng):
    f = lambda lim: rng.uniform(-lim, lim)  # noqa: E731
    q = [f(1) for _ in range(4)]
    n = sum(v * v for v in q) ** 0.5
    return mavlink2.MAVLink_sim_state_message(
        *(v / n for v in q), f(3), f(1.5), f(3), f(20), f(20), f(20), f(5), f(5), f(5),
        f(89), f(179), f(5000), f(2), f(2), f(100), f(100), f(50),
        rng.randint(-900000000, 900000000), rng.randint(-1800000000, 1800000000))
