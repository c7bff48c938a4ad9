"""The INS history (navsvc.measurements.InsHistory): the past states as corrected, and the free INS."""

import types

import numpy as np
import pytest

from navsvc.measurements import InsHistory


def _ins(t_us, vn, north_m):
    """An INS stand-in moving north: lat in radians of a 6.4e6 m sphere."""
    return types.SimpleNamespace(time_us=t_us, lat=north_m / 6.4e6, lon=0.0, alt=0.0, vn=vn, ve=0.0, vd=0.0,
                                 radii=(6.4e6, 6.4e6))


def test_free_positions_hold_no_velocity_correction():
    # GIVEN an INS at 1 m/s north, recorded at 10 Hz for 1 s, whose velocity a fix then corrects
    # by 0.5 m/s (removed from it) at 1 s and which runs on at 0.5 m/s for another second
    h = InsHistory(5.0, 10.0)
    north = 0.0
    for k in range(11):
        h.record(_ins(k * 100_000, 1.0, north))
        north += 0.1
    north -= 0.1
    h.shift(0.0, 0.0, 0.0, 0.5, 0.0, 0.0)
    for k in range(11, 21):
        north += 0.05
        h.record(_ins(k * 100_000, 0.5, north))
    now = _ins(2_100_000, 0.5, north + 0.05)
    t = np.array([500_000, 1_500_000, 2_000_000])
    free = h.free_positions(now, t)
    # THEN the free INS ran on at 1 m/s: the correction is not in its steps
    assert free[1, 0] - free[0, 0] == pytest.approx(1.0, abs=1e-9)
    assert free[2, 0] - free[1, 0] == pytest.approx(0.5, abs=1e-9)
    # while the corrected history's step holds the slower half second
    pos = h.positions(now, t)
    assert (pos[1, 0] - pos[0, 0]) * 6.4e6 == pytest.approx(0.75, abs=1e-6)
    assert h.free_positions(now, np.array([-1])) is None  # older than the history


def test_after_a_clear_nothing_before_it_is_reached():
    # a block of the latency estimator must not span an INS restart: the history cleared at
    # 1 s no longer reaches a fix-to-fix step that began before it
    h = InsHistory(5.0, 10.0)
    for k in range(11):
        h.record(_ins(k * 100_000, 1.0, 0.1 * k))
    h.clear()
    h.record(_ins(1_000_000, 1.0, 1.0))
    now = _ins(1_200_000, 1.0, 1.2)
    assert h.free_positions(now, np.array([900_000, 1_100_000])) is None
    assert h.positions(now, np.array([900_000, 1_100_000])) is None
    assert h.free_positions(now, np.array([1_000_000, 1_100_000])) is not None


def test_the_free_positions_kernel_is_numpy_s_arithmetic_bit_for_bit():
    """Reference: numpy's cumsum of the trapezoids and interp of each column (its value at a
    node, its end values beyond the ends), on random histories, at times on and off the nodes."""
    from navsvc.measurements import free_at
    rng = np.random.default_rng(2)
    for trial in range(300):
        n = int(rng.integers(2, 60))
        t = np.cumsum(rng.integers(1, 100_000, n)).astype(float) + 1e9
        if trial % 5 == 0:
            t[-1] = t[-2]  # the INS now at the last state's time
        v = rng.normal(size=(n, 3)) * 10 ** rng.uniform(-2, 2)
        tq = np.sort(np.concatenate([rng.uniform(t[0] - 1e5, t[-1] + 1e5, 90), t[rng.integers(0, n, 12)]]))
        dt = np.diff(t) * 1e-6
        p = np.zeros((n, 3))
        p[1:] = np.cumsum(0.5 * (v[1:] + v[:-1]) * dt[:, None], axis=0)
        want = np.stack([np.interp(tq, t, p[:, k]) for k in range(3)], axis=1)
        assert free_at(tq, t, v).tobytes() == want.tobytes()
