"""bench scenarios' NEES split: the 6-dof figure, and position and velocity each on its own block."""

import numpy as np

from navsvc.bench.scenarios import split_nees


def test_consistent_errors_give_six_three_and_three():
    # GIVEN errors drawn from their own correlated 6x6 covariance
    rng = np.random.default_rng(3)
    a = rng.standard_normal((6, 6))
    cov = a @ a.T + 0.5 * np.eye(6)
    err = rng.multivariate_normal(np.zeros(6), cov, size=20_000)
    n6, npos, nvel = split_nees(err, np.broadcast_to(cov, (len(err), 6, 6)))
    # THEN each NEES averages its degrees of freedom
    assert abs(n6.mean() - 6.0) < 0.15 and abs(npos.mean() - 3.0) < 0.1 and abs(nvel.mean() - 3.0) < 0.1


def test_an_unknown_velocity_error_shows_in_the_velocity_alone():
    # GIVEN a diagonal covariance and a velocity error 3 sigma on every axis, the position at 1 sigma
    cov = np.broadcast_to(np.diag([4.0, 4.0, 9.0, 0.01, 0.01, 0.04]), (1, 6, 6))
    err = np.array([[2.0, -2.0, 3.0, 0.3, 0.3, -0.6]])
    n6, npos, nvel = split_nees(err, cov)
    # THEN the position's is 3 (1 per axis), the velocity's 27 (9 per axis), the 6-dof one their sum
    np.testing.assert_allclose([npos[0], nvel[0], n6[0]], [3.0, 27.0, 30.0])


def test_no_samples_no_nees():
    n6, npos, nvel = split_nees(np.zeros((0, 6)), np.zeros((0, 6, 6)))
    assert n6.size == npos.size == nvel.size == 0
