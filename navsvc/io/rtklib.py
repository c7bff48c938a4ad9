"""RTKLIB files: a ``.pos`` solution and a raw IMU CSV tied to GPS time by its ``.tag`` file.

Time: both readers give ``time_us`` as microseconds of GPS time since the start
of the GPS week of the first epoch (a boot-like clock: small, monotonic, no leap
seconds), so the IMU and the fixes of one recording share a timeline.

``.pos`` (RTKLIB's text solution, ``%`` header lines, GPST as ``YYYY/MM/DD
hh:mm:ss.sss``; latitude/longitude deg, ellipsoidal height m, Q, ns, sdn/sde/sdu,
sdne/sdeu/sdun m, age s, ratio, then vn/ve/vu m/s and their sigmas) ->
:class:`~navsvc.types.GnssFix` with the fix type from Q (1 fixed -> RTK_FIXED,
2 float -> RTK_FLOAT, 3 SBAS and 4 DGPS -> DGPS, 5 single -> 3D, 6 PPP -> PPP).
The height stays ellipsoidal (``alt_m`` is "as reported").

The IMU CSV (``imu_1730.csv`` of rtklibexplorer/GNSS_IMU): no header;
acceleration x, y, z in g, rates x, y, z in deg/s, a millisecond counter. The
sensor is polled faster than it updates, so about a third of the rows repeat
the previous sample: a row whose six values equal the previous row's is the
same measurement and is dropped (counted ``repeat``). Rows that are cut short
or do not parse are counted, never fatal.

Axes, as the data show them (tests/realdata/test_rtklib.py): z up (at rest it reads
+1 g, and the rate about -z follows the GPS course), x left (in the walk's turns the
centripetal specific force, speed x yaw rate, is on -x), so y back: FRD is
(-y, -x, -z). The walker's forward is then the sensor's -y to within about 15 deg.

The ``.tag`` file (RTKLIB's stream time tag, "TIMETAG RTKLIB EX"): a 64-byte
header whose last 4 bytes are the host tick at the start, then the start time
(uint32 seconds + float64 fraction, GPS time counted like UNIX time), then
records (uint32 ms since the start, uint32 file size then). The file sizes
count CR LF line ends (the CSV here has LF only: the size is corrected by one
byte a line). Each record says the rows up to that size had arrived by then:
the counter's offset to GPS time is the lower envelope of arrival time minus
counter (arrival is late by the host's buffering, never early), fitted per
10 s window as a line so that the sensor clock's drift is followed.
"""

from __future__ import annotations

import calendar
import math
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..types import FixType, GnssFix, ImuSample

G0 = 9.80665  # m/s^2 per g (the standard gravity a "g" unit means)
_DEG = math.pi / 180.0
_GPS_EPOCH_UNIX_S = 315_964_800  # 1980-01-06 in UNIX-like seconds
_WEEK_S = 604_800
_Q_FIX = {1: FixType.RTK_FIXED, 2: FixType.RTK_FLOAT, 3: FixType.DGPS, 4: FixType.DGPS,
          5: FixType.FIX_3D, 6: FixType.PPP}
_TAG_MAGIC = b"TIMETAG RTKLIB"
_TAG_HEAD = 64


def gps_week_start_s(gps_unix_s: float) -> int:
    """The start of the GPS week holding ``gps_unix_s`` (GPS time counted like UNIX time), s."""
    return _GPS_EPOCH_UNIX_S + int((gps_unix_s - _GPS_EPOCH_UNIX_S) // _WEEK_S) * _WEEK_S


@dataclass(frozen=True, slots=True)
class PosFile:
    """An RTKLIB solution: one fix per epoch, with what was skipped and why."""

    fixes: list[GnssFix]
    quality: list[int]  # RTKLIB's Q of each fix
    week_start_s: int  # GPS week start (UNIX-like seconds of GPS time) that time_us counts from
    rejected: Counter = field(default_factory=Counter)


@dataclass(frozen=True, slots=True)
class ImuFile:
    """The IMU samples of a raw CSV on GPS time, with the counts of the rows dropped."""

    samples: list[ImuSample]
    rejected: Counter
    rows: int
    clock: str  # how the counter was tied to GPS time


def read_pos(path: str | Path, week_start_s: int | None = None) -> PosFile:
    """Read an RTKLIB ``.pos`` (GPST date/time, lat/lon/height form)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    fixes, quality, rejected = [], [], Counter()
    for line in p.read_text(errors="replace").splitlines():
        if not line.strip() or line.startswith("%"):
            continue
        parts = line.split()
        if len(parts) < 15:
            rejected["short row"] += 1
            continue
        try:
            t = _gpst_s(parts[0], parts[1])
            lat, lon, h, q = (float(x) for x in parts[2:6])
            ns = int(float(parts[6]))
            sdn, sde, sdu = (float(x) for x in parts[7:10])
            vel = [float(x) for x in parts[15:21]] if len(parts) >= 21 else None
        except ValueError:
            rejected["unparsable row"] += 1
            continue
        if int(q) not in _Q_FIX:
            rejected[f"quality {int(q)}"] += 1
            continue
        if week_start_s is None:
            week_start_s = gps_week_start_s(t)
        t_us = int(round((t - week_start_s) * 1e6))
        vel_ne = vel_d = vel_acc = None
        if vel is not None:
            vel_ne, vel_d = (vel[0], vel[1]), -vel[2]
            vel_acc = math.sqrt((vel[3] ** 2 + vel[4] ** 2) / 2.0)
        if fixes and t_us <= fixes[-1].time_us:
            rejected["time not increasing"] += 1
            continue
        fixes.append(GnssFix(t_us, int(_Q_FIX[int(q)]), lat * _DEG, lon * _DEG, h, vel_ne, vel_d,
                             h_acc_m=math.sqrt((sdn ** 2 + sde ** 2) / 2.0), v_acc_m=sdu,
                             vel_acc_m_s=vel_acc, satellites=ns))
        quality.append(int(q))
    if week_start_s is None:
        raise InputError(f"{p}: no solution epochs")
    return PosFile(fixes, quality, week_start_s, rejected)


def _gpst_s(date: str, clock: str) -> float:
    """``YYYY/MM/DD`` ``hh:mm:ss.sss`` of GPS time as UNIX-like seconds (no leap seconds)."""
    y, mo, d = (int(x) for x in date.split("/"))
    hh, mm, ss = clock.split(":")
    return calendar.timegm((y, mo, d, int(hh), int(mm), 0, 0, 0, 0)) + float(ss)


def read_imu_csv(path: str | Path, week_start_s: int, tag_path: str | Path | None = None) -> ImuFile:
    """Read the raw IMU CSV and put it on GPS time with its time tag (default: ``path`` + ``.tag``)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    raw = p.read_bytes()
    lines = raw.split(b"\n")
    rejected = Counter()
    vals, counters, row_end = [], [], []  # row_end: byte offset after the row, CR LF counted
    last = None
    end = 0
    for i, line in enumerate(lines):
        end += len(line.rstrip(b"\r")) + 2
        if not line.strip():
            continue
        parts = line.split(b",")
        if len(parts) != 7:
            rejected["cut-short row" if len(parts) < 7 else "long row"] += 1
            continue
        try:
            v = tuple(float(x) for x in parts[:6])
            c = int(parts[6])
        except ValueError:
            rejected["unparsable row"] += 1
            continue
        if not all(math.isfinite(x) for x in v):
            rejected["non-finite value"] += 1
            continue
        if v == last:
            rejected["repeat"] += 1
            continue
        last = v
        if counters and c <= counters[-1]:
            rejected["counter not increasing"] += 1
            continue
        vals.append(v)
        counters.append(c)
        row_end.append(end)
    rows = sum(1 for line in lines if line.strip())
    if not vals:
        raise InputError(f"{p}: no IMU rows")
    cnt = np.array(counters, dtype=np.int64)
    tag = Path(tag_path) if tag_path is not None else p.with_name(p.name + ".tag")
    if not tag.exists():
        raise InputError(f"{p}: no {tag.name} to tie the counter to GPS time")
    t_s = _tag_times(tag, cnt, np.array(row_end, dtype=np.int64))
    clock = f"tag file {tag.name}"
    a = np.array(vals)
    samples = []
    for (ax, ay, az, gx, gy, gz), t in zip(a.tolist(), t_s.tolist()):
        # sensor x left, y back, z up -> FRD
        samples.append(ImuSample(int(round((t - week_start_s) * 1e6)), (-gy * _DEG, -gx * _DEG, -gz * _DEG),
                                 (-ay * G0, -ax * G0, -az * G0)))
    return ImuFile(samples, rejected, rows, clock)


def read_tag(path: str | Path) -> tuple[float, np.ndarray, np.ndarray]:
    """An RTKLIB time tag: start time (GPS time counted like UNIX time, s), and per record the
    ms since the start and the stream's size then (bytes)."""
    b = Path(path).read_bytes()
    if not b.startswith(_TAG_MAGIC) or len(b) < _TAG_HEAD + 12:
        raise InputError(f"{path}: not an RTKLIB time tag")
    sec, frac = struct.unpack_from("<Id", b, _TAG_HEAD)
    body = b[_TAG_HEAD + 12:]
    rec = np.frombuffer(body[: len(body) // 8 * 8], dtype="<u4").reshape(-1, 2)
    return sec + frac, rec[:, 0].astype(np.int64), rec[:, 1].astype(np.int64)


def _tag_times(tag: Path, counter: np.ndarray, row_end: np.ndarray) -> np.ndarray:
    start, tick_ms, size = read_tag(tag)
    # the last complete row each record says had arrived
    k = np.searchsorted(row_end, size, side="right") - 1
    ok = k >= 0
    arrive = start + tick_ms[ok] * 1e-3
    c = counter[k[ok]] * 1e-3
    d = arrive - c
    # lower envelope per 10 s of counter, then a line through it: offset and the clock's drift
    bins = ((c - c[0]) // 10.0).astype(int)
    xs, ys = [], []
    for b in np.unique(bins):
        m = bins == b
        j = np.argmin(d[m])
        xs.append(c[m][j])
        ys.append(d[m][j])
    if len(xs) >= 2:
        slope, off = np.polyfit(xs, ys, 1)
    else:
        slope, off = 0.0, ys[0]
    cs = counter * 1e-3
    return cs + off + slope * cs

