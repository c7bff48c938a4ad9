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


def _damaged(full_log, tmp_path, spans_hit, how, cut=None):
    """The log with chunks ``spans_hit`` (indexes into its chunk spans) damaged ``how``."""
    data = bytearray(full_log.read_bytes())
    spans = _chunk_spans(full_log)
    for k in spans_hit:
        start, end = spans[k]
        how(data, start, end)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data[:cut]))
    return bad, [spans[k] for k in spans_hit]


def _zero_middle(data, start, end):
    mid = (start + end) // 2  # inside the compressed data
    data[mid:mid + 16] = bytes(16)


def test_a_damaged_chunk_costs_only_its_own_messages(full_log, tmp_path):
    # GIVEN a complete log with its middle chunk's data damaged
    n = len(_chunk_spans(full_log))
    bad, (span,) = _damaged(full_log, tmp_path, [n // 2], _zero_middle)
    # WHEN it is read
    reader = LogReader(bad)
    got = _all(reader)
    # THEN every other chunk's messages are read, in order, and the damage is said
    full = _all(LogReader(full_log))
    lost = _chunk_messages(full_log, span)
    assert lost and got == [m for m in full if m not in lost]
    assert "1 damaged part(s) skipped: chunk at byte %d" % span[0] in reader.recovered


def _chunk_messages(path, span):
    """The messages of the chunk record at ``span`` (a log with unique messages)."""
    data = path.read_bytes()
    first = _chunk_spans(path)[0]  # where the channels are defined
    one = path.with_name("one.mcap")
    one.write_bytes(data[:8] + data[first[0]:first[1]])
    defs = _all(LogReader(one))
    if span == first:
        return defs
    one.write_bytes(data[:8] + data[first[0]:first[1]] + data[span[0]:span[1]])
    return [m for m in _all(LogReader(one)) if m not in defs]


def test_bytes_that_are_no_record_are_skipped_to_the_next_chunk(full_log, tmp_path):
    # GIVEN chunk headers overwritten: one zeroed (opcode 0), one with a length past the file's end
    n = len(_chunk_spans(full_log))

    def zero_header(data, start, end):
        data[start:start + 40] = bytes(40)

    def long_length(data, start, end):
        data[start + 1:start + 9] = (1 << 40).to_bytes(8, "little")

    for how in (zero_header, long_length):
        bad, (span,) = _damaged(full_log, tmp_path, [n // 3], how)
        # WHEN it is read
        reader = LogReader(bad)
        got = _all(reader)
        # THEN reading picks up at the next chunk: only that chunk's messages are lost
        full = _all(LogReader(full_log))
        lost = _chunk_messages(full_log, span)
        assert got == [m for m in full if m not in lost], how.__name__
        resumed = _chunk_spans(full_log)[n // 3 + 1][0]  # the next chunk, past this one's indexes
        assert f"bytes {span[0]}-{resumed} are not MCAP records" in reader.recovered, how.__name__


def test_a_cut_file_with_damage_reads_on_to_the_cut(full_log, tmp_path):
    # GIVEN a log cut short (kill -9) that also has a damaged chunk before the cut
    n = len(_chunk_spans(full_log))
    spans = _chunk_spans(full_log)
    cut = spans[-2][1] + 100
    bad, (span,) = _damaged(full_log, tmp_path, [n // 4], _zero_middle, cut=cut)
    reader = LogReader(bad)
    got = _all(reader)
    # THEN both are said, and everything but the damaged chunk up to the cut is read
    assert "truncated" in reader.recovered and "1 damaged part(s) skipped" in reader.recovered
    lost = _chunk_messages(full_log, span)
    full = _all(LogReader(full_log))
    upto = [m for m in full if m[1] <= got[-1][1] and m not in lost]
    assert got == upto and len(got) > 0.8 * len(full)


def test_channels_defined_in_a_damaged_chunk(full_log, tmp_path):
    # GIVEN the first chunk (where every channel is defined) damaged
    bad, (span,) = _damaged(full_log, tmp_path, [0], _zero_middle)
    full = _all(LogReader(full_log))
    lost = _chunk_messages(full_log, span)
    # WHEN the file is complete: its summary names the channels, so only that chunk is lost
    reader = LogReader(bad)
    assert _all(reader) == [m for m in full if m not in lost]
    assert reader.orphaned == 0
    # WHEN it is also cut (no summary): the later messages have no channel; they are counted
    cut = bad.with_name("badcut.mcap")
    cut.write_bytes(bad.read_bytes()[:-200])
    reader = LogReader(cut)
    assert _all(reader) == []
    assert reader.orphaned > 0.9 * (len(full) - len(lost))
    assert f"{reader.orphaned} messages dropped: their channel was defined only in a damaged part" \
        in reader.recovered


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


def test_a_summary_channel_whose_encoding_is_damaged_is_read_from_the_data_instead(full_log, tmp_path):
    # GIVEN the log with one byte of a summary Channel record's message encoding made invalid UTF-8
    # (the fuzz bench's case 5081 of 10,000: a bit flip there ended replay in UnicodeDecodeError)
    import struct
    b = bytearray(full_log.read_bytes())
    summary_start = struct.unpack_from("<Q", b, len(b) - 8 - 20)[0]
    pos = summary_start
    while b[pos] != 0x04:  # the first Channel record of the summary
        pos += 9 + struct.unpack_from("<Q", b, pos + 1)[0]
    body = pos + 9
    topic_len = struct.unpack_from("<I", b, body + 4)[0]
    encoding = body + 4 + 4 + topic_len
    assert struct.unpack_from("<I", b, encoding)[0] > 0
    b[encoding + 4] = 0xD6
    bad = tmp_path / "bad-summary.mcap"
    bad.write_bytes(bytes(b))
    # THEN every record is read as from the clean file (the channels from the data section), no exception
    reader = LogReader(bad)
    assert _all(reader) == _all(LogReader(full_log))
    assert reader.topics() == LogReader(full_log).topics()
