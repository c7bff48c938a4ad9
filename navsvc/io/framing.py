"""MAVLink framing and CRC, stated once: what the frame at a magic byte is.

:func:`frame_at` reads the header at a magic byte (MAVLink 1 or 2, the MAVLink 2 signature's
13 bytes), and says whether a whole frame is there, of a message the dialect knows, with a good
CRC (the message's CRC_EXTRA from pymavlink's dialect, :data:`CRC_EXTRAS`); or why not. The
codec's byte-stream parser (:meth:`navsvc.io.codec.Decoder.feed`) and the IMU runs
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
        b = buf[k] if k < end else extra
        tmp = (b ^ (c & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        c = ((c >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return c


@njit(cache=True)
def frame_at(buf, i, n):
    """The frame at the magic byte ``buf[i]`` of ``buf[:n]``: (what, GOOD...; frame length;
    header length; payload length; message id; incompatibility flags)."""
    if buf[i] == MAGIC_V2:
        if n - i < 12:
            return SHORT_HEADER, 0, 10, 0, 0, 0
        plen = np.int64(buf[i + 1])
        iflags = np.int64(buf[i + 2])
        msgid = np.int64(buf[i + 7]) | (np.int64(buf[i + 8]) << 8) | (np.int64(buf[i + 9]) << 16)
        if iflags & ~IFLAG_SIGNED:
            return BAD_HEADER, 0, 10, plen, msgid, iflags
        hlen = 10
        flen = 12 + plen + (SIG_LEN if iflags else 0)
    else:
        if n - i < 8:
            return SHORT_HEADER, 0, 6, 0, 0, 0
        plen = np.int64(buf[i + 1])
        iflags = np.int64(0)
        msgid = np.int64(buf[i + 5])
        hlen = 6
        flen = 8 + plen
    if n - i < flen:
        return INCOMPLETE, flen, hlen, plen, msgid, iflags
    if msgid >= CRC_EXTRAS.shape[0] or CRC_EXTRAS[msgid] < 0:
        return UNKNOWN, flen, hlen, plen, msgid, iflags
    end = i + hlen + plen
    if crc(buf, i + 1, end, np.int64(CRC_EXTRAS[msgid])) != (np.int64(buf[end]) | (np.int64(buf[end + 1]) << 8)):
        return BAD_CRC, flen, hlen, plen, msgid, iflags
    return GOOD, flen, hlen, plen, msgid, iflags
