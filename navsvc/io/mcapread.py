"""Read navsvc MCAP logs, complete or cut short by a crash.

The reader walks the file's records in file order (the order the logger
wrote them, which is the service's order) and parses the records inside each
chunk itself with ``struct``: about 1 us per record plus ``json.loads``,
where the mcap package's readers took 4-10 us when measured,
and it needs no summary section, so a file truncated by ``kill -9`` reads up
to its last complete chunk. Each chunk's CRC is checked. A damaged part costs
only itself: a chunk that fails its CRC or does not decompress is skipped, and
after bytes that are not a record (a wrong length, an unknown opcode) reading
picks up again at the next chunk found beyond them; each is noted in
``recovered``. A complete file's summary names every channel, so a damaged
chunk that held a channel's definition does not lose that channel's later
messages. Memory is one chunk at a time.

What a :class:`LogReader` gives, each a new pass over the file, in file order:
``raw_frames()`` the MAVLink frames for replay; ``messages()`` the JSON
topics decoded; ``samples(topic, cls)`` those as ``navsvc.types`` samples
again; ``records()`` any topic's bytes undecoded (for byte-exact comparisons);
``topics()`` counts (from the summary when the file is complete);
``schemas()`` each topic's encoding and JSON Schema. Times are the logger's
``time_us`` (the MCAP log time in ns // 1000).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import json
import math
import os
import struct
import types as _pytypes
import typing
import zlib
from pathlib import Path
from typing import Any, BinaryIO, Iterator, TypeVar, get_type_hints

from ..errors import FileKindError, LogError

T = TypeVar("T")

MAGIC = b"\x89MCAP0\r\n"

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_STATISTICS, _OP_METADATA, _OP_DATA_END = 0x06, 0x0B, 0x0C, 0x0F

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_FOOTER_LEN = 9 + 20
_OPCODES = range(0x01, 0x10)  # those the MCAP specification defines
_SCAN_BLOCK = 1 << 20  # bytes read at a time while looking for the next chunk after damage

RAW_PREFIX = "/mavlink/raw/"


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    return buf[pos + 4:end].decode(), end


def _string_map(buf: bytes, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


class _Channel:
    __slots__ = ("topic", "encoding", "schema_id")

    def __init__(self, topic: str, encoding: str, schema_id: int):
        self.topic, self.encoding, self.schema_id = topic, encoding, schema_id


def _channel(buf: bytes, pos: int) -> tuple[int, _Channel]:
    """The id and channel of the Channel record at ``pos`` (struct.error, UnicodeDecodeError if damaged)."""
    cid, sid = struct.unpack_from("<HH", buf, pos)
    topic, q = _string(buf, pos + 4)
    enc, _q = _string(buf, q)
    return cid, _Channel(topic, enc, sid)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    return data


class LogReader:
    """A navsvc MCAP log, read tolerantly.

    Parameters
    ----------
    path : str or Path

    Attributes
    ----------
    metadata : dict of str to dict of str to str
        The metadata records (``navsvc``, ``config`` ...).
    complete : bool
        The file ends with its footer (it was closed); False after a crash.
    recovered : str
        One line saying what can be read: complete, or up to which log time
        and byte a truncated file is readable, and every damaged part skipped.
    start_time_us, end_time_us : int or None
        Log time of the first and last readable message, from the chunk headers.
    chunks : int
        Complete chunks in the file.
    damaged : dict of int to str
        Each damaged part met so far (by the scan on opening, then by each pass): its
        byte offset and what was wrong; its bytes were skipped.
    orphaned : int
        Messages dropped in the last pass because their channel was defined only in a
        damaged part.
    bytes_read : int
        How far the current (or last) pass over the file has got, for progress.

    Raises
    ------
    LogError
        No such file, or not an MCAP file.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self.size = os.path.getsize(self.path)
            with open(self.path, "rb") as f:
                head = f.read(len(MAGIC))
                if self.size >= len(MAGIC) + _FOOTER_LEN + len(MAGIC):
                    f.seek(self.size - len(MAGIC) - _FOOTER_LEN)
                    tail = f.read()
                else:
                    tail = b""
        except OSError as exc:
            raise LogError(f"cannot read log {self.path}: {exc.strerror or exc}") from None
        if head != MAGIC[:len(head)] or (len(head) == len(MAGIC) and head != MAGIC):
            # another kind of file where an MCAP was asked for is bad usage; a .mcap that is
            # not one is a bad input
            kind = LogError if self.path.suffix.lower() == ".mcap" else FileKindError
            raise kind(f"{self.path}: not an MCAP file")
        self.complete = tail[-len(MAGIC):] == MAGIC and tail[0] == _OP_FOOTER if tail else False
        self.metadata: dict[str, dict[str, str]] = {}
        self.start_time_us: int | None = None
        self.end_time_us: int | None = None
        self.chunks = 0
        self.readable_bytes = 0
        self.damaged: dict[int, str] = {}
        self.orphaned = 0
        self.bytes_read = 0  # how far the last pass over the file got (for progress bars)
        self.undecodable = 0  # JSON messages that did not parse (only in a damaged file)
        self._schema_records: dict[int, tuple[str, str, bytes]] = {}
        self._scan()

    # ------------------------------------------------------------------ file walking

    def _records(self, f: BinaryIO, headers_only: bool = False) -> Iterator[tuple[int, bytes, int]]:
        """(opcode, body, end offset) of each complete top-level record up to the data end.

        With ``headers_only`` a chunk's body is only its fixed header (the data is
        skipped by seeking), for a cheap scan. Bytes that are not a record are skipped
        up to the next chunk (and noted in :attr:`damaged`); a record running past the
        end of the file with no chunk after its start is the cut of a truncated file.
        """
        if f.read(len(MAGIC)) != MAGIC:
            return
        pos = len(MAGIC)
        while True:
            hdr = f.read(9)
            if len(hdr) < 9:
                return
            op, length = _REC.unpack(hdr)
            end = pos + 9 + length
            if op not in _OPCODES or end > self.size:
                nxt = self._next_chunk(f, pos + 1)
                if nxt is None:
                    if op in _OPCODES:
                        return  # a record cut short: the file ends here
                    self.damaged[pos] = f"bytes {pos}-{self.size} are not MCAP records"
                    return
                self.damaged[pos] = f"bytes {pos}-{nxt} are not MCAP records"
                f.seek(nxt)
                pos = nxt
                continue
            if headers_only and op == _OP_CHUNK:
                body = f.read(min(length, _CHUNK.size))
                f.seek(end)
            else:
                body = f.read(length)
            pos = end
            yield op, body, end
            if op in (_OP_DATA_END, _OP_FOOTER):
                return

    def _next_chunk(self, f: BinaryIO, start: int) -> int | None:
        """The offset of the first plausible chunk record at or after ``start`` (None: none)."""
        head = 9 + _CHUNK.size
        pos = start
        while pos < self.size:
            f.seek(pos)
            block = f.read(_SCAN_BLOCK + head + 4)
            i = block.find(b"\x06")
            while 0 <= i < _SCAN_BLOCK:
                if self._chunk_header_ok(block, i, pos + i):
                    return pos + i
                i = block.find(b"\x06", i + 1)
            pos += _SCAN_BLOCK
        return None

    def _chunk_header_ok(self, block: bytes, i: int, at: int) -> bool:
        """Whether a chunk record starts at ``block[i]`` (offset ``at``): its length agrees with its
        compression name and data length, and it ends inside the file (a chance match of all
        of that in damaged or compressed bytes is below 2^-60)."""
        try:
            _, length = _REC.unpack_from(block, i)
            start, stop, usize, _, clen = _CHUNK.unpack_from(block, i + 9)
            if clen > 4:
                return False
            p = i + 9 + _CHUNK.size
            name = block[p:p + clen]
            (dlen,) = _U64.unpack_from(block, p + clen)
        except struct.error:
            return False
        return (name in (b"", b"lz4", b"zstd") and length == _CHUNK.size + clen + 8 + dlen
                and start <= stop and (name != b"" or dlen == usize) and at + 9 + length <= self.size)

    def _scan(self) -> None:
        with open(self.path, "rb") as f:
            for op, body, end in self._records(f, headers_only=True):
                try:
                    self._scan_record(op, body)
                except (struct.error, UnicodeDecodeError, ValueError) as exc:  # only in a damaged file
                    self.damaged[end - 9 - len(body)] = f"record at byte {end - 9 - len(body)} is malformed ({exc})"
                    continue
                self.readable_bytes = end

    def _scan_record(self, op: int, body: bytes) -> None:
        if op == _OP_METADATA:
            name, p = _string(body, 0)
            self.metadata[name], _ = _string_map(body, p)
        elif op == _OP_CHUNK and len(body) >= _CHUNK.size:
            start, stop, _, _, _ = _CHUNK.unpack_from(body, 0)
            self.chunks += 1
            self._span(start // 1000, stop // 1000)
        elif op == _OP_MESSAGE and len(body) >= _MSG.size:
            t = _MSG.unpack_from(body, 0)[2] // 1000
            self._span(t, t)

    def _span(self, start_us: int, end_us: int) -> None:
        if self.start_time_us is None:
            self.start_time_us, self.end_time_us = start_us, end_us
        else:
            self.start_time_us = min(self.start_time_us, start_us)
            self.end_time_us = max(self.end_time_us, end_us)

    @property
    def recovered(self) -> str:
        """What can be read, in one line, with the damaged parts skipped so far."""
        text = self._describe()
        if self.damaged:
            parts = [self.damaged[k] for k in sorted(self.damaged)]
            more = f"; and {len(parts) - 3} more" if len(parts) > 3 else ""
            text += f"; {len(parts)} damaged part(s) skipped: {'; '.join(parts[:3])}{more}"
        if self.orphaned:
            text += (f"; {self.orphaned} messages dropped: their channel was defined only in a "
                     "damaged part")
        return text

    def _describe(self) -> str:
        span = ""
        if self.start_time_us is not None:
            span = f", log time {self.start_time_us / 1e6:.3f}-{self.end_time_us / 1e6:.3f} s"
        if self.complete:
            return f"complete: {self.chunks} chunks{span}"
        lost = self.size - self.readable_bytes
        tail = f"; the last {lost} bytes (an unfinished record) were dropped" if lost else ""
        return (f"truncated (no footer): read {self.readable_bytes} of {self.size} bytes, "
                f"{self.chunks} complete chunks{span}{tail}")

    def _iter(self, want=None, publish: bool = False) -> Iterator[tuple[_Channel, int, bytes]]:
        """(channel, log_time_ns, data) of every message in file order (``publish``: the
        publish time instead of the log time).

        ``want(channel) -> bool`` selects channels (decided once per channel).
        """
        channels: dict[int, _Channel] = {}
        selected: dict[int, _Channel] = {}
        self.orphaned = 0

        def add_channel(body: bytes, p: int) -> None:
            cid, ch = _channel(body, p)
            channels[cid] = ch
            if want is None or want(ch):
                selected[cid] = ch

        for body, p in self._summary_channels():
            add_channel(body, p)
        msg_unpack = _MSG.unpack_from
        rec_unpack = _REC.unpack_from
        with open(self.path, "rb") as f:
            for op, body, end in self._records(f):
                at = end - len(body) - 9
                self.bytes_read = end
                try:
                    if op == _OP_CHUNK:
                        raw = self._chunk_data(body, at)
                        if raw is None:
                            continue
                        pos, n = 0, len(raw)
                        while pos < n:
                            iop, ilen = rec_unpack(raw, pos)
                            pos += 9
                            if pos + ilen > n:
                                raise ValueError("a record runs past the end of its chunk")
                            if iop == _OP_MESSAGE:
                                cid, _, log_time, pub_time = msg_unpack(raw, pos)
                                if publish:
                                    log_time = pub_time
                                ch = selected.get(cid)
                                if ch is not None:
                                    yield ch, log_time, raw[pos + 22:pos + ilen]
                                elif cid not in channels:
                                    self.orphaned += 1
                            elif iop == _OP_CHANNEL:
                                add_channel(raw, pos)
                            elif iop == _OP_SCHEMA:
                                self._add_schema(raw, pos)
                            pos += ilen
                    elif op == _OP_MESSAGE:
                        cid, _, log_time, pub_time = msg_unpack(body, 0)
                        if publish:
                            log_time = pub_time
                        ch = selected.get(cid)
                        if ch is not None:
                            yield ch, log_time, body[22:]
                        elif cid not in channels:
                            self.orphaned += 1
                    elif op == _OP_CHANNEL:
                        add_channel(body, 0)
                    elif op == _OP_SCHEMA:
                        self._add_schema(body, 0)
                except (struct.error, UnicodeDecodeError, ValueError) as exc:  # only in a damaged file
                    self.damaged[at] = f"record at byte {at} is malformed ({exc})"

    def _summary_records(self) -> tuple[bytes, list[tuple[int, int]]]:
        """A complete file's summary section and (opcode, body offset) of each record in it;
        ``(b"", [])`` if the file has no readable summary."""
        if not self.complete:
            return b"", []
        try:
            with open(self.path, "rb") as f:
                f.seek(self.size - len(MAGIC) - _FOOTER_LEN + 9)
                summary_start, _ = struct.unpack("<QQ", f.read(16))
                if not 0 < summary_start < self.size:
                    return b"", []
                f.seek(summary_start)
                summary = f.read(self.size - len(MAGIC) - _FOOTER_LEN - summary_start)
            records, pos = [], 0
            while pos < len(summary):
                op, length = _REC.unpack_from(summary, pos)
                records.append((op, pos + 9))
                pos += 9 + length
        except (OSError, struct.error):
            return b"", []
        return (summary, records) if pos == len(summary) else (b"", [])

    def _summary_channels(self) -> list[tuple[bytes, int]]:
        """(buffer, offset) of each Channel record in a complete file's summary (its Schema
        records are taken in on the way)."""
        summary, records = self._summary_records()
        out = []
        try:
            for op, pos in records:
                if op == _OP_CHANNEL:
                    _channel(summary, pos)  # it must parse, as the reading will parse it
                    out.append((summary, pos))
                elif op == _OP_SCHEMA:
                    self._add_schema(summary, pos)
        except (struct.error, UnicodeDecodeError, ValueError):
            return []
        return out

    def _chunk_data(self, body: bytes, at: int) -> bytes | None:
        """The records of a chunk, decompressed and checked; None (noted in ``damaged``) if unusable."""
        _, _, usize, crc, clen = _CHUNK.unpack_from(body, 0)
        p = _CHUNK.size
        compression = body[p:p + clen].decode()
        p += clen
        (dlen,) = _U64.unpack_from(body, p)
        if compression not in ("", "zstd", "lz4"):
            self.damaged[at] = f"chunk at byte {at} has an unsupported compression {compression!r}"
            return None
        try:
            raw = _decompress(compression, body[p + 8:p + 8 + dlen], usize)
        except Exception as exc:  # zstd and lz4 raise their own types on damaged data
            self.damaged[at] = f"chunk at byte {at} does not decompress ({exc})"
            return None
        if crc and zlib.crc32(raw) != crc:
            self.damaged[at] = f"chunk at byte {at} fails its CRC"
            return None
        return raw

    def _add_schema(self, buf: bytes, pos: int) -> None:
        (sid,) = _U16.unpack_from(buf, pos)
        name, p = _string(buf, pos + 2)
        enc, p = _string(buf, p)
        (n,) = _U32.unpack_from(buf, p)
        self._schema_records[sid] = (name, enc, buf[p + 4:p + 4 + n])

    # ------------------------------------------------------------------ public

    def raw_frames(self, link: str | None = None) -> Iterator[tuple[int, str, bytes]]:
        """``(time_us, link, frame)`` of every raw MAVLink frame (of ``link``, e.g. "in"), in file order."""
        skip = len(RAW_PREFIX)
        want = (lambda c: c.topic.startswith(RAW_PREFIX)) if link is None else \
            (lambda c: c.topic == RAW_PREFIX + link)
        for ch, t, data in self._iter(want):
            yield t // 1000, ch.topic[skip:], data

    def raw_frames_rx(self) -> Iterator[tuple[int, str, bytes]]:
        """``(rx_us, link, frame)`` of every raw frame: the receive time a live run logged as the
        publish time (for a log without them, the log time again)."""
        skip = len(RAW_PREFIX)
        for ch, t, data in self._iter(lambda c: c.topic.startswith(RAW_PREFIX), publish=True):
            yield t // 1000, ch.topic[skip:], data

    def messages(self, topics: list[str] | None = None) -> Iterator[tuple[str, int, dict]]:
        """``(topic, time_us, message)`` of every JSON message (of ``topics``), in file order."""
        wanted = None if topics is None else set(topics)
        loads = json.loads
        for ch, t, data in self._iter(
                lambda c: c.encoding == "json" and (wanted is None or c.topic in wanted)):
            try:
                d = loads(data)
            except ValueError:
                self.undecodable += 1
                continue
            yield ch.topic, t // 1000, d

    def samples(self, topic: str, cls: type[T]) -> Iterator[T]:
        """The messages of ``topic`` as ``cls`` samples again (e.g. ``/navsvc/solution``, NavSolution)."""
        for _, _, d in self.messages([topic]):
            yield to_sample(cls, d)

    def records(self, topics: list[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        """``(topic, log_time_ns, data)`` of every message (of ``topics``), undecoded, in file order."""
        wanted = None if topics is None else set(topics)
        for ch, t, data in self._iter(None if wanted is None else (lambda c: c.topic in wanted)):
            yield ch.topic, t, data

    def topics(self) -> dict[str, int]:
        """Message count per topic: from the summary of a complete, undamaged file, else by a pass
        over it (what can be read)."""
        counts = self._summary_counts() if self.complete and not self.damaged else None
        if counts is None:
            counts = {}
            for ch, _, _ in self._iter():
                counts[ch.topic] = counts.get(ch.topic, 0) + 1
        return counts

    def _summary_counts(self) -> dict[str, int] | None:
        """Counts per topic from the summary's Statistics and Channel records (None if it has none)."""
        summary, records = self._summary_records()
        topics: dict[int, str] = {}
        per_channel = None
        try:
            for op, pos in records:
                if op == _OP_CHANNEL:
                    cid, ch = _channel(summary, pos)
                    topics[cid] = ch.topic
                elif op == _OP_STATISTICS:
                    p = pos + 8 + 2 + 4 * 4 + 8 + 8
                    (n,) = _U32.unpack_from(summary, p)
                    per_channel = dict(struct.iter_unpack("<HQ", summary[p + 4:p + 4 + n]))
        except (struct.error, UnicodeDecodeError, ValueError):
            return None
        if per_channel is None or not set(per_channel) <= set(topics):
            return None
        counts: dict[str, int] = {}
        for cid, n in per_channel.items():  # two channels may share a topic
            counts[topics[cid]] = counts.get(topics[cid], 0) + n
        return counts

    def schemas(self) -> dict[str, tuple[str, str, dict | None]]:
        """Per topic: ``(message encoding, schema name, JSON Schema or None)`` (a pass over the file)."""
        self._schema_records = {}
        seen: dict[str, tuple[str, int]] = {}

        def note(c: _Channel) -> bool:
            seen[c.topic] = (c.encoding, c.schema_id)
            return False

        for _ in self._iter(note):
            pass
        out = {}
        for topic, (enc, sid) in seen.items():
            rec = self._schema_records.get(sid)
            if rec is None:
                out[topic] = (enc, "", None)
            else:
                name, senc, data = rec
                out[topic] = (enc, name, json.loads(data) if senc == "jsonschema" else None)
        return out


@functools.cache
def _converters(cls: type) -> tuple[tuple[str, Any], ...]:
    def conv(hint):
        origin = typing.get_origin(hint)
        if origin in (typing.Union, _pytypes.UnionType):
            (inner,) = [a for a in typing.get_args(hint) if a is not type(None)]
            f = conv(inner)
            return lambda v: None if v is None else f(v)
        if origin is tuple:
            args = typing.get_args(hint)
            item = conv(args[0]) if len(args) == 2 and args[1] is Ellipsis else None
            if item is not None:
                return lambda v: tuple(item(x) for x in v)
            fs = [conv(a) for a in args]
            return lambda v: tuple(f(x) for f, x in zip(fs, v))
        if isinstance(hint, type) and issubclass(hint, enum.Enum):
            return hint
        if hint is float:  # the logger writes non-finite floats as null
            return lambda v: math.nan if v is None else float(v)
        return lambda v: v

    hints = get_type_hints(cls)
    return tuple((f.name, conv(hints[f.name])) for f in dataclasses.fields(cls))


def to_sample(cls: type[T], d: dict) -> T:
    """A ``navsvc.types`` sample from its logged JSON: tuples, enums and NaN restored."""
    return cls(**{name: conv(d[name]) for name, conv in _converters(cls)})
