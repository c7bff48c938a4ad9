"""The RTKLIB readers: the shared walk (units, axes, time) and a small damaged file (bad rows counted)."""

import math
import struct

import numpy as np
import pytest

from navsvc.bench.real import data_folder
from navsvc.earth import lla_to_ned_array
from navsvc.errors import InputError
from navsvc.io.rtklib import G0, read_imu_csv, read_pos, read_tag
from navsvc.types import FixType

WALK = data_folder() / "rtklib-walk"
needs_walk = pytest.mark.skipif(not (WALK / "imu_1730.csv").exists(), reason=f"shared walk not at {WALK}")


@pytest.fixture(scope="module")
def walk():
    pos = read_pos(WALK / "gnss_1730_sf.pos")
    return pos, read_imu_csv(WALK / "imu_1730.csv", pos.week_start_s)


@needs_walk
def test_pos_fix_types_sigmas_and_velocities(walk):
    pos, _ = walk
    assert len(pos.fixes) == 536 and not pos.rejected
    kinds = {f.fix_type for f in pos.fixes}
    assert kinds == {FixType.RTK_FIXED, FixType.RTK_FLOAT}
    fixed = [f for f in pos.fixes if f.fix_type == FixType.RTK_FIXED]
    assert 0.6 < len(fixed) / len(pos.fixes) < 0.7  # "about 65 %" in the data's README
    assert max(f.h_acc_m for f in fixed) < 0.05  # cm-level
    assert all(f.vel_ne is not None and f.vel_d is not None for f in pos.fixes)
    assert np.diff([f.time_us for f in pos.fixes]).tolist() == [250_000] * 535  # 4 Hz, GPST
    # the first epoch, 17:30:39.749 GPST on Thursday 2025-08-28, is 4 d 17:30:39.749 into the GPS week
    assert pos.fixes[0].time_us == ((4 * 24 + 17) * 3600 + 30 * 60 + 39.749) * 1e6
    assert math.degrees(pos.fixes[0].lat_rad) == pytest.approx(40.0966916)


@needs_walk
def test_imu_rows_repeats_and_cut_short_rows_are_counted(walk):
    _, imu = walk
    assert imu.rejected["cut-short row"] == 2  # the first row, and the last (no line end)
    assert 0.3 < imu.rejected["repeat"] / imu.rows < 0.4  # "about a third"
    assert len(imu.samples) + sum(imu.rejected.values()) == imu.rows
    a = np.array([s.accel_b + s.gyro_b for s in imu.samples])
    assert not (np.diff(a, axis=0) == 0).all(axis=1).any()  # no repeat left
    # rows mostly 6 ms apart (about 150 Hz on average), new samples at about 100 Hz: the sensor's own rate
    span = (imu.samples[-1].time_us - imu.samples[0].time_us) * 1e-6
    assert 140 < imu.rows / span < 170
    assert len(imu.samples) / span == pytest.approx(100, rel=0.05)


@needs_walk
def test_imu_units_and_axes(walk):
    pos, imu = walk
    t = np.array([s.time_us for s in imu.samples]) * 1e-6
    acc = np.array([s.accel_b for s in imu.samples])
    gyro = np.array([s.gyro_b for s in imu.samples])
    rest = t < t[0] + 8.0  # the walker starts after about 12 s
    assert np.linalg.norm(acc[rest].mean(axis=0)) == pytest.approx(G0, rel=0.02)
    assert acc[rest, 2].mean() < -0.98 * G0  # FRD: the specific force at rest points up, -z
    assert np.abs(gyro[rest].mean(axis=0)).max() < 0.01  # rad/s, not deg/s
    # in motion: the rate about z follows the GPS course, and the centripetal specific force
    # (speed x yaw rate, to the right in a right turn) is on +y
    tf = np.array([f.time_us for f in pos.fixes]) * 1e-6
    v = np.array([f.vel_ne for f in pos.fixes])
    speed = np.hypot(v[:, 0], v[:, 1])
    course_rate = np.gradient(np.unwrap(np.arctan2(v[:, 1], v[:, 0])), tf)
    box = np.ones(334) / 334  # 2 s: the steps averaged out

    def smooth(x):
        return np.interp(tf, t, np.convolve(x, box, "same"))

    moving = speed > 0.5
    r = smooth(gyro[:, 2])
    assert np.corrcoef(r[moving], course_rate[moving])[0, 1] > 0.6
    centripetal = speed * r
    assert np.corrcoef(smooth(acc[:, 1])[moving], centripetal[moving])[0, 1] > 0.4
    assert abs(np.corrcoef(smooth(acc[:, 0])[moving], centripetal[moving])[0, 1]) < 0.3


@needs_walk
def test_imu_time_agrees_with_the_converted_copy(walk):
    """The tag file's clock against the repository's converter (its first column, GPS time):
    within 15 ms at both ends."""
    pos, imu = walk
    conv = np.loadtxt(WALK / "imu_1730_sf.csv", delimiter=",", usecols=0)
    first, last = (conv[0] - pos.week_start_s) * 1e6, (conv[-1] - pos.week_start_s) * 1e6
    assert abs(imu.samples[0].time_us - first) < 15_000
    assert abs(imu.samples[-1].time_us - last) < 15_000
    # and the fixes' span holds the IMU's
    assert pos.fixes[0].time_us < imu.samples[0].time_us < imu.samples[-1].time_us < pos.fixes[-1].time_us + 3e6


@needs_walk
def test_fixed_and_float_positions_agree_within_metres(walk):
    pos, _ = walk
    """Where the solution switches between fixed and float, one epoch (0.25 s, 0.3 m of walking)
    apart, the positions are within a metre: the float epochs are usable fixes, not outliers."""
    f = pos.fixes
    ned = lla_to_ned_array([x.lat_rad for x in f], [x.lon_rad for x in f], [x.alt_m for x in f],
                    (f[0].lat_rad, f[0].lon_rad, f[0].alt_m))
    switch = [i for i in range(1, len(f)) if f[i].fix_type != f[i - 1].fix_type]
    assert len(switch) >= 2
    step = np.hypot(*(ned[switch, :2] - ned[[i - 1 for i in switch], :2]).T)
    assert step.max() < 1.0


def _tag(path, start_s, records):
    head = b"TIMETAG RTKLIB EX".ljust(60, b"\0") + struct.pack("<I", 12345)
    body = struct.pack("<Id", int(start_s), start_s % 1) + b"".join(struct.pack("<II", *r) for r in records)
    path.write_bytes(head + body)


def test_damaged_csv_counts_every_bad_row(tmp_path):
    rows = ["0.1,1.0,0.0,0.0,0.0,100",  # cut short: the logger started mid-line
            "0.0,0.0,1.0,1.0,2.0,3.0,1000",
            "0.0,0.0,1.0,1.0,2.0,3.0,1006",  # a repeat of the sample before
            "0.0,0.0,1.0,x,2.0,3.0,1012",
            "0.0,0.0,1.0,1.0,2.0,nan,1018",
            "0.1,0.0,1.0,1.0,2.0,3.0,990",  # the counter stepped back
            "0.2,0.0,1.0,1.0,2.0,3.0,1024",
            "0.2,0.0"]
    csv = tmp_path / "imu.csv"
    csv.write_text("\n".join(rows))
    # the file (CR LF line ends) grew row by row, 6 ms apart, from 11 ms after a start at 1000 s
    ends = np.cumsum([len(r) + 2 for r in rows])
    _tag(tmp_path / "imu.csv.tag", 1000.0, [(6 * i + 5, int(ends[i])) for i in range(1, 7)])
    out = read_imu_csv(csv, week_start_s=0)
    assert out.rejected == {"cut-short row": 2, "repeat": 1, "unparsable row": 1, "non-finite value": 1,
                            "counter not increasing": 1}
    assert len(out.samples) == 2 and out.rows == 8
    s = out.samples[0]
    assert s.accel_b == pytest.approx((0.0, 0.0, -G0))
    assert s.gyro_b == pytest.approx(tuple(math.radians(x) for x in (-2.0, -1.0, -3.0)))
    # the earliest arrival relative to its counter: counter 1000 ms in by 11 ms after the start
    assert s.time_us == 1_000_011_000
    assert out.samples[1].time_us - s.time_us == 24_000


def test_tag_and_missing_files(tmp_path):
    _tag(tmp_path / "x.tag", 1756402240.961, [(113, 835), (128, 943)])
    start, tick, size = read_tag(tmp_path / "x.tag")
    assert start == pytest.approx(1756402240.961) and tick.tolist() == [113, 128] and size.tolist() == [835, 943]
    (tmp_path / "bad.tag").write_bytes(b"nothing")
    with pytest.raises(InputError):
        read_tag(tmp_path / "bad.tag")
    (tmp_path / "imu.csv").write_text("0,0,1,0,0,0,5\n")
    with pytest.raises(InputError, match="tag"):
        read_imu_csv(tmp_path / "imu.csv", 0)
    with pytest.raises(InputError):
        read_pos(tmp_path / "none.pos")
