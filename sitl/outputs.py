"""Where the emitter's frames go: an MCAP log, a .tlog, or any pymavlink connection; paced or not.

Every sink is a context manager with ``write(time_us, frame)``. The MCAP sink
is navsvc's own logger (raw frames on ``/mavlink/raw/in``), so ``navsvc
replay`` and ``navsvc run --source FILE.mcap`` read what ``navsvc sim``
wrote. A .tlog is stamped with SYSTEM_TIME's wall clock (boot epoch + time_us).
"""

from __future__ import annotations

from collections.abc import Iterable

from navsvc.errors import LinkError
from navsvc.io.pacing import Pacer

from .emitter import UNIX_EPOCH_AT_BOOT_US


class MavlinkSink:
    """A pymavlink connection (``udpout:host:port``, ``tcp:host:port``, ``tcpin:``, a serial port)."""

    def __init__(self, connection: str, sysid: int = 1):
        from pymavlink import mavutil

        try:
            self._conn = mavutil.mavlink_connection(connection, source_system=sysid, dialect="common",
                                                    autoreconnect=True)
        except Exception as exc:  # pymavlink raises bare OSError/ValueError/SerialException
            raise LinkError(f"{connection}: cannot open: {exc}") from None
        self.name = connection

    def write(self, time_us: int, frame: bytes) -> None:
        try:
            self._conn.write(frame)
        except OSError as exc:
            raise LinkError(f"{self.name}: send failed: {exc.strerror or exc}") from None

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> MavlinkSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class McapSink:
    """navsvc's MCAP logger: raw inbound frames, the run in the metadata, and (if given) the IMU's
    true biases on ``/truth/biases`` interleaved in time order, for ``navsvc report``."""

    def __init__(self, path: str, metadata: dict[str, str], biases: list[tuple[int, tuple, tuple]] = ()):
        from navsvc.io.mcaplog import McapLogger

        self._log = McapLogger(path, {"sitl": metadata})
        self._biases = list(biases)
        self._next = 0
        self.name = str(self._log.path)

    def write(self, time_us: int, frame: bytes) -> None:
        while self._next < len(self._biases) and self._biases[self._next][0] <= time_us:
            self._log.truth_biases(*self._biases[self._next])
            self._next += 1
        self._log.raw(time_us, frame, "in")

    def close(self) -> None:
        self._log.close()

    def __enter__(self) -> McapSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class TlogSink:
    """A .tlog file (navsvc's writer), stamped in UNIX microseconds."""

    def __init__(self, path: str):
        from navsvc.io.tlog import TlogWriter

        self._w = TlogWriter(path)
        self.name = path

    def write(self, time_us: int, frame: bytes) -> None:
        self._w.write(UNIX_EPOCH_AT_BOOT_US + time_us, frame)

    def close(self) -> None:
        self._w.close()

    def __enter__(self) -> TlogSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RawFileSink:
    """MAVLink frames back to back, nothing else."""

    def __init__(self, path: str):
        try:
            self._f = open(path, "wb")
        except OSError as exc:
            raise LinkError(f"{path}: cannot write: {exc.strerror or exc}") from None
        self.name = path

    def write(self, time_us: int, frame: bytes) -> None:
        self._f.write(frame)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> RawFileSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_CONNECTIONS = ("udpout:", "udpin:", "udp:", "udpbcast:", "tcp:", "tcpin:", "uds:", "unix:", "mcast:", "ws:",
                "wss:", "wsserver:", "/dev/", "com")


def open_sink(out: str, metadata: dict[str, str] | None = None, sysid: int = 1, biases=()):
    """The sink for ``out``: ``*.mcap`` (with ``biases``, see :class:`McapSink`), ``*.tlog``, a
    pymavlink connection (``udpout:``, ``tcp:``, a serial device), else a file of bare frames."""
    if out.endswith(".mcap"):
        return McapSink(out, metadata or {}, biases)
    if out.endswith(".tlog"):
        return TlogSink(out)
    if out.lower().startswith(_CONNECTIONS):
        return MavlinkSink(out, sysid)
    return RawFileSink(out)


def pump(frames: Iterable[tuple[int, bytes]], sink, pacer: Pacer | None = None, progress=None) -> int:
    """Write every frame to ``sink`` (paced if ``pacer``); returns the number written.

    ``progress(time_us, n)`` is called about once per simulated second.
    """
    n = 0
    next_report = None
    for t, frame in frames:
        if pacer is not None:
            pacer.wait(t)
        sink.write(t, frame)
        n += 1
        if progress is not None and (next_report is None or t >= next_report):
            progress(t, n)
            next_report = t + 1_000_000
    return n
