"""Noise statistics: the Allan deviation of a static IMU shows the configured random walk and bias instability."""

import math

import numpy as np
import pytest

from navsvc.config import build
from sitl.imu import DEG, G0, ImuConfig, simulate
from sitl.noise import gauss_markov


def _adev(y, dt, taus):
    """Overlapping Allan deviation of rate samples ``y`` (n, k), averaged over the k axes (variance)."""
    theta = np.concatenate([np.zeros((1, y.shape[1])), np.cumsum(y, axis=0) * dt])
    out = []
    for tau in taus:
        m = int(round(tau / dt))
        d = theta[2 * m:] - 2 * theta[m:-m] + theta[:-2 * m]
        out.append(math.sqrt(np.mean(d**2) / (2 * tau**2)))
    return np.array(out)


def _theory(taus, white_density, gm_sigma, gm_tau):
    """Allan deviation of white noise plus a first-order Gauss-Markov process."""
    t = np.asarray(taus, dtype=float)
    x = t / gm_tau
    gm = gm_sigma**2 / x**2 * (2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x))
    return np.sqrt(white_density**2 / t + gm)


TAUS = [2.0, 10.0, 100.0, 300.0, 1000.0, 3000.0]


@pytest.fixture(scope="module")
def static_imu():
    cfg = build(ImuConfig, {"rate_hz": 1.0})  # consumer profile; 1 Hz keeps 24 h of data small
    n = 24 * 3600
    gyro_true = np.tile([7.29e-5 * 0.7, 0.0, -7.29e-5 * 0.7], (n, 1))
    accel_true = np.tile([0.0, 0.0, -9.8], (n, 1))
    return cfg, simulate(cfg, gyro_true, accel_true, None, np.random.default_rng(11))


def test_gyro_allan_deviation_shows_arw_and_bias_instability(static_imu):
    cfg, data = static_imu
    got = _adev(data.gyro_b, 1.0, TAUS)
    want = _theory(TAUS, cfg.gyro_arw_deg_sqrt_h * DEG / 60, cfg.gyro_bias_instability_deg_h * DEG / 3600,
                   cfg.gyro_bias_tau_s)
    assert np.all(np.abs(got / want - 1) < 0.20), got / want
    # at 2 s the angle random walk dominates: 0.3 deg/sqrt(h) -> N = ADEV * sqrt(tau)
    assert got[0] * math.sqrt(2.0) / (DEG / 60) == pytest.approx(0.3, rel=0.2)


def test_accel_allan_deviation_shows_vrw_and_bias_instability(static_imu):
    cfg, data = static_imu
    got = _adev(data.accel_b, 1.0, TAUS)
    want = _theory(TAUS, cfg.accel_vrw_m_s_sqrt_h / 60, cfg.accel_bias_instability_mg * 1e-3 * G0,
                   cfg.accel_bias_tau_s)
    assert np.all(np.abs(got / want - 1) < 0.20), got / want


def test_turn_on_bias_and_scale_factor_are_drawn_at_the_configured_sigma():
    cfg = build(ImuConfig, {"rate_hz": 10.0})
    biases, scales = [], []
    for seed in range(200):
        d = simulate(cfg, np.zeros((2, 3)), np.zeros((2, 3)), None, np.random.default_rng(seed))
        biases.append(d.errors.gyro_bias_b[0] - 0.0)
        scales.append(d.errors.accel_scale)
    assert np.std(biases) / DEG == pytest.approx(0.5, rel=0.1)
    assert np.std(scales) * 100 == pytest.approx(0.3, rel=0.1)


def test_gauss_markov_is_stationary_with_the_configured_correlation():
    x = gauss_markov(np.random.default_rng(5), 200_000, 2, 0.5, 2.0, 30.0)
    assert np.std(x) == pytest.approx(2.0, rel=0.05)
    lag = 60  # 30 s
    r = np.mean(x[lag:] * x[:-lag]) / np.var(x)
    assert r == pytest.approx(math.exp(-1.0), abs=0.05)


def test_a_band_stream_differenced_is_a_band_and_the_same_in_pieces():
    # GIVEN the walk's accelerometer floor band (3.6 Hz at 83 Hz): a displacement of four stages
    from scipy.signal import welch

    from sitl.noise import BandStream, BlockNormals

    rate, hz, n = 83.3, 3.6, 40_000
    whole = BandStream(BlockNormals((7, 1), 6), (0, 1, 2), n, 1 / rate, hz, 4).rows(0, n)
    pieced = BandStream(BlockNormals((7, 1), 6), (0, 1, 2), n, 1 / rate, hz, 4)
    # pieces overlapping by a row, as the emitter asks them (a halo row after each)
    parts = [pieced.rows(a, min(a + 1667, n)) for a in range(0, n, 1666)]
    got = np.concatenate([parts[0]] + [p[3:] for p in parts[1:]])
    # THEN pieces give the rows the whole run does (two before the first: the first repeated)
    assert np.allclose(got[:len(whole)], whole)
    # and its second difference (the force) has the rms diff_std says, its power in the band: not at
    # Nyquist, where white rows' first difference has its most
    y = whole[2:]
    d2 = y[2:] - 2 * y[1:-1] + y[:-2]
    assert d2.std() == pytest.approx(BandStream(BlockNormals((7, 1), 6), (0, 1, 2), n, 1 / rate, hz, 4).diff_std(2),
                                     rel=0.05)
    f, p = welch(d2[:, 0], fs=rate, nperseg=1024)
    assert 1.0 < f[np.argmax(p)] < 6.0
    assert p[f > 30.0].mean() < 1e-2 * p.max()
