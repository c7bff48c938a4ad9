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
    """navsvc's MCAP logger: raw inbound frames, the run (and the errors drawn once) in the metadata,
    and the emitter's truth records (:meth:`sitl.emitter.Emitter.stream`) as they come: the IMU's
    true biases on ``/truth/biases`` (for ``navsvc report``), everything else the profile drew over
    time on ``/truth/imu_errors`` and, per fix, on ``/truth/gnss_errors``."""

    def __init__(self, path: str, metadata: dict[str, str], drawn: dict[str, str] | None = None):
        from navsvc.io.mcaplog import McapLogger

        self._log = McapLogger(path, {"sitl": metadata, **({"sitl.errors": drawn} if drawn else {})})
        self.name = str(self._log.path)

    def write(self, time_us: int, item: bytes | dict) -> None:
        if isinstance(item, bytes):
            self._log.raw(time_us, item, "in")
            return
        from navsvc.io.mcaplog import encode_json

        rec = dict(item)
        kind = rec.pop("kind")
        if kind == "imu":
            self._log.truth_biases(time_us, rec.pop("gyro_bias_b"), rec.pop("accel_bias_b"))
            if not rec:
                return
        topic = "/truth/imu_errors" if kind == "imu" else "/truth/gnss_errors"
        cid = self._log.channel(topic, f"sitl.{kind}_errors", {"type": "object"})
        self._log.write(cid, time_us, encode_json({"time_us": time_us, **rec}))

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


def open_sink(out: str, metadata: dict[str, str] | None = None, sysid: int = 1, drawn: dict[str, str] | None = None):
    """The sink for ``out``: ``*.mcap`` (with ``drawn``, see :class:`McapSink`), ``*.tlog``, a
    pymavlink connection (``udpout:``, ``tcp:``, a serial device), else a file of bare frames."""
    if out.endswith(".mcap"):
        return McapSink(out, metadata or {}, drawn)
    if out.endswith(".tlog"):
        return TlogSink(out)
    if out.lower().startswith(_CONNECTIONS):
        return MavlinkSink(out, sysid)
    return RawFileSink(out)


def pump(frames: Iterable[tuple[int, bytes | dict]], sink, pacer: Pacer | None = None, progress=None) -> int:
    """Write every frame (and truth record, for an MCAP sink) to ``sink`` (paced if ``pacer``);
    returns the number of frames written.

    ``progress(time_us, n)`` is called about once per simulated second.
    """
    n = 0
    next_report = None
    for t, frame in frames:
        if pacer is not None:
            pacer.wait(t)
        sink.write(t, frame)
        n += isinstance(frame, bytes)
        if progress is not None and (next_report is None or t >= next_report):
            progress(t, n)
            next_report = t + 1_000_000
    return n
