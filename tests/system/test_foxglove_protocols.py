"""The Foxglove live view with a real WebSocket client (the `websockets` package): GIVEN the live
server, WHEN a client offers the protocol's old name (foxglove.websocket.v1), its new one or both,
THEN it is let in under the name it offered and gets the channels and their messages; the SDK's
own lines go through navsvc's logging, silent with --quiet."""

import json
import logging
import struct

import pytest

from navsvc.io import foxglove_live

pytestmark = pytest.mark.skipif(foxglove_live.sdk() is None,
                                reason="the live view needs the optional foxglove-sdk (navsvc[foxglove])")
ws_client = pytest.importorskip("websockets.sync.client", reason="websockets (in the test extra)")


def _channels_and_a_message(url, protocols, live, channel):
    with ws_client.connect(url, subprotocols=protocols, open_timeout=5) as ws:
        chosen = ws.subprotocol
        topics = {}
        while "/x/state" not in topics:
            msg = json.loads(ws.recv(timeout=5))
            if msg["op"] == "advertise":
                topics.update({c["topic"]: c for c in msg["channels"]})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": topics["/x/state"]["id"]}]}))
        for _ in range(50):  # until the subscription is in: each message after it arrives
            live.write(channel, 1_000_000, b'{"v": 1}')
            try:
                data = ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            if isinstance(data, bytes) and data[0] == 1:
                sub, log_ns = struct.unpack_from("<IQ", data, 1)
                return chosen, topics["/x/state"], (sub, log_ns, json.loads(data[13:]))
    return chosen, topics["/x/state"], None


@pytest.mark.parametrize("protocols", [["foxglove.websocket.v1"], ["foxglove.sdk.v1"],
                                       ["foxglove.websocket.v1", "foxglove.sdk.v1"]])
def test_either_name_of_the_protocol_gets_the_channels(protocols):
    with foxglove_live.FoxgloveLive("127.0.0.1", 0, quiet=True) as live:
        channel = live.channel("/x/state", "json", "x.State", {"type": "object"})
        chosen, ch, msg = _channels_and_a_message(live.url, protocols, live, channel)
    assert chosen == ("foxglove.sdk.v1" if "foxglove.sdk.v1" in protocols else "foxglove.websocket.v1")
    assert ch["encoding"] == "json" and ch["schemaName"] == "x.State"
    assert msg == (3, 1_000_000_000, {"v": 1})


def _refused_client(live) -> None:
    with pytest.raises(Exception, match="400"):  # neither name: the SDK's own refusal
        ws_client.connect(live.url, subprotocols=["something.else"], open_timeout=5).close()


@pytest.mark.parametrize("quiet", [False, True])
def test_the_sdks_lines_are_navsvcs_warnings_and_quiet_with_quiet(quiet, caplog):
    caplog.set_level(logging.DEBUG)
    with foxglove_live.FoxgloveLive("127.0.0.1", 0, quiet=quiet) as live:
        _refused_client(live)
        import time
        time.sleep(0.3)  # the SDK logs from its own threads
    ours = [r for r in caplog.records if r.name == "navsvc.io.foxglove_live"]
    sdk_own = [r for r in caplog.records if r.name.split(".")[0] in ("foxglove", "tungstenite")]
    assert sdk_own == []  # nothing straight from the SDK's loggers
    if quiet:
        assert ours == []
    else:
        assert any(r.levelno == logging.WARNING and "navsvc: foxglove live view: Dropping client" in r.getMessage()
                   and "handshake failed" in r.getMessage() for r in ours)
