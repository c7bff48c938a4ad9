"""Metrics on arrays with known answers."""

import math

import numpy as np
import pytest

from navsvc.analysis import metrics


def test_rms_and_cep_of_gaussian_errors():
    rng = np.random.default_rng(0)
    e = rng.normal(size=(200_000, 2))
    assert metrics.rms(e[:, 0]) == pytest.approx(1.0, rel=0.01)
    h = metrics.horizontal(e)
    # Rayleigh: CEP50 = 1.1774 sigma, CEP95 = 2.4477 sigma
    assert metrics.cep(h, 0.5) == pytest.approx(1.1774, rel=0.01)
    assert metrics.cep(h, 0.95) == pytest.approx(2.4477, rel=0.01)


def test_nees_of_consistent_errors_averages_the_dimension():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(6, 6))
    cov = a @ a.T + 6 * np.eye(6)
    e = rng.multivariate_normal(np.zeros(6), cov, size=20_000)
    n = metrics.nees(e, np.broadcast_to(cov, (len(e), 6, 6)))
    assert n.mean() == pytest.approx(6.0, rel=0.03)
    # and four times the covariance halves nothing but quarters the NEES
    assert metrics.nees(e, np.broadcast_to(4 * cov, (len(e), 6, 6))).mean() == pytest.approx(1.5, rel=0.03)


def test_outage_end_and_recovery_time():
    t = np.arange(0, 100_000_000, 100_000)
    h = np.where((t >= 20_000_000) & (t < 30_000_000), (t - 20_000_000) * 1e-6, 0.5)
    assert metrics.outage_end_errors(t, h, [(20_000_000, 30_000_000)])[0] == pytest.approx(9.9)
    # error back under 1 m at 30 s: recovered at once after the window
    assert metrics.recovery_time_s(t, h, 30_000_000, 1.0) == 0.0
    assert metrics.recovery_time_s(t, h, 25_000_000, 1.0) == pytest.approx(5.0)
    assert math.isnan(metrics.recovery_time_s(t, np.full(len(t), 5.0), 0, 1.0))
