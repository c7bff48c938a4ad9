"""The odometer's scale, fitted to the fixes' ground speed (navsvc.odometry)."""

import pytest

from navsvc.odometry import MIN_PAIRS, SCALE_SIGMA_FLOOR, OdometerScale
from navsvc.types import SpeedSample


def _drive(odo, seconds, wheel_of_t, ground_of_t, t0=0.0, wheel_hz=50, fix_hz=10):
    """Wheel speeds at wheel_hz and a fix at fix_hz, each fix paired at its own time."""
    fixes = 0
    for k in range(int(seconds * wheel_hz) + 1):
        t = t0 + k / wheel_hz
        odo.add_wheel(SpeedSample(int(round(t * 1e6)), wheel_of_t(t)))
        if k % (wheel_hz // fix_hz) == 0 and k:
            tf = t - 0.5 / fix_hz  # the fix is of an instant between two wheel samples
            fixes += odo.learn(int(round(tf * 1e6)), ground_of_t(tf))
    return fixes


def test_wheels_one_per_cent_slow_are_scaled_once_enough_fixes_agree():
    # GIVEN wheels that read 1 % below the ground speed, which varies (8-12 m/s)
    odo = OdometerScale(prior_sigma=0.03)
    assert (odo.scale, odo.sigma) == (1.0, 0.03)
    ground = lambda t: 10.0 + 2.0 * (t % 4.0 - 2.0) / 2.0  # noqa: E731
    # WHEN fewer fixes than MIN_PAIRS have been paired, the prior holds
    _drive(odo, (MIN_PAIRS - 2) / 10, lambda t: ground(t) / 1.01, ground)
    assert (odo.scale, odo.sigma) == (1.0, 0.03)
    # THEN after them the fit is the true scale, known to the floor (the pairs agree exactly)
    _drive(odo, 10.0, lambda t: ground(t) / 1.01, ground, t0=(MIN_PAIRS - 2) / 10)
    assert odo.scale == pytest.approx(1.01, abs=2e-4)
    assert odo.sigma == SCALE_SIGMA_FLOOR


def test_the_wheel_speed_is_taken_at_the_fixs_time_not_the_latest():
    odo = OdometerScale(0.03)
    for t_us, v in ((0, 10.0), (100_000, 12.0), (200_000, 14.0)):
        odo.add_wheel(SpeedSample(t_us, v))
    assert odo.wheel_at(50_000) == pytest.approx(11.0)
    assert odo.wheel_at(200_000) == 14.0
    assert odo.wheel_at(-1) is None and odo.wheel_at(200_001) is None  # not guessed beyond the samples


def test_slow_pairs_teach_nothing_and_a_wrong_unit_is_refused():
    odo = OdometerScale(0.03)
    assert _drive(odo, 10.0, lambda t: 1.0, lambda t: 1.0) == 0  # below MIN_SPEED_M_S
    # wheels in km/h: a "scale" of 0.28 is no tyre; it is counted, not taken
    kmh = OdometerScale(0.03)
    _drive(kmh, 5.0, lambda t: 36.0, lambda t: 10.0)
    assert kmh.scale == 1.0 and kmh.sigma == 0.03 and kmh.refused > 0


def test_the_fit_spreads_with_noisy_pairs_and_follows_a_changed_tyre():
    import random
    rng = random.Random(1)
    odo = OdometerScale(0.03)
    _drive(odo, 60.0, lambda t: 10.0 + 3.0 * ((t // 7) % 2), lambda t: 1.02 * (10.0 + 3.0 * ((t // 7) % 2))
           + rng.gauss(0.0, 1.0))
    # 1 m/s of noise on 600 pairs at 10-13 m/s: 1 / sqrt(600) / 11.5 = 0.0035 of spread
    assert 0.0025 < odo.sigma < 0.0045
    assert odo.scale == pytest.approx(1.02, abs=3 * odo.sigma)
    # an hour later the wheels read 1 % high: the old pairs are forgotten
    _drive(odo, 1800.0, lambda t: 12.0, lambda t: 0.99 * 12.0, t0=3600.0, fix_hz=1)
    assert odo.scale == pytest.approx(0.99, abs=0.002)
