"""MAVLink framing and CRC, stated once: what the frame at a magic byte is.

:func:`header` reads a frame's header (MAVLink 1 or 2: lengths, flags, sequence, system,
component, message id) and :func:`frame_length` its length from the first three bytes (the
MAVLink 2 signature's 13 bytes counted); every reader of a header calls them, in Python (the
codec's accepted frames, the decoded log topics, the tlog reader) or compiled from the same
source (:data:`header_kernel`, :data:`frame_length_kernel`) inside the compiled code.
:func:`frame_at` says whether a whole frame is at a magic byte, of a message the dialect knows,
with a good CRC (the message's CRC_EXTRA from pymavlink's dialect, :data:`CRC_EXTRAS`); or why
not. The codec's byte-stream parser (:meth:`navsvc.io.codec.Decoder.feed`) and the IMU runs
(:mod:`navsvc.io.imurun`) both ask it, and act on its answer.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import common as mavlink2

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
IFLAG_SIGNED = 0x01
SIG_LEN = 13


def _crc_extras() -> np.ndarray:
    out = np.full(max(mavlink2.mavlink_map) + 1, -1, np.int16)
    for msgid, cls in mavlink2.mavlink_map.items():
        out[msgid] = cls.crc_extra
    return out


# message id -> CRC_EXTRA, -1 for an id the dialect does not know (a constant of the compiled code)
CRC_EXTRAS = _crc_extras()

# what frame_at found
GOOD = 0  # a whole frame of a known message with a good CRC
SHORT_HEADER = 1  # not even the header yet
BAD_HEADER = 2  # MAVLink 2 incompatibility flags we do not know
INCOMPLETE = 3  # the header says more bytes than there are
UNKNOWN = 4  # a whole frame of a message the dialect does not know (or noise that looks like one)
BAD_CRC = 5


@njit(cache=True)
def crc(buf, start, end, extra):
    """MAVLink's CRC (X.25, MCRF4XX) of ``buf[start:end]`` and then the byte ``extra``."""
    c = 0xFFFF
    for k in range(start, end + 1):
        b = np.int64(buf[k]) if k < end else extra  # int64 (a uint8 would lose tmp << 8 in plain Python)
        tmp = (b ^ (c & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        c = ((c >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return c


def header(buf, i: int, n: int) -> tuple[int, int, int, int, int, int, int]:
    """The header of the frame at the magic byte ``buf[i]`` of ``buf[:n]`` (bytes): (header
    length, 10 or 6; payload length; incompatibility flags, 0 for MAVLink 1; sequence; system
    id; component id; message id); all zero where ``buf[:n]`` is shorter than the header.

    Written for every caller: on bytes in Python, on a uint8 array compiled
    (:data:`header_kernel`) or as plain Python (:mod:`navsvc.jitswap`): each byte is taken
    through ``int`` before any arithmetic (an int64 compiled, a Python int in Python; numpy's
    uint8 would overflow or wrap), and every field comes out so."""
    if n - i < 6 or (buf[i] == MAGIC_V2 and n - i < 10):
        return 0, 0, 0, 0, 0, 0, 0
    if buf[i] == MAGIC_V2:  # magic, len, incompat, compat, seq, sysid, compid, msgid x3
        return 10, int(buf[i + 1]), int(buf[i + 2]), int(buf[i + 4]), int(buf[i + 5]), int(buf[i + 6]), \
            int(buf[i + 7]) + int(buf[i + 8]) * 256 + int(buf[i + 9]) * 65536
    return 6, int(buf[i + 1]), 0, int(buf[i + 2]), int(buf[i + 3]), int(buf[i + 4]), int(buf[i + 5])  # magic, len, seq, sysid, compid, msgid


def frame_length(buf, i: int, n: int) -> int:
    """The length of the frame at ``buf[i]`` from its first three bytes (magic, payload length,
    MAVLink 2 incompatibility flags), the signature counted: -1 where fewer than three bytes are
    there; 0 where ``buf[i]`` starts no frame (no magic byte, or flags this code does not know)."""
    if n - i < 3:
        return -1
    if buf[i] == MAGIC_V2:  # (the bytes through int, as in header)
        if int(buf[i + 2]) & ~IFLAG_SIGNED:
            return 0
        return 12 + int(buf[i + 1]) + (SIG_LEN if buf[i + 2] else 0)
    if buf[i] == MAGIC_V1:
        return 8 + int(buf[i + 1])
    return 0


def frame_msgid(frame: bytes) -> int:
    """The message id in the header of one whole frame (v2 or v1), or -1 for too short a one."""
    h = header(frame, 0, len(frame))
    return h[6] if h[0] else -1


def msgid_low_byte(frame: bytes) -> bytes:
    """The low byte of a v2 frame's message id (b"" for a shorter frame): a cheap hint, compared
    with :attr:`navsvc.io.codec.Decoder.imu_run_id_byte`, of a frame that may start an IMU run
    (a slice of the header, not a parse of it: the run's kernel checks each frame whole)."""
    return frame[7:8]


# the same rules compiled, for the compiled code (the kernels call these, never a copy)
header_kernel = njit(cache=True)(header)
frame_length_kernel = njit(cache=True)(frame_length)


@njit(cache=True)
def frame_at(buf, i, n):
    """The frame at the magic byte ``buf[i]`` of ``buf[:n]``: (what, GOOD...; frame length;
    header length; payload length; message id; incompatibility flags)."""
    v2 = buf[i] == MAGIC_V2
    if n - i < (12 if v2 else 8):
        return SHORT_HEADER, 0, 10 if v2 else 6, 0, 0, 0
    hlen, plen, iflags, _seq, _sysid, _compid, msgid = header_kernel(buf, i, n)
    flen = frame_length_kernel(buf, i, n)
    if flen == 0:
        return BAD_HEADER, 0, hlen, plen, msgid, iflags
    if n - i < flen:
        return INCOMPLETE, flen, hlen, plen, msgid, iflags
    if msgid >= CRC_EXTRAS.shape[0] or CRC_EXTRAS[msgid] < 0:
        return UNKNOWN, flen, hlen, plen, msgid, iflags
    end = i + hlen + plen
    if crc(buf, i + 1, end, np.int64(CRC_EXTRAS[msgid])) != (np.int64(buf[end]) | (np.int64(buf[end + 1]) << 8)):
        return BAD_CRC, flen, hlen, plen, msgid, iflags
    return GOOD, flen, hlen, plen, msgid, iflags
