"""Reference implementation: navsvc's MCAP writer writes the bytes mcap's own Writer writes
for the same calls (chunked, indexed, summary), and mcap's reader reads them back."""

from __future__ import annotations

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from navsvc.io.mcapwrite import McapWriter

_KINDS = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "": CompressionType.NONE}


def _calls(seed: int) -> list[tuple]:
    rng = random.Random(seed)
    calls: list[tuple] = [("metadata", "config", {"a": "1", "b": "x"})]
    channels = 0
    t = 1_000_000
    for k in range(3000):
        r = rng.random()
        if channels == 0 or r < 0.005:
            calls.append(("schema", f"s{k}", b'{"type":"object"}'))
            calls.append(("channel", f"/topic/{k}", "json", rng.randint(0, 1)))
            channels += 1
        elif r < 0.01:
            calls.append(("flush",))
        elif r < 0.012:
            calls.append(("metadata", f"m{k}", {"k": str(k)}))
        else:
            t += rng.randint(-2000, 20_000)  # now and then earlier than the one before
            calls.append(("message", rng.randint(1, channels), max(t, 0), rng.randbytes(rng.randint(0, 300))))
    return calls


def _replay(calls, w, ours: bool) -> None:
    w.start("", "navsvc test")
    for c in calls:
        if c[0] == "metadata":
            w.add_metadata(c[1], c[2])
        elif c[0] == "schema":
            w.register_schema(c[1], "jsonschema", c[2])
        elif c[0] == "channel":
            w.register_channel(c[1], c[2], c[3])
        elif c[0] == "flush":
            w.flush()
        elif ours:
            w.add_message(c[1], c[2], c[3])
        else:
            w.add_message(c[1], c[2], c[3], c[2])
    w.finish()


@pytest.mark.parametrize("compression", ["lz4", "zstd", ""])
@pytest.mark.parametrize("chunk_size", [4096, 1024 * 1024])
def test_same_bytes_as_mcap_writer(compression, chunk_size):
    calls = _calls(seed=len(compression) + chunk_size)
    ref, ours = io.BytesIO(), io.BytesIO()
    _replay(calls, Writer(ref, chunk_size=chunk_size, compression=_KINDS[compression]), ours=False)
    _replay(calls, McapWriter(ours, chunk_size=chunk_size, compression=compression), ours=True)
    assert len(ours.getvalue()) > 100_000
    assert ours.getvalue() == ref.getvalue()
    # and it reads back: every message, the summary's counts
    reader = make_reader(io.BytesIO(ours.getvalue()))
    sent = [c for c in calls if c[0] == "message"]
    got = [(ch.id, m.log_time, m.data) for _, ch, m in reader.iter_messages(log_time_order=False)]
    assert got == [c[1:] for c in sent]
    assert reader.get_summary().statistics.message_count == len(sent)
