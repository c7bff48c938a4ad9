"""Analytic tests of the mechanisation: a resting INS stays at rest, the Schuler period,
exact attitude for a constant rate, the coning correction for a coning motion, and the curvature
the linear sample model misses."""

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.rotation import quat_mul, quat_to_dcm, rotvec_to_quat, euler_to_quat
from navsvc.strapdown import CURV_F, CURV_W, W0, Strapdown

LAT, LON, ALT = math.radians(45.0), math.radians(20.0), 100.0


def resting_imu(lat, alt, quat_nb):
    """What a perfect IMU at rest on the Earth reads: Earth rate and the reaction to gravity."""
    mat_bn = quat_to_dcm(quat_nb).T
    gyro = mat_bn @ np.array(earth.earth_rate_n(lat))
    accel = mat_bn @ np.array([0.0, 0.0, -earth.gravity(lat, alt)])
    return tuple(gyro), tuple(accel)


def test_resting_ins_stays_at_rest_for_ten_minutes():
    # GIVEN a tilted, yawed INS at rest with perfect sensors
    q = euler_to_quat(0.1, -0.2, 2.0)
    gyro, accel = resting_imu(LAT, ALT, q)
    sd = Strapdown(0, LAT, LON, ALT, (0, 0, 0), q)
    # WHEN it integrates 600 s at 100 Hz
    for k in range(60001):
        sd.step(k * 10_000, gyro, accel)
    # THEN it has not moved by more than centimetres and the attitude is unchanged
    r_n, r_e = earth.radii(LAT)
    assert abs(sd.lat - LAT) * r_n < 0.05
    assert abs(sd.lon - LON) * r_e * math.cos(LAT) < 0.05
    assert abs(sd.alt - ALT) < 0.05
    assert max(abs(v) for v in sd.vel_n) < 1e-3
    assert np.allclose(sd.quat_nb, q, atol=1e-8)


def test_schuler_period_of_a_velocity_error():
    # GIVEN a resting INS started with a 0.1 m/s north velocity error
    q = (1.0, 0.0, 0.0, 0.0)
    gyro, accel = resting_imu(0.0, 0.0, q)  # equator: no Foucault modulation of the north channel
    sd = Strapdown(0, 0.0, 0.0, 0.0, (0.1, 0.0, 0.0), q)
    # WHEN it integrates two Schuler periods at 5 Hz, the vertical channel held (it is unstable)
    crossings, last = [], 0.1
    dt_us = 200_000
    for k in range(1, int(2 * 5100 / 0.2)):
        sd.step(k * dt_us, gyro, accel)
        sd.alt, sd.vd = 0.0, 0.0
        if last > 0.0 >= sd.vn or last < 0.0 <= sd.vn:
            crossings.append(k * dt_us * 1e-6)
        last = sd.vn
    # THEN the velocity error oscillates with the Schuler period 2 pi sqrt(R / g) ~ 84.4 min
    period = 2.0 * (crossings[2] - crossings[0]) / 2.0
    r_n, r_e = earth.radii(0.0)
    expected = 2.0 * math.pi * math.sqrt(math.sqrt(r_n * r_e) / earth.gravity(0.0, 0.0))
    assert expected / 60.0 == pytest.approx(84.4, abs=0.3)
    assert period == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("sphere", [0.0, 6378100.0])
def test_a_northward_run_moves_the_latitude_by_the_distance_over_the_radius(sphere):
    # GIVEN an INS flying north at 10 m/s, its nav frame turning with it (the IMU reads the Earth
    # and transport rates), on the ellipsoid or on a simulator's sphere
    v, t_end = 10.0, 20.0
    sd = Strapdown(0, LAT, LON, ALT, (v, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), sphere)
    r_n = earth.radii(LAT, sphere)[0] + ALT
    gyro = (earth.earth_rate_n(LAT)[0], -v / r_n, earth.earth_rate_n(LAT)[2])
    for k in range(int(t_end * 100) + 1):  # (the first sample starts the integration)
        g = earth.gravity(sd.lat, sd.alt)
        # the Coriolis reaction (vertical) of a northward velocity is nil: gravity alone
        sd.step(k * 10_000, gyro, (0.0, 0.0, -g))
        sd.alt, sd.vd = ALT, 0.0
    # THEN the latitude has moved by v t over that radius (200 m: the sphere's 6378100 m at 45 deg
    # is 0.3 % from the ellipsoid's 6367 km meridian radius, 0.6 m here)
    assert (sd.lat - LAT) * r_n == pytest.approx(v * t_end, abs=2e-3)
    assert sd.radii == pytest.approx(earth.radii(sd.lat, sphere), rel=1e-6)


def test_constant_rate_rotation_is_exact():
    # GIVEN a body turning at a constant rate about a fixed body axis
    w = np.array([0.3, -0.5, 1.1])
    sd = Strapdown(0, 0.0, 0.0, 0.0, (0, 0, 0), (1, 0, 0, 0))
    t_end = 2.0
    for k in range(201):
        sd.step(k * 10_000, tuple(w), (0.0, 0.0, 0.0))
    # THEN q(t) = q(w t), up to the Earth rate rotation of the nav frame (7e-5 rad/s)
    expected = rotvec_to_quat(w * t_end)
    err = quat_mul(np.array(sd.quat_nb), [expected[0], *(-expected[1:])])
    assert 2 * np.linalg.norm(err[1:]) < 2 * earth.RATE * t_end


def test_coning_correction_beats_plain_integration():
    # GIVEN a coning motion: q(t) = q(a) rotating about z at rate W, sampled at 100 Hz
    a, W = 0.1, 2 * math.pi * 2.0  # 0.1 rad half-cone at 2 Hz
    def truth_q(t):
        return quat_mul(rotvec_to_quat([0, 0, W * t]), rotvec_to_quat([a, 0, 0]))
    def body_rate(t):
        # w_b = 2 * conj(q) * q_dot, by a central difference on the exact quaternion
        e = 1e-6
        dq = (truth_q(t + e) - truth_q(t - e)) / (2 * e)
        q = truth_q(t)
        # plus the Earth rate the gyros also sense (the test runs at rest at the equator)
        return (2 * quat_mul([q[0], -q[1], -q[2], -q[3]], dq)[1:]
                + quat_to_dcm(q).T @ np.array(earth.earth_rate_n(0.0)))
    def run(coning: bool):
        sd = Strapdown(0, 0.0, 0.0, 0.0, (0, 0, 0), truth_q(0.0))
        for k in range(1001):
            t = k * 0.01
            w = body_rate(t)
            if not coning:  # defeat the coning term by feeding each interval a constant rate
                sd.s[W0:W0 + 3] = w
            sd.step(k * 10_000, tuple(w), (0.0, 0.0, 0.0))
        q = truth_q(10.0)
        err = quat_mul(np.array(sd.quat_nb), [q[0], -q[1], -q[2], -q[3]])
        return 2 * np.linalg.norm(err[1:])
    # THEN the two-sample coning term removes most of the drift of plain integration
    with_coning, without = run(True), run(False)
    assert with_coning < 0.2 * without


def test_the_curvature_sums_are_the_error_the_linear_sample_model_makes():
    # GIVEN a roll rate rising as c t^2 (and a force along x as k t^2), point-sampled at 25 Hz,
    # at the equator facing north (the gyro also senses the Earth's rate, about x)
    c, k, T, n = 0.5, 2.0, 0.04, 50
    sd = Strapdown(0, 0.0, 0.0, 0.0, (0, 0, 0), (1, 0, 0, 0))
    for i in range(n + 1):
        t = i * T
        sd.step(round(t * 1e6), (c * t * t + earth.RATE, 0.0, 0.0), (k * t * t, 0.0, 0.0))
    # THEN the linear model's roll angle is short of c t^3 / 3 by c T^3 / 6 an interval (the
    # trapezoid on a parabola), and the sums hold (T d2)^2 = (2 c T^3)^2 an interval after the
    # first (d2 = 2 c T^2): the sampling noise sqrt(sum / 144) an interval is that error
    t_end = n * T
    roll = 2.0 * math.atan2(sd.quat_nb[1], sd.quat_nb[0])
    per_interval = c * T ** 3 / 6.0
    assert roll - c * t_end ** 3 / 3.0 == pytest.approx(n * per_interval, rel=1e-3)
    assert sd.s[CURV_W] == pytest.approx((n - 1) * (2.0 * c * T ** 3) ** 2, rel=1e-9)
    assert math.sqrt(sd.s[CURV_W] / 144.0 / (n - 1)) == pytest.approx(per_interval, rel=1e-9)
    assert sd.s[CURV_F] == pytest.approx((n - 1) * (2.0 * k * T ** 3) ** 2, rel=1e-9)
    assert sd.s[CURV_W + 1] == sd.s[CURV_W + 2] == sd.s[CURV_F + 1] == 0.0


def test_a_linear_rate_bends_nothing_and_a_restart_starts_the_differences_again():
    # GIVEN a rate and force linear in time: the sample model is exact, nothing is missed
    sd = Strapdown(0, 0.0, 0.0, 0.0, (0, 0, 0), (1, 0, 0, 0))
    for i in range(20):
        sd.step(i * 40_000, (0.1 * i, -0.05 * i, 0.02 * i), (0.3 * i, 0.0, -9.8))
    assert np.allclose(sd.s[CURV_W:CURV_W + 3], 0.0, atol=1e-20)
    assert np.allclose(sd.s[CURV_F:CURV_F + 3], 0.0, atol=1e-20)
    # WHEN the INS restarts (a gap) and the rate then jumps: the first two samples after it
    # hold no second difference, so nothing across the gap is counted here (the bridge is)
    before = sd.s[CURV_W]
    sd.restart(20 * 40_000)
    sd.step(21 * 40_000, (5.0, 0.0, 0.0), (0.0, 0.0, -9.8))
    sd.step(22 * 40_000, (5.0, 0.0, 0.0), (0.0, 0.0, -9.8))
    assert sd.s[CURV_W] == before
