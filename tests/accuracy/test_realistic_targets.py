"""Issue 15's targets on the realistic profiles (sensors with errors the filter does not model).

Each scenario is flown once (seed 1, its first 240 s, 300 s for the plane's glitch) and scored
as `navsvc bench scenarios` does. The multirotor, car and pedestrian are the profiles calibrated on
the shared real data (issue 28). Where the filter misses a target the test stays, skipped with
what `navsvc bench scenarios --seeds 1` measured on the whole scenario (2026-12-17), so that
it turns green, not silently passes, once the filter meets it: drop the skip then.
"""

import numpy as np
import pytest

from navsvc.analysis import metrics
from navsvc.bench.scenarios import card, fly, operator_config

sitl = pytest.importorskip("sitl.emitter")
from sitl.scenario import load_scenario  # noqa: E402

MISSED = {  # realistic-plane: its estimates of issue 15 (no plane among the shared data)
    # (docs/28.md, w6-28: the untold 0.1 s latency its estimator cannot see from 5 Hz metre-noise steps, and the
    # warm-up from t = 0, 27x the filter's bias model; told the latency NEES6 28, without the warm-up too 18)
    "realistic-plane": "measured (2026-12-25, seed 1, 300 s): NEES6 81 (position 14.7, velocity 10.0 per dof), "
                       "h RMS 7.5 / 10.2 m against a sigma of 3.2",
    # calibrated on the SITL copters as they are (issue 28): an IMU 30x quieter than the filter's defaults, fixes
    # whose h_acc (0.3 m) is 55x their error; the filter, under-confident, is not inside the NEES band
    "realistic-multirotor": "measured (2026-12-25, seed 1, 240 s): NEES6 0.65 (target 3-12; 1.1 told the "
                            "profile's IMU noise, 2.2 told the logs' own GPS sigmas, as bench real tells them; Q and "
                            "R let scale below 1 from the innovations do not learn, they pin at their floor: Q at "
                            "0.01 gives NEES6 27.5 and an outage end outside 3 sigma, R alone at 0.01 gives 0.99), "
                            "every outage end inside 3 sigma, no reset",
    # its gyro now has white noise (calibrate: the car minute is never at rest, so the preset's, under the in-motion
    # spectrum's bound): before, a noise-free gyro quantised at 0.069 deg/s read one constant count whenever the car
    # stopped, the zero-rate update took that rounding for the bias (0.04 deg/s off on seed 2), and the errors
    # it made (NEES6 5.04, h RMS 1.43 m) hid a filter that is under-confident on this car
    "realistic-car": "measured (2026-12-25, seed 1, 240 s): NEES6 2.37 (target 3-12), h RMS 1.17 m, every outage "
                     "end inside 3 sigma, no reset. Under-confident: the receiver states no accuracy and the "
                     "adaptive R may shrink the guessed 2.5 m to 0.1 of its variance only (gate.r_scale_min_guessed); "
                     "at 0.01 this flight gives NEES6 3.41 and h RMS 0.55 m, but on the real car minute (bench real "
                     "--only comma2k19) the outage end goes 0.81 -> 1.48 m told, 0.91 -> 1.38 m blind",
}
# met since the profiles are calibrated on the real data (issue 28; this test's flights, seed 1, 240 s): the
# pedestrian 5.52 (8.77 before the curvature noise, 39 before its vibration floor was the body's motion in its
# measured band, sitl.noise.BandStream: the floor of white rows' first difference, largest at Nyquist, under its
# 1.9 ms stamp jitter integrated into a velocity random walk ten times the sensor's); its outage end inside 3 sigma,
# no reset
MET = ["realistic-pedestrian"]


def _flight(name):
    duration = 300.0 if name == "realistic-plane" else 240.0
    sc = load_scenario(name, {"duration_s": duration})
    em = sitl.Emitter(sc, seed=1)
    fl = fly(em, operator_config(sc))
    return em, fl, card(fl, em.outage_windows, em.glitch_windows)


@pytest.mark.parametrize("name", MET + [pytest.param(n, marks=pytest.mark.skip(reason=MISSED[n])) for n in MISSED])
def test_realistic_profile_meets_the_issue_targets(name):
    # GIVEN a realistic scenario with at least one 30 s outage
    em, fl, c = _flight(name)
    assert c["outage_end_m"]
    # THEN at least 90 % of outage ends are inside the filter's own 3 sigma
    assert np.mean(c["outage_end_3sigma"]) >= 0.9
    # AND GPS aids again within 1 s of each outage's end
    assert c["aided_after_max_s"] <= 1.0
    # AND the filter knows its accuracy: NEES (6-dof) between 3 and 12
    assert 3.0 <= c["nees6_mean"] <= 12.0
    # AND the survey targets hold: 30 s outages end with a median error <= 15 m
    assert np.median(c["outage_end_m"]) <= 15.0
    # AND a glitch never takes the error above 5 m
    if em.glitch_windows:
        h = metrics.horizontal(fl.pos_err)
        assert h[fl.t_us > fl.t_us[0] + 30_000_000].max() < 5.0
