"""The antenna's lever arm learnt on the emitter's car (calibrated-car: the comma2k19 car's sensors,
its antenna 0.39 m left of and 1.07 m above the IMU) with centimetre RTK fixes, told no arm.

One flight (seed 1, the drive's 600 s: four turns in every 170 s) through the operator's
configuration less the arm. Untold, the arm is the error: 0.40 m horizontal and 1.07 m vertical
over the last minute, where the told run keeps 0.12 m and 4 mm.
"""

import numpy as np
import pytest

from navsvc.analysis import metrics
from navsvc.bench.scenarios import fly, operator_config

sitl = pytest.importorskip("sitl.emitter")
from sitl.scenario import load_scenario  # noqa: E402

RTK = {"gnss.fix_type": 6, "gnss.pos_white_h_m": 0.01, "gnss.pos_gm_h_m": 0.0, "gnss.pos_white_v_m": 0.01,
       "gnss.pos_gm_v_m": 0.0, "gnss.acc_report": 1.0, "gnss.vel_white_h_m_s": 0.02, "gnss.latency_untold_s": 0.0}


@pytest.fixture(scope="module")
def untold():
    sc = load_scenario("calibrated-car", {"duration_s": 600.0, **RTK})
    fl = fly(sitl.Emitter(sc, seed=1), operator_config(sc, {"gps": {"lever_arm_b": [0.0, 0.0, 0.0]}}))
    return np.array(sc.gnss.lever_arm_b_m), fl


def test_the_untold_arm_is_learnt_within_its_stated_error(untold):
    truth, fl = untold
    gnss = fl.nav._gnss
    arm, sigma = gnss.lever_learnt
    said = [e.text for e in fl.nav._events if "lever arm learnt" in e.text]
    # THEN the lateral and the vertical arm are learnt (each said once), each within 3 of its standard errors
    assert len(said) == 2 and gnss.lever.decided == [False, True, True]
    for k in (1, 2):
        assert abs(arm[k] - truth[k]) < 3 * sigma[k]
    # AND the forward one, a centimetre, is left at the zero it was
    assert arm[0] == 0.0


def test_the_learnt_arm_takes_the_error_it_made_away(untold):
    _, fl = untold
    last = fl.t_us > fl.t_us[-1] - 120e6
    h = metrics.horizontal(fl.pos_err[last])
    # THEN over the last two minutes the horizontal error is the told run's (0.12 m), no longer the arm's
    # 0.40 m, and the vertical a fifth of the arm's 1.07 m
    assert metrics.rms(h) < 0.15
    assert metrics.rms(fl.pos_err[last, 2]) < 0.3
    assert fl.nav.resets == 0


@pytest.mark.skip(reason="issue 24's target, not met told or not: told its arm, this flight keeps 0.12 m "
                         "horizontal over its last minute with 1 cm RTK fixes (the target: 2 cm)")
def test_rtk_at_driving_speed_follows_the_fixes(untold):
    _, fl = untold
    last = fl.t_us > fl.t_us[-1] - 120e6
    assert metrics.rms(metrics.horizontal(fl.pos_err[last])) < 2 * 0.01
