"""Links: the in-memory fake, and real sockets on loopback."""

import os
import random
import socket
import time

import pytest

from navsvc.errors import LinkError
from navsvc.io.codec import CodecConfig, Decoder, Encoder
from navsvc.io import mmsg
from navsvc.io.links import Link, MavlinkLink, MemoryLink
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


# --- real sockets on loopback ------------------------------------------------------------

def _sockets_work():
    try:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.close()
        return True
    except OSError:
        return False


needs_sockets = pytest.mark.skipif(not _sockets_work(), reason="no loopback sockets here")


def recv_until(link, n_chunks=None, n_bytes=None, timeout_s=3.0):
    """Receive until enough arrived or the (bounded) time is up."""
    got = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got += link.recv(0.05)
        if n_chunks is not None and len(got) >= n_chunks:
            break
        if n_bytes is not None and sum(map(len, got)) >= n_bytes:
            break
    return got


@needs_sockets
def test_udp_loopback_both_ways_through_the_codec():
    fs = imu_frames(200)
    with MavlinkLink("udpin:127.0.0.1:0") as server:
        port = server.local_port
        with MavlinkLink(f"udpout:127.0.0.1:{port}") as client:
            for f in fs:
                client.send(f)
            got = recv_until(server, n_chunks=200)
            dec = Decoder()
            out = [d for c in got for d in dec.feed(c, server.name)]
            assert [d.frame for d in out] == fs  # one datagram per frame, in order, none lost
            enc = Encoder(CodecConfig(local_position_hz=0.0))
            server.send(enc.solution(solution_at(out[-1].sample.time_us))[0])  # back to the peer heard
            (reply,) = recv_until(client, n_chunks=1)
            assert parse(reply)[0].get_type() == "LOCAL_POSITION_NED"
        assert server.rcvbuf_bytes >= 200_000


@needs_sockets
@pytest.mark.skipif(os.uname().sysname != "Linux" or os.uname().machine not in ("x86_64", "aarch64"),
                    reason="SO_TIMESTAMPNS's number is known for Linux's generic ABI only")
def test_datagrams_read_late_keep_the_time_they_came():
    # GIVEN three datagrams 20 ms apart, read together 60 ms after the last (a nap, a loaded machine)
    with MavlinkLink("udpin:127.0.0.1:0") as server:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sent = []
        for f in imu_frames(3):
            sent.append(time.monotonic())
            tx.sendto(f, ("127.0.0.1", server.local_port))
            time.sleep(0.02)
        time.sleep(0.04)
        read = time.monotonic()
        chunks = recv_until(server, n_chunks=3)
        tx.close()
        # THEN each has the kernel's receive time on time.monotonic's clock, not the read's
        assert len(chunks) == 3 and len(server.rx_times) == 3
        for s, r in zip(sent, server.rx_times):
            assert s <= r + 1e-4 and r - s < 0.01
        assert read - server.rx_times[-1] > 0.03


@needs_sockets
def test_udp_source_that_disappears_and_comes_back():
    (f,) = imu_frames(1)
    with MavlinkLink("udpin:127.0.0.1:0") as server:
        port = server.local_port
        with MavlinkLink(f"udpout:127.0.0.1:{port}") as first:
            first.send(f)
            assert recv_until(server, n_chunks=1) == [f]
        assert server.recv(0.05) == []  # silence: nothing raises
        server.send(b"to a peer that is gone")  # nor does answering it
        with MavlinkLink(f"udpout:127.0.0.1:{port}") as second:
            second.send(f)
            assert recv_until(server, n_chunks=1) == [f]
            server.send(b"hello")
            assert b"hello" in recv_until(second, n_chunks=1)


@needs_sockets
@pytest.mark.parametrize("kind", ["udpin", "tcpin"])
def test_port_in_use_is_one_clear_link_error(kind):
    with MavlinkLink(f"{kind}:127.0.0.1:0") as first:
        port = first.local_port
        with pytest.raises(LinkError) as info:
            MavlinkLink(f"{kind}:127.0.0.1:{port}")
    assert str(info.value) == f"{kind}:127.0.0.1:{port}: port already in use"


@needs_sockets
def test_bad_connection_strings_are_link_errors():
    with pytest.raises(LinkError, match="expected udpin:HOST:PORT"):
        MavlinkLink("udpin:127.0.0.1:notaport")
    with pytest.raises(LinkError, match="unsupported connection type 'udpbcast'"):
        MavlinkLink("udpbcast:127.0.0.1:14550")
    with pytest.raises(LinkError, match="unknown host"):
        MavlinkLink("udpout:no-such-host.invalid:14550")
    free = socket.socket()
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()
    with pytest.raises(LinkError, match="cannot connect"):
        MavlinkLink(f"tcp:127.0.0.1:{port}", reconnect_s=0.5)


@needs_sockets
def test_tcp_client_and_server_survive_a_reconnect():
    fs = imu_frames(20)
    blob = b"".join(fs)
    with MavlinkLink("tcpin:127.0.0.1:0") as server:
        port = server.local_port
        with MavlinkLink(f"tcp:127.0.0.1:{port}") as client:
            recv_until(server, n_chunks=0, timeout_s=0.2)  # accept
            client.send(blob)
            got = b"".join(recv_until(server, n_bytes=len(blob)))
            assert got == blob
        # the client went away: the server notices, then takes the next one
        recv_until(server, timeout_s=0.3)
        assert server.counts["disconnects"] == 1
        with MavlinkLink(f"tcp:127.0.0.1:{port}") as again:
            recv_until(server, timeout_s=0.2)
            again.send(blob)
            dec = Decoder()
            out = [d for c in recv_until(server, n_bytes=len(blob)) for d in dec.feed(c)]
            assert len(out) == 20
        assert server.counts["connects"] == 2


@needs_sockets
def test_tcp_client_reconnects_when_the_server_comes_back():
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    with MavlinkLink(f"tcp:127.0.0.1:{port}", reconnect_s=0.1) as client:
        conn, _ = listener.accept()
        conn.close()  # the server drops us
        recv_until(client, timeout_s=0.3)
        assert client.counts["disconnects"] == 1
        conn, _ = listener.accept()  # the client came back by itself
        conn.sendall(b"\xfd")
        assert recv_until(client, n_bytes=1) == [b"\xfd"]
        conn.close()
    listener.close()


def test_serial_on_a_pty_and_a_missing_device():
    pytest.importorskip("serial")
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        fs = imu_frames(10)
        with MavlinkLink(f"{path},57600") as link:
            os.write(master, b"".join(fs))
            got = b"".join(recv_until(link, n_bytes=sum(map(len, fs))))
            assert got == b"".join(fs)
            link.send(fs[0])
            assert os.read(master, 1000) == fs[0]
    finally:
        os.close(master)
        os.close(slave)
    with pytest.raises(LinkError, match="no such device"):
        MavlinkLink("/dev/ttyNOPE99")


@needs_sockets
def test_pymavlink_mavutil_as_the_peer():
    # the service side (our link + encoder) against mavutil on the other end, both directions
    from pymavlink import mavutil

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common", source_system=255)
    try:
        with MavlinkLink(f"udpout:127.0.0.1:{port}") as link:
            enc = Encoder(CodecConfig(local_position_hz=0.0))
            for k in range(5):
                link.send(enc.solution(solution_at(1_000_000 + 2500 * k))[0])
            got = []
            deadline = time.monotonic() + 3.0
            while len(got) < 5 and time.monotonic() < deadline:
                m = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
                if m is not None:
                    got.append(m)
            assert [m.time_boot_ms for m in got] == [1000, 1002, 1005, 1007, 1010]
            assert got[0].get_srcSystem() == 1 and got[0].get_srcComponent() == 197
            gcs.mav.command_long_send(1, 197, 512, 0, 49, 0, 0, 0, 0, 0, 0)  # where is the origin?
            dec = Decoder()
            reqs = [d for c in recv_until(link, n_chunks=1) for d in dec.feed(c)]
            assert [d.request for d in reqs] == ["GPS_GLOBAL_ORIGIN"]
    finally:
        gcs.close()


@needs_sockets
def test_tcpin_a_new_client_replaces_a_silent_one():
    with MavlinkLink("tcpin:127.0.0.1:0") as server:
        port = server.local_port
        stale = socket.create_connection(("127.0.0.1", port))  # connects, then never speaks
        recv_until(server, timeout_s=0.2)
        fresh = socket.create_connection(("127.0.0.1", port))
        recv_until(server, timeout_s=0.2)
        fresh.sendall(b"\xfe\x00")
        assert b"".join(recv_until(server, n_bytes=2)) == b"\xfe\x00"
        assert server.counts["connects"] == 2
        server.send(b"reply")
        fresh.settimeout(2.0)
        assert fresh.recv(16) == b"reply"
        stale.close()
        fresh.close()


needs_batches = pytest.mark.skipif(not mmsg.available(), reason="recvmmsg is read through ctypes on Linux only")


@needs_sockets
@needs_batches
@pytest.mark.parametrize("batches", [True, False])
def test_udp_batches_deliver_every_datagram_whole_with_its_time_and_sender(batches):
    # GIVEN 300 datagrams of 1 to 3000 bytes (more than one batch), and the link reading a
    # batch per call or one datagram per call
    rng = random.Random(7)
    sent = [bytes(rng.randrange(256) for _ in range(rng.choice((1, 21, 280, 3000)))) for _ in range(300)]
    with MavlinkLink("udpin:127.0.0.1:0") as server:
        if not batches:
            server._reader = None
        assert server.batches == batches
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.monotonic()
        for d in sent:
            tx.sendto(d, ("127.0.0.1", server.local_port))
        time.sleep(0.05)
        got, times = [], []
        deadline = time.monotonic() + 3
        while len(got) < len(sent) and time.monotonic() < deadline:
            got += server.recv(0.05)
            times += server.rx_times
        # THEN each is whole and in order, stamped when it came, and its sender is answered (the
        # kernel's stamps are the wall clock's, taken onto time.monotonic's at each read: a wall
        # clock slewed meanwhile moves them by as much; one loaded suite run saw 51 ms)
        assert got == sent
        assert len(times) == len(sent) and t0 - 0.1 <= times[0] and times == sorted(times)
        assert times[-1] <= time.monotonic()
        server.send(b"reply")
        tx.settimeout(2)
        assert tx.recv(100) == b"reply"
        tx.close()


@needs_sockets
@needs_batches
def test_a_batch_goes_through_the_admit_filter_before_its_datagrams_become_bytes():
    with MavlinkLink("udpin:127.0.0.1:0") as server:
        seen = []

        def admit(data, lens, rx_us, n):  # keeps the datagrams whose first byte is even
            seen.append(n)
            assert rx_us.dtype.kind == "i" and len(rx_us) == n
            return data[:n, 0] % 2 == 0

        server.admit = admit
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k in range(100):
            tx.sendto(bytes([k, 1, 2]), ("127.0.0.1", server.local_port))
        time.sleep(0.05)
        got = recv_until(server, n_chunks=50)
        tx.close()
        assert got == [bytes([k, 1, 2]) for k in range(0, 100, 2)] and sum(seen) == 100


@needs_sockets
@needs_batches
def test_a_full_socket_buffer_counts_the_datagrams_it_dropped():
    # GIVEN a small buffer and 3,000 datagrams sent before any is read
    with MavlinkLink("udpin:127.0.0.1:0", rcvbuf_bytes=4096) as server:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k in range(3000):
            tx.sendto(b"x" * 40, ("127.0.0.1", server.local_port))
        got = recv_until(server, n_chunks=3000, timeout_s=0.5)
        tx.sendto(b"late", ("127.0.0.1", server.local_port))  # the kernel's count comes with the next datagram
        got += recv_until(server, n_chunks=1, timeout_s=1.0)
        tx.close()
        # THEN what came plus what the kernel says it dropped is what was sent
        assert 0 < server.counts["socket_drops"] == server.socket_drops()
        assert len(got) + server.counts["socket_drops"] == 3001
