"""A run of RAW_IMU frames decoded in one call: the replay's hot path.

A log replays one frame per message, most of them RAW_IMU of one sensor. The
:class:`~navsvc.io.codec.Decoder` takes them one by one in Python; here a
numba kernel takes a whole run of them, with the same checks in the same
order, for as long as each frame is one the decoder would accept without a
second look: a whole unsigned MAVLink 2 frame of the stream already selected,
a good CRC, no saturated or out-of-range axis, and a timestamp that continues
its clock (no reboot, jump, duplicate or re-anchor). The first frame that is
anything else ends the run, and the decoder takes it as usual, so counts and
rejections are the decoder's own.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .timeline import UNIX_MIN_US

RAW_IMU = 27
RAW_IMU_CRC_EXTRA = 144
RAW_IMU_LEN = 29  # payload with extensions: time_usec u64, 9 x int16, id u8, temperature i16
_INT16_MAX = 0x7FFF

# the int64 parameters and clock state the kernel reads and updates
SYSID, COMPID, SENSOR, UNIX, OFFSET, CLOCK_LAST_RAW, CLOCK_LAST_STEP, STREAM_LAST_RAW, STREAM_LAST_T, LATEST, \
    REBOOT_US, JUMP_US = range(12)
# the float64 ones
RAW_ACCEL2, RAW_GYRO2, ACCEL_SCALE, GYRO_SCALE, MAG_SCALE = range(5)


@njit(cache=True)
def _crc(buf, start, end, extra):
    crc = 0xFFFF
    for k in range(start, end + 1):
        b = buf[k] if k < end else extra
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@njit(cache=True)
def _i16(p, k):
    v = p[k] | (p[k + 1] << 8)
    return v - 65536 if v >= 32768 else v


@njit(cache=True)
def raw_imu_run(buf, starts, lens, start, stop, ip, fp, out_t, out_gyro, out_accel, out_mag):
    """Decode frames ``start``.. while each is an ordinary RAW_IMU frame (module docstring);
    returns the index of the first that is not. ``ip`` (int64) holds the clock state and is
    updated; rates, forces and magnetometer (NaN when absent) go to the ``out_`` arrays."""
    p = np.zeros(RAW_IMU_LEN, np.int64)
    raw = np.zeros(9, np.int64)
    i = start
    while i < stop:
        s, n = starts[i], lens[i]
        if n < 12 or buf[s] != 0xFD:
            break
        plen = buf[s + 1]
        if (n != 12 + plen or buf[s + 2] != 0 or buf[s + 5] != ip[SYSID] or buf[s + 6] != ip[COMPID]
                or buf[s + 7] != RAW_IMU or buf[s + 8] != 0 or buf[s + 9] != 0):
            break
        end = s + 10 + plen
        if _crc(buf, s + 1, end, RAW_IMU_CRC_EXTRA) != (buf[end] | (buf[end + 1] << 8)):
            break
        # MAVLink 2 trims trailing zero bytes: the rest of the payload is zero
        for k in range(RAW_IMU_LEN):
            p[k] = buf[s + 10 + k] if k < plen else 0
        if p[26] != ip[SENSOR]:
            break
        t_raw = 0
        for k in range(8):
            t_raw |= p[k] << (8 * k)
        pinned = False  # an int16 axis at a limit: the sensor was saturated
        for k in range(9):
            raw[k] = _i16(p, 8 + 2 * k)
            if k < 6 and (raw[k] >= _INT16_MAX or raw[k] <= -_INT16_MAX):
                pinned = True
        if pinned:
            break
        xa, ya, za, xg, yg, zg = raw[0], raw[1], raw[2], raw[3], raw[4], raw[5]
        if xa * xa + ya * ya + za * za > fp[RAW_ACCEL2] or xg * xg + yg * yg + zg * zg > fp[RAW_GYRO2]:
            break
        # the timeline's steady state (timeline.Stream.map); anything else is the decoder's
        if t_raw <= 0 or (t_raw >= UNIX_MIN_US) != (ip[UNIX] != 0):
            break
        step = t_raw - ip[CLOCK_LAST_RAW]
        if step < -ip[REBOOT_US] or step > ip[JUMP_US] or t_raw <= ip[STREAM_LAST_RAW]:
            break
        t = t_raw + ip[OFFSET]
        if t <= ip[STREAM_LAST_T]:
            break
        ip[STREAM_LAST_RAW] = t_raw
        ip[STREAM_LAST_T] = t
        if step > 0:
            ip[CLOCK_LAST_STEP] = step
            ip[CLOCK_LAST_RAW] = t_raw
        if t > ip[LATEST]:
            ip[LATEST] = t
        out_t[i] = t
        sa, sg = fp[ACCEL_SCALE], fp[GYRO_SCALE]
        out_accel[i, 0], out_accel[i, 1], out_accel[i, 2] = xa * sa, ya * sa, za * sa
        out_gyro[i, 0], out_gyro[i, 1], out_gyro[i, 2] = xg * sg, yg * sg, zg * sg
        if raw[6] != 0 or raw[7] != 0 or raw[8] != 0:
            sm = fp[MAG_SCALE]
            out_mag[i, 0], out_mag[i, 1], out_mag[i, 2] = raw[6] * sm, raw[7] * sm, raw[8] * sm
        else:
            out_mag[i, 0] = np.nan
        i += 1
    return i
