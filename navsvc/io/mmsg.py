"""Many UDP datagrams per system call: Linux's ``recvmmsg``, through ctypes.

Python's socket module reads one datagram per call (``recvmsg``: about 4.6 us each here, its
ancillary data parsed in Python); a flood of 15,000 a second then costs a starved service more
CPU than it gets, the socket overflows and the genuine frames are dropped with the flood's.
:class:`BatchReader` reads up to :data:`BATCH` datagrams per call into fixed slots of one numpy
array, with each one's length, sender and kernel receive time (SO_TIMESTAMPNS) as arrays and the
socket's drop count (SO_RXQ_OVFL), so that a filter can look at every datagram's header bytes
at once (:mod:`navsvc.io.floodguard`) and only the datagrams it keeps become ``bytes``.

:func:`available` says whether this works here (Linux on x86_64 or aarch64, with libc's
``recvmmsg``); elsewhere the link reads one datagram per call as before.
"""

from __future__ import annotations

import ctypes
import errno
import os
import socket

import numpy as np

BATCH = 64  # datagrams per call: the call's cost spread thin, the loop's turn still short
SLOT = 65536  # bytes per datagram slot: any UDP datagram whole (the pages a short one leaves untouched cost nothing)
_CTRL = 64  # control bytes per datagram: a timespec's and a uint32's control messages
_NAME = 16  # a sockaddr_in
_SOL_SOCKET = socket.SOL_SOCKET
_SO_TIMESTAMPNS = 35
_SO_RXQ_OVFL = 40
_MSG_DONTWAIT = 0x40
_MSG_TRUNC = 0x20

# struct mmsghdr on LP64 Linux: struct msghdr (name, namelen, iov, iovlen, control, controllen,
# flags) then msg_len, 64 bytes
_MMSGHDR = np.dtype({"names": ["name", "namelen", "iov", "iovlen", "control", "controllen", "flags", "len"],
                     "formats": ["<u8", "<u4", "<u8", "<u8", "<u8", "<u8", "<i4", "<u4"],
                     "offsets": [0, 8, 16, 24, 32, 40, 48, 56], "itemsize": 64})
_IOVEC = np.dtype({"names": ["base", "len"], "formats": ["<u8", "<u8"], "offsets": [0, 8], "itemsize": 16})


def _libc_recvmmsg():
    if os.uname().sysname != "Linux" or os.uname().machine not in ("x86_64", "aarch64"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        f = libc.recvmmsg
    except (OSError, AttributeError):
        return None
    f.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_void_p]
    f.restype = ctypes.c_int
    return f


_RECVMMSG = _libc_recvmmsg()


def available() -> bool:
    """Whether :class:`BatchReader` can read here."""
    return _RECVMMSG is not None


class BatchReader:
    """Reads a non-blocking UDP socket's queued datagrams, up to :data:`BATCH` per call.

    After :meth:`read` returned ``n``: ``data[k, :lens[k]]`` is datagram ``k`` (k < n),
    ``rx_s[k]`` its kernel receive time (CLOCK_REALTIME seconds; NaN where the kernel gave none),
    ``peer[k]`` its sender's sockaddr_in packed in a uint64 (:meth:`address` turns it into
    ``(host, port)``), ``truncated`` how many were longer than a slot (cut, counted), and
    ``drops`` the socket's count of datagrams dropped for want of buffer (None until the kernel
    first reports one).
    """

    def __init__(self, batch: int = BATCH):
        self.batch = batch
        self.data = np.zeros((batch, SLOT), np.uint8)
        self.lens = np.zeros(batch, np.int64)
        self.rx_s = np.full(batch, np.nan)
        self.peer = np.zeros(batch, np.uint64)
        self.truncated = 0
        self.drops: int | None = None
        self._names = np.zeros((batch, _NAME), np.uint8)
        self._ctrl = np.zeros((batch, _CTRL), np.uint8)
        self._iov = np.zeros(batch, _IOVEC)
        self._iov["base"] = self.data.ctypes.data + np.arange(batch, dtype=np.uint64) * SLOT
        self._iov["len"] = SLOT
        self._hdr = np.zeros(batch, _MMSGHDR)
        self._hdr["name"] = self._names.ctypes.data + np.arange(batch, dtype=np.uint64) * _NAME
        self._hdr["iov"] = self._iov.ctypes.data + np.arange(batch, dtype=np.uint64) * _IOVEC.itemsize
        self._hdr["iovlen"] = 1
        self._hdr["control"] = self._ctrl.ctypes.data + np.arange(batch, dtype=np.uint64) * _CTRL
        self._hdr_ptr = self._hdr.ctypes.data
        self._addresses: dict[int, tuple[str, int]] = {}

    def read(self, fd: int) -> int:
        """The datagrams queued on ``fd`` now, at most :attr:`batch` (0: none); OSError as
        ``recvmsg`` raises it (ECONNREFUSED: a UDP peer that went away)."""
        hdr = self._hdr
        hdr["namelen"] = _NAME  # the kernel writes back what it used: given afresh each call
        hdr["controllen"] = _CTRL
        n = _RECVMMSG(fd, self._hdr_ptr, self.batch, _MSG_DONTWAIT, None)
        if n < 0:
            err = ctypes.get_errno()
            if err in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR):
                return 0
            raise OSError(err, os.strerror(err))
        if n == 0:
            return 0
        h = hdr[:n]
        lens = h["len"].astype(np.int64)
        cut = (h["flags"] & _MSG_TRUNC) != 0
        if cut.any():
            self.truncated += int(cut.sum())
        self.lens[:n] = np.minimum(lens, SLOT)
        self.peer[:n] = self._names[:n, :8].copy().view(np.uint64)[:, 0]
        self._control(n, h["controllen"])
        return n

    def _control(self, n: int, used: np.ndarray) -> None:
        """Each datagram's receive time and the drop count, from its control messages (the
        kernel puts the timestamp first and the drop count after it, the latter only once a
        datagram has been dropped; any other layout is walked one message at a time)."""
        c = self._ctrl[:n]
        words = c[:, :16].copy().view("<u8")  # cmsg_len; level, type as two int32 in the second word
        first_len = words[:, 0]
        level = words[:, 1] & 0xFFFFFFFF
        typ = words[:, 1] >> 32
        stamped = (used >= 32) & (first_len == 32) & (level == _SOL_SOCKET) & (typ == _SO_TIMESTAMPNS)
        ts = c[:, 16:32].copy().view("<i8")
        self.rx_s[:n] = np.where(stamped, ts[:, 0] + ts[:, 1] * 1e-9, np.nan)
        second = c[:, 32:48].copy().view("<u8")
        counted = stamped & (used >= 52) & (second[:, 0] == 20) & ((second[:, 1] & 0xFFFFFFFF) == _SOL_SOCKET) \
            & ((second[:, 1] >> 32) == _SO_RXQ_OVFL)
        if counted.any():
            self._dropped(int(c[np.flatnonzero(counted)[-1], 48:52].copy().view("<u4")[0]))
        for k in np.flatnonzero((~stamped & (used > 0)) | (stamped & ~counted & (used > 32))):
            self._walk(k, int(used[k]))

    def _walk(self, k: int, used: int) -> None:
        buf = bytes(self._ctrl[k, :used])
        at = 0
        while at + 16 <= used:
            clen = int.from_bytes(buf[at:at + 8], "little")
            level = int.from_bytes(buf[at + 8:at + 12], "little")
            typ = int.from_bytes(buf[at + 12:at + 16], "little")
            if clen < 16:
                break
            body = buf[at + 16:at + clen]
            if level == _SOL_SOCKET and typ == _SO_TIMESTAMPNS and len(body) >= 16:
                sec, nsec = int.from_bytes(body[:8], "little", signed=True), int.from_bytes(body[8:16], "little")
                self.rx_s[k] = sec + nsec * 1e-9
            elif level == _SOL_SOCKET and typ == _SO_RXQ_OVFL and len(body) >= 4:
                self._dropped(int.from_bytes(body[:4], "little"))
            at += (clen + 7) & ~7

    def _dropped(self, count: int) -> None:
        self.drops = count if self.drops is None else max(self.drops, count)

    def address(self, packed: int) -> tuple[str, int]:
        """``(host, port)`` of a sender as :attr:`peer` packs it."""
        a = self._addresses.get(packed)
        if a is None:
            b = int(packed).to_bytes(8, "little")
            a = self._addresses[packed] = (socket.inet_ntoa(b[4:8]), int.from_bytes(b[2:4], "big"))
        return a
