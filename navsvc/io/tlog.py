"""MAVLink telemetry logs (.tlog): an 8-byte big-endian UNIX time in microseconds, then one frame, repeated.

That is what MAVProxy, QGroundControl and Mission Planner write. Reading is
tolerant: a truncated tail ends the file (counted ``truncated_tail``), and a
corrupt record is skipped by scanning to the next plausible stamp + frame
(counted ``resync``); the frames themselves are checked by the codec.
"""

from __future__ import annotations

import struct
from collections import Counter
from pathlib import Path
from typing import BinaryIO, Iterator

from ..errors import InputError
from .framing import frame_length

_STAMP = struct.Struct(">Q")
_MAX_STAMP_STEP_US = 86_400_000_000  # a stamp more than a day from the last one is not a stamp


class TlogReader:
    """Iterate ``(time_us, frame)`` over a .tlog file.

    Parameters
    ----------
    path : str or Path
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.counts: Counter = Counter()
        try:
            self._data = self.path.read_bytes()
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read tlog: {exc.strerror or exc}") from None

    def __iter__(self) -> Iterator[tuple[int, bytes]]:
        data = self._data
        n = len(data)
        i = 0
        last: int | None = None
        while i < n:
            if n - i < 8 + 3:
                self.counts["truncated_tail"] += 1
                return
            (stamp,) = _STAMP.unpack_from(data, i)
            flen = frame_length(data, i + 8, n)
            plausible = last is None or abs(stamp - last) <= _MAX_STAMP_STEP_US
            if flen > 0 and plausible:
                if i + 8 + flen > n:
                    self.counts["truncated_tail"] += 1
                    return
                yield stamp, data[i + 8:i + 8 + flen]
                last = stamp
                i += 8 + flen
                self.counts["frames"] += 1
                continue
            nxt = self._resync(i + 1, last)
            self.counts["resync"] += 1
            if nxt < 0:
                return
            i = nxt

    def _resync(self, i: int, last: int | None) -> int:
        data = self._data
        while True:
            j = min((k for k in (data.find(b"\xfd", i + 8), data.find(b"\xfe", i + 8)) if k >= 0),
                    default=-1)
            if j < 0:
                return -1
            start = j - 8
            (stamp,) = _STAMP.unpack_from(data, start)
            if (last is None or abs(stamp - last) <= _MAX_STAMP_STEP_US) and frame_length(data, j, len(data)) > 0:
                return start
            i = start + 1


def read_tlog(path: str | Path) -> Iterator[tuple[int, bytes]]:
    """``(time_us, frame)`` for every record of a .tlog (see :class:`TlogReader`)."""
    return iter(TlogReader(path))


class TlogWriter:
    """Write a .tlog; a context manager, so it cannot be left open.

    Parameters
    ----------
    path : str or Path
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self._f: BinaryIO = self.path.open("wb")
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write tlog: {exc.strerror or exc}") from None

    def write(self, time_us: int, frame: bytes) -> None:
        """One record: the stamp (UNIX microseconds) and one whole frame."""
        self._f.write(_STAMP.pack(time_us) + frame)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
