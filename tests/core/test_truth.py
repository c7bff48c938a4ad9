"""minus_truth: the one pairing of truth with a solution, on analytic tracks."""

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.truth import minus_truth

ORIGIN = (math.radians(47.4), math.radians(8.5), 400.0)


def _lla(ned):
    return np.array([earth.ned_to_lla(tuple(p), ORIGIN) for p in ned])


def test_a_known_offset_on_a_straight_line_with_truth_at_a_third_of_the_rate():
    # truth at 10 Hz moving north-east at (10, 5, -1) m/s; the solution at 30 Hz, 3 m north,
    # 4 m west and 2 m below it, and 0.5 m/s too fast north: interpolation is exact on a line
    vel = np.array([10.0, 5.0, -1.0])
    t_truth = np.arange(0, 2_000_001, 100_000)
    t_sol = np.arange(-50_000, 2_100_000, 33_333)
    e = minus_truth(t_sol, _lla(np.outer(t_sol * 1e-6, vel) + [3.0, -4.0, 2.0]),
                    t_truth, _lla(np.outer(t_truth * 1e-6, vel)),
                    vel_n=np.tile(vel + [0.5, 0.0, 0.0], (len(t_sol), 1)), truth_vel_n=np.tile(vel, (len(t_truth), 1)))
    inside = (t_sol >= 0) & (t_sol <= 2_000_000)
    np.testing.assert_array_equal(e.time_us, t_sol[inside])  # nothing outside the truth's span
    np.testing.assert_array_equal(e.index, np.nonzero(inside)[0])
    np.testing.assert_allclose(e.pos_ned, np.tile([3.0, -4.0, 2.0], (len(e), 1)), atol=2e-3)
    np.testing.assert_allclose(e.horizontal, 5.0, atol=2e-3)
    np.testing.assert_allclose(e.vertical, 2.0, atol=2e-3)
    np.testing.assert_allclose(e.vel_ned, np.tile([0.5, 0.0, 0.0], (len(e), 1)), atol=1e-12)


def test_gaps_are_skipped_but_epochs_on_a_truth_epoch_are_kept():
    t_truth = np.array([0, 1_000_000, 5_000_000, 6_000_000])
    t_sol = np.array([500_000, 1_000_000, 3_000_000, 5_000_000, 5_500_000])
    e = minus_truth(t_sol, np.ones((5, 3)), t_truth, np.zeros((4, 3)), frame="ned", max_gap_us=2_000_000)
    np.testing.assert_array_equal(e.time_us, [500_000, 1_000_000, 5_000_000, 5_500_000])
    assert e.vel_ned is None


def test_reach_carries_the_last_truth_along_its_velocity_and_no_further():
    t_truth = np.array([0, 100_000])
    truth = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    vel = np.array([[10.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    t_sol = np.array([150_000, 250_000, 400_000])
    sol = np.array([[1.5, 0.0, 0.0], [2.5, 0.0, 0.0], [4.0, 0.0, 0.0]])
    e = minus_truth(t_sol, sol, t_truth, truth, truth_vel_n=vel, frame="ned", reach_us=200_000)
    np.testing.assert_array_equal(e.time_us, [150_000, 250_000])
    np.testing.assert_allclose(e.pos_ned, 0.0, atol=1e-12)
    assert len(minus_truth(t_sol, sol, t_truth, truth, truth_vel_n=vel, frame="ned")) == 0


def test_truth_out_of_order_repeated_or_without_position_is_tidied_not_fatal():
    t_truth = np.array([100, 0, 100, 50])
    truth = np.array([[1.0, 0, 0], [0.0, 0, 0], [9.0, 0, 0], [np.nan, 0, 0]])
    e = minus_truth([25, 75], np.zeros((2, 3)), t_truth, truth, frame="ned")
    np.testing.assert_allclose(e.pos_ned[:, 0], [-0.25, -0.75])
    with pytest.raises(ValueError, match="frame"):
        minus_truth([0], np.zeros((1, 3)), [0], np.zeros((1, 3)), frame="enu")
