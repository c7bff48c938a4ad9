"""The fixes' scatter against the INS (navsvc.gnss_scatter) and the likelihood test between the
slow and the white receiver-error models (navsvc.model_trial): analytic cases."""

import math

import numpy as np
import pytest

from navsvc.gnss_scatter import FixScatter
from navsvc.model_trial import NU2_CAP, ModelTrial, log_likelihood
from navsvc.types import FixOutcome, FixReport


def test_white_steps_give_their_sigma():
    # GIVEN fixes with 2 cm of white noise per axis (3 cm vertical) and an INS that steps exactly
    rng = np.random.default_rng(1)
    sc = FixScatter(window=400, settled=30)
    noise = rng.normal(0.0, 1.0, (401, 3)) * [0.02, 0.02, 0.03]
    for k in range(400):
        step_true = np.array([2.0, -1.0, 0.1])
        assert sc.add(200_000, step_true + noise[k + 1] - noise[k], step_true)
    # THEN the bound is the white sigma (a step holds two fixes' noise), within the medians' spread
    h, v = sc.white_sigma()
    assert h == pytest.approx(0.02, rel=0.12) and v == pytest.approx(0.03, rel=0.15)


def test_no_bound_before_settled_and_no_step_across_a_gap():
    sc = FixScatter(settled=5)
    for _ in range(4):
        sc.add(200_000, (0.01, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert sc.white_sigma() is None and sc.stated_scale() == (None, None)
    assert not sc.add(2_000_000, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # 2 s apart: an outage, not a step
    assert not sc.add(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert not sc.add(200_000, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert sc.count == 4


def test_a_few_jumps_do_not_move_the_white_bound():
    # GIVEN 1 cm steps with one 3 m jump in every ten (a glitch, a satellite change)
    rng = np.random.default_rng(2)
    sc = FixScatter(window=100)
    for k in range(100):
        d = rng.normal(0.0, 0.01 * math.sqrt(2.0), 3)
        if k % 10 == 0:
            d[0] += 3.0
        sc.add(200_000, d, (0.0, 0.0, 0.0))
    # THEN the median keeps to the white part (a mean would say 0.67 m)
    assert sc.white_sigma()[0] < 0.02


def test_stated_scale_is_the_scatter_over_the_accuracy_stated():
    # GIVEN a simulator's fixes: they state 0.3 m and step with the INS to 6 mm
    rng = np.random.default_rng(3)
    sc = FixScatter()
    for _ in range(100):
        sc.add(200_000, rng.normal(0.0, 0.006 * math.sqrt(2.0), 3), (0.0, 0.0, 0.0), (0.3, None))
    k_h, k_v = sc.stated_scale()
    assert k_h == pytest.approx(0.02, rel=0.15)  # 6 mm of 0.3 m
    assert k_v is None  # no vertical accuracy stated


def _report(nu, s, outcome=FixOutcome.ACCEPTED, t_us=0):
    return FixReport(t_us, outcome, "x", 0.0, 0.0, 1.0, tuple(nu), tuple(s))


def test_log_likelihood_of_a_report():
    rep = _report([0.1, -0.2, 0.0, 0.01, 0.02, 5.0], [0.01, 0.04, 0.25, 1e-4, 4e-4, 1.0])
    # five rows (the sixth, a vertical velocity GPS_RAW_INT has not, is left out)
    expect = -0.5 * sum(n * n / v + math.log(v) for n, v in zip(rep.innovation[:5], rep.innovation_var[:5]))
    assert log_likelihood(rep) == pytest.approx(expect)
    # a wild row counts at its cap; a skipped fix, a reset and a fix without velocity not at all
    wild = _report([10.0, 0, 0, 0, 0], [0.01, 1, 1, 1, 1])
    assert log_likelihood(wild) == pytest.approx(-0.5 * (NU2_CAP + math.log(0.01)))
    assert log_likelihood(_report([0.0] * 5, [1.0] * 5, FixOutcome.SKIPPED)) is None
    assert log_likelihood(_report([0.0] * 5, [1.0] * 5, FixOutcome.RESET)) is None
    assert log_likelihood(_report([0.0] * 3, [1.0] * 3)) is None


def test_the_trial_takes_white_then_gives_it_back_then_drops_it():
    mt = ModelTrial(threshold=5.0, cap=20.0, min_fixes=10, min_s=2.0)
    # GIVEN fixes the white model predicts with a tenth of the slow one's spread, as well, at 5 Hz
    slow, white = _report([0.01] * 5, [1.0] * 5), _report([0.01] * 5, [0.01] * 5)
    gain = log_likelihood(white) - log_likelihood(slow)
    assert gain > 5.0
    for k in range(10):
        mt.fix(_report([0.01] * 5, [1.0] * 5, t_us=200_000 * k), white)
    assert mt.decide("slow") is None  # 10 fixes, but over 1.8 s
    for k in range(10, 12):
        mt.fix(_report([0.01] * 5, [1.0] * 5, t_us=200_000 * k), white)
    assert mt.decide("slow") == "white" and mt.llr == 20.0  # held at the cap
    # WHEN the fixes start to wander, 1 m off: the white model's 0.1 m sigma is wrong
    wander_slow, wander_white = _report([1.0] * 5, [1.0] * 5, t_us=3_000_000), _report([1.0] * 5, [0.01] * 5)
    mt.fix(wander_slow, wander_white)
    # THEN one such fix takes the lead back (the cap left only 20 to lose) and more refute it
    assert mt.decide("white") == "slow"
    for _ in range(3):
        mt.fix(wander_slow, wander_white)
    assert mt.llr == -20.0 and mt.decide("slow") == "drop"


def test_reports_not_innovated_by_both_do_not_count():
    mt = ModelTrial(min_fixes=1, min_s=0.0)
    mt.fix(_report([0.0] * 5, [1.0] * 5), _report([0.0] * 5, [1.0] * 5, FixOutcome.RESET))
    assert mt.fixes == 0 and mt.decide("slow") is None
