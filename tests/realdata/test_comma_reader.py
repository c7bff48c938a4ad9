"""The comma2k19 segment reader: units, axes, time and the reference."""

import math

import numpy as np
import pytest

from navsvc.bench.real import data_folder, time_fit
from navsvc.analysis.compare import compare, track_of
from navsvc.errors import InputError
from navsvc.io.comma import open_segment

SEG = data_folder() / "comma2k19" / "segment"


@pytest.fixture(scope="module")
def seg():
    if not (SEG / "processed_log").exists():
        pytest.skip(f"shared comma2k19 segment not at {SEG}")
    return open_segment(SEG)


def test_counts_and_time_order(seg):
    assert (len(seg.imu), len(seg.gnss), len(seg.speed), len(seg.reference)) == (6256, 579, 4974, 1200)
    assert not seg.rejected
    for xs in (seg.imu, seg.gnss, seg.speed, seg.reference):
        assert np.all(np.diff([x.time_us for x in xs]) > 0)


def test_imu_units_and_axes(seg):
    acc = np.array([s.accel_b for s in seg.imu])
    gyro = np.array([s.gyro_b for s in seg.imu])
    # a car on a road: gravity along the third axis (down), specific force up, about 1 g
    assert np.linalg.norm(acc.mean(axis=0)) == pytest.approx(9.8, abs=0.3)
    assert acc[:, 2].mean() < -9.3
    assert np.abs(gyro).max() < 1.0  # rad/s
    # forward is the first axis: the speed's rate of change (CAN) is seen there, not on the second
    ts = np.array([s.time_us for s in seg.speed]) * 1e-6
    sp = np.array([s.speed_m_s for s in seg.speed])
    t = np.array([s.time_us for s in seg.imu]) * 1e-6
    box = np.ones(104) / 104
    dv = np.gradient(np.convolve(np.interp(t, ts, sp), box, "same"), t)
    ax, ay = (np.convolve(acc[:, k], box, "same") for k in (0, 1))
    inner = slice(104, -104)
    assert np.corrcoef(dv[inner], ax[inner])[0, 1] > 0.5
    assert abs(np.corrcoef(dv[inner], ay[inner])[0, 1]) < 0.3


def test_gnss_against_the_reference_and_the_wheels(seg):
    c = compare(track_of(seg.gnss), track_of(seg.reference))
    assert c["n"] > 500 and c["h_rms_m"] < 5.0  # a u-blox against comma's pose: metres
    gs = np.array([math.hypot(*f.vel_ne) for f in seg.gnss])
    tg = np.array([f.time_us for f in seg.gnss])
    can = np.interp(tg, [s.time_us for s in seg.speed], [s.speed_m_s for s in seg.speed])
    assert np.median(np.abs(gs - can)) < 0.5
    assert all(f.fix_type == 3 and f.h_acc_m is None for f in seg.gnss)  # the log has no accuracy


def test_the_fixes_are_on_the_receivers_clock_and_fit_the_pose_at_their_time(seg):
    # the receiver's epochs (raw_gnss_ublox) put the fixes on boot time, 126 ms from the offset
    # global_pose's frame_gps_times give
    pose = np.load(SEG / "global_pose" / "frame_gps_times")
    ft = np.load(SEG / "global_pose" / "frame_times")
    assert seg.clock == "raw_gnss_ublox"
    assert np.median(pose[:, 0] * 604_800 + pose[:, 1] - ft) - seg.gps_minus_boot_s == pytest.approx(0.126, abs=2e-3)
    # so stamped, the fixes fit comma's pose (which keeps the IMU's time) best within 25 ms of
    # their stamp (by the pose's offset: 125 ms before it, outside time_fit's 100 ms)
    epochs = np.array([r.time_us for r in seg.reference])
    shift_ms, rms = time_fit(track_of(seg.gnss), track_of(seg.reference), epochs)
    assert abs(shift_ms) <= 25 and rms < 0.6


def test_without_raw_measurements_the_poses_clock_is_used(tmp_path):
    # a copy of the segment without raw_gnss_ublox (links to the rest)
    (tmp_path / "processed_log" / "GNSS").mkdir(parents=True)
    if not (SEG / "processed_log").exists():
        pytest.skip(f"shared comma2k19 segment not at {SEG}")
    for d in (SEG / "processed_log").iterdir():
        if d.name != "GNSS":
            (tmp_path / "processed_log" / d.name).symlink_to(d)
    (tmp_path / "processed_log" / "GNSS" / "live_gnss_ublox").symlink_to(SEG / "processed_log" / "GNSS" / "live_gnss_ublox")
    (tmp_path / "global_pose").symlink_to(SEG / "global_pose")
    alone = open_segment(tmp_path)
    assert alone.clock == "global_pose" and len(alone.gnss) == 579


def test_missing_folder_and_bad_choice(tmp_path):
    with pytest.raises(InputError, match="processed_log"):
        open_segment(tmp_path)
    (tmp_path / "processed_log").mkdir()
    with pytest.raises(InputError, match="gyro"):
        open_segment(tmp_path, gyro="nope")
