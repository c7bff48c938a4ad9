"""Reference implementation: navsvc's MCAP writer writes the bytes mcap's own Writer writes
for the same calls (chunked, indexed, summary), and mcap's reader reads them back."""

from __future__ import annotations

import io
import random
import threading
import time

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


def test_written_behind_the_same_bytes():
    # GIVEN the same calls (metadata only at the start, as a log writes it) WHEN the chunks are
    # written by the write-behind thread THEN the file is byte for byte the one written in place
    calls = [c for c in _calls(seed=5) if c[0] != "metadata"]
    plain, behind = io.BytesIO(), io.BytesIO()
    _replay(calls, McapWriter(plain, chunk_size=4096, compression="lz4"), ours=True)
    w = McapWriter(behind, chunk_size=4096, compression="lz4")
    w.write_behind(1000)
    _replay(calls, w, ours=True)
    assert w.dropped_chunks == 0 and w.write_error is None
    assert len(plain.getvalue()) > 100_000 and behind.getvalue() == plain.getvalue()


class _Stalled(io.BytesIO):
    """A stream whose writes from any thread but the main one wait until ``go`` is set."""

    def __init__(self):
        super().__init__()
        self.go = threading.Event()

    def write(self, b):
        if threading.current_thread() is not threading.main_thread():
            self.go.wait()
        return super().write(b)


def test_a_chunk_that_finds_the_queue_full_is_dropped_counted_and_the_file_stays_whole():
    # GIVEN a write-behind of two chunks whose disk stalls WHEN forty chunks close meanwhile,
    # a channel registered in one that is dropped
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    stream = _Stalled()
    w = McapWriter(stream, chunk_size=1 << 20, compression="lz4")  # closed by the flushes alone
    w.start("", "test")
    w.write_behind(2)
    a = w.register_channel("/a", "json", 0)
    sent = []
    for k in range(40):
        if k == 20:
            b = w.register_channel("/b", "json", 0)
        for j in range(50):
            t = (k * 50 + j) * 1000
            w.add_message(a if k < 20 or j % 2 else b, t, bytes(100))
            sent.append(t)
        w.flush()
    stream.go.set()  # the disk back: the last chunk goes whole
    for j in range(10):
        w.add_message(b, (2000 + j) * 1000, bytes(100))
        sent.append((2000 + j) * 1000)
    w.finish()
    # THEN the chunks beyond the queue were dropped and counted, message by message
    assert w.dropped_chunks >= 30 and w.dropped_messages == 50 * w.dropped_chunks
    # and the file reads record by record, each message after its channel's record
    channels, got = set(), []
    for record in StreamReader(io.BytesIO(stream.getvalue())).records:
        if isinstance(record, Channel):
            channels.add(record.id)
        elif isinstance(record, Message):
            assert record.channel_id in channels
            got.append(record.log_time)
    assert len(got) == len(sent) - w.dropped_messages and set(got) <= set(sent)
    assert got[-10:] == sent[-10:]  # /b's, its channel record carried on from the chunk dropped
    reader = make_reader(io.BytesIO(stream.getvalue()))
    assert reader.get_summary().statistics.message_count == len(got)


class _Failing(io.BytesIO):
    def write(self, b):
        if threading.current_thread() is not threading.main_thread():
            raise OSError(28, "No space left on device")
        return super().write(b)


def test_a_write_behind_failure_is_kept_and_raised_at_finish():
    w = McapWriter(_Failing(), chunk_size=4096, compression="lz4")
    w.start("", "test")
    w.write_behind(4)
    c = w.register_channel("/a", "json", 0)
    for k in range(200):
        w.add_message(c, k * 1000, bytes(100))
    w.flush()
    for _ in range(1000):  # the thread's first write fails: kept for the caller to see
        if w.write_error is not None:
            break
        time.sleep(0.01)
    assert isinstance(w.write_error, OSError)
    with pytest.raises(OSError, match="No space left"):
        w.finish()
