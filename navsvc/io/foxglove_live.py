"""The log's topics served live over the Foxglove WebSocket protocol (``navsvc run --foxglove``).

:class:`FoxgloveLive` is a mirror for :class:`navsvc.io.mcaplog.McapLogger`:
every JSON channel the logger registers (``/navsvc/solution/fix``,
``/navsvc/pose``, ``/tf``, ``/navsvc/error``, ``/gnss/fix``, ``/log``, ...) is
advertised with the same topic and schema, and every message the logger
writes goes out with its log time, so Foxglove shows the vehicle on its map
while it flies, with the same layout (``foxglove/navsvc-layout.json``) as a
recorded log. The server is foxglove-sdk's (``pip install 'navsvc[foxglove]'``);
it runs on its own threads, and a client that is slow or gone never holds the
service up. Raw MAVLink channels are not mirrored (they are not JSON).

Clients may offer either name of the protocol: the SDK knows only
``foxglove.sdk.v1``, so it listens on a loopback port behind a
:class:`~navsvc.io.wsfront.SubprotocolFront` that lets ``foxglove.websocket.v1``
clients in too. The SDK's own log lines (a client dropped, a connection reset)
go through navsvc's logging as warnings, ``navsvc: foxglove live view: ...``,
and are silent with ``--quiet``.
"""

from __future__ import annotations

import json
import logging

from ..errors import LinkError, NavsvcError

_log = logging.getLogger(__name__)
DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
PROTOCOL_ALIASES = {"foxglove.websocket.v1": "foxglove.sdk.v1"}  # the old name -> the one the SDK knows
_SDK_LOGGERS = ("foxglove", "tungstenite")  # where the SDK's Rust side logs (through pyo3-log)


class _ToNavsvc(logging.Handler):
    """The SDK's records, as navsvc's own warnings (a client's trouble is not navsvc's error)."""

    def emit(self, record: logging.LogRecord) -> None:
        _log.log(min(record.levelno, logging.WARNING), "navsvc: foxglove live view: %s", record.getMessage())


_TO_NAVSVC = _ToNavsvc()


def route_sdk_logging(quiet: bool) -> None:
    """The SDK's log lines through navsvc's logger (only warnings and worse; none when ``quiet``).
    Set before the server starts: the SDK reads the levels once."""
    for name in _SDK_LOGGERS:
        lg = logging.getLogger(name)
        lg.handlers[:] = [_TO_NAVSVC]
        lg.propagate = False
        lg.setLevel(logging.WARNING)
    _log.setLevel(logging.ERROR if quiet else logging.NOTSET)


def parse_address(text: str | None) -> tuple[str, int]:
    """``HOST:PORT``, ``:PORT``, ``HOST`` or nothing, with the defaults 127.0.0.1:8765."""
    if not text:
        return DEFAULT_HOST, DEFAULT_PORT
    host, sep, port = text.rpartition(":")
    if not sep:
        return text, DEFAULT_PORT
    try:
        p = int(port)
    except ValueError:
        raise NavsvcError(f"--foxglove {text!r}: expected HOST:PORT (port a number)") from None
    if not 0 <= p <= 65535:
        raise NavsvcError(f"--foxglove {text!r}: port must be 0-65535")
    return host.strip("[]") or DEFAULT_HOST, p


def sdk():
    """The foxglove-sdk module, or None if it is not installed (a folder named ``foxglove`` on the
    path, such as this repository's layout folder, imports as an empty namespace: not the SDK)."""
    try:
        import foxglove
    except ImportError:
        return None
    return foxglove if hasattr(foxglove, "start_server") else None


class FoxgloveLive:
    """A Foxglove WebSocket server mirroring a logger's JSON channels.

    Parameters
    ----------
    host, port : str, int
        Where to listen (port 0: any free port, see :attr:`port`).
    quiet : bool
        The SDK's log lines silent (``--quiet``).

    Raises
    ------
    NavsvcError
        foxglove-sdk is not installed (the line says how to install it).
    LinkError
        The server cannot listen there (address in use, no such address).
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "navsvc",
                 quiet: bool = False):
        foxglove = sdk()
        if foxglove is None:
            raise NavsvcError("--foxglove needs foxglove-sdk: pip install 'navsvc[foxglove]'")
        from .wsfront import SubprotocolFront
        route_sdk_logging(quiet)
        self._fg = foxglove
        self._context = foxglove.Context()  # only the logger's channels reach this server
        try:
            self._server = foxglove.start_server(name=name, host="127.0.0.1", port=0, context=self._context)
        except Exception as exc:  # the SDK raises its own error types for bind failures
            raise LinkError(f"--foxglove: cannot start the server ({exc})") from None
        try:
            self._front = SubprotocolFront(host, port, self._server.port, PROTOCOL_ALIASES)
        except LinkError as exc:
            self._server.stop()
            raise LinkError(f"--foxglove {exc}") from None
        self.host = host
        self.failures = 0
        self._closed = False

    @property
    def port(self) -> int:
        return self._front.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def channel(self, topic: str, encoding: str, schema_name: str, schema: dict | None):
        """A channel to mirror ``topic`` on, or None for one that is not JSON."""
        if encoding != "json":
            return None
        sch = None
        if schema is not None:
            sch = self._fg.Schema(name=schema_name, encoding="jsonschema",
                                  data=json.dumps(schema, separators=(",", ":")).encode())
        return self._fg.Channel(topic, schema=sch, message_encoding="json", context=self._context)

    def write(self, channel, time_us: int, data: bytes) -> None:
        """Send one message (JSON bytes) to the connected clients; never raises."""
        if channel is None or self._closed:
            return
        try:
            channel.log(data, log_time=time_us * 1000)
        except Exception as exc:  # a live view must not stop the navigation
            self.failures += 1
            if self.failures == 1:
                _log.warning("navsvc: foxglove live view: %s (further failures counted)", exc)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._front.close()
            self._server.stop()

    def __enter__(self) -> FoxgloveLive:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
