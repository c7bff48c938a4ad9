"""The smoother's checkpoints on disk: a :class:`navsvc.smoother.CheckpointStore` whose memory
does not grow with the log.

Each full chunk of checkpoints is written to one uncompressed ``.npz`` file in a temporary
directory (under ``dir``, default the system's), and read back, last first, by the backward
pass; a file is deleted once read, the directory when the store closes (a context manager),
or else when it is collected or the interpreter exits (a run that failed leaves nothing
behind). What the store holds in memory is the chunk being read.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import LogError
from ..smoother import Chunk


class DiskCheckpoints:
    """Chunks of checkpoints in files, read back last first."""

    def __init__(self, dir: str | Path | None = None):
        try:
            self._dir = tempfile.TemporaryDirectory(prefix="navsvc-smoother-", dir=dir, ignore_cleanup_errors=True)
        except OSError as exc:
            raise LogError(f"cannot make the smoother's checkpoint directory in {dir or tempfile.gettempdir()}: "
                           f"{exc.strerror or exc}") from None
        self.path = Path(self._dir.name)
        self._files: list[Path] = []
        self.bytes_written = 0

    def __enter__(self) -> "DiskCheckpoints":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def put(self, chunk: Chunk) -> None:
        f = self.path / f"{len(self._files):06d}.npz"
        try:
            np.savez(f, **chunk.arrays())
        except OSError as exc:
            raise LogError(f"cannot write the smoother's checkpoints to {f}: {exc.strerror or exc}") from None
        self._files.append(f)
        self.bytes_written += f.stat().st_size

    def last_first(self) -> Iterator[Chunk]:
        while self._files:
            f = self._files.pop()
            with np.load(f) as z:
                chunk = Chunk.of({k: z[k] for k in Chunk.FIELDS})
            f.unlink()
            yield chunk

    def close(self) -> None:
        self._files.clear()
        self._dir.cleanup()
