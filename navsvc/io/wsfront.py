"""A TCP front for a WebSocket server that knows only the new name of its subprotocol.

foxglove-sdk's server accepts the Foxglove WebSocket protocol only under its new name,
``foxglove.sdk.v1``, and answers HTTP 400 to a client that offers the old one,
``foxglove.websocket.v1`` (Foxglove before 2025, Lichtblick, foxglove_bridge clients), though
the two are one protocol. :class:`SubprotocolFront` listens where the user asked, relays each
connection to the server on a loopback port, and in the upgrade request alone maps an old
name offered to the new (and the server's choice back to the name the client offered); after
the handshake it copies bytes both ways untouched. Each connection has two daemon threads: a
slow or vanished client never holds up the service.
"""

from __future__ import annotations

import socket
import threading

from ..errors import LinkError

HEAD_MAX = 16384  # an upgrade request's head larger than this is not a browser's: dropped
_PROTOCOL = b"sec-websocket-protocol:"


class SubprotocolFront:
    """Listen on ``host:port`` and relay to ``127.0.0.1:backend_port``, mapping ``aliases``
    (old subprotocol name -> the name the server knows) in the handshake.

    Raises :class:`~navsvc.errors.LinkError` when it cannot listen there.
    """

    def __init__(self, host: str, port: int, backend_port: int, aliases: dict[str, str]):
        self._backend = ("127.0.0.1", backend_port)
        self._aliases = {k.encode(): v.encode() for k, v in aliases.items()}
        try:
            self._listen = socket.create_server((host, port))
        except OSError as exc:
            raise LinkError(f"{host}:{port}: cannot listen ({exc.strerror or exc})") from None
        self.port = self._listen.getsockname()[1]
        self.relayed = 0  # connections relayed
        self.mapped = 0  # of which the client offered only an old name
        self._open: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._closed = False
        threading.Thread(target=self._accept, name="ws-front", daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listen.accept()
            except OSError:  # closed
                return
            threading.Thread(target=self._relay, args=(client,), name="ws-front-conn", daemon=True).start()

    def _relay(self, client: socket.socket) -> None:
        server = None
        try:
            head, rest = _read_head(client)
            if head is None:
                return
            head, back = self._map_request(head)
            server = socket.create_connection(self._backend, timeout=5)
            server.settimeout(None)
            self._track(client, server)
            server.sendall(head + rest)
            answer, rest = _read_head(server)
            if answer is None:
                return
            if back is not None:
                answer = _replace_protocol(answer, lambda name: back if name == self._aliases[back] else name)
            client.sendall(answer + rest)
            with self._lock:
                self.relayed += 1
                self.mapped += back is not None
            threading.Thread(target=_pump, args=(server, client), daemon=True).start()
            _pump(client, server)
        except OSError:
            pass  # a client gone mid-handshake: nothing to tell
        finally:
            for s in (client, server):
                if s is not None:
                    self._untrack(s)

    def _map_request(self, head: bytes) -> tuple[bytes, bytes | None]:
        """The request head with an old name offered mapped to its new one, unless the new one
        is offered too; and the old name mapped (None if none)."""
        offered = _protocols(head)
        for old, new in self._aliases.items():
            if old in offered and new not in offered:
                return _replace_protocol(head, lambda name: new if name == old else name), old
        return head, None

    def _track(self, *socks: socket.socket) -> None:
        with self._lock:
            self._open.update(socks)

    def _untrack(self, s: socket.socket) -> None:
        with self._lock:
            self._open.discard(s)
        try:
            s.close()
        except OSError:
            pass

    def close(self) -> None:
        """Stop listening and drop every relayed connection."""
        if self._closed:
            return
        self._closed = True
        self._listen.close()
        with self._lock:
            socks = list(self._open)
        for s in socks:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


def _read_head(s: socket.socket) -> tuple[bytes | None, bytes]:
    """An HTTP head (through its blank line) and whatever came after it; None if the peer
    closed first or sent more than HEAD_MAX without one."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        part = s.recv(4096)
        if not part or len(buf) > HEAD_MAX:
            return None, b""
        buf += part
    end = buf.index(b"\r\n\r\n") + 4
    return buf[:end], buf[end:]


def _protocols(head: bytes) -> list[bytes]:
    out = []
    for line in head.split(b"\r\n"):
        if line.lower().startswith(_PROTOCOL):
            out += [t.strip() for t in line[len(_PROTOCOL):].split(b",")]
    return out


def _replace_protocol(head: bytes, rename) -> bytes:
    lines = head.split(b"\r\n")
    for i, line in enumerate(lines):
        if line.lower().startswith(_PROTOCOL):
            names = [rename(t.strip()) for t in line[len(_PROTOCOL):].split(b",")]
            lines[i] = line[:len(_PROTOCOL)] + b" " + b", ".join(names)
    return b"\r\n".join(lines)


def _pump(src: socket.socket, dst: socket.socket) -> None:
    """Copy ``src`` to ``dst`` until ``src`` ends; then end ``dst``'s writing side."""
    try:
        while True:
            data = src.recv(65536)
            if not data:
                break
            dst.sendall(data)
    except OSError:
        pass
    try:
        dst.shutdown(socket.SHUT_WR)
    except OSError:
        pass
