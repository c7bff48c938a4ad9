"""The smoother's checkpoints on disk: a :class:`navsvc.smoother.CheckpointStore` whose memory
does not grow with the log.

Each full chunk of checkpoints is written to one raw file (its fields one after the other, as
they are in memory: no archive, no checksum to work out) in a temporary directory (under
``dir``, default the system's), and read back, last first, by the backward pass; a file is
deleted once read, the directory when the store closes (a context manager), or else when it is
collected or the interpreter exits (a run that failed leaves nothing behind).

The writing is done by a thread beside the forward pass (a copy of the chunk, so the recorder
may fill its arrays again at once); one write at a time is in flight, so what the store holds
in memory is at most the chunk being written or the chunk being read. A write that failed is
said at the next :meth:`DiskCheckpoints.put` or when the chunks are read back.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ..errors import LogError
from ..smoother import Chunk


class DiskCheckpoints:
    """Chunks of checkpoints in files, written beside the forward pass, read back last first."""

    def __init__(self, dir: str | Path | None = None):
        try:
            self._dir = tempfile.TemporaryDirectory(prefix="navsvc-smoother-", dir=dir, ignore_cleanup_errors=True)
        except OSError as exc:
            raise LogError(f"cannot make the smoother's checkpoint directory in {dir or tempfile.gettempdir()}: "
                           f"{exc.strerror or exc}") from None
        self.path = Path(self._dir.name)
        self._files: list[tuple[Path, list[tuple[str, np.dtype, tuple]]]] = []  # each file's fields' layout
        self._writer: ThreadPoolExecutor | None = None
        self._pending: Future | None = None
        self.bytes_written = 0

    def __enter__(self) -> "DiskCheckpoints":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def put(self, chunk: Chunk) -> None:
        self.flush()  # one write in flight: the memory held stays one chunk
        arrays = [(name, a.copy()) for name, a in chunk.arrays().items()]
        f = self.path / f"{len(self._files):06d}.bin"
        self._files.append((f, [(name, a.dtype, a.shape) for name, a in arrays]))
        self.bytes_written += sum(a.nbytes for _n, a in arrays)
        if self._writer is None:
            self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="navsvc-checkpoints")
        self._pending = self._writer.submit(_write, f, arrays)

    def flush(self) -> None:
        """Wait for the write in flight; a failed one is a :class:`LogError`."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def last_first(self) -> Iterator[Chunk]:
        self.flush()
        while self._files:
            f, layout = self._files.pop()
            try:
                with open(f, "rb") as fh:
                    chunk = Chunk.of({name: np.fromfile(fh, dtype, int(np.prod(shape))).reshape(shape)
                                      for name, dtype, shape in layout})
            except (OSError, ValueError) as exc:
                raise LogError(f"cannot read the smoother's checkpoints from {f}: {exc}") from None
            f.unlink()
            yield chunk

    def close(self) -> None:
        if self._writer is not None:
            self._writer.shutdown(wait=True)
            self._writer = None
        self._pending = None
        self._files.clear()
        self._dir.cleanup()


def _write(f: Path, arrays: list[tuple[str, np.ndarray]]) -> None:
    try:
        with open(f, "wb") as fh:
            for _name, a in arrays:
                a.tofile(fh)
    except OSError as exc:
        raise LogError(f"cannot write the smoother's checkpoints to {f}: {exc.strerror or exc}") from None
