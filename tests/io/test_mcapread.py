"""The log reader: truncated and damaged files, other writers' files, agreement with the mcap package."""

import io

import pytest
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer

from navsvc.errors import LogError
from navsvc.io.mcaplog import McapLogger
from navsvc.io.mcapread import LogReader
from navsvc.types import NavMode, NavSolution


def _sol(t):
    return NavSolution(t, NavMode.AIDED, 0.7, 0.2, 50.0, (t * 1e-6, 0.0, 0.0), (1.0, 0.0, 0.0),
                       (1.0, 0.0, 0.0, 0.0), (1.0, 1.0, 2.0), (0.1, 0.1, 0.1), (0.01, 0.01, 0.02),
                       (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)


@pytest.fixture(scope="module")
def full_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("read") / "full.mcap"
    with McapLogger(path, {"navsvc": {"scenario": "unit"}}, chunk_size=8192, flush_interval_s=0.5) as log:
        for k in range(3000):
            t = 2000 * k
            log.raw(t, k.to_bytes(4, "little") * 5)
            if k % 10 == 0:
                log.solution(_sol(t))
    return path


def _all(reader):
    return list(reader.records())


def test_truncated_file_reads_up_to_the_cut(full_log, tmp_path):
    data = full_log.read_bytes()
    full = _all(LogReader(full_log))
    cuts = sorted({0, 3, 8, 20, 60, 200, 500, len(data) - 1, len(data) - 8, len(data) - 100}
                  | set(range(1000, len(data), len(data) // 37)))
    previous = 0
    for cut in cuts:
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        reader = LogReader(part)  # never raises on a cut file
        got = _all(reader)
        assert got == full[:len(got)], cut  # a prefix of the complete file's messages
        assert len(got) >= previous, cut  # more file, more messages
        previous = len(got)
        assert not reader.complete or cut == len(data)
        assert "truncated" in reader.recovered
        if cut > 500:
            assert reader.metadata == {"navsvc": {"scenario": "unit"}}
    assert previous > 0.9 * len(full)


def test_cut_at_a_chunk_end_keeps_that_whole_chunk(full_log, tmp_path):
    data = full_log.read_bytes()
    chunk_ends = [end for _, end in _chunk_spans(full_log)]
    cut = chunk_ends[len(chunk_ends) // 2]
    part = tmp_path / "atchunk.mcap"
    part.write_bytes(data[:cut])
    r = LogReader(part)
    assert r.chunks == len(chunk_ends) // 2 + 1
    last_t = max(t for _, t, _ in r.records())
    assert last_t // 1000 == r.end_time_us


def _chunk_spans(path):
    reader = LogReader(path)
    spans, start = [], None
    with open(path, "rb") as f:
        for op, body, end in reader._records(f, headers_only=True):
            if op == 0x06:
                spans.append((start, end))
            start = end
    return spans


def test_damaged_chunk_ends_the_reading_without_raising(full_log, tmp_path):
    data = bytearray(full_log.read_bytes())
    spans = _chunk_spans(full_log)
    start, end = spans[len(spans) // 2]
    mid = (start + end) // 2  # inside the compressed data of a middle chunk
    data[mid:mid + 16] = bytes(16)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    reader = LogReader(bad)
    got = _all(reader)
    full = _all(LogReader(full_log))
    assert 0 < len(got) < len(full) and got == full[:len(got)]
    assert reader.damaged and "reading stopped" in reader.recovered


def test_topic_counts_from_the_summary_match_a_full_pass(full_log, tmp_path):
    reader = LogReader(full_log)
    by_pass = {}
    for topic, _, _ in reader.records():
        by_pass[topic] = by_pass.get(topic, 0) + 1
    assert reader._summary_counts() == by_pass == reader.topics()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full_log.read_bytes()[:-100])  # no footer: counted by a pass
    r = LogReader(cut)
    assert not r.complete
    assert r.topics() == by_pass  # the cut only lost the summary


def test_agrees_with_the_mcap_package(full_log):
    ours = [(topic, t, data) for topic, t, data in LogReader(full_log).records()]
    with open(full_log, "rb") as f:
        theirs = [(ch.topic, m.log_time, m.data) for _, ch, m in NonSeekingReader(f).iter_messages()]
    assert ours == theirs


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4, CompressionType.ZSTD])
@pytest.mark.parametrize("chunking", [True, False])
def test_reads_other_writers_files(tmp_path, compression, chunking):
    buf = io.BytesIO()
    w = Writer(buf, compression=compression, use_chunking=chunking, chunk_size=256)
    w.start()
    sid = w.register_schema("s", "jsonschema", b'{"type":"object"}')
    a = w.register_channel("/a", "json", sid)
    b = w.register_channel("/b", "cdr", 0)
    for k in range(100):
        w.add_message(a, 1000 * k, b'{"k":%d}' % k, 1000 * k)
        w.add_message(b, 1000 * k + 1, b"\x00\x01", 1000 * k + 1)
    w.finish()
    path = tmp_path / "other.mcap"
    path.write_bytes(buf.getvalue())
    r = LogReader(path)
    assert r.complete
    assert [d["k"] for _, _, d in r.messages()] == list(range(100))  # only the JSON channel decodes
    assert r.topics() == {"/a": 100, "/b": 100}
    assert r.schemas()["/a"] == ("json", "s", {"type": "object"})


def test_not_an_mcap_file_or_no_file(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"definitely not mcap")
    with pytest.raises(LogError, match="not an MCAP file"):
        LogReader(p)
    with pytest.raises(LogError, match="cannot read"):
        LogReader(tmp_path / "missing.mcap")


@pytest.mark.parametrize("crcs", [True, False])
def test_random_damage_never_raises_while_reading(tmp_path, crcs):
    import random
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.NONE, enable_crcs=crcs, chunk_size=512)
    w.start()
    w.add_metadata("navsvc", {"scenario": "fuzz"})
    sid = w.register_schema("s", "jsonschema", b'{"type":"object"}')
    a = w.register_channel("/a", "json", sid)
    for k in range(300):
        w.add_message(a, 1000 * k, b'{"k":%d}' % k, 1000 * k)
    w.finish()
    clean = buf.getvalue()
    rng = random.Random(5)
    path = tmp_path / "fuzz.mcap"
    for _ in range(150):
        data = bytearray(clean)
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(8, len(data))  # keep the magic: a file that is not MCAP is refused up front
            data[i] = rng.randrange(256)
        path.write_bytes(bytes(data))
        reader = LogReader(path)
        list(reader.messages())  # never raises: damage ends the reading (or a message is skipped)
        reader.topics()
        reader.schemas()
