"""The lever arm's estimator (navsvc.lever_arm): analytic trajectories with a known arm."""

import numpy as np
import pytest

from navsvc.lever_arm import LeverArmEstimator
from navsvc.rotation import euler_to_dcm

ARM = np.array([0.30, -0.40, -1.00])  # body FRD, m


def _drive(arm, turns=True, seconds=300.0, rate_hz=10.0, noise_m=0.01, dtau=0.0, seed=1):
    """A vehicle at 5-15 m/s, turning 90 deg now and then (and rolling 5 deg into each turn)
    or going straight; the fixes of an antenna at ``arm``, white to ``noise_m``, taken ``dtau``
    later than assumed; the free INS drifting along a random walk of its velocity. Yields what
    the estimator is fed: (time, step, C_nb, velocity)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    yaw_rate = np.where((t % 20.0 > 6.0) & (t % 20.0 < 11.0), np.pi / 2 / 5.0, 0.0) if turns else 0.0 * t
    yaw = np.cumsum(yaw_rate) / rate_hz
    roll = 0.09 * (yaw_rate > 0) * np.sign(yaw_rate + 1e-9)
    speed = 10.0 + 5.0 * np.sin(2 * np.pi * t / 37.0)
    vel = np.column_stack([speed * np.cos(yaw), speed * np.sin(yaw), np.zeros_like(t)])
    mats = np.array([euler_to_dcm(r, 0.02 * np.sin(0.3 * x), y) for r, x, y in zip(roll, t, yaw)])
    drift_v = np.cumsum(rng.normal(0.0, 0.002, (len(t), 3)), axis=0)
    drift = np.cumsum(drift_v, axis=0) / rate_hz
    antenna = np.einsum("nij,j->ni", mats, arm) - vel * dtau + rng.normal(0.0, noise_m, (len(t), 3))
    res = antenna - drift  # the GPS less the free INS, less the track both share
    for k in range(len(t)):
        step = None if k == 0 else res[k] - res[k - 1]
        yield int(t[k] * 1e6), step, mats[k], vel[k]


def _fed(gen, **kw):
    est = LeverArmEstimator(**kw)
    for t_us, step, mat, vel in gen:
        est.add(t_us, step, mat, vel)
    return est


def test_a_known_arm_is_recovered_on_a_turning_drive_within_its_standard_error():
    # GIVEN a drive with 90 deg turns, 1 cm fixes of an antenna 0.3 m ahead, 0.4 m left and 1 m above the IMU
    est = _fed(_drive(ARM))
    arm_dtau, se = est.estimate()
    # THEN every axis is within 3 of its standard errors of the truth, and those are centimetres
    assert np.all(np.abs(arm_dtau[:3] - ARM) < 3 * se[:3])
    assert se[0] < 0.02 and se[1] < 0.015 and se[2] < 0.05
    # AND a zero arm in use is refuted on every axis, the estimate taken, and the sums start anew
    axes, first, theta, _ = est.refutes([0.0, 0.0, 0.0])
    assert axes == first == [0, 1, 2] and np.allclose(theta[:3], ARM, atol=0.1)
    assert est.refutes([0.0, 0.0, 0.0]) is None


def test_the_vertical_arm_is_left_where_the_caller_says_so():
    # GIVEN the same drive, the vertical arm not to be learnt (a vehicle that tilts as it accelerates)
    est = _fed(_drive(ARM))
    # THEN the horizontal arm alone is refuted and taken
    axes, first, _, _ = est.refutes([0.0, 0.0, 0.0], vertical=False)
    assert axes == first == [0, 1] and est.decided == [True, True, False]


def test_the_arm_in_use_is_kept_where_the_data_agrees():
    # GIVEN the same drive, told its arm
    est = _fed(_drive(ARM))
    # THEN the told arm is not refuted
    assert est.refutes(ARM) is None


def test_a_latency_error_is_not_taken_for_a_forward_arm():
    # GIVEN fixes 50 ms later than the latency in use (at 10 m/s, 0.5 m along the track)
    est = _fed(_drive(ARM, dtau=0.05))
    arm_dtau, se = est.estimate()
    # THEN the forward arm is still the true one, and the latency's error is found
    assert abs(arm_dtau[0] - ARM[0]) < 3 * se[0]
    assert arm_dtau[3] == pytest.approx(0.05, abs=3 * se[3])


def test_a_latency_far_off_decides_nothing():
    # GIVEN fixes 50 ms later than the latency in use: more than the 20 ms the sums may find it off by
    est = _fed(_drive(ARM, dtau=0.05))
    # THEN the timing, not the antenna, may be what they see: no axis is decided
    assert est.refutes([0.0, 0.0, 0.0]) is None and est.decided == [False, False, False]


def test_a_straight_drive_decides_nothing():
    # GIVEN a drive that never turns (speed changes, the fixes of an antenna 1 m off)
    est = _fed(_drive(ARM, turns=False))
    # THEN no block turned: no estimate, and the zero arm is not refuted
    assert est.turning == 0
    assert est.estimate() is None and est.refutes([0.0, 0.0, 0.0]) is None


def test_a_correlated_receiver_error_widens_the_standard_error():
    # GIVEN fixes whose error wanders (a 10 cm random walk over seconds) instead of 1 cm white
    rng = np.random.default_rng(3)
    slow = np.cumsum(rng.normal(0.0, 0.01, (3000, 3)), axis=0)
    gen = ((t, None if s is None else s + slow[k] - slow[k - 1], m, v) for k, (t, s, m, v) in enumerate(_drive(ARM)))
    est = _fed(gen)
    white = _fed(_drive(ARM))
    # THEN the standard errors grow with it, and still cover the truth
    _, se_white = white.estimate()
    arm_dtau, se = est.estimate()
    assert np.all(se[:3] > 2 * se_white[:3])
    assert np.all(np.abs(arm_dtau[:3] - ARM) < 3 * se[:3])
