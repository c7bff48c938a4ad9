"""TruthScore: the run summary's errors, paired by navsvc.truth.minus_truth."""

import math

import numpy as np
import pytest

from navsvc.analysis.scoring import TruthScore
from navsvc.earth import ned_to_lla
from navsvc.types import NavMode, NavSolution, TruthSample

ORIGIN = (math.radians(-35.36), math.radians(149.17), 584.0)
VEL = (12.0, -4.0, 0.5)


def _at(t_us: int, offset=(0.0, 0.0, 0.0)):
    return ned_to_lla(tuple(v * t_us * 1e-6 + o for v, o in zip(VEL, offset)), ORIGIN)


def test_a_solution_between_two_truth_samples_is_scored_against_the_interpolated_truth():
    # GIVEN truth at 50 Hz and the solution 5 ms before each truth sample (the summary used to
    # leave these out: no truth within 2.5 ms), 1 m north and 2 m below the truth
    score = TruthScore(rate_hz=10.0)
    for k in range(1, 201):
        t = k * 20_000
        sol = NavSolution(t - 5_000, NavMode.AIDED, *_at(t - 5_000, (1.0, 0.0, 2.0)), (0.0, 0.0, 0.0), VEL,
                          (1.0, 0.0, 0.0, 0.0), (0.5, 0.5, 1.0), (0.1,) * 3, (0.01,) * 3, (0.0,) * 3, (0.0,) * 3, 0)
        score.truth(TruthSample(t, *_at(t), VEL, (1.0, 0.0, 0.0, 0.0)), sol)
    a = score.arrays()
    # THEN the first bracketed epoch (35 ms) and one in each tenth of a second after it are
    # scored, at the solution's time
    assert a[0, 0] == 35_000 and len(a) == 40 and np.all(a[1:, 0] % 100_000 == 15_000)
    np.testing.assert_allclose(a[:, 1:4], np.tile([1.0, 0.0, 2.0], (len(a), 1)), atol=2e-3)
    s = score.summary()
    assert s["n"] == 40 and s["horiz_rms_m"] == pytest.approx(1.0, abs=2e-3)
    assert s["vert_rms_m"] == pytest.approx(2.0, abs=2e-3) and s["inside_3sigma"] == 1.0


def test_a_long_run_keeps_a_bounded_even_share_of_its_epochs():
    # GIVEN a score that keeps at most 64 epochs, fed 100 s at 10 Hz (truth at 50 Hz, the solution
    # 1 m north of it) -- a service scored against a simulator for days grew 9 MB an hour
    score = TruthScore(rate_hz=10.0, max_epochs=64)
    for k in range(1, 5001):
        t = k * 20_000
        sol = NavSolution(t - 5_000, NavMode.AIDED, *_at(t - 5_000, (1.0, 0.0, 0.0)), (0.0, 0.0, 0.0), VEL,
                          (1.0, 0.0, 0.0, 0.0), (0.5, 0.5, 1.0), (0.1,) * 3, (0.01,) * 3, (0.0,) * 3, (0.0,) * 3, 0)
        score.truth(TruthSample(t, *_at(t), VEL, (1.0, 0.0, 0.0, 0.0)), sol)
        assert len(score._sol) < 8 * 64 and len(score._truth) <= 2 * 4 * 64
    # THEN what is kept spans the run evenly, each epoch still paired with the truth either side
    a = score.arrays()
    assert 32 <= len(a) < 64 and a[0, 0] == 35_000 and a[-1, 0] >= 100e6 - 2 * 1.6e6
    steps = np.diff(a[:, 0])
    assert steps.max() <= 2 * steps.min()
    np.testing.assert_allclose(a[:, 1:4], np.tile([1.0, 0.0, 0.0], (len(a), 1)), atol=2e-3)
