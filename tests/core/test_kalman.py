"""Reference tests: the Kalman step against filterpy, the chi-square helpers against tables."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from navsvc.kalman import ErrorStateKalman, Gate, chi2_cdf, chi2_quantile, quad_inv


def random_spd(rng, n, scale=1.0):
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T + n * np.eye(n))


@pytest.mark.parametrize("n,m", [(15, 6), (12, 5), (15, 2)])
def test_predict_update_matches_filterpy_joseph_form(n, m):
    # GIVEN the same random system in filterpy and in ours
    rng = np.random.default_rng(n * 100 + m)
    x0, P0 = rng.normal(size=n), random_spd(rng, n)
    ref = KalmanFilter(dim_x=n, dim_z=m)
    ref.x, ref.P = x0.copy().reshape(n, 1), P0.copy()
    ours = ErrorStateKalman(x0, P0)
    # WHEN both run 20 predict + Joseph-form update steps
    for _ in range(20):
        Phi = np.eye(n) + 0.05 * rng.normal(size=(n, n))
        Q = random_spd(rng, n, 1e-3)
        H = rng.normal(size=(m, n))
        R = random_spd(rng, m, 0.1)
        z = rng.normal(size=m)
        ref.F, ref.Q, ref.H, ref.R = Phi, Q, H, R
        ref.predict()
        ref.update(z.reshape(m, 1))  # filterpy's update is the Joseph form
        ours.predict(Phi, Q)
        nu, S = ours.innovation(z, H, R)
        ours.update(nu, S, H, R)
        # THEN the states and covariances agree to rounding
        np.testing.assert_allclose(ours.x, ref.x.ravel(), rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(ours.P, ref.P, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("rows", [[0, 1, 2, 3, 4, 5], [0, 1, 2], [0, 1, 3, 4], [2, 5]])
def test_update_of_chosen_rows_matches_filterpy(rows):
    # GIVEN a 6-row measurement of a 21-state system, its rows gated one group at a time
    rng = np.random.default_rng(len(rows))
    n = 21
    x0, P0 = rng.normal(size=n), random_spd(rng, n)
    H_all, z_all = rng.normal(size=(6, n)), rng.normal(size=6)
    r_diag = rng.uniform(0.5, 2.0, size=len(rows))
    ref = KalmanFilter(dim_x=n, dim_z=len(rows))
    ref.x, ref.P = x0.copy().reshape(n, 1), P0.copy()
    ref.H, ref.R = H_all[rows], np.diag(r_diag)
    ours = ErrorStateKalman(x0, P0)
    # WHEN only the chosen rows are fused, from the products worked out for all six
    pht = P0 @ H_all.T
    ours.update_rows(z_all - H_all @ x0, H_all @ pht, pht, np.array(rows), r_diag)
    ref.update(z_all[rows].reshape(-1, 1))
    # THEN it is filterpy's Joseph-form update with those rows
    np.testing.assert_allclose(ours.x, ref.x.ravel(), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(ours.P, ref.P, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_quad_inv_is_the_normalised_innovation_squared(k):
    rng = np.random.default_rng(k)
    for _ in range(50):
        hph, nu, add = random_spd(rng, k), rng.normal(size=k), rng.uniform(0.0, 2.0)
        want = nu @ np.linalg.solve(hph + add * np.eye(k), nu)
        assert quad_inv(nu.tolist(), hph.tolist(), add) == pytest.approx(want, rel=1e-12)
    # a covariance that is not positive definite fails every gate
    assert quad_inv([1.0] * k, (-np.eye(k)).tolist()) == np.inf


@pytest.mark.parametrize("dof,prob,table", [(1, 0.95, 3.841), (2, 0.95, 5.991), (3, 0.95, 7.815),
                                            (3, 0.999, 16.266), (2, 0.9999, 18.421), (6, 0.99, 16.812),
                                            (5, 0.5, 4.351)])
def test_chi2_quantiles_match_tables(dof, prob, table):
    assert chi2_quantile(prob, dof) == pytest.approx(table, abs=2e-3)
    assert chi2_cdf(table, dof) == pytest.approx(prob, abs=1e-4)


def test_gate_rejects_outliers_downweights_large_and_learns_noisy_receiver():
    # GIVEN a 3-dof gate with a nominal R of 1 m^2 and a negligible prior
    gate = Gate(3, 0.9999, 0.99, window=20, r_scale_max=10)
    hph, r_var = 1e-4 * np.eye(3), 1.0
    # WHEN innovations of 1, 4 and 30 sigma arrive
    small, large, huge = (gate.test(np.full(3, s / np.sqrt(3)), hph, r_var) for s in (1.0, 4.0, 30.0))
    # THEN they are accepted, down-weighted to the soft threshold, and rejected
    assert small.passed and not small.downweighted and small.r_scale == 1.0
    assert large.passed and large.downweighted
    assert large.nis / large.r_scale == pytest.approx(gate.soft, rel=1e-2)
    assert not huge.passed and huge.test_ratio > 1
    # AND a receiver twice as noisy (4x variance) as it says drives the adaptive scale near 4
    rng = np.random.default_rng(3)
    for _ in range(400):
        gate.learn(2.0 * rng.normal(size=3), hph, r_var)
    assert 3.0 < gate.r_scale < 5.0


@pytest.mark.parametrize("least, low, high", [(1.0, 1.0, 1.0), (0.1, 0.2, 0.33)])
def test_a_receiver_quieter_than_its_sigma_shrinks_r_only_down_to_the_least_given(least, low, high):
    # GIVEN a 2-dof gate and fixes whose innovations have half the sigma R says (a quarter of
    # its variance)
    gate = Gate(2, 0.9999, 0.999, window=30, r_scale_max=25)
    hph, r_var = 1e-4 * np.eye(2), 1.0
    rng = np.random.default_rng(7)
    # WHEN they are learnt with a stated sigma (least 1) and with a guessed one (least 0.1)
    for _ in range(600):
        gate.learn(0.5 * rng.normal(size=2), hph, r_var, least)
    # THEN a stated sigma stays the least R believed; a guessed one follows the innovations down
    assert low <= gate.r_scale <= high


@pytest.mark.parametrize("rows", [[0, 1, 2, 3, 4, 5], [0, 1, 2], [0, 1, 3, 4]])
def test_a_correlated_part_of_r_riding_in_hph_is_the_joseph_update_with_the_full_r(rows):
    # GIVEN a 6-row measurement whose R is a diagonal plus one correlated error for all six rows
    # (a fix time's: (v, a) (v, a)^T sigma_t^2), as the navigator forms it: the correlated part
    # added to H P H^T, the diagonal handed to the kernel
    rng = np.random.default_rng(10 + len(rows))
    n = 18
    x0, P0 = rng.normal(size=n), random_spd(rng, n)
    H_all, z_all = rng.normal(size=(6, n)), rng.normal(size=6)
    g = rng.normal(size=6) * 2.0
    r_corr = np.outer(g, g)
    r_diag = rng.uniform(0.5, 2.0, size=len(rows))
    ref = KalmanFilter(dim_x=n, dim_z=len(rows))
    ref.x, ref.P = x0.copy().reshape(n, 1), P0.copy()
    ref.H, ref.R = H_all[rows], np.diag(r_diag) + r_corr[np.ix_(rows, rows)]
    ours = ErrorStateKalman(x0, P0)
    # WHEN the chosen rows are fused
    pht = P0 @ H_all.T
    ours.update_rows(z_all - H_all @ x0, H_all @ pht + r_corr, pht, np.array(rows), r_diag)
    ref.update(z_all[rows].reshape(-1, 1))
    # THEN it is filterpy's Joseph-form update with the full R: the same gain, and the same P
    np.testing.assert_allclose(ours.x, ref.x.ravel(), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(ours.P, ref.P, rtol=1e-8, atol=1e-10)
    # AND not the one with R's diagonal alone (the correlated part does move P)
    diag_only = KalmanFilter(dim_x=n, dim_z=len(rows))
    diag_only.x, diag_only.P = x0.copy().reshape(n, 1), P0.copy()
    diag_only.H, diag_only.R = H_all[rows], np.diag(r_diag + np.diag(r_corr)[rows])
    diag_only.update(z_all[rows].reshape(-1, 1))
    assert np.abs(ours.P - diag_only.P).max() > 1e-3


def _spd(n, seed=0):
    a = np.random.default_rng(seed).normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


def test_set_states_decorrelates_and_sets_value_and_variance():
    kf = ErrorStateKalman(np.arange(5.0), _spd(5))
    before = kf.P.copy()
    kf.set_states([1, 3], [4.0, 9.0], [0.5, -0.5])
    assert kf.P[1, 1] == 4.0 and kf.P[3, 3] == 9.0 and kf.x[1] == 0.5 and kf.x[3] == -0.5
    assert not kf.P[1, [0, 2, 3, 4]].any() and not kf.P[[0, 1, 2, 4], 3].any()
    keep = [0, 2, 4]
    assert (kf.P[np.ix_(keep, keep)] == before[np.ix_(keep, keep)]).all()
    kf.set_states([0], [2.0])  # the value kept
    assert kf.x[0] == 0.0 and kf.P[0, 0] == 2.0


def test_scale_state_is_a_congruence():
    kf = ErrorStateKalman(np.ones(4), _spd(4, 1))
    want = np.diag([1.0, 0.5, 1.0, 1.0])
    p = want @ kf.P @ want
    kf.scale_state(1, 0.5)
    assert np.allclose(kf.P, p) and kf.x[1] == 0.5
    assert np.linalg.eigvalsh(kf.P).min() > 0.0


def test_tie_gives_each_state_its_bias_covariance():
    kf = ErrorStateKalman(np.ones(4), _spd(4, 2))
    p_b, p_s = kf.P[3, 3], kf.P[0, 0]
    kf.tie([0], [3])
    assert kf.x[3] == 0.0 and kf.P[3, 3] == p_b and kf.P[0, 3] == kf.P[3, 0] == p_b
    assert kf.P[0, 0] == p_s + p_b and not kf.P[3, 1:3].any()
    assert np.linalg.eigvalsh(kf.P).min() > 0.0


def test_inflate_saved_and_restore():
    kf = ErrorStateKalman(np.zeros(3), _spd(3, 3))
    saved = kf.saved()
    kf.inflate([0, 2], 1.5)
    kf.inflate_block([1, 2], np.ones((2, 2)))
    assert kf.P[0, 0] == saved[0, 0] + 1.5 and kf.P[1, 2] == saved[1, 2] + 1.0
    kf.restore(saved)
    assert (kf.P == saved).all()
