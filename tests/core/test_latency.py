"""The GPS latency estimator (navsvc.latency) on a motion whose lag is known."""

import numpy as np
import pytest

from navsvc.latency import LatencyEstimator


def _steps(est, lag_s, noise, seed=3, fixes=400, rate=5.0, drift=0.0):
    """Fix-to-fix mean velocities of a vehicle swinging 2 m/s at 0.3 Hz, the GPS's ``lag_s`` late,
    against the INS's at every lag of the grid (off by ``drift`` m/s per second of the run)."""
    rng = np.random.default_rng(seed)

    def mean_v(t0, t1):  # the mean of 2 sin(2 pi 0.3 t) over [t0, t1]
        w = 2 * np.pi * 0.3
        return 2.0 * (np.cos(w * t0) - np.cos(w * t1)) / (w * (t1 - t0))

    dt = 1.0 / rate
    for k in range(1, fixes):
        t = k * dt
        gps = mean_v(t - dt - lag_s, t - lag_s) + noise * rng.normal()
        ins = np.array([mean_v(t - dt - tau, t - tau) for tau in est.grid]) + drift * t
        est.add(np.array([gps, 0.0, 0.0]), np.stack([ins, 0 * ins, 0 * ins], axis=1))


@pytest.mark.parametrize("lag_s", [0.0, 0.11, 0.2, 0.37])
def test_the_lag_of_a_swinging_motion_is_found(lag_s):
    est = LatencyEstimator()
    _steps(est, lag_s, noise=0.05)
    assert est.count > 300
    assert est.estimate() == pytest.approx(lag_s, abs=0.01)
    assert est.gain(0.25 if lag_s < 0.1 else 0.0) > 1.1  # a wrong lag fits clearly worse


def test_steady_motion_says_nothing_and_noise_alone_is_flat():
    est = LatencyEstimator()
    for _ in range(100):  # constant velocity: the INS's is the same at every lag
        est.add(np.array([5.0, 0.0, 0.0]), np.tile([5.0, 0.0, 0.0], (len(est.grid), 1)))
    assert est.count == 0 and est.estimate() is None
    beyond = LatencyEstimator(max_s=0.5)
    _steps(beyond, 0.8, noise=0.05)  # a lag beyond the grid has no minimum inside it
    assert beyond.estimate() is None


def test_a_drifting_free_ins_still_gives_the_lag():
    # GIVEN an INS whose velocity drifts off by 0.02 m/s per second (its mechanisation alone:
    # a tilt error), against GPS 0.2 s late
    est = LatencyEstimator()
    _steps(est, 0.2, noise=0.05, drift=0.02)
    # THEN the drift, the same over a block of fixes, leaves the lag where it is
    assert est.estimate() == pytest.approx(0.2, abs=0.01)


def test_a_restart_starts_the_block_anew():
    est = LatencyEstimator(block=4)
    row = np.stack([np.linspace(0.0, 1.0, len(est.grid))] + [np.zeros(len(est.grid))] * 2, axis=1)
    for _ in range(3):
        assert not est.add(np.zeros(3), row)
    # the fourth fix would fill the block; after a restart (an outage, the INS restarted) it does not
    est.restart()
    assert not est.add(np.zeros(3), row)
    assert [est.add(np.zeros(3), row) for _ in range(3)] == [False, False, True]


def test_a_block_counts_as_its_definition_says():
    """Reference: a full block counts where the INS velocity's range over the block and the lags
    (numpy's ptp) reaches min_change, and adds the mean squared deviation of GPS minus INS from
    its block mean, bit for bit."""
    rng = np.random.default_rng(5)
    est = LatencyEstimator(block=5)
    n = len(est.grid)
    block, cost, count = [], np.zeros(n), 0
    for k in range(300):
        scale = 0.01 if (k // 30) % 2 else 1.0  # stretches of steady motion and of manoeuvres
        gps, ins = rng.normal(size=3) * scale, 3.0 + rng.normal(size=(n, 3)) * scale
        block = (block + [(ins, gps)])[-5:]
        w = np.array([b[0] for b in block])
        counts = len(block) == 5 and np.ptp(w, axis=(0, 1)).max() >= est.min_change
        if counts:
            d = w - np.array([b[1] for b in block])[:, None, :]
            count += 1
            cost += max(est.alpha, 1.0 / count) * (np.sum((d - d.mean(axis=0)) ** 2, axis=(0, 2)) / 5 - cost)
        assert est.add(gps, ins) == counts
        assert np.array_equal(est.cost, cost)
    assert 0 < count < 270


def test_a_new_latency_forgets_the_receiver_error_learnt_with_the_old():
    # GIVEN a navigator with the slow receiver-error states, which took up 0.7 m while its fixes
    # were taken as of the wrong time
    from navsvc.filter import FilterConfig
    from navsvc.navigator import Navigator

    nav = Navigator(FilterConfig())
    nav.initialize(0, 0.7, 0.2, 100.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    src, kf = nav._gnss, nav.kf
    gps, pos = list(nav.model.gps_idx), src._pos_idx
    assert gps, "the default model carries the receiver's slow error"
    kf.x[gps] = [0.7, 0.6, 0.1]
    kf.P[gps[0], pos[0]] = kf.P[pos[0], gps[0]] = 0.001
    before = kf.P[np.ix_(pos, pos)].copy()
    off = np.array([1.0, 0.5, 0.0])
    # WHEN the latency in use changes by what moves the fixes by ``off``
    src.remodelled(kf, off)
    # THEN those states are back at their prior, uncorrelated, and the position is doubted by
    # the offset and by what they held
    g = nav.config.gps
    assert np.all(kf.x[gps] == 0.0)
    assert np.allclose(np.diag(kf.P)[gps], [g.pos_gm_h_m ** 2, g.pos_gm_h_m ** 2, g.pos_gm_v_m ** 2])
    assert kf.P[gps[0], pos[0]] == 0.0
    b = np.array([0.7, 0.6, 0.1])
    assert np.allclose(kf.P[np.ix_(pos, pos)] - before, np.outer(off, off) + np.outer(b, b))
    # AND WHEN a later latency refines it, what the states hold is the receiver's: kept
    kf.x[gps] = b
    held, before = kf.P[np.ix_(gps, gps)].copy(), kf.P[np.ix_(pos, pos)].copy()
    src.remodelled(kf, off, forget=False)
    assert np.all(kf.x[gps] == b) and np.array_equal(kf.P[np.ix_(gps, gps)], held)
    assert np.allclose(kf.P[np.ix_(pos, pos)] - before, np.outer(off, off))
