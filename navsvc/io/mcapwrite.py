"""An MCAP writer with a fast message path, on the mcap library's record types.

mcap's :class:`mcap.writer.Writer` spends about 10 us of Python on every
message (a record object, six stream writes, per-message index objects): at
the solution's 50 Hz and the Foxglove topics beside it, that was a third of a
replay (``navsvc bench speed``). Here a message is one ``struct`` header and
the data appended to the chunk in progress, and its index entry two integers
on a list. Everything else (header, schemas, channels, metadata, chunks, indexes,
statistics, the summary and the footer) is written with mcap's own record
classes, in the same order and layout as its ``Writer`` with chunking, every
index, repeated schemas and channels, statistics and summary offsets: given the
same calls, the two write the same bytes (a test holds us to that).

Write-behind (:meth:`McapWriter.write_behind`, a live loop's): a closed chunk is handed to a
writer thread of its own, which compresses it and writes it (compression and the file's
writes let go of the GIL), so that a chunk's close costs the loop a copy of its bytes; the
queue between them is bounded, and a chunk that finds it full is dropped and counted
(``dropped_chunks``, ``dropped_messages``), never silently and never by blocking the loop:
the schema and channel records it carried go into the next chunk, so the file stays whole.
The bytes written are those written without it, less what was dropped.

Memory: the summary's chunk indexes (one record per chunk, some 400 bytes with a
few dozen channels) go to an unnamed temporary file as each chunk closes, and are
copied into the summary at :meth:`finish` (the file is in the folder of the
stream's file, where it has a name, else in the system's): a live log closes a chunk every 0.1 s
of data, and held in memory they grew a day's run by hundreds of megabytes.
"""

from __future__ import annotations

import os
import queue
import struct
import tempfile
import threading
import time
import zlib
from collections import deque
from typing import BinaryIO

from mcap.data_stream import RecordBuilder
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)
from mcap.opcode import Opcode
from mcap.writer import MCAP0_MAGIC

_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time
_MESSAGE_FIXED = 2 + 4 + 8 + 8


def _compressor(name: str):
    if name == "lz4":
        import lz4.frame
        return lz4.frame.compress
    if name == "zstd":
        import zstandard
        return zstandard.compress
    if name == "":
        return None
    raise ValueError(f"compression {name!r}: expected lz4, zstd or ''")


class McapWriter:
    """Write an MCAP file: chunked, indexed, with a summary.

    Parameters
    ----------
    stream : binary file
        Written to as records are complete; not closed by :meth:`finish`.
    chunk_size : int
        Uncompressed bytes after which the chunk in progress is closed.
    compression : {"lz4", "zstd", ""}
    """

    def __init__(self, stream: BinaryIO, chunk_size: int = 1024 * 1024, compression: str = "zstd"):
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._compress = _compressor(compression)
        self._records = RecordBuilder()  # records outside chunks, until written
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_index_file: BinaryIO | None = None  # the chunk index records, until finish
        self._chunk_count = 0
        self._metadata_indexes: list[MetadataIndex] = []
        self._message_counts: dict[int, int] = {}  # per channel, in the order first written
        self._message_count = 0
        self._metadata_count = 0
        self._start_time = 0
        self._end_time = 0
        # how long the calls that closed a chunk took, (wall s, CPU s of this thread): the live
        # loop waits that long (the most recent ones, and the longest of all)
        self.chunk_close_s: deque[tuple[float, float]] = deque(maxlen=4096)
        self.chunk_close_max_s = 0.0
        # a live loop closes full chunks itself (close_full) once a frame's outputs are out, rather
        # than in the middle of the frame's handling, where the close (0.3-0.6 ms) delays them
        self.defer_close = False
        self._behind: _WriteBehind | None = None
        self.dropped_chunks = 0
        self.dropped_messages = 0
        self._new_chunk()

    def _new_chunk(self) -> None:
        self._chunk_records: list = []  # the schemas and channels this chunk carries
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._index: dict[int, list[int]] = {}  # channel -> [log time, offset, log time, offset, ...]

    # ------------------------------------------------------------------ records

    def start(self, profile: str = "", library: str = "") -> None:
        self._stream.write(MCAP0_MAGIC)
        Header(profile, library).write(self._records)
        self._write_records()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._write_records()
        offset = self._stream.tell()
        self._metadata_count += 1
        Metadata(name=name, metadata=data).write(self._records)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._records.count, name=name))
        self._write_records()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = self._schemas[sid] = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._add_to_chunk(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        cid = len(self._channels) + 1
        channel = self._channels[cid] = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                                schema_id=schema_id, metadata={})
        self._add_to_chunk(channel)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None) -> None:
        """One message; its publish time is its log time (ns) unless given."""
        chunk = self._chunk
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = []
        index.append(log_time)
        index.append(len(chunk))
        chunk += _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, 0, log_time,
                               log_time if publish_time is None else publish_time)
        chunk += data
        # the file's statistics are taken from the chunks' as each is closed
        if self._chunk_messages:
            if log_time < self._chunk_start:
                self._chunk_start = log_time
            elif log_time > self._chunk_end:
                self._chunk_end = log_time
        else:
            self._chunk_start = self._chunk_end = log_time
        self._chunk_messages += 1
        if len(chunk) > self._chunk_size and not self.defer_close:
            self.close_full()

    def close_full(self) -> None:
        """Close the chunk in progress if it has reached the chunk size."""
        if len(self._chunk) > self._chunk_size:
            t0, c0 = time.perf_counter(), time.thread_time()
            self._finish_chunk()
            self._timed(t0, c0)

    def flush(self) -> None:
        """Close the chunk in progress (if it has messages) and flush the stream."""
        closing = self._chunk_messages > 0
        t0, c0 = time.perf_counter(), time.thread_time()
        if self._behind is not None:
            self._finish_chunk(flush=True)
        else:
            self._finish_chunk()
            self._write_records()
            self._stream.flush()
        if closing:
            self._timed(t0, c0)

    def _timed(self, t0: float, c0: float) -> None:
        wall = time.perf_counter() - t0
        self.chunk_close_s.append((wall, time.thread_time() - c0))
        if wall > self.chunk_close_max_s:
            self.chunk_close_max_s = wall

    def finish(self) -> None:
        """The last chunk, the summary and the footer (once the write-behind thread, if any,
        has written what it holds)."""
        if self._behind is not None:
            behind, self._behind = self._behind, None
            behind.end()
            if behind.error is not None:
                raise behind.error
        self._finish_chunk()
        DataEnd(0).write(self._records)
        self._write_records()
        start = self._stream.tell()
        length = crc = 0
        offsets: list[SummaryOffset] = []

        def put(block: bytes) -> None:
            nonlocal length, crc
            self._stream.write(block)
            crc = zlib.crc32(block, crc)
            length += len(block)

        def group(opcode: int, records=(), blocks=()) -> None:
            begin = length
            out = RecordBuilder()
            for r in records:
                r.write(out)
            put(out.end())
            for block in blocks:
                put(block)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=start + begin, group_length=length - begin))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0, metadata_count=self._metadata_count,
            chunk_count=self._chunk_count, message_start_time=self._start_time,
            message_end_time=self._end_time, channel_message_counts=self._message_counts)])
        group(Opcode.CHUNK_INDEX, blocks=self._chunk_index_blocks())
        group(Opcode.ATTACHMENT_INDEX)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = start + length
        out = RecordBuilder()
        for o in offsets:
            o.write(out)
        put(out.end())
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, start, offset_start), crc)
        Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc).write(self._records)
        self._write_records()
        self._stream.write(MCAP0_MAGIC)

    def _chunk_index_blocks(self):
        """The chunk index records written so far, in blocks of 1 MiB (the temporary file closed)."""
        f, self._chunk_index_file = self._chunk_index_file, None
        if f is None:
            return
        with f:
            f.seek(0)
            while block := f.read(1 << 20):
                yield block

    # ------------------------------------------------------------------ plumbing

    def _write_records(self) -> None:
        self._stream.write(self._records.end())

    def _add_to_chunk(self, record) -> None:
        rb = RecordBuilder()
        record.write(rb)
        self._chunk += rb.end()
        self._chunk_records.append(record)
        if len(self._chunk) > self._chunk_size and not self.defer_close:
            self.close_full()

    def write_behind(self, max_chunks: int) -> None:
        """From now on closed chunks are written by a thread of their own, up to ``max_chunks``
        waiting (see the module's docstring); :meth:`finish` waits for them and ends it."""
        if self._behind is None:
            self._behind = _WriteBehind(self, max_chunks)

    @property
    def write_error(self) -> OSError | None:
        """The write-behind thread's failure (it writes nothing more after one), else None."""
        return None if self._behind is None else self._behind.error

    def _finish_chunk(self, flush: bool = False) -> None:
        """Close the chunk in progress: written here, or handed to the write-behind thread
        (``flush``: the file flushed after it) or, with its queue full, dropped and counted."""
        if not self._chunk_messages:
            if flush and self._behind is not None:
                self._behind.put(None)
            return
        job = (bytes(self._chunk), self._index, self._chunk_start, self._chunk_end, flush)
        if self._behind is not None and not self._behind.put(job):
            self.dropped_chunks += 1
            self.dropped_messages += self._chunk_messages
            carried = self._chunk_records
            self._new_chunk()
            for record in carried:  # a reader meets them before the messages that need them
                self._add_to_chunk(record)
            return
        self._chunk_count += 1
        counts = self._message_counts
        for cid, flat in self._index.items():
            counts[cid] = counts.get(cid, 0) + len(flat) // 2
        if self._message_count:
            self._start_time = min(self._start_time, self._chunk_start)
            self._end_time = max(self._end_time, self._chunk_end)
        else:
            self._start_time, self._end_time = self._chunk_start, self._chunk_end
        self._message_count += self._chunk_messages
        self._new_chunk()
        if self._behind is None:
            self._write_chunk(*job)

    def _write_chunk(self, data: bytes, index: dict, start: int, end: int, flush: bool) -> None:
        """A closed chunk's Chunk, MessageIndex and ChunkIndex records (the caller's thread, or
        the write-behind thread's)."""
        packed = self._compress(data) if self._compress is not None else data
        chunk = Chunk(compression=self._compression, data=packed, message_start_time=start,
                      message_end_time=end, uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data))
        self._write_records()
        chunk_offset = self._stream.tell()
        chunk.write(self._records)
        chunk_length = self._records.count
        self._write_records()
        index_offset = self._stream.tell()
        offsets: dict[int, int] = {}
        parts = []
        pos = 0
        for cid, flat in index.items():
            offsets[cid] = index_offset + pos
            n = len(flat) * 8
            parts.append(struct.pack(f"<BQHI{len(flat)}Q", Opcode.MESSAGE_INDEX, 2 + 4 + n, cid, n, *flat))
            pos += 1 + 8 + 2 + 4 + n
        self._stream.write(b"".join(parts))
        rb = RecordBuilder()
        ChunkIndex(message_start_time=start, message_end_time=end,
                   chunk_start_offset=chunk_offset, chunk_length=chunk_length, message_index_offsets=offsets,
                   message_index_length=pos, compression=self._compression, compressed_size=len(packed),
                   uncompressed_size=len(data)).write(rb)
        if self._chunk_index_file is None:  # beside the file written, where it has a name
            name = getattr(self._stream, "name", None)
            self._chunk_index_file = tempfile.TemporaryFile(
                dir=os.path.dirname(os.path.abspath(name)) if isinstance(name, (str, os.PathLike)) else None)
        self._chunk_index_file.write(rb.end())
        if flush:
            self._stream.flush()


class _WriteBehind:
    """The thread that writes a :class:`McapWriter`'s closed chunks (``put``), in order; a
    ``None`` job flushes the file. After a write fails it keeps the error and writes no more."""

    def __init__(self, writer: McapWriter, max_chunks: int):
        self._writer = writer
        self._jobs: queue.Queue = queue.Queue(maxsize=max_chunks)
        self.error: OSError | None = None
        self._thread = threading.Thread(target=self._run, name="navsvc-log-writer", daemon=True)
        self._thread.start()

    def put(self, job) -> bool:
        """Queue ``job``; False (nothing queued) when the queue is full."""
        try:
            self._jobs.put_nowait(job)
        except queue.Full:
            return False
        return True

    def _run(self) -> None:
        w = self._writer
        while (job := self._jobs.get()) != "end":
            if self.error is not None:
                continue
            try:
                if job is None:
                    w._stream.flush()
                else:
                    w._write_chunk(*job)
            except OSError as exc:
                self.error = exc

    def end(self) -> None:
        """Wait until every chunk queued is written, and end the thread."""
        self._jobs.put("end")  # (blocks while the queue is full: the thread is emptying it)
        self._thread.join()
