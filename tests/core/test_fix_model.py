"""The fixes' latency fitted and their world taken after the fact (navsvc.fix_model): on a linear
system the smoother of fixes formed with a wrong latency, corrected by the linear runs, is the
smoother of the fixes formed right (analytic: the same numbers by another road), and the fit finds
the latency they were made with (seeded)."""

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.fix_model import LagEstimate, World, offsets, to_world
from navsvc.kalman import ErrorStateKalman
from navsvc.smoother import MemoryCheckpoints, Recorder, backward_chunks

N, M, EPOCHS = 6, 3, 300
ROWS = [0, 1, 3, 4]  # the error states the fixes' latency and world act on (N, E position and velocity)
TAU = 0.3  # the latency the filter forms its fixes with
H2 = np.array([[0.0, 0.0, 0.0, 1.0, 0.5, 0.0], [0.3, 0.0, 0.0, 0.0, 1.0, 0.2]])  # a source the latency does not touch


def system(seed: int):
    """A stable linear system and, per epoch, a measurement's noise and its time gradient ``g``
    (6: velocity then acceleration, as GnssPosVel.time_gradient) and position (N, E from the start)."""
    rng = np.random.default_rng(seed)
    F = np.eye(N) + 0.05 * rng.normal(size=(N, N))
    F /= max(1.0, np.abs(np.linalg.eigvals(F)).max() * 1.01)
    a = rng.normal(size=(N, N))
    Q = 1e-2 * (a @ a.T + N * np.eye(N)) / N
    H = rng.normal(size=(M, N))
    R = 0.05 * np.eye(M)
    x, truth, noise, grads = rng.normal(size=N), [], [], []
    for _ in range(EPOCHS):
        x = F @ x + rng.multivariate_normal(np.zeros(N), Q)
        truth.append(x)
        noise.append(rng.normal(scale=math.sqrt(0.05), size=M))
        grads.append(rng.normal(size=6) * 3.0)
    pos = np.cumsum(rng.normal(size=(EPOCHS, 2)) * 20.0, axis=0)
    return F, Q, H, R, np.array(truth), np.array(noise), np.array(grads), pos


def u_of(g):
    """The error state that a unit of latency makes of a fix's ``y`` (``-g`` in N, E position and velocity)."""
    u = np.zeros(N)
    u[ROWS] = -g[[0, 1, 3, 4]]
    return u


def filtered(sysm, lag_s: float):
    """The filter over fixes whose true latency is ``lag_s`` formed with TAU, recorded; the recorder."""
    F, Q, H, R, truth, noise, grads, _pos = sysm
    store = MemoryCheckpoints()
    rec = Recorder(N, store, nominal_size=N, chunk_epochs=37, lag_rows=ROWS)
    kf = ErrorStateKalman(np.zeros(N), np.eye(N))
    for k in range(EPOCHS):
        t = k * 100_000
        kf.predict(F, Q)
        rec.predicted(t, F, kf.x, kf.P)
        # the fix formed right: y = H x + noise; formed with TAU where it is lag_s late: less H u (lag - TAU)
        y = H @ truth[k] + noise[k] - H @ u_of(grads[k]) * (lag_s - TAU)
        if k > 0:  # (the first epoch starts the segment: the filter's alignment, no fix fused)
            # another source's update first, on the same states (a car's constraint on its velocity)
            z2 = H2 @ truth[k] + noise[k][:2]
            nu2, S2 = kf.innovation(z2, H2, R[:2, :2])
            kf.update(nu2, S2, H2, R[:2, :2])
            rec.fix_prior(kf.x, kf.P)
            nu, S = kf.innovation(y, H, R)
            kf.update(nu, S, H, R)
            rec.fix_fused(grads[k], TAU, (0.0, 0.0, 0.0))
        rec.settled(t, np.zeros(N), kf.x, kf.P, 0)
    rec.finish()
    return rec


def smoothed(rec, lag=None, world=False):
    out = []
    for _c, d, P, _a in backward_chunks(rec.store, lag, world):
        out = [(d, P)] + out
    return np.concatenate([d for d, _P in out]), np.concatenate([P for _d, P in out])


@pytest.fixture(scope="module")
def sysm():
    return system(5)


def test_the_smoother_corrected_to_the_true_latency_is_the_smoother_of_the_fixes_formed_right(sysm):
    # GIVEN the same fixes formed with their true latency, and with TAU where they are 0.42 s late,
    # each after another source's update at its epoch
    right = filtered(sysm, TAU)
    wrong = filtered(sysm, 0.42)
    # WHEN the wrong run is smoothed with the latency set to the true one
    d_ref, P_ref = smoothed(right)
    d, P = smoothed(wrong, LagEstimate(0.42, 0.0, TAU, True))
    # THEN it is the right run's smoothed estimate, and its covariance (the filter's does not depend on y)
    np.testing.assert_allclose(d, d_ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("lag_s", [0.2, TAU, 0.45])
def test_the_latency_fitted_is_the_fixes_own_within_its_sigma(sysm, lag_s):
    # GIVEN fixes lag_s late, formed with TAU (the first 20 s of the segment not fitted: SETTLE_US)
    rec = filtered(sysm, lag_s)
    # WHEN the latency is fitted to the run
    est = rec.lag_estimate()
    # THEN it is theirs within 2.5 sigma, and used
    assert est.used and est.filter_lag_s == TAU
    assert abs(est.lag_s - lag_s) <= 2.5 * est.sigma_s and est.sigma_s < 0.05


def test_a_fit_outside_the_online_grid_is_not_used(sysm):
    est = filtered(sysm, 0.9).lag_estimate()
    assert est.lag_s > 0.5 and not est.used


def test_fixes_on_another_world_are_taken_there():
    # GIVEN fixes on ArduPilot SITL's sphere, the INS on the WGS-84 ellipsoid at 35 deg S
    lat0, lon0 = math.radians(-35.36), math.radians(149.16)
    world = World(6378100.0, lat0, lon0)
    eps_n, eps_e = world.stretch(lat0, 0.0, 0.0)
    r_n, r_e = earth.radii(lat0)
    # THEN a distance north is 0.33 % shorter on the ellipsoid than on the sphere, east 0.11 % longer
    assert eps_n == pytest.approx((r_n - 6378100.0) / 6378100.0) and -0.0034 < eps_n < -0.0032
    assert 0.0010 < eps_e < 0.0012
    # AND on the sphere itself, nothing
    assert world.stretch(lat0, 0.0, 6378100.0) == (0.0, 0.0)
    # AND a position 1 km north and 1 km east of the first fix on the ellipsoid is as far on the sphere
    lla = np.array([[lat0 + 1000.0 / r_n, lon0 + 1000.0 / (r_e * math.cos(lat0)), 0.0]])
    out = to_world(lla, np.zeros(1), world)
    assert (out[0, 0] - lat0) * 6378100.0 == pytest.approx(1000.0, abs=0.005)
    assert (out[0, 1] - lon0) * 6378100.0 * math.cos(lat0) == pytest.approx(1000.0, abs=0.01)


def test_where_the_ins_takes_the_sphere_only_the_distance_before_is_stretched():
    # GIVEN a path north from the first fix, 1 km on the ellipsoid, then 1 km more with the INS on
    # the fixes' sphere (the Earth it learnt from them: navsvc.fix_earth)
    lat0, lon0 = math.radians(-35.36), math.radians(149.16)
    world = World(6378100.0, lat0, lon0)
    r_n, _r_e = earth.radii(lat0)
    lat1 = lat0 + 1000.0 / r_n
    lla = np.array([[lat0 + k * (lat1 - lat0) / 10, lon0, 0.0] for k in range(1, 11)]
                   + [[lat1 + k * 100.0 / 6378100.0, lon0, 0.0] for k in range(1, 11)])
    earth_m = np.r_[np.zeros(10), np.full(10, 6378100.0)]
    # WHEN taken to the fixes' world
    off = offsets(world, lla, earth_m)
    out = to_world(lla, earth_m, world)
    # THEN the offset is the ellipsoid's eps times the first kilometre, and stays so on the sphere
    eps_n, _ = world.stretch(lat0, 0.0, 0.0)
    assert off[9, 0] * r_n == pytest.approx(eps_n * 1000.0, rel=1e-3)
    np.testing.assert_allclose(off[10:, 0], off[9, 0], rtol=1e-12)
    # AND the end is 2 km from the first fix on the sphere
    assert (out[-1, 0] - lat0) * 6378100.0 == pytest.approx(2000.0, abs=0.01)
    # AND the fixes' inputs, step by step from the last fix (FixPass.fix), are the path's at once
    step = np.zeros(2)
    last = None
    for k in range(len(lla)):
        step = offsets(world, lla[k:k + 1], earth_m[k:k + 1], last, *step)[0]
        last = tuple(lla[k])
    np.testing.assert_allclose(step, off[-1], rtol=1e-9)
