"""Links: where MAVLink bytes come from and go to.

A :class:`Link` moves raw bytes only; framing and meaning are the codec's.
:class:`MemoryLink` is the in-memory fake the whole service runs on in tests;
:class:`MavlinkLink` is a real connection (UDP, TCP, serial) from a pymavlink
connection string.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
import struct
import time
from collections import Counter, deque
from typing import Iterable, Protocol, runtime_checkable

import numpy as np

from ..errors import ConnectionStringError, LinkError
from . import mmsg


@runtime_checkable
class Link(Protocol):
    """Raw bytes in and out.

    ``recv`` returns the chunks that arrived (datagrams, stream reads), waiting
    at most ``timeout_s`` for the first; ``eof`` is True once the source can
    deliver nothing more (a drained fake, a finished file); live links never
    reach it.
    """

    name: str

    def recv(self, timeout_s: float = 0.0) -> list[bytes]: ...

    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...

    @property
    def eof(self) -> bool: ...

    def __enter__(self): ...

    def __exit__(self, *exc) -> None: ...


class MemoryLink:
    """An in-memory link: preloaded input, captured output.

    Parameters
    ----------
    chunks : iterable of bytes
        What ``recv`` delivers, in order.
    batch : int
        At most this many chunks per ``recv`` call.
    name : str
    peer : MemoryLink, optional
        Where ``send`` delivers (see :meth:`pair`); sent bytes are also kept in ``sent``.
    open_ended : bool
        If True, ``eof`` stays False when the input is drained (more may be ``push``-ed).
    datagrams : bool
        Each chunk is a whole datagram, as UDP delivers (the service parses each on its own).
    """

    def __init__(self, chunks: Iterable[bytes] = (), *, batch: int = 64, name: str = "memory",
                 peer: "MemoryLink | None" = None, open_ended: bool = False, datagrams: bool = False):
        self.name = name
        self.datagrams = datagrams  # each chunk is whole (as a UDP datagram): parsed on its own
        self._in: deque[bytes] = deque(chunks)
        self._batch = batch
        self.peer = peer
        self.open_ended = open_ended
        self.sent: list[bytes] = []
        self.closed = False

    @classmethod
    def pair(cls, name_a: str = "a", name_b: str = "b") -> tuple["MemoryLink", "MemoryLink"]:
        """Two open-ended links wired to each other: what one sends, the other receives."""
        a = cls(name=name_a, open_ended=True)
        b = cls(name=name_b, open_ended=True, peer=a)
        a.peer = b
        return a, b

    def push(self, data: bytes) -> None:
        """Queue more input."""
        self._in.append(bytes(data))

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        """Up to ``batch`` queued chunks; never waits (a fake has nothing to wait for)."""
        if self.closed:
            return []
        out = []
        while self._in and len(out) < self._batch:
            out.append(self._in.popleft())
        return out

    def send(self, data: bytes) -> None:
        if self.closed:
            return
        self.sent.append(bytes(data))
        if self.peer is not None:
            self.peer.push(data)

    @property
    def eof(self) -> bool:
        return self.closed or (not self._in and not self.open_ended)

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> "MemoryLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- real links ------------------------------------------------------------------------------

# asked of the kernel, which grants at most net.core.rmem_max (4 MiB on a stock Linux; a process
# with CAP_NET_ADMIN gets it all, SO_RCVBUFFORCE): a datagram costs ~1 KB of it however short, so
# 32 MiB holds a 15,000/s flood for about 2 s, 4 MiB a quarter of that
DEFAULT_RCVBUF_BYTES = 32 << 20
_UDP_MAX = 65535
_MAX_CHUNKS = 512  # per recv call, so a flood cannot starve the caller
_KINDS = ("udp", "udpin", "udpout", "tcp", "tcpin")
# Linux: SO_RXQ_OVFL makes recvmsg carry the socket's count of datagrams dropped for want of
# buffer (a uint32 in ancillary data); Python's socket module does not name it
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if os.uname().sysname == "Linux" else None)
_OVFL_SPACE = socket.CMSG_SPACE(4) if hasattr(socket, "CMSG_SPACE") else 0
# and SO_TIMESTAMPNS the kernel's receive time of each datagram (a timespec, CLOCK_REALTIME): a
# frame left in the buffer during a nap, or read late on a loaded machine, keeps the time it came.
# Its number is 35 on Linux's generic ABI (x86, Arm), which Python does not name either.
_SO_TIMESTAMPNS = 35 if os.uname().sysname == "Linux" and os.uname().machine in ("x86_64", "aarch64") else None
_TS = struct.Struct("@qq")
_TS_SPACE = socket.CMSG_SPACE(_TS.size) if hasattr(socket, "CMSG_SPACE") else 0


class MavlinkLink:
    """A real MAVLink connection moving raw bytes, from a pymavlink-style connection string.

    ``udpin:HOST:PORT`` (also ``udp:``) listens and answers every peer heard in
    the last ``peer_timeout_s``; ``udpout:HOST:PORT`` sends there and reads the
    replies; ``tcp:HOST:PORT`` connects (and reconnects); ``tcpin:HOST:PORT``
    listens for one client at a time (a new one replaces it); anything else is
    a serial device, ``DEVICE[,BAUD]``, opened through pymavlink's mavutil.

    Sockets are our own rather than mavutil's: mavutil's ``udpin`` sets
    SO_REUSEADDR, so a port already in use is silently shared instead of
    reported, and its TCP client prints and sleeps on errors.

    Opening raises :class:`LinkError` with one clear line (port in use, no such
    host or device). Afterwards nothing raises: a TCP peer or serial device
    that goes away is reopened every ``reconnect_s`` (counted in ``counts``).
    """

    def __init__(self, connection: str, *, baud: int = 115200, rcvbuf_bytes: int = DEFAULT_RCVBUF_BYTES,
                 reconnect_s: float = 1.0, peer_timeout_s: float = 10.0, name: str | None = None):
        self.connection = connection
        self.name = name or connection
        self.counts: Counter = Counter()
        self._rcvbuf = rcvbuf_bytes
        self._reconnect_s = reconnect_s
        self._peer_timeout_s = peer_timeout_s
        self._baud = baud
        self._sock: socket.socket | None = None  # the data socket (UDP, TCP connection)
        self._listen: socket.socket | None = None  # tcpin
        self._serial = None  # mavutil.mavserial
        self._device = ""
        self._peers: dict[tuple, float] = {}  # udpin: address -> last heard (monotonic s)
        self._dest: tuple | None = None  # udpout / tcp: where to
        self._next_retry = 0.0
        self.closed = False
        self._ovfl = False  # the socket reports its drops (SO_RXQ_OVFL)
        self._stamped = False  # and its datagrams' receive times (SO_TIMESTAMPNS)
        self._reader: mmsg.BatchReader | None = None  # many datagrams per call, where the OS can
        # a filter of whole batches before any datagram becomes bytes (navsvc.io.floodguard's
        # FloodGuard.admit: (data, lens, rx_us, n) -> the mask of those kept); None keeps all
        self.admit = None
        # the receive time of each chunk the last recv returned, on time.monotonic's clock (s);
        # empty where the link cannot tell (serial, TCP): the caller's own clock then
        self.rx_times: list[float] = []
        kind, _, rest = connection.partition(":")
        if rest and kind.isalpha() and kind not in _KINDS:
            raise ConnectionStringError(f"{connection}: unsupported connection type {kind!r} "
                            "(udpin:, udpout:, tcp:, tcpin: or a serial DEVICE[,BAUD])")
        self._kind = kind if rest and kind in _KINDS else "serial"
        if self._kind == "udp":
            self._kind = "udpin"
        # UDP delivers whole datagrams: the service parses each on its own, so a bad one's tail
        # cannot swallow the next
        self.datagrams = self._kind in ("udpin", "udpout")
        try:
            if self._kind == "serial":
                self._open_serial(connection)
            else:
                host, port = self._host_port(rest)
                getattr(self, "_open_" + self._kind)(host, port)
        except LinkError:
            self.close()
            raise

    # --- opening -----------------------------------------------------------------------

    def _host_port(self, rest: str) -> tuple[str, int]:
        host, sep, port = rest.rpartition(":")
        if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ConnectionStringError(f"{self.connection}: expected {self._kind}:HOST:PORT")
        if int(port) == 0 and self._kind in ("udpout", "tcp"):
            # (listening on port 0 takes any free port; sending to it reaches no one)
            raise ConnectionStringError(f"{self.connection}: port 0 is not a destination: give the port "
                                        f"the peer listens on ({self._kind}:HOST:PORT)")
        return host or "0.0.0.0", int(port)

    def _fail(self, what: str, exc: OSError) -> LinkError:
        if exc.errno == errno.EADDRINUSE:
            return LinkError(f"{self.connection}: port already in use")
        if isinstance(exc, socket.gaierror):
            return LinkError(f"{self.connection}: unknown host")
        return LinkError(f"{self.connection}: cannot {what}: {exc.strerror or exc}")

    def _tune(self, s: socket.socket) -> None:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._rcvbuf)  # the kernel caps it at rmem_max
        if s.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) < self._rcvbuf and hasattr(socket, "SO_RCVBUFFORCE"):
            with contextlib.suppress(OSError):  # allowed with CAP_NET_ADMIN only
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUFFORCE, self._rcvbuf)
        s.setblocking(False)
        if s.type == socket.SOCK_DGRAM and _SO_RXQ_OVFL is not None and _OVFL_SPACE:
            try:
                s.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._ovfl = True
            except OSError:
                self._ovfl = False
        if s.type == socket.SOCK_DGRAM and _SO_TIMESTAMPNS is not None and self._ovfl:
            try:
                s.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self._stamped = True
            except OSError:
                self._stamped = False
        if s.type == socket.SOCK_DGRAM and self._stamped and mmsg.available():
            self._reader = mmsg.BatchReader()

    def _open_udpin(self, host: str, port: int) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock = s
        self._tune(s)
        try:
            s.bind((host, port))  # no SO_REUSEADDR: a port in use must be reported, not shared
        except OSError as exc:
            raise self._fail("listen", exc) from None

    def _open_udpout(self, host: str, port: int) -> None:
        try:
            self._dest = (socket.gethostbyname(host), port)
        except OSError as exc:
            raise self._fail("resolve", exc) from None
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock = s
        self._tune(s)
        s.bind(("0.0.0.0", 0))  # replies come back to this port

    def _open_tcp(self, host: str, port: int) -> None:
        try:
            self._dest = (socket.gethostbyname(host), port)
        except OSError as exc:
            raise self._fail("resolve", exc) from None
        try:
            self._connect()
        except OSError as exc:
            raise self._fail("connect", exc) from None

    def _connect(self) -> None:
        s = socket.create_connection(self._dest, timeout=self._reconnect_s)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._tune(s)
        self._sock = s

    def _open_tcpin(self, host: str, port: int) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen = s
        # SO_REUSEADDR on a listener only skips TIME_WAIT; a live listener still makes bind fail
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
            s.listen(1)
        except OSError as exc:
            raise self._fail("listen", exc) from None
        s.setblocking(False)

    def _open_serial(self, spec: str) -> None:
        device, _, baud = spec.partition(",")
        if baud:
            if not baud.isdigit():
                raise ConnectionStringError(f"{spec}: expected DEVICE[,BAUD]")
            self._baud = int(baud)
        self._device = device
        try:
            import serial  # noqa: F401  (pyserial, which mavutil uses for serial ports)
        except ImportError:
            raise LinkError(f"{spec}: serial links need pyserial (pip install pyserial)") from None
        self._reopen_serial(raise_errors=True)

    def _reopen_serial(self, raise_errors: bool = False) -> None:
        import serial
        from pymavlink import mavutil

        try:
            self._serial = mavutil.mavserial(self._device, baud=self._baud)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._serial = None
            if raise_errors:
                msg = "no such device" if not os.path.exists(self._device) else str(exc).splitlines()[0]
                raise LinkError(f"{self._device}: cannot open serial port: {msg}") from None

    # --- I/O ---------------------------------------------------------------------------

    def _fds(self) -> list[int]:
        """What to wait on: the data socket or device, and a tcpin listener (a new client)."""
        if self._kind == "serial":
            return [] if self._serial is None or self._serial.fd is None else [self._serial.fd]
        return [s.fileno() for s in (self._sock, self._listen) if s is not None]

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        """The chunks that arrived, waiting at most ``timeout_s`` for the first (their receive
        times in :attr:`rx_times`, where the link knows them)."""
        self.rx_times = []
        if self.closed:
            return []
        if self._sock is None and self._serial is None:
            self._maybe_reconnect()
        fds = self._fds()
        if not fds:
            if timeout_s > 0:
                time.sleep(timeout_s)
            return []
        try:
            ready, _, _ = select.select(fds, [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            ready = fds  # let the reads below find out what is wrong
        if not ready:
            return []
        if self._listen is not None and self._listen.fileno() in ready:
            self._accept_client()
        if self._sock is None and self._serial is None:
            return []
        try:
            return self._drain()
        except OSError:
            self._lost()
            return []

    def _drain(self) -> list[bytes]:
        out: list[bytes] = []
        kind = self._kind
        if kind == "serial":
            data = self._serial.port.read(65536)
            if data:
                out.append(bytes(data))
            return out
        s = self._sock
        if self._reader is not None:
            return self._drain_batches(s, out)
        stamped = self._stamped
        if stamped:
            # the kernel's times are the wall clock's; the loop's are time.monotonic's
            wall_minus_mono = time.time() - time.monotonic()
        space = _OVFL_SPACE + (_TS_SPACE if stamped else 0)
        while len(out) < _MAX_CHUNKS:
            try:
                if kind in ("udpin", "udpout"):
                    if self._ovfl:
                        data, anc, _flags, addr = s.recvmsg(_UDP_MAX, space)
                        rx = None
                        for level, typ, cdata in anc:
                            if level != socket.SOL_SOCKET:
                                continue
                            if typ == _SO_RXQ_OVFL and len(cdata) >= 4:
                                # the kernel's running total for this socket
                                self.counts["socket_drops"] = int.from_bytes(cdata[:4], "little")
                            elif typ == _SO_TIMESTAMPNS and len(cdata) >= _TS.size:
                                sec, nsec = _TS.unpack_from(cdata)
                                rx = sec + nsec * 1e-9 - wall_minus_mono
                        if stamped:
                            self.rx_times.append(time.monotonic() if rx is None else rx)
                    else:
                        data, addr = s.recvfrom(_UDP_MAX)
                    if kind == "udpin":
                        self._peers[addr] = time.monotonic()
                else:
                    data = s.recv(_UDP_MAX)
                    if not data:  # the peer closed the connection
                        self._lost()
                        return out
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                # a UDP peer that went away (ICMP port unreachable): it may come back
                self.counts["refused"] += 1
                break
            out.append(data)
        return out

    def _drain_batches(self, s: socket.socket, out: list[bytes]) -> list[bytes]:
        """:meth:`_drain` of a UDP socket by :class:`~navsvc.io.mmsg.BatchReader`: whole batches,
        each through :attr:`admit` before its datagrams become bytes."""
        r = self._reader
        fd = s.fileno()
        rx_times = self.rx_times
        while len(out) < _MAX_CHUNKS:
            try:
                n = r.read(fd)
            except ConnectionRefusedError:
                self.counts["refused"] += 1  # a UDP peer that went away: it may come back
                break
            if n == 0:
                break
            now = time.monotonic()
            rx = r.rx_s[:n] - (time.time() - now)  # the kernel's wall-clock times on the loop's
            rx = np.where(np.isnan(rx), now, rx)
            if self._kind == "udpin":
                for packed in np.unique(r.peer[:n]).tolist():
                    self._peers[r.address(packed)] = now
            keep = range(n) if self.admit is None else \
                np.flatnonzero(self.admit(r.data, r.lens, (rx * 1e6).astype(np.int64), n)).tolist()
            data, lens = r.data, r.lens
            for k in keep:
                out.append(data[k, :lens[k]].tobytes())
                rx_times.append(float(rx[k]))
            if n < r.batch:
                break
        if r.drops is not None:
            self.counts["socket_drops"] = r.drops
        if r.truncated:
            self.counts["truncated_datagrams"] = r.truncated
        return out

    def send(self, data: bytes) -> None:
        """Send ``data``; a link without a peer yet (or any more) drops it, counted."""
        if self.closed:
            return
        try:
            if self._kind == "udpin":
                now = time.monotonic()
                peers = [a for a, t in self._peers.items() if now - t <= self._peer_timeout_s]
                if not peers and self._peers:  # keep answering the last one heard
                    peers = [max(self._peers, key=self._peers.get)]
                if not peers:
                    self.counts["send_no_peer"] += 1
                for addr in peers:
                    self._sock.sendto(data, addr)
            elif self._kind == "udpout":
                self._sock.sendto(data, self._dest)
            elif self._kind == "serial":
                if self._serial is None:
                    self.counts["send_no_peer"] += 1
                else:
                    self._serial.port.write(data)
            else:
                if self._sock is None:
                    self.counts["send_no_peer"] += 1
                else:
                    self._sock.sendall(data)
        except (BlockingIOError, InterruptedError):
            self.counts["send_dropped"] += 1  # kernel buffer full: drop rather than block the loop
        except ConnectionRefusedError:
            self.counts["refused"] += 1
        except OSError:
            self.counts["send_errors"] += 1
            if self._kind in ("tcp", "tcpin", "serial"):
                self._lost()

    def _accept_client(self) -> None:
        try:
            conn, _addr = self._listen.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self.counts["accept_errors"] += 1
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._tune(conn)
        if self._sock is not None:  # a new client replaces the old (which may be half-dead)
            with contextlib.suppress(OSError):
                self._sock.close()
        self._sock = conn
        self.counts["connects"] += 1

    def _lost(self) -> None:
        """The peer or device went away: drop it and try again later."""
        self.counts["disconnects"] += 1
        if self._kind == "serial":
            if self._serial is not None:
                with contextlib.suppress(Exception):
                    self._serial.close()
            self._serial = None
        elif self._kind in ("tcp", "tcpin"):
            if self._sock is not None:
                with contextlib.suppress(OSError):
                    self._sock.close()
            self._sock = None
        self._next_retry = time.monotonic() + self._reconnect_s

    def _maybe_reconnect(self) -> None:
        if self._kind == "tcpin" or time.monotonic() < self._next_retry:
            return
        self._next_retry = time.monotonic() + self._reconnect_s
        if self._kind == "tcp":
            try:
                self._connect()
                self.counts["connects"] += 1
            except OSError:
                self._sock = None
        elif self._kind == "serial":
            self._reopen_serial()
            if self._serial is not None:
                self.counts["connects"] += 1

    @property
    def eof(self) -> bool:
        return self.closed

    @property
    def batches(self) -> bool:
        """Whether this link reads datagrams a batch at a time (through :attr:`admit`)."""
        return self._reader is not None

    @property
    def local_port(self) -> int | None:
        """The local port of a socket link (e.g. the ephemeral one of ``udpin:...:0``)."""
        s = self._listen or self._sock
        return None if s is None else s.getsockname()[1]

    def socket_drops(self) -> int | None:
        """Datagrams the kernel dropped on this UDP socket for want of buffer, now (Linux:
        ``/proc/net/udp``'s count for the socket's inode; the SO_RXQ_OVFL count that recv keeps
        in ``counts`` comes only with the next datagram after a loss). None where not known."""
        if self._sock is None or self._kind not in ("udpin", "udpout"):
            return None
        try:
            inode = str(os.fstat(self._sock.fileno()).st_ino)
            with open("/proc/net/udp") as f:
                for line in f:
                    cols = line.split()
                    if len(cols) > 12 and cols[9] == inode:
                        return int(cols[-1])
        except (OSError, ValueError):
            pass
        return None

    @property
    def rcvbuf_bytes(self) -> int | None:
        """The receive buffer the kernel actually granted."""
        s = self._sock or self._listen
        return None if s is None else s.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)

    def rcvbuf_note(self) -> str | None:
        """A line saying the kernel granted a smaller receive buffer than asked, and how to raise
        its limit; None where it granted it (Linux counts twice what is set) or cannot tell."""
        got = self.rcvbuf_bytes if self._kind in ("udpin", "udpout") else None
        if got is None or got >= 2 * self._rcvbuf:
            return None
        try:
            with open("/proc/sys/net/core/rmem_max") as f:
                limit = f" (net.core.rmem_max {int(f.read()) >> 10} KiB: sysctl -w net.core.rmem_max={self._rcvbuf})"
        except (OSError, ValueError):
            limit = ""
        return f"{self.connection}: socket receive buffer {got >> 10} KiB as the kernel counts it, " \
               f"{self._rcvbuf >> 10} KiB asked{limit}"

    def close(self) -> None:
        self.closed = True
        for s in (self._sock, self._listen):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()
        self._sock = self._listen = None
        if self._serial is not None:
            with contextlib.suppress(Exception):
                self._serial.close()
            self._serial = None

    def __enter__(self) -> "MavlinkLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

