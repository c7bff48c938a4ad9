"""`navsvc run --foxglove`: the log's topics served live over the Foxglove WebSocket protocol.

GIVEN a live server on loopback fed by the logger, WHEN a WebSocket client subscribes to
/navsvc/solution/fix, THEN it receives LocationFix messages where the vehicle is.
"""

import base64
import json
import os
import socket
import struct
import time

import pytest

from navsvc.io import foxglove_live
from navsvc.io.foxglove_live import parse_address
from navsvc.errors import NavsvcError


def test_addresses_parse_with_defaults():
    assert parse_address(None) == ("127.0.0.1", 8765) and parse_address("") == ("127.0.0.1", 8765)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000) and parse_address(":0") == ("127.0.0.1", 0)
    with pytest.raises(NavsvcError, match="HOST:PORT"):
        parse_address("host:port")


def test_without_the_sdk_the_line_says_how_to_install_it(monkeypatch):
    import builtins
    from navsvc.io import foxglove_live

    real = builtins.__import__
    monkeypatch.setattr(builtins, "__import__",
                        lambda name, *a, **k: (_ for _ in ()).throw(ImportError(name)) if name == "foxglove"
                        else real(name, *a, **k))
    with pytest.raises(NavsvcError, match=r"pip install 'navsvc\[foxglove\]'"):
        foxglove_live.FoxgloveLive(port=0)


# -- a minimal WebSocket client (RFC 6455), enough for the Foxglove protocol's JSON and binary frames

def _connect(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               "Sec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def _exact(s: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        part = s.recv(n - len(out))
        if not part:
            raise ConnectionError("closed")
        out += part
    return out


def _recv(s: socket.socket) -> tuple[int, bytes]:
    b0, b1 = _exact(s, 2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack(">H", _exact(s, 2))[0]
    elif n == 127:
        n = struct.unpack(">Q", _exact(s, 8))[0]
    return b0 & 0x0F, _exact(s, n)


def _send_text(s: socket.socket, text: str) -> None:
    data, mask = text.encode(), os.urandom(4)
    n = len(data)
    head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
    s.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


def test_a_client_receives_location_fixes_while_the_service_runs(tmp_path):
    if foxglove_live.sdk() is None:
        pytest.skip("the live view needs the optional foxglove-sdk (navsvc[foxglove])")
    from navsvc.io.foxglove_live import FoxgloveLive
    from navsvc.io.mcaplog import McapLogger
    from navsvc.service import Pipeline, load_config, sim_frames

    frames, _ = sim_frames("survey", 1)
    with FoxgloveLive("127.0.0.1", 0) as live, McapLogger(tmp_path / "live.mcap", mirror=live) as logger:
        pipe = Pipeline(load_config(), logger)
        client = _connect(live.port)
        topic, channel_id, deadline = "/navsvc/solution/fix", None, time.monotonic() + 20
        got = []
        while not got and time.monotonic() < deadline:
            for _ in range(200):  # a second of samples between looks at the socket
                pipe.feed(next(frames)[1], "in")
            client.settimeout(0.05)
            try:
                while True:
                    op, payload = _recv(client)
                    if op == 1:  # text: serverInfo, advertise, status
                        msg = json.loads(payload)
                        if msg.get("op") == "advertise" and channel_id is None:
                            for ch in msg["channels"]:
                                if ch["topic"] == topic:
                                    channel_id = ch["id"]
                                    assert ch["encoding"] == "json" and ch["schemaName"] == "foxglove.LocationFix"
                                    _send_text(client, json.dumps({"op": "subscribe", "subscriptions": [
                                        {"id": 7, "channelId": channel_id}]}))
                    elif op == 2 and payload[0] == 1:  # binary message data: opcode, sub id, log time, payload
                        sub, log_ns = struct.unpack_from("<IQ", payload, 1)
                        assert sub == 7
                        got.append((log_ns, json.loads(payload[13:])))
            except (socket.timeout, TimeoutError):
                pass
        client.close()
    assert channel_id is not None, "the solution's LocationFix was never advertised"
    assert got, "no LocationFix received"
    log_ns, fix = got[0]
    assert fix["latitude"] == pytest.approx(44.8, abs=0.05) and fix["longitude"] == pytest.approx(20.4, abs=0.05)
    assert log_ns // 1000 <= pipe.now_us and live.failures == 0


def test_run_with_foxglove_and_no_log_serves_and_stops(capsys):
    if foxglove_live.sdk() is None:
        pytest.skip("the live view needs the optional foxglove-sdk (navsvc[foxglove])")
    from navsvc.cli import main
    assert main(["run", "--fast", "--duration", "3", "--no-log", "--foxglove", "127.0.0.1:0"]) == 0
    out = capsys.readouterr()
    assert "Foxglove live view on ws://127.0.0.1:" in out.err and "log:" not in out.out
