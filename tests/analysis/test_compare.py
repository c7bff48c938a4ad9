"""compare(): analytic cases with known errors."""

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.analysis.compare import (Track, attitude_error, compare, error_series, side_by_side, summarise,
                                     track_of)
from navsvc.types import ReferenceSample

ORIGIN = (math.radians(-35.36), math.radians(149.17), 584.0)


def _lla_track(t_us, ned):
    lla = np.array([earth.ned_to_lla(tuple(p), ORIGIN) for p in ned])
    return Track(t_us, lla)


def test_constant_offset_gives_exact_figures():
    t = np.arange(0, 60_000_000, 100_000)
    path = np.stack([t * 1e-5, np.zeros_like(t, float), -np.full(len(t), 10.0)], axis=1)
    ref = _lla_track(t, path)
    sol = _lla_track(t, path + [3.0, 4.0, -2.0])
    r = compare(sol, ref)
    assert r["n"] == len(t)
    # the offset is made in the origin's NED frame, the errors are taken in the frame at each
    # reference point, which turns by 600 m / R = 1e-4 rad along the track: 5e-4 m of 5 m at most
    for k in ("h_rms_m", "h_cep95_m", "h_max_m"):
        assert r[k] == pytest.approx(5.0, abs=5e-4)
    assert r["v_rms_m"] == pytest.approx(2.0, abs=5e-4)
    _, err = error_series(sol, ref)
    np.testing.assert_allclose(err[0], [3.0, 4.0, -2.0], atol=1e-5)  # at the origin the frames agree
    np.testing.assert_allclose(err.mean(axis=0), [3.0, 4.0, -2.0], atol=5e-4)


def test_interpolation_between_sparse_reference_epochs_is_exact_on_a_line():
    t_ref = np.arange(0, 11_000_000, 1_000_000)
    ref = Track(t_ref, np.stack([t_ref * 1e-5, t_ref * -2e-6, np.zeros(len(t_ref))], axis=1), "ned")
    t_sol = np.arange(0, 10_000_001, 10_000)
    sol = Track(t_sol, np.stack([t_sol * 1e-5, t_sol * -2e-6, np.zeros(len(t_sol))], axis=1), "ned")
    r = compare(sol, ref)
    assert r["n"] == len(t_sol)
    assert r["h_max_m"] < 1e-9


def test_time_offset_removes_a_known_lag():
    # reference moves north at 10 m/s; the solution is the same track 200 ms late: 2 m behind
    t = np.arange(0, 20_000_000, 50_000)
    ref = Track(t, np.stack([t * 1e-5, np.zeros(len(t)), np.zeros(len(t))], axis=1), "ned")
    sol = Track(t, np.stack([(t - 200_000) * 1e-5, np.zeros(len(t)), np.zeros(len(t))], axis=1), "ned")
    assert compare(sol, ref)["h_rms_m"] == pytest.approx(2.0, abs=1e-9)
    aligned = compare(sol, ref, time_offset_us=200_000)
    assert aligned["h_max_m"] < 1e-9
    assert aligned["n"] == len(t) - 4  # the first 200 ms fall before the shifted reference


def test_no_extrapolation_and_gaps_are_skipped():
    t_ref = np.array([0, 1_000_000, 2_000_000, 10_000_000, 11_000_000])
    ref = Track(t_ref, np.zeros((5, 3)), "ned")
    t_sol = np.arange(-2_000_000, 14_000_000, 500_000)
    sol = Track(t_sol, np.ones((len(t_sol), 3)), "ned")
    _, err = error_series(sol, ref, max_gap_us=1_500_000)
    # inside [0, 2 s] and [10 s, 11 s]: 0, .5, 1, 1.5, 2, 10, 10.5, 11 s
    assert len(err) == 8


def test_cep95_is_the_95th_percentile_and_rms_of_known_errors():
    h = np.arange(1.0, 101.0)  # 1..100 m east
    err = np.stack([np.zeros(100), h, np.full(100, np.nan)], axis=1)
    r = summarise(err)
    assert r["h_cep95_m"] == pytest.approx(np.percentile(h, 95))
    assert r["h_rms_m"] == pytest.approx(math.sqrt(np.mean(h**2)))
    assert r["h_max_m"] == 100.0
    assert r["n_v"] == 0 and math.isnan(r["v_rms_m"])


def test_frames_must_match_and_times_must_increase():
    ned = Track([0, 1], np.zeros((2, 3)), "ned")
    lla = Track([0, 1], np.zeros((2, 3)), "lla")
    with pytest.raises(ValueError, match="frame"):
        compare(ned, lla)
    with pytest.raises(ValueError, match="increasing"):
        Track([1, 1], np.zeros((2, 3)))


def test_track_of_samples_sorts_and_drops_repeated_times():
    s = [ReferenceSample(t, "X", 0.1 * t, 0.2, 3.0, None) for t in (3, 1, 2, 2)]
    tr = track_of(s)
    assert list(tr.time_us) == [1, 2, 3]
    np.testing.assert_allclose(tr.pos[:, 0], [0.1, 0.2, 0.3])


def test_side_by_side_pairs_solution_references_and_truth():
    t = np.arange(0, 10_000_000, 100_000)
    z = np.zeros(len(t))
    truth = Track(t, np.stack([t * 1e-6, z, z], axis=1), "ned")
    sol = Track(t, np.stack([t * 1e-6 + 1.0, z, z], axis=1), "ned")  # 1 m north of the truth
    ekf = Track(t, np.stack([t * 1e-6, z + 2.0, z], axis=1), "ned")  # 2 m east of it
    out = side_by_side(sol, {"XKF1": ekf, "POS": Track([], np.zeros((0, 3)), "ned")}, truth)
    assert set(out) == {"navsvc-truth", "XKF1-truth", "navsvc-XKF1"}
    assert out["navsvc-truth"]["h_rms_m"] == pytest.approx(1.0)
    assert out["XKF1-truth"]["h_rms_m"] == pytest.approx(2.0)
    assert out["navsvc-XKF1"]["h_rms_m"] == pytest.approx(math.sqrt(5.0))
    assert set(side_by_side(sol, {"XKF1": ekf})) == {"navsvc-XKF1"}


def test_attitude_error_is_the_rotation_angle_against_the_interpolated_reference():
    from navsvc.rotation import euler_to_quat

    t = np.arange(0, 1_000_000, 10_000)
    q = np.array([euler_to_quat(0.0, 0.0, 0.001 * k) for k in range(len(t))])
    ref_t = t[::10] + 3_000  # 3 ms off the solution's epochs, at a tenth of the rate
    ref_q = np.array([euler_to_quat(0.0, 0.02, 0.0001 * (tr - 3_000) / 1_000) for tr in ref_t])
    # the reference yaws as the solution does, 3 ms late (0.3 mrad behind), pitched 0.02 rad
    r = attitude_error(t, q, ref_t, -ref_q)  # the sign of a quaternion does not matter
    assert r["n"] == 90  # the solution epochs inside the reference's span, 3 ms to 903 ms
    assert r["att_rms_rad"] == pytest.approx(math.hypot(0.02, 3e-4), abs=2e-6)
    assert r["att_max_rad"] == pytest.approx(math.hypot(0.02, 3e-4), abs=2e-6)
    assert attitude_error(t, q, ref_t + 50_000_000, ref_q)["n"] == 0  # no overlap: nothing compared
