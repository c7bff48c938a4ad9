"""A run of IMU frames decoded in one call: the replay's hot path.

A log replays one frame per message, most of them the IMU message of one
sensor (RAW_IMU from ArduPilot, HIGHRES_IMU from PX4, SCALED_IMU/2/3). The
:class:`~navsvc.io.codec.Decoder` takes them one by one in Python; here a numba
kernel takes a whole run of them, with the same checks in the same order, for
as long as each frame is one the decoder would accept without a second look: a
whole unsigned MAVLink 2 frame of the stream already selected, a good CRC, no
saturated, partial, non-finite or out-of-range reading, and a timestamp that
continues its clock (no reboot, jump, duplicate or re-anchor). The first frame
that is anything else ends the run, and the decoder takes it as usual, so
counts and rejections are the decoder's own.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .timeline import RAW_MAX_US, UNIX_MIN_US

RAW_IMU, HIGHRES_IMU, SCALED_IMU, SCALED_IMU2, SCALED_IMU3 = 27, 105, 26, 116, 129
# message id -> (CRC extra, payload length with extensions)
MESSAGES = {RAW_IMU: (144, 29), HIGHRES_IMU: (93, 63), SCALED_IMU: (170, 24), SCALED_IMU2: (76, 24),
            SCALED_IMU3: (46, 24)}
# the decoder's names of the messages besides RAW_IMU that the kernel takes
IDS = {"HIGHRES_IMU": HIGHRES_IMU, "SCALED_IMU": SCALED_IMU, "SCALED_IMU2": SCALED_IMU2, "SCALED_IMU3": SCALED_IMU3}
_G0_MILLI = 9.80665 * 1e-3  # SCALED_IMU: m/s^2 per mG (as the decoder works it out)
_MAX_LEN = 63
_INT16_MAX = 0x7FFF
_HIGHRES_ACCEL_GYRO = 0x3F  # HIGHRES_IMU fields_updated bits
_HIGHRES_MAG = 0x1C0

# the int64 parameters and clock state the kernel reads (and updates: the clock's and stream's)
MSGID, CRC_EXTRA, SIZE, SYSID, COMPID, SENSOR, UNIX, OFFSET, CLOCK_LAST_RAW, CLOCK_LAST_STEP, \
    STREAM_LAST_RAW, STREAM_LAST_T, LATEST, REBOOT_US, JUMP_US = range(15)
N_INT = 15
# the float64 ones: RAW_IMU count limits (squared) and scales, and the SI limits (squared)
RAW_ACCEL2, RAW_GYRO2, ACCEL_SCALE, GYRO_SCALE, MAG_SCALE, ACCEL2, GYRO2 = range(7)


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
def _payload(buf, s, n, ip, p):
    """The payload of the frame at ``buf[s:s + n]`` into ``p``, zero-padded to full length
    (MAVLink 2 trims trailing zeros), if it is a whole unsigned frame of the hot message and
    source with a good CRC; else False."""
    if n < 12 or buf[s] != 0xFD:
        return False
    plen = buf[s + 1]
    msgid = ip[MSGID]
    if (n != 12 + plen or plen > ip[SIZE] or buf[s + 2] != 0 or buf[s + 5] != ip[SYSID]
            or buf[s + 6] != ip[COMPID] or buf[s + 7] != (msgid & 0xFF) or buf[s + 8] != ((msgid >> 8) & 0xFF)
            or buf[s + 9] != (msgid >> 16)):
        return False
    end = s + 10 + plen
    if _crc(buf, s + 1, end, ip[CRC_EXTRA]) != (np.int64(buf[end]) | (np.int64(buf[end + 1]) << 8)):
        return False
    for k in range(ip[SIZE]):
        p[k] = buf[s + 10 + k] if k < plen else 0
    return True


@njit(cache=True)
def _u64(p, at):
    v = np.int64(0)
    for k in range(8):
        v |= np.int64(p[at + k]) << (8 * k)
    return v  # negative past 2^63: no timestamp the timeline's steady state takes


@njit(cache=True)
def _u32(p, at):
    return np.int64(p[at]) | (np.int64(p[at + 1]) << 8) | (np.int64(p[at + 2]) << 16) | (np.int64(p[at + 3]) << 24)


@njit(cache=True)
def _pinned(raw):
    """An int16 axis at a limit: the sensor was saturated."""
    for k in range(6):
        if raw[k] >= _INT16_MAX or raw[k] <= -_INT16_MAX:
            return True
    return False


@njit(cache=True)
def _i16(p, at):
    v = np.int64(p[at]) | (np.int64(p[at + 1]) << 8)
    return v - 65536 if v >= 32768 else v


@njit(cache=True)
def _service_time(ip, t_raw):
    """The timeline's steady state (timeline.Stream.map), updating the clock state; -1 for
    anything else (the decoder's to handle)."""
    if t_raw <= 0 or t_raw > RAW_MAX_US or (t_raw >= UNIX_MIN_US) != (ip[UNIX] != 0):
        return -1
    step = t_raw - ip[CLOCK_LAST_RAW]
    if step < -ip[REBOOT_US] or step > ip[JUMP_US] or t_raw <= ip[STREAM_LAST_RAW]:
        return -1
    t = t_raw + ip[OFFSET]
    if t <= ip[STREAM_LAST_T]:
        return -1
    ip[STREAM_LAST_RAW] = t_raw
    ip[STREAM_LAST_T] = t
    if step > 0:
        ip[CLOCK_LAST_STEP] = step
        ip[CLOCK_LAST_RAW] = t_raw
    if t > ip[LATEST]:
        ip[LATEST] = t
    return t


@njit(cache=True)
def imu_run(buf, starts, lens, start, stop, ip, fp, out_t, out_gyro, out_accel, out_mag):
    """Decode frames ``start``.. while each is an ordinary frame of the hot IMU stream (module
    docstring); returns the index of the first that is not. ``ip`` holds the clock state and is
    updated; rates, forces and magnetometer (NaN when absent) go to the ``out_`` arrays."""
    p = np.zeros(_MAX_LEN, np.uint8)
    raw = np.zeros(9, np.int64)
    i = start
    while i < stop:
        if not _payload(buf, starts[i], lens[i], ip, p):
            break
        mx = my = mz = math.nan
        msgid = ip[MSGID]
        if msgid == RAW_IMU:
            if p[26] != ip[SENSOR]:
                break
            for k in range(9):
                raw[k] = _i16(p, 8 + 2 * k)
            if _pinned(raw):
                break
            xa, ya, za, xg, yg, zg = raw[0], raw[1], raw[2], raw[3], raw[4], raw[5]
            if xa * xa + ya * ya + za * za > fp[RAW_ACCEL2] or xg * xg + yg * yg + zg * zg > fp[RAW_GYRO2]:
                break
            t = _service_time(ip, _u64(p, 0))
            if t < 0:
                break
            sa, sg = fp[ACCEL_SCALE], fp[GYRO_SCALE]
            ax, ay, az, gx, gy, gz = xa * sa, ya * sa, za * sa, xg * sg, yg * sg, zg * sg
            if raw[6] != 0 or raw[7] != 0 or raw[8] != 0:
                sm = fp[MAG_SCALE]
                mx, my, mz = raw[6] * sm, raw[7] * sm, raw[8] * sm
        elif msgid != HIGHRES_IMU:  # SCALED_IMU/2/3: mG, mrad/s, mgauss; the sensor is the message
            for k in range(9):
                raw[k] = _i16(p, 4 + 2 * k)
            if _pinned(raw):
                break
            sa = _G0_MILLI
            ax, ay, az = raw[0] * sa, raw[1] * sa, raw[2] * sa
            gx, gy, gz = raw[3] * 1e-3, raw[4] * 1e-3, raw[5] * 1e-3
            if ax * ax + ay * ay + az * az > fp[ACCEL2] or gx * gx + gy * gy + gz * gz > fp[GYRO2]:
                break
            t = _service_time(ip, _u32(p, 0) * 1000)
            if t < 0:
                break
            if raw[6] != 0 or raw[7] != 0 or raw[8] != 0:
                mx, my, mz = raw[6] * 1e-3, raw[7] * 1e-3, raw[8] * 1e-3
        else:  # HIGHRES_IMU: float32 fields, and which of them hold data
            f = p[8:60].view(np.float32)
            updated = np.int64(p[60]) | (np.int64(p[61]) << 8)
            if p[62] != ip[SENSOR] or updated & _HIGHRES_ACCEL_GYRO != _HIGHRES_ACCEL_GYRO:
                break
            ax, ay, az, gx, gy, gz = (np.float64(f[0]), np.float64(f[1]), np.float64(f[2]), np.float64(f[3]),
                                      np.float64(f[4]), np.float64(f[5]))
            if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az) and math.isfinite(gx)
                    and math.isfinite(gy) and math.isfinite(gz)):
                break
            if ax * ax + ay * ay + az * az > fp[ACCEL2] or gx * gx + gy * gy + gz * gz > fp[GYRO2]:
                break
            t = _service_time(ip, _u64(p, 0))
            if t < 0:
                break
            m0, m1, m2 = np.float64(f[6]), np.float64(f[7]), np.float64(f[8])
            if updated & _HIGHRES_MAG == _HIGHRES_MAG and math.isfinite(m0) and math.isfinite(m1) \
                    and math.isfinite(m2):
                mx, my, mz = m0, m1, m2
        out_t[i] = t
        out_accel[i, 0], out_accel[i, 1], out_accel[i, 2] = ax, ay, az
        out_gyro[i, 0], out_gyro[i, 1], out_gyro[i, 2] = gx, gy, gz
        out_mag[i, 0], out_mag[i, 1], out_mag[i, 2] = mx, my, mz
        i += 1
    return i
