"""Links: where MAVLink bytes come from and go to.

A :class:`Link` moves raw bytes only; framing and meaning are the codec's.
:class:`MemoryLink` is the in-memory fake the whole service runs on in tests.
"""

from __future__ import annotations

from collections import deque
from typing import Iterable, Protocol, runtime_checkable


@runtime_checkable
class Link(Protocol):
    """Raw bytes in and out.

    ``recv`` returns the chunks that arrived (datagrams, stream reads), waiting
    at most ``timeout_s`` for the first; ``eof`` is True once the source can
    deliver nothing more (a drained fake, a finished file); live links never
    reach it.
    """

    name: str

    def recv(self, timeout_s: float = 0.0) -> list[bytes]: ...

    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...

    @property
    def eof(self) -> bool: ...

    def __enter__(self): ...

    def __exit__(self, *exc) -> None: ...


class MemoryLink:
    """An in-memory link: preloaded input, captured output.

    Parameters
    ----------
    chunks : iterable of bytes
        What ``recv`` delivers, in order.
    batch : int
        At most this many chunks per ``recv`` call.
    name : str
    peer : MemoryLink, optional
        Where ``send`` delivers (see :meth:`pair`); sent bytes are also kept in ``sent``.
    open_ended : bool
        If True, ``eof`` stays False when the input is drained (more may be ``push``-ed).
    """

    def __init__(self, chunks: Iterable[bytes] = (), *, batch: int = 64, name: str = "memory",
                 peer: "MemoryLink | None" = None, open_ended: bool = False):
        self.name = name
        self._in: deque[bytes] = deque(chunks)
        self._batch = batch
        self.peer = peer
        self.open_ended = open_ended
        self.sent: list[bytes] = []
        self.closed = False

    @classmethod
    def pair(cls, name_a: str = "a", name_b: str = "b") -> tuple["MemoryLink", "MemoryLink"]:
        """Two open-ended links wired to each other: what one sends, the other receives."""
        a = cls(name=name_a, open_ended=True)
        b = cls(name=name_b, open_ended=True, peer=a)
        a.peer = b
        return a, b

    def push(self, data: bytes) -> None:
        """Queue more input."""
        self._in.append(bytes(data))

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        """Up to ``batch`` queued chunks; never waits (a fake has nothing to wait for)."""
        if self.closed:
            return []
        out = []
        while self._in and len(out) < self._batch:
            out.append(self._in.popleft())
        return out

    def send(self, data: bytes) -> None:
        if self.closed:
            return
        self.sent.append(bytes(data))
        if self.peer is not None:
            self.peer.push(data)

    @property
    def eof(self) -> bool:
        return self.closed or (not self._in and not self.open_ended)

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> "MemoryLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
