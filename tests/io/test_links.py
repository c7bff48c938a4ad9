"""Links: the in-memory fake, and real sockets on loopback."""

import random

from navsvc.io.codec import CodecConfig, Decoder, Encoder
from navsvc.io.links import Link, MemoryLink
from navsvc.types import NavMode, NavSolution

from mavref import mav, parse, raw_imu


def imu_frames(n, seed=60):
    rng = random.Random(seed)
    m = mav()
    out = []
    for k in range(n):
        msg = raw_imu(rng, 1_000_000 + 2500 * k)
        msg.id = 0
        out.append(msg.pack(m))
    return out


def solution_at(t):
    return NavSolution(t, NavMode.AIDED, 0.7, 0.3, 100.0, (1.0, 2.0, -3.0), (0.5, 0.0, 0.0),
                       (1.0, 0.0, 0.0, 0.0), (1.0, 1.0, 2.0), (0.1, 0.1, 0.1), (0.01, 0.01, 0.02),
                       (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)


def test_memory_link_round_trip():
    # IMU frames in, one LOCAL_POSITION_NED per sample out, read back by pymavlink
    fs = imu_frames(100)
    dec = Decoder()
    enc = Encoder(CodecConfig(local_position_hz=0.0))
    with MemoryLink(fs, batch=16) as link:
        assert isinstance(link, Link)
        n_recv = 0
        while not link.eof:
            chunks = link.recv(0.1)
            assert 0 < len(chunks) <= 16
            for c in chunks:
                n_recv += 1
                for d in dec.feed(c, link.name):
                    for out in enc.solution(solution_at(d.sample.time_us)):
                        link.send(out)
    assert n_recv == 100 and link.closed and link.recv() == []
    msgs = parse(b"".join(link.sent))
    assert [m.get_type() for m in msgs] == ["LOCAL_POSITION_NED"] * 100
    assert [m.time_boot_ms for m in msgs[:2]] == [1000, 1002]


def test_memory_pair_delivers_to_the_peer():
    a, b = MemoryLink.pair()
    a.send(b"hello")
    b.send(b"world")
    assert b.recv() == [b"hello"] and a.recv() == [b"world"]
    assert not a.eof and a.sent == [b"hello"]
    b.push(b"more")
    assert b.recv() == [b"more"]
