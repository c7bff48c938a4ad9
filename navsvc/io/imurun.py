"""The IMU messages' one decoder: MAVLink IMU frames -> SI samples, one frame or a run at a time.

Every IMU frame the :class:`~navsvc.io.codec.Decoder` accepts is decoded here, whether it came
alone (a live datagram: a block of one, :func:`imu_one`) or in a run of a log's frames
(:func:`imu_run`): RAW_IMU from ArduPilot, HIGHRES_IMU from PX4, SCALED_IMU/2/3. The rules on
the values live here only, and each call says why it stopped (``VALUE``, ``PARTIAL``, ...); the
decoder acts on that reason (counts it, selects the stream, maps the time) and does not check
again:

- an int16 axis at +-32767 or -32768 (saturated), a rate or force beyond the codec's limits, a
  non-finite HIGHRES_IMU value: ``VALUE`` (counted ``out_of_range:<TYPE>``);
- HIGHRES_IMU without both accel and gyro flagged in ``fields_updated``: ``PARTIAL``;
- a magnetometer of exact zeros, or not flagged (HIGHRES_IMU), is none (NaN).

A run (:func:`imu_run`) goes on for as long as each frame is a whole unsigned MAVLink 2 frame
of the stream already selected (message, system, component, sensor) with a good CRC, its values
good, and its timestamp in the timeline's steady state (:func:`navsvc.io.timeline.map_time`);
the first that is anything else ends it (``FRAME``, ``VALUE``, ``PARTIAL``, ``SENSOR``,
``CLOCK``), and the decoder takes that frame the usual way.

The message ids, CRC_EXTRA, payload lengths and field offsets come from pymavlink's dialect at
import (:data:`TABLE`); only the units are this module's, as the MAVLink spec fixes them.
"""

from __future__ import annotations

import math
import re
import struct

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import common as mavlink2

from .framing import GOOD, MAGIC_V2, frame_at, header_kernel
from .timeline import TAKEN, map_time

# how a message carries its values (the spec's units, not the dialect's)
KIND_RAW, KIND_SCALED, KIND_HIGHRES = 0, 1, 2  # int16 x codec scales; int16 mG, mrad/s, mgauss; float32 SI
_MESSAGES = (("RAW_IMU", KIND_RAW, -1), ("SCALED_IMU", KIND_SCALED, 0), ("SCALED_IMU2", KIND_SCALED, 1),
             ("SCALED_IMU3", KIND_SCALED, 2), ("HIGHRES_IMU", KIND_HIGHRES, -1))
_AXES = ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag")

# a row of TABLE per message (its CRC_EXTRA is framing's): its id, the full payload length, the kind, the
# time field's offset and whether it is in ms, the sensor id's offset (-1: the message is the
# sensor, FIXED_ID), fields_updated's offset (-1: none), the nine axes' offsets
MSGID, SIZE, KIND, OFF_TIME, TIME_MS, OFF_ID, FIXED_ID, OFF_UPDATED, OFF_AXES = range(9)
N_COLS = OFF_AXES + 9
_AXIS_CODE = {KIND_RAW: "h", KIND_SCALED: "h", KIND_HIGHRES: "f"}


def _offsets(cls) -> dict[str, tuple[int, str]]:
    """Field name -> (offset in the payload, struct code), in wire order (the dialect's)."""
    items = re.findall(r"(\d*)([a-zA-Z?])", cls.unpacker.format.lstrip("<"))
    out, at = {}, 0
    for name, (count, code) in zip(cls.ordered_fieldnames, items):
        out[name] = (at, code)
        at += struct.calcsize("<" + count + code)
    if at != cls.unpacker.size:
        raise ImportError(f"navsvc.io.imurun: {cls.msgname}'s layout does not add up to its length")
    return out


def _table() -> tuple[np.ndarray, tuple[str, ...]]:
    rows = []
    for name, kind, sensor in _MESSAGES:
        cls = mavlink2.mavlink_map[getattr(mavlink2, "MAVLINK_MSG_ID_" + name)]
        f = _offsets(cls)
        time_field = "time_boot_ms" if kind == KIND_SCALED else "time_usec"
        want = {time_field: "I" if kind == KIND_SCALED else "Q", **{a: _AXIS_CODE[kind] for a in _AXES}}
        if kind != KIND_SCALED:
            want["id"] = "B"
        if kind == KIND_HIGHRES:
            want["fields_updated"] = "H"
        for field, code in want.items():
            if field not in f or f[field][1] != code:
                raise ImportError(f"navsvc.io.imurun: {name}.{field} is not the {code!r} the decoder reads")
        if kind == KIND_HIGHRES and any(f[a][0] % 4 for a in _AXES):
            raise ImportError(f"navsvc.io.imurun: {name}'s floats are not aligned")
        rows.append([cls.id, cls.unpacker.size, kind, f[time_field][0], int(kind == KIND_SCALED),
                     f["id"][0] if "id" in want else -1, sensor,
                     f["fields_updated"][0] if kind == KIND_HIGHRES else -1, *(f[a][0] for a in _AXES)])
    return np.array(rows, np.int64), tuple(m[0] for m in _MESSAGES)


TABLE, NAMES = _table()
ROWS = {int(TABLE[r, MSGID]): r for r in range(len(NAMES))}  # message id -> row
_MAX_LEN = int(TABLE[:, SIZE].max())
_P_LEN = (_MAX_LEN + 3) // 4 * 4  # the payload buffer, viewed as float32 too

# why a call stopped at a frame
OK = 0  # (imu_one) decoded; (imu_run) every frame up to ``stop`` taken
FRAME = 1  # (imu_run) not a whole unsigned MAVLink 2 frame of the run's message and source with a good CRC
VALUE = 2  # a saturated, out-of-range or non-finite value: dropped, ``out_of_range:<TYPE>``
PARTIAL = 3  # HIGHRES_IMU without accel and gyro both: no sample, ``partial:HIGHRES_IMU``
SENSOR = 4  # (imu_run) another sensor's
CLOCK = 5  # (imu_run) a timestamp outside the timeline's steady state

# the run's stream (``hot``): its row in TABLE, system, component and sensor id
H_ROW, H_SYSID, H_COMPID, H_SENSOR = range(4)
N_HOT = 4
# the float64 limits (``fp``): RAW_IMU count limits (squared) and scales, and the SI limits (squared)
RAW_ACCEL2, RAW_GYRO2, ACCEL_SCALE, GYRO_SCALE, MAG_SCALE, ACCEL2, GYRO2 = range(7)
N_FP = 7

_G0_MILLI = 9.80665 * 1e-3  # SCALED_IMU: m/s^2 per mG
_INT16_MAX = 0x7FFF
_HIGHRES_ACCEL_GYRO = 0x3F  # HIGHRES_IMU fields_updated bits
_HIGHRES_MAG = 0x1C0


@njit(cache=True)
def _frame_of(buf, s, n, hot):
    """Whether ``buf[s:s + n]`` is a whole unsigned MAVLink 2 frame (framing.frame_at: a good
    CRC) of the run's message and source."""
    row = hot[H_ROW]
    if n < 12 or buf[s] != MAGIC_V2:
        return False
    _hlen, _plen, iflags, _seq, sysid, compid, _msgid = header_kernel(buf, s, s + n)
    if iflags != 0 or sysid != hot[H_SYSID] or compid != hot[H_COMPID]:
        return False
    what, flen, _hlen, _plen, msgid, _iflags = frame_at(buf, s, s + n)
    return what == GOOD and flen == n and msgid == TABLE[row, MSGID]


@njit(cache=True)
def _i16(p, at):
    v = np.int64(p[at]) | (np.int64(p[at + 1]) << 8)
    return v - 65536 if v >= 32768 else v


@njit(cache=True)
def _uint(p, at, nbytes):
    v = np.int64(0)
    for k in range(nbytes):
        v |= np.int64(p[at + k]) << (8 * k)
    return v  # a u64 past 2^63 is negative: a timestamp the timeline drops as bad


@njit(cache=True)
def _decode(buf, base, plen, row, fp, p, i, out_gyro, out_accel, out_mag):
    """Decode the payload at ``buf[base:base + plen]`` (zero-padded to full length: MAVLink 2
    trims trailing zeros) of a ``TABLE[row]`` message into row ``i`` of the ``out_`` arrays;
    returns (OK, VALUE or PARTIAL; its sensor id; its raw timestamp, us)."""
    size = TABLE[row, SIZE]
    for k in range(size):
        p[k] = buf[base + k] if k < plen else 0
    kind = TABLE[row, KIND]
    sensor = TABLE[row, FIXED_ID] if TABLE[row, OFF_ID] < 0 else np.int64(p[TABLE[row, OFF_ID]])
    if TABLE[row, TIME_MS]:
        t_raw = _uint(p, TABLE[row, OFF_TIME], 4) * 1000
    else:
        t_raw = _uint(p, TABLE[row, OFF_TIME], 8)
    mx = my = mz = math.nan
    if kind == KIND_HIGHRES:
        updated = np.int64(p[TABLE[row, OFF_UPDATED]]) | (np.int64(p[TABLE[row, OFF_UPDATED] + 1]) << 8)
        if updated & _HIGHRES_ACCEL_GYRO != _HIGHRES_ACCEL_GYRO:
            return PARTIAL, sensor, t_raw
        f = p.view(np.float32)
        ax, ay, az = (np.float64(f[TABLE[row, OFF_AXES] >> 2]), np.float64(f[TABLE[row, OFF_AXES + 1] >> 2]),
                      np.float64(f[TABLE[row, OFF_AXES + 2] >> 2]))
        gx, gy, gz = (np.float64(f[TABLE[row, OFF_AXES + 3] >> 2]), np.float64(f[TABLE[row, OFF_AXES + 4] >> 2]),
                      np.float64(f[TABLE[row, OFF_AXES + 5] >> 2]))
        if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az) and math.isfinite(gx)
                and math.isfinite(gy) and math.isfinite(gz)):
            return VALUE, sensor, t_raw
        if ax * ax + ay * ay + az * az > fp[ACCEL2] or gx * gx + gy * gy + gz * gz > fp[GYRO2]:
            return VALUE, sensor, t_raw
        m0, m1, m2 = (np.float64(f[TABLE[row, OFF_AXES + 6] >> 2]), np.float64(f[TABLE[row, OFF_AXES + 7] >> 2]),
                      np.float64(f[TABLE[row, OFF_AXES + 8] >> 2]))
        if updated & _HIGHRES_MAG == _HIGHRES_MAG and math.isfinite(m0) and math.isfinite(m1) \
                and math.isfinite(m2):
            mx, my, mz = m0, m1, m2
    else:
        xa, ya, za = _i16(p, TABLE[row, OFF_AXES]), _i16(p, TABLE[row, OFF_AXES + 1]), _i16(p, TABLE[row, OFF_AXES + 2])
        xg, yg, zg = (_i16(p, TABLE[row, OFF_AXES + 3]), _i16(p, TABLE[row, OFF_AXES + 4]),
                      _i16(p, TABLE[row, OFF_AXES + 5]))
        # an int16 axis pinned at a limit: the sensor was saturated, the value is wrong
        if (max(xa, ya, za, xg, yg, zg) >= _INT16_MAX or min(xa, ya, za, xg, yg, zg) <= -_INT16_MAX):
            return VALUE, sensor, t_raw
        xm, ym, zm = _i16(p, TABLE[row, OFF_AXES + 6]), _i16(p, TABLE[row, OFF_AXES + 7]), _i16(p, TABLE[row, OFF_AXES + 8])
        if kind == KIND_RAW:
            # the limits in counts squared: integer arithmetic
            if xa * xa + ya * ya + za * za > fp[RAW_ACCEL2] or xg * xg + yg * yg + zg * zg > fp[RAW_GYRO2]:
                return VALUE, sensor, t_raw
            sa, sg, sm = fp[ACCEL_SCALE], fp[GYRO_SCALE], fp[MAG_SCALE]
            ax, ay, az, gx, gy, gz = xa * sa, ya * sa, za * sa, xg * sg, yg * sg, zg * sg
        else:
            sa, sm = _G0_MILLI, 1e-3
            ax, ay, az = xa * sa, ya * sa, za * sa
            gx, gy, gz = xg * 1e-3, yg * 1e-3, zg * 1e-3
            if ax * ax + ay * ay + az * az > fp[ACCEL2] or gx * gx + gy * gy + gz * gz > fp[GYRO2]:
                return VALUE, sensor, t_raw
        if xm != 0 or ym != 0 or zm != 0:
            mx, my, mz = xm * sm, ym * sm, zm * sm
    out_accel[i, 0], out_accel[i, 1], out_accel[i, 2] = ax, ay, az
    out_gyro[i, 0], out_gyro[i, 1], out_gyro[i, 2] = gx, gy, gz
    out_mag[i, 0], out_mag[i, 1], out_mag[i, 2] = mx, my, mz
    return OK, sensor, t_raw


@njit(cache=True)
def imu_one(frame, hlen, plen, row, fp):
    """One accepted frame (bytes) of a ``TABLE[row]`` message, its payload at ``frame[hlen:]``,
    ``plen`` bytes: (OK, VALUE or PARTIAL; sensor id; raw time, us; gyro x, y, z; accel x, y, z;
    mag x, y, z, NaN: none), the values valid with OK."""
    p = np.zeros(_P_LEN, np.uint8)
    v = np.zeros((3, 1, 3))
    why, sensor, t_raw = _decode(frame, hlen, plen, row, fp, p, 0, v[0], v[1], v[2])
    return (why, sensor, t_raw, v[0, 0, 0], v[0, 0, 1], v[0, 0, 2], v[1, 0, 0], v[1, 0, 1], v[1, 0, 2],
            v[2, 0, 0], v[2, 0, 1], v[2, 0, 2])


@njit(cache=True)
def imu_run(buf, starts, lens, start, stop, hot, fp, st_stream, st_clock, st_timeline, out_t, out_gyro, out_accel,
            out_mag, rx_us, has_rx):
    """Decode frames ``start``.. of a block (``buf[starts[i]:][:lens[i]]``, one whole frame
    each) while each is an ordinary frame of the run's stream ``hot`` (module docstring);
    returns (the index of the first not taken, or ``stop``; why: OK, FRAME, VALUE, PARTIAL,
    SENSOR, CLOCK). ``st_*`` is the stream's timeline state
    (:meth:`navsvc.io.timeline.Stream.run_state`), moved on for each frame taken; times, rates, forces and magnetometer (NaN:
    none) go to the ``out_`` arrays. ``rx_us`` (where ``has_rx``): when the frames were received."""
    p = np.zeros(_P_LEN, np.uint8)
    row = hot[H_ROW]
    i = start
    while i < stop:
        s = starts[i]
        if not _frame_of(buf, s, lens[i], hot):
            return i, FRAME
        why, sensor, t_raw = _decode(buf, s + 10, buf[s + 1], row, fp, p, i, out_gyro, out_accel, out_mag)
        if why != OK:
            return i, why
        if sensor != hot[H_SENSOR]:
            return i, SENSOR
        # the timeline's rules, with no held run: the steady state, or not
        why, t = map_time(st_stream, st_clock, st_timeline, t_raw, rx_us, has_rx, True, True)
        if why != TAKEN:
            return i, CLOCK
        out_t[i] = t
        i += 1
    return i, OK
