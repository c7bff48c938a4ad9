"""Truth trajectories: self-consistency, and ideal sensors reproduce the truth through a reference strapdown."""

import math

import numpy as np
import pytest

import refnav
from navsvc import earth
from navsvc.types import ImuSample
from sitl.emitter import Emitter
from sitl.scenario import load_scenario
from sitl.trajectory import KINDS, program


def _ins_errors(name, overrides=None):
    """NED position errors (N, 3) of the reference strapdown fed the emitted IMU, started at truth."""
    e = Emitter(load_scenario(name, overrides))
    imu = [s for s in e.samples() if isinstance(s, ImuSample)]
    t0 = e.initial_truth()
    out = refnav.integrate(imu, t0.lat_rad, t0.lon_rad, t0.alt_m, t0.vel_n, t0.quat_nb)
    tr = e.truth
    lat, lon, alt = (np.array([o[i] for o in out]) for i in (1, 2, 3))
    r_n, r_e = earth.radii_array(tr.lat)
    return np.stack([(lat - tr.lat) * (r_n + tr.alt), (lon - tr.lon) * (r_e + tr.alt) * np.cos(tr.lat),
                     -(alt - tr.alt)], axis=1), e


# The paper's INS-only columns (Table 1) and the planar integration of notes.md
@pytest.mark.parametrize("name,paper,planar", [
    ("paper-accx-5hz", (34.27, 18.82), (34.0, 18.5)),
    ("paper-accy-1hz", (18.34, 32.96), (18.5, 34.0)),
    ("paper-gyroz-5hz", (49.38, 35.89), (49.2, 36.0)),
])
def test_paper_ins_only_error_matches_table1(name, paper, planar):
    err, _ = _ins_errors(name)
    rms = np.sqrt(np.mean(err[:, :2] ** 2, axis=0))
    assert np.all(np.abs(rms / paper - 1) < 0.10), rms
    assert np.all(np.abs(rms / planar - 1) < 0.02), rms


def test_paper_ideal_sensors_reproduce_truth():
    err, _ = _ins_errors("paper")
    assert np.max(np.linalg.norm(err, axis=1)) < 0.01


def test_survey_ideal_sensors_reproduce_truth_for_ten_minutes():
    err, e = _ins_errors("survey-ideal")
    assert e.truth.time_us[-1] - e.truth.time_us[0] == 600_000_000
    drift = np.linalg.norm(err, axis=1)
    assert drift.max() < 1.0, drift.max()


@pytest.mark.parametrize("kind", ["multirotor", "drive"])
def test_other_kinds_ideal_sensors_reproduce_truth(kind):
    err, _ = _ins_errors("survey-ideal", {"trajectory": {"kind": kind, "duration_s": 180.0}})
    assert np.linalg.norm(err, axis=1).max() < 0.5


def test_paper_trajectory_is_the_reconstruction():
    tr = Emitter("paper").truth
    t = (tr.time_us - tr.time_us[0]) * 1e-6
    speed = np.linalg.norm(tr.vel_n, axis=1)
    assert speed[0] == pytest.approx(61.2) and speed[-1] == pytest.approx(61.2 - 0.63 * 25.8)
    assert t[-1] == pytest.approx(25.8)
    yaw = tr.euler[:, 2]
    assert yaw[t <= 2.8].max() == pytest.approx(0.0, abs=1e-12)
    assert yaw[t >= 13.4] == pytest.approx(-1.5 * math.pi)  # 270 degrees left
    assert np.all(np.diff(yaw) <= 1e-15)  # heading only decreases
    assert np.abs(tr.alt - 500.0).max() < 1e-9 and np.abs(tr.euler[:, :2]).max() == 0.0
    assert math.degrees(tr.lat[0]) == pytest.approx(44.8) and math.degrees(tr.lon[0]) == pytest.approx(20.4)


@pytest.mark.parametrize("kind", KINDS)
def test_position_is_the_integral_of_velocity(kind):
    sc = load_scenario("survey-ideal", {"trajectory": {"kind": kind, "duration_s": 25.8 if kind == "paper" else 120.0}})
    tr = Emitter(sc).truth
    t = (tr.time_us - tr.time_us[0]) * 1e-6
    r_n, r_e = earth.radii_array(tr.lat)
    vn = np.gradient(tr.lat, t) * (r_n + tr.alt)
    ve = np.gradient(tr.lon, t) * (r_e + tr.alt) * np.cos(tr.lat)
    vd = -np.gradient(tr.alt, t)
    # away from the paper's steps (its turn starts and ends at once)
    edges = np.cumsum([s.duration_s for s in program(sc.trajectory)[0]])
    smooth = np.min(np.abs(t[:, None] - edges[None, :]), axis=1) > 0.011
    assert np.abs(np.stack([vn, ve, vd], 1) - tr.vel_n)[1:-1][smooth[1:-1]].max() < 1e-4
    acc = np.gradient(tr.vel_n, t, axis=0)
    assert np.abs(acc - tr.accel_n)[2:-2][smooth[2:-2]].max() < 1e-2


def test_static_multirotor_senses_gravity_and_earth_rate():
    tr = Emitter("multirotor").truth
    t = (tr.time_us - tr.time_us[0]) * 1e-6
    still = t < 29.0
    lat = tr.lat[0]
    assert np.abs(tr.vel_n[still]).max() == 0.0
    assert tr.accel_b[still][:, 2] == pytest.approx(-earth.gravity(lat, tr.alt[0]))
    assert tr.gyro_b[still][:, 0] == pytest.approx(earth.RATE * math.cos(lat))
    assert tr.gyro_b[still][:, 2] == pytest.approx(-earth.RATE * math.sin(lat))
    assert (tr.alt.max() - tr.alt[0]) == pytest.approx(30.0, abs=1e-6)  # climbs to 30 m
    assert abs(tr.alt[-1] - tr.alt[0]) < 1e-6 and np.linalg.norm(tr.vel_n[-1]) < 1e-9  # landed
    assert t[-1] == pytest.approx(480.0)


@pytest.mark.parametrize("name,limit", [("survey-ideal", 1.0), ("paper", 0.01)])
def test_navsvc_strapdown_reproduces_the_truth_from_ideal_sensors(name, limit):
    """The production mechanisation agrees with the emitter as the reference one does."""
    from navsvc.strapdown import Strapdown

    e = Emitter(name)
    imu = [s for s in e.samples() if isinstance(s, ImuSample)]
    t0 = e.initial_truth()
    sd = Strapdown(t0.time_us, t0.lat_rad, t0.lon_rad, t0.alt_m, t0.vel_n, t0.quat_nb)
    pos = []
    for s in imu:
        sd.step(s.time_us, s.gyro_b, s.accel_b)
        pos.append((sd.lat, sd.lon, sd.alt))
    lat, lon, alt = np.array(pos).T
    tr = e.truth
    r_n, r_e = earth.radii_array(tr.lat)
    d = np.stack([(lat - tr.lat) * (r_n + tr.alt), (lon - tr.lon) * (r_e + tr.alt) * np.cos(tr.lat), alt - tr.alt], 1)
    assert np.linalg.norm(d, axis=1).max() < limit


@pytest.mark.parametrize("smooth_s", [1.0, 8.0])
def test_multirotor_faces_its_leg_and_turns_only_at_rest(smooth_s):
    tr = Emitter(load_scenario("multirotor", {"trajectory.smooth_s": smooth_s})).truth
    yaw = tr.euler[:, 2]
    sideways = -np.sin(yaw) * tr.vel_n[:, 0] + np.cos(yaw) * tr.vel_n[:, 1]
    assert np.abs(sideways).max() < 1e-9
    turning = np.abs(tr.rate_nb_b[:, 2]) > 1e-6
    assert np.linalg.norm(tr.vel_n[turning, :2], axis=1).max() < 1e-9
    assert np.linalg.norm(tr.vel_n[:, :2], axis=1).max() == pytest.approx(8.0)
