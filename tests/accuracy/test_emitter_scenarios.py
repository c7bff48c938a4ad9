"""Seeded Monte Carlo accuracy and consistency on the emitter's scenarios (short runs).

Thresholds sit between what the filter does and what a broken one does: each
was checked failing with the gate disabled, the GNSS error states removed, or
the bias feedback cut (see the commit that added them).
"""

import numpy as np
import pytest

from navsvc.analysis import metrics
from navsvc.bench import paper
from navsvc.bench.scenarios import card, fly, operator_config
from navsvc.types import FixOutcome

sitl = pytest.importorskip("sitl.emitter")
from sitl.scenario import load_scenario  # noqa: E402

S = 1_000_000


def survey(seed, **overrides):
    sc = load_scenario("survey", {"trajectory.duration_s": 240.0, **overrides})
    em = sitl.Emitter(sc, seed=seed)
    return em, fly(em, operator_config(sc))


@pytest.mark.parametrize("seed", [1, 2])
def test_survey_is_accurate_and_consistent(seed):
    # GIVEN the fixed-wing survey, consumer MEMS IMU, standard 5 Hz GNSS (1 m correlated error)
    em, fl = survey(seed)
    c = card(fl, em.outage_windows, em.glitch_windows)
    # THEN the horizontal error is that of the GNSS's slow error, no worse
    assert c["h_rms_m"] < 2.5
    assert c["v_rms_m"] < 5.0
    # AND the filter knows its own accuracy: average 6-dof NEES of a consistent filter is 6
    assert 2.0 < c["nees6_mean"] < 15.0
    assert c["rejected_good_pct"] < 1.0


def test_survey_outage_error_is_bounded_and_inside_3_sigma():
    # GIVEN 30 s outages at 120 s and 200 s
    errs, inside = [], []
    for seed in (1, 2):
        em, fl = survey(seed, **{"gnss.outages": [{"start_s": 120.0, "end_s": 150.0},
                                                  {"start_s": 200.0, "end_s": 230.0}]})
        c = card(fl, em.outage_windows, em.glitch_windows)
        errs += c["outage_end_m"]
        inside += c["outage_end_3sigma"]
    # THEN the error at each outage end is under 15 m and inside the filter's 3 sigma
    assert len(errs) == 4
    assert max(errs) < 15.0
    assert all(inside)


def test_survey_step_glitch_is_rejected_without_harm():
    # GIVEN a 30 m north step glitch of 10 s at 150 s
    em, fl = survey(1, **{"gnss.glitches": [{"start_s": 150.0, "duration_s": 10.0, "kind": "step",
                                             "offset_n_m": [30.0, 0.0, 0.0]}]})
    h = metrics.horizontal(fl.pos_err)
    inside = [r for f, r in fl.fixes if 150 * S <= f.time_us < 160 * S]
    # THEN the glitched fixes are rejected, the error stays under 5 m, and nothing is reset
    assert sum(r.outcome == FixOutcome.REJECTED for r in inside) >= 0.9 * len(inside)
    assert h[fl.t_us > 30 * S].max() < 5.0
    assert fl.nav.resets == 0


def test_paper_row_acc_y_5hz():
    # GIVEN the paper's acc_y row at 5 Hz
    em = sitl.Emitter("paper-accy-5hz", seed=1)
    (p_ins_x, p_ins_y), (p_x, p_y) = paper.PAPER_TABLE[("acc_y", 5)]
    # THEN the free INS reproduces the paper's INS column (the scenario is the right one)
    ins = paper.ins_only_rms(em)
    np.testing.assert_allclose(ins, (p_ins_x, p_ins_y), rtol=0.10)
    # AND the full model in feedback is at least four times better than the paper's INS/GPS
    fused = metrics.rms(fly(em, paper.config("full"), start_at_truth=True).pos_err[:, :2])
    assert fused[0] < 0.25 * p_x and fused[1] < 0.25 * p_y
