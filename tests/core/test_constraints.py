"""The vehicle constraints (navsvc.constraints): their H against a numerical derivative, and the
stillness detector on motions it must and must not call rest."""

import math

import numpy as np
import pytest

from navsvc.constraints import StillDetector, _body_velocity_rows, zero_rate
from navsvc.rotation import euler_to_dcm, skew


def test_body_velocity_rows_are_the_derivative_of_the_ins_body_velocity():
    # GIVEN a true attitude and velocity, and INS errors dv and phi (C_nb(ins) = (I - [phi x]) C_nb)
    rng = np.random.default_rng(3)
    c_nb = euler_to_dcm(0.1, -0.05, 2.0)
    v = np.array([12.0, -3.0, 0.4])

    def v_b_ins(dv, phi):
        return ((np.eye(3) - skew(phi)) @ c_nb).T @ (v + dv)

    # WHEN H is formed at the INS state and the errors are small
    dv, phi = 1e-4 * rng.normal(size=3), 1e-5 * rng.normal(size=3)
    c_ins = (np.eye(3) - skew(phi)) @ c_nb
    rows = [0, 1, 2]
    _, h = _body_velocity_rows(c_ins, v + dv, rows)
    # THEN H (dv, phi) predicts the body velocity's change to first order
    dx = np.concatenate([1e-5 * rng.normal(size=3), 1e-6 * rng.normal(size=3)])
    predicted = h[:, 3:9] @ dx
    actual = v_b_ins(dv + dx[:3], phi + dx[3:]) - v_b_ins(dv, phi)
    assert np.allclose(predicted, actual, rtol=1e-3, atol=1e-10)  # the terms are 1e-5 m/s


def test_zero_rate_is_the_uncorrected_bias():
    # GIVEN a resting IMU whose corrected rate is its residual bias plus the Earth's rate
    lat = math.radians(45.0)
    c_nb = euler_to_dcm(0.0, 0.0, 0.7)
    w_ie_n = np.array([7.292115e-5 * math.cos(lat), 0.0, -7.292115e-5 * math.sin(lat)])
    bias = np.array([1e-3, -2e-3, 5e-4])
    y, h, groups = zero_rate(np.eye(15), c_nb.T @ w_ie_n + bias, c_nb, lat, 1e-3)
    # THEN y is the bias, on the gyro-bias states
    assert np.allclose(y, bias, atol=1e-12)
    assert np.array_equal(h[:, 12:15], np.eye(3)) and not h[:, :12].any()
    assert groups[0].name == "zaru"


def _feed(det, seconds, rate_fn, force_fn, step_s=0.05, n=10):
    """Feed the detector steps of ``step_s`` made of ``n`` samples each (as the strapdown sums them)."""
    t = 0.0
    for _ in range(int(seconds / step_s)):
        w = np.array([rate_fn(t + k * step_s / n) for k in range(n)])
        f = np.array([force_fn(t + k * step_s / n) for k in range(n)])
        det.add(step_s, w.mean(axis=0), f.mean(axis=0), float((w * w).sum(axis=1).mean()),
                float((f * f).sum(axis=1).mean()))
        t += step_s


@pytest.mark.parametrize("what, rate, force, still", [
    ("at rest, sensor noise", lambda t: 1e-3 * np.sin([97 * t, 89 * t, 83 * t]),
     lambda t: np.array([0.0, 0.0, -9.81]) + 0.01 * np.sin([91 * t, 79 * t, 73 * t]), True),
    ("a slow turn", lambda t: np.array([0.0, 0.0, 0.05]), lambda t: np.array([0.0, 0.0, -9.81]), False),
    ("engine vibration", lambda t: 1e-3 * np.ones(3), lambda t: np.array([0.0, 0.0, -9.81]) + 0.5 * np.sin(
        [300 * t, 310 * t, 320 * t]), False),
    # (a gentle push looks like a tilt to the force's size: the navigator also asks that the INS be slow)
    ("braking hard", lambda t: np.zeros(3), lambda t: np.array([-4.0, 0.0, -9.81]), False),
])
def test_the_still_detector(what, rate, force, still):
    det = StillDetector(0.5, 0.02, 0.08)
    _feed(det, 1.0, rate, force)
    assert (det.still(9.81) is not None) == still, what


def test_the_still_detector_waits_for_a_full_window():
    det = StillDetector(0.5, 0.02, 0.08)
    _feed(det, 0.3, lambda t: np.zeros(3), lambda t: np.array([0.0, 0.0, -9.81]))
    assert det.still(9.81) is None


def test_the_noise_at_rest_is_measured_and_a_smooth_start_does_not_add_to_it():
    from navsvc.alignment import Levelling
    from navsvc.filter import AlignConfig
    from navsvc.types import ImuSample
    # GIVEN 2 s at 100 Hz of a resting IMU with white noise of known density, then a vehicle
    # moving off at 1.5 m/s^2 (the gyros see nothing of it)
    rng = np.random.default_rng(11)
    rate, accel_density, gyro_density = 100.0, 4e-3, 3e-4
    lvl = Levelling()
    for k in range(400):
        push = 1.5 if k >= 200 else 0.0
        a = np.array([push, 0.0, -9.81]) + accel_density * math.sqrt(rate) * rng.normal(size=3)
        g = gyro_density * math.sqrt(rate) * rng.normal(size=3)
        lvl.add(ImuSample(k * 10_000, tuple(g), tuple(a)), AlignConfig())
    # THEN the densities are the sensor's, within the spread of 400 samples
    a_n, g_n = lvl.noise_density()
    assert a_n == pytest.approx(accel_density, rel=0.1) and g_n == pytest.approx(gyro_density, rel=0.1)
