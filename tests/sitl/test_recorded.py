"""trajectory.kind = "recorded": a reference track flown by the emitter (sitl/recorded.py)."""

import math

import numpy as np
import pytest

from navsvc.errors import ConfigError
from sitl import trajectory
from sitl.emitter import Emitter
from sitl.recorded import truth_of, write_reference
from sitl.scenario import load_scenario


def _drive_truth():
    cfg = load_scenario("drive", {"trajectory.duration_s": 120.0}).trajectory
    return trajectory.generate(cfg, 100.0, 0)


def _arrays(tr, every=10, attitude=True):
    k = slice(0, len(tr), every)
    out = {"t_s": tr.time_us[k] * 1e-6, "lat_deg": np.degrees(tr.lat[k]), "lon_deg": np.degrees(tr.lon[k]),
           "alt_m": tr.alt[k], "noise_m": np.float64(0.0005)}
    if attitude:
        out.update(roll_deg=np.degrees(tr.euler[k, 0]), pitch_deg=np.degrees(tr.euler[k, 1]),
                   yaw_deg=np.degrees(tr.euler[k, 2]))
    return out


@pytest.mark.parametrize("attitude", [True, False], ids=["with attitude", "level, along the course"])
def test_a_recorded_drive_gives_the_drive_s_imu_truth(attitude):
    """A drive's truth at 10 Hz, flown back at 100 Hz: the IMU truth is the drive's own (away from
    the blends' sharpest corners, which 10 Hz samples round off)."""
    tr = _drive_truth()
    got = truth_of(_arrays(tr, attitude=attitude), tr.time_us, 0)
    inner = slice(200, len(tr) - 200)
    pos_err = np.hypot((got.lat - tr.lat) * 6.37e6, (got.lon - tr.lon) * 6.37e6 * math.cos(tr.lat[0]))
    assert pos_err[inner].max() < 0.5
    assert np.percentile(np.abs(got.accel_b - tr.accel_b)[inner], 95) < 0.03
    assert np.percentile(np.abs(got.gyro_b - tr.gyro_b)[inner], 95) < 2e-3


def test_the_emitter_flies_a_recorded_file(tmp_path):
    tr = _drive_truth()
    path = tmp_path / "ref.npz"
    write_reference(path, _arrays(tr))
    sc = load_scenario("calibrated-car", {"trajectory": {"kind": "recorded", "file": str(path), "duration_s": 60.0}})
    em = Emitter(sc, seed=1)
    assert (em.truth.time_us[-1] - em.truth.time_us[0]) * 1e-6 == pytest.approx(60.0, abs=0.01)
    start = em.initial_truth()
    assert start.lat_rad == pytest.approx(tr.lat[0], abs=1e-9)


def test_a_recorded_trajectory_says_what_is_missing(tmp_path):
    with pytest.raises(ConfigError, match="trajectory.file"):
        load_scenario("drive", {"trajectory.kind": "recorded", "vehicle": "car"})
    tr = _drive_truth()
    path = tmp_path / "ref.npz"
    write_reference(path, _arrays(tr))
    with pytest.raises(ConfigError, match="vehicle"):
        load_scenario("drive", {"trajectory": {"kind": "recorded", "file": str(path), "duration_s": 10.0}})
    with pytest.raises(ConfigError, match="lasts"):
        load_scenario("drive", {"vehicle": "car", "trajectory": {"kind": "recorded", "file": str(path),
                                                                 "duration_s": 500.0}})
