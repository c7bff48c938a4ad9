"""The RTS smoother on the error state: against filterpy's rts_smoother (reference tier) and
through the feedback scheme and segment breaks (analytic: the same numbers by another road)."""

import numpy as np
import pytest
from filterpy.kalman import rts_smoother

from navsvc.kalman import ErrorStateKalman
from navsvc.smoother import MemoryCheckpoints, Recorder, backward, fix_time_spread, in_sigma_fraction

N, M, EPOCHS = 6, 2, 60


def linear_system(seed: int):
    """A random stable linear system (F, Q, H, R) and its measurements, with an outage (epochs
    20-34 have none) and two measurements at some epochs."""
    rng = np.random.default_rng(seed)
    F = np.eye(N) + 0.05 * rng.normal(size=(N, N))
    a = rng.normal(size=(N, N))
    Q = 1e-2 * (a @ a.T + N * np.eye(N)) / N
    H = rng.normal(size=(M, N))
    R = 0.2 * np.eye(M)
    x = rng.normal(size=N)
    truth, zs = [], []
    for k in range(EPOCHS):
        x = F @ x + rng.multivariate_normal(np.zeros(N), Q)
        truth.append(x)
        n_meas = 0 if 20 <= k < 35 else (2 if k % 7 == 0 else 1)
        zs.append([H @ x + rng.normal(scale=np.sqrt(0.2), size=M) for _ in range(n_meas)])
    return F, Q, H, R, np.array(truth), zs


def update(kf, y, H, R):
    nu, S = kf.innovation(y, H, R)
    kf.update(nu, S, H, R)


def plain_filter(F, Q, H, R, zs, P0, rec=None, split_at=None):
    """The filter on the state itself; its posteriors (recorded too when ``rec`` is given)."""
    kf = ErrorStateKalman(np.zeros(N), P0)
    xs, Ps = [], []
    for k, zk in enumerate(zs):
        kf.predict(F, Q)
        if rec is not None:
            rec.predicted(k, F, kf.x, kf.P)
        if split_at is not None and k == split_at:
            kf.P = P0.copy()  # a reset: what came before says nothing of what follows
            kf.x = np.zeros(N)
            rec.split()
        for z in zk:
            update(kf, z, H, R)
        if rec is not None:
            rec.settled(k, np.zeros(N), kf.x, kf.P, 0)
        xs.append(kf.x.copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps)


def smoothed(store):
    out = sorted(((s.time_us, s.d.copy(), s.P.copy(), s.start) for _c, _i, s in backward(store)),
                 key=lambda r: r[0])
    return (np.array([r[1] for r in out]), np.array([r[2] for r in out]), np.array([r[3] for r in out]))


@pytest.mark.parametrize("seed,chunk", [(1, 2048), (2, 7), (3, 1)])
def test_matches_filterpy_rts_smoother_on_a_linear_model(seed, chunk):
    # GIVEN a linear system filtered by navsvc's Kalman step, recorded in chunks of `chunk` epochs
    F, Q, H, R, _truth, zs = linear_system(seed)
    store = MemoryCheckpoints()
    rec = Recorder(N, store, nominal_size=N, chunk_epochs=chunk)
    xf, Pf = plain_filter(F, Q, H, R, zs, np.eye(N), rec)
    rec.finish()
    # WHEN smoothed by ours and by filterpy's rts_smoother
    xs, Ps, start = smoothed(store)
    ref_x, ref_P, _, _ = rts_smoother(xf, Pf, [F] * EPOCHS, [Q] * EPOCHS)
    # THEN they agree to rounding, and the run is one segment
    np.testing.assert_allclose(xs, ref_x, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Ps, ref_P, rtol=1e-9, atol=1e-11)
    assert start.tolist() == [True] + [False] * (EPOCHS - 1)
    assert rec.epochs == EPOCHS and rec.segments == 1


def test_feedback_scheme_smooths_to_what_the_state_filter_smooths():
    # GIVEN the same system filtered as an error state about a nominal that every update is fed
    # back into (the navigator's scheme: y = H nominal - z, error = nominal - truth)
    F, Q, H, R, _truth, zs = linear_system(4)
    P0 = np.eye(N)
    xf, Pf = plain_filter(F, Q, H, R, zs, P0)
    ref_x, ref_P, _, _ = rts_smoother(xf, Pf, [F] * EPOCHS, [Q] * EPOCHS)
    store = MemoryCheckpoints()
    rec = Recorder(N, store, nominal_size=N, chunk_epochs=5)
    kf = ErrorStateKalman(np.zeros(N), P0.copy())
    nominal = np.zeros(N)
    nominals = []
    for k, zk in enumerate(zs):
        nominal = F @ nominal
        kf.predict(F, Q)
        rec.predicted(k, F, kf.x, kf.P)
        for z in zk:  # each measurement fused and fed back on its own, as the navigator does
            update(kf, H @ nominal - z, H, R)
            rec.fed_back(kf.x)
            nominal = nominal - kf.x
            kf.x = np.zeros(N)
            rec.settled(k, nominal, kf.x, kf.P, 0)
        if not zk:
            rec.settled(k, nominal, kf.x, kf.P, 0)
        nominals.append(nominal.copy())
    rec.finish()
    # WHEN smoothed
    d, Ps, _ = smoothed(store)
    # THEN the nominal corrected by the smoothed error is the state filter's smoothed state
    np.testing.assert_allclose(np.array(nominals) - d, ref_x, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(Ps, ref_P, rtol=1e-8, atol=1e-10)


def test_noise_added_before_an_update_is_process_noise_of_that_prediction():
    # GIVEN a run whose filter widens P by W at epoch 35 before its update (the outage's end)
    F, Q, H, R, _truth, zs = linear_system(7)
    W = np.diag([0.5, 0.5, 0.0, 0.2, 0.0, 0.0])
    store = MemoryCheckpoints()
    rec = Recorder(N, store, nominal_size=N)
    kf = ErrorStateKalman(np.zeros(N), np.eye(N))
    xf, Pf = [], []
    for k, zk in enumerate(zs):
        kf.predict(F, Q)
        rec.predicted(k, F, kf.x, kf.P)
        if k == 35:
            kf.P = kf.P + W
            rec.widened([0, 1, 3], W[np.ix_([0, 1, 3], [0, 1, 3])])
        for z in zk:
            update(kf, z, H, R)
        rec.settled(k, np.zeros(N), kf.x, kf.P, 0)
        xf.append(kf.x.copy())
        Pf.append(kf.P.copy())
    rec.finish()
    # THEN the smoother is filterpy's with Q + W in that epoch's prediction (filterpy's Qs[k]
    # is the noise from epoch k to k + 1)
    Qs = [Q] * EPOCHS
    Qs[34] = Q + W
    ref_x, ref_P, _, _ = rts_smoother(np.array(xf), np.array(Pf), [F] * EPOCHS, Qs)
    xs, Ps, _ = smoothed(store)
    np.testing.assert_allclose(xs, ref_x, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Ps, ref_P, rtol=1e-9, atol=1e-11)


def test_states_rescaled_or_reinitialised_before_an_update_are_that_epoch_s_transition():
    # GIVEN a run whose filter scales state 2 by 0.5 at epoch 40 and re-initialises states 4, 5
    # at epoch 45 (the receiver-error states bounded by an RTK fix, forgotten after a glitch)
    F, Q, H, R, _truth, zs = linear_system(8)
    store = MemoryCheckpoints()
    rec = Recorder(N, store, nominal_size=N, chunk_epochs=9)
    kf = ErrorStateKalman(np.zeros(N), np.eye(N))
    var = np.array([1.5, 0.7])
    xf, Pf = [], []
    for k, zk in enumerate(zs):
        kf.predict(F, Q)
        rec.predicted(k, F, kf.x, kf.P)
        if k == 40:
            kf.P[2, :] *= 0.5
            kf.P[:, 2] *= 0.5
            kf.x[2] *= 0.5
            rec.rescaled(2, 0.5)
        if k == 45:
            kf.x[[4, 5]] = 0.0
            kf.P[[4, 5], :] = 0.0
            kf.P[:, [4, 5]] = 0.0
            kf.P[[4, 5], [4, 5]] = var
            rec.reinitialised([4, 5], var)
        for z in zk:
            update(kf, z, H, R)
        rec.settled(k, np.zeros(N), kf.x, kf.P, 0)
        xf.append(kf.x.copy())
        Pf.append(kf.P.copy())
    rec.finish()
    # THEN the smoother is filterpy's with A F and A Q A^T + N in those epochs' predictions
    Fs, Qs = [F] * EPOCHS, [Q] * EPOCHS
    scale = np.eye(N)
    scale[2, 2] = 0.5
    drop = np.eye(N)
    drop[[4, 5], [4, 5]] = 0.0
    Fs[39], Qs[39] = scale @ F, scale @ Q @ scale.T
    Fs[44], Qs[44] = drop @ F, drop @ Q @ drop.T + np.diag([0, 0, 0, 0, *var])
    ref_x, ref_P, _, _ = rts_smoother(np.array(xf), np.array(Pf), Fs, Qs)
    xs, Ps, _ = smoothed(store)
    np.testing.assert_allclose(xs, ref_x, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Ps, ref_P, rtol=1e-9, atol=1e-11)


def test_a_reset_splits_the_interval():
    # GIVEN a run whose state is reset at epoch 30 (the recorder told so)
    F, Q, H, R, _truth, zs = linear_system(5)
    store = MemoryCheckpoints()
    rec = Recorder(N, store, nominal_size=N, chunk_epochs=8)
    xf, Pf = plain_filter(F, Q, H, R, zs, np.eye(N), rec, split_at=30)
    rec.finish()
    # WHEN smoothed
    xs, Ps, start = smoothed(store)
    # THEN each side is smoothed on its own: nothing after the reset reaches back before it
    a_x, a_P, _, _ = rts_smoother(xf[:30], Pf[:30], [F] * 30, [Q] * 30)
    b_x, b_P, _, _ = rts_smoother(xf[30:], Pf[30:], [F] * 30, [Q] * 30)
    np.testing.assert_allclose(xs, np.concatenate([a_x, b_x]), rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Ps, np.concatenate([a_P, b_P]), rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(xs[29], xf[29])  # the end of a segment is the filter's estimate
    assert np.flatnonzero(start).tolist() == [0, 30] and rec.segments == 2


def test_a_state_settled_at_a_new_time_without_prediction_starts_a_segment():
    # GIVEN epochs 0, 1 linked, then one settled at time 5 with no prediction (a time jump)
    store = MemoryCheckpoints()
    rec = Recorder(2, store, nominal_size=1)
    P = np.eye(2)
    rec.settled(0, np.zeros(1), np.zeros(2), P, 2)
    rec.predicted(1, np.eye(2), np.zeros(2), 2 * P)
    rec.settled(1, np.zeros(1), np.ones(2), P, 2)
    rec.settled(5, np.zeros(1), 3 * np.ones(2), P, 3)
    rec.finish()
    out = [(s.time_us, s.start, s.d.tolist()) for _c, _i, s in backward(store)]
    # THEN the backward pass restarts there, with the filter's estimate
    assert out[0] == (5, True, [3.0, 3.0])
    assert [r[:2] for r in out] == [(5, True), (1, False), (0, True)]


def test_smoothed_is_no_less_sure_than_filtered_and_surest_inside_the_outage():
    F, Q, H, R, truth, zs = linear_system(6)
    store = MemoryCheckpoints()
    rec = Recorder(N, store, nominal_size=N)
    _xf, Pf = plain_filter(F, Q, H, R, zs, np.eye(N), rec)
    rec.finish()
    _xs, Ps, _ = smoothed(store)
    tr_f, tr_s = np.trace(Pf, axis1=1, axis2=2), np.trace(Ps, axis1=1, axis2=2)
    assert np.all(tr_s <= tr_f + 1e-12)
    assert tr_s[34] < 0.5 * tr_f[34]  # the outage's end: the filter at its worst


def test_in_sigma_fraction_counts_epochs_with_every_component_inside():
    err = np.array([[1.0, 0.0, np.nan], [0.0, 4.0, 0.0], [np.nan, np.nan, np.nan], [-2.9, 0.0, 0.0]])
    sigma = np.ones((4, 3))
    assert in_sigma_fraction(err, sigma) == pytest.approx(2 / 3)
    assert np.isnan(in_sigma_fraction(err[2:3], sigma[2:3]))


def test_fix_time_error_spreads_along_the_track_by_velocity_and_acceleration():
    # GIVEN epochs every 0.1 s accelerating north at 2 m/s^2 from 1 m/s, east at a steady 3 m/s,
    # a segment starting at epoch 4 (the east speed stepped to 5 m/s there), and 10 ms of fix time
    t_us = np.arange(8) * 100_000
    vn = 1.0 + 2.0 * t_us * 1e-6
    ve = np.where(np.arange(8) < 4, 3.0, 5.0)
    vel = np.stack([vn, ve, np.zeros(8)], 1)
    start = np.arange(8) % 4 == 0
    # WHEN spread
    pos_var, vel_var = fix_time_spread(t_us, start, vel, 0.01)
    # THEN the position's is the velocity times 10 ms, squared; the velocity's the acceleration's,
    # the step between segments not taken for one (each segment's first epoch: from the one after)
    np.testing.assert_allclose(pos_var, (vel * 0.01) ** 2)
    np.testing.assert_allclose(vel_var[:, 0], (2.0 * 0.01) ** 2)
    np.testing.assert_allclose(vel_var[:, 1:], 0.0, atol=1e-20)


def test_recorder_refuses_an_empty_chunk():
    with pytest.raises(ValueError, match="chunk_epochs"):
        Recorder(3, MemoryCheckpoints(), chunk_epochs=0)


@pytest.mark.parametrize("gps, fit_used, delay", [
    ({"latency_s": 0.2033}, False, 0.0),  # told against the true time: the filter is pulled onto it
    ({"latency_s": 0.2033}, True, 0.0113),  # the fit is the fixes' latency against the (late) INS
    ({}, False, 0.0113),  # learnt online, against the INS
    ({"estimate_latency": False}, False, 0.0),  # the fixes taken as stamped: told 0
])
def test_the_imu_delay_is_taken_off_where_the_latency_is_one_against_the_ins(gps, fit_used, delay):
    from navsvc.filter import FilterConfig
    from navsvc.fix_model import LagEstimate
    from navsvc.smoother import imu_delay_s

    cfg = FilterConfig.from_mapping({"gps": gps, "imu": {"delay_s": 0.0113}})
    lag = LagEstimate(0.192, 0.003, 0.2033, fit_used)
    assert imu_delay_s(cfg, lag) == delay
    # AND with no fit at all, as with one not used
    assert imu_delay_s(cfg, None) == imu_delay_s(cfg, LagEstimate(0.192, 0.003, 0.2033, False))
