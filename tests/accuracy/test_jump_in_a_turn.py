"""A time jump that begins in a banked turn and ends on the straight leg after it (a service starved
of CPU until its socket dropped 4 s of frames, as the live soak saw on a loaded machine)."""

import math

import numpy as np
import pytest

pytest.importorskip("sitl.emitter")
from navsvc.bench.scenarios import operator_config  # noqa: E402
from navsvc.navigator import Navigator  # noqa: E402
from navsvc.rotation import quat_to_euler  # noqa: E402
from navsvc.truth import error_at  # noqa: E402
from navsvc.types import FixOutcome, GnssFix, ImuSample, TruthSample  # noqa: E402

S = 1_000_000
GAP = (74.3 * S, 78.5 * S)


def test_a_time_jump_out_of_a_banked_turn_is_reset_once_and_the_bank_put_right():
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    sc = load_scenario("survey", {"duration_s": 90.0, "truth.rate_hz": 10.0})
    nav = Navigator(operator_config(sc))
    bank, reports, errors, sol = {}, [], [], None
    for s in Emitter(sc, seed=1).samples():
        if isinstance(s, TruthSample):
            bank[s.time_us] = math.degrees(quat_to_euler(s.quat_nb)[0])
            if sol is not None and sol.time_us == s.time_us and reports and s.time_us > reports[0].time_us:
                e, _ = error_at(sol.time_us, (sol.lat_rad, sol.lon_rad, sol.alt_m), [s.time_us],
                                [(s.lat_rad, s.lon_rad, s.alt_m)], [s.vel_n])
                errors.append(math.hypot(e[0], e[1]))
        elif GAP[0] <= s.time_us < GAP[1]:
            continue  # nothing comes: IMU and GPS alike
        elif isinstance(s, ImuSample):
            sol = nav.add_imu(s)
        elif isinstance(s, GnssFix) and s.time_us >= GAP[1]:
            reports.append(nav.add_gnss(s))
        elif isinstance(s, GnssFix):
            nav.add_gnss(s)
    # GIVEN the plane banked 27 deg as the data stopped and level when it came back
    near = lambda t: bank[min(bank, key=lambda k: abs(k - t))]  # noqa: E731
    assert abs(near(GAP[0])) > 20.0 and abs(near(GAP[1])) < 2.0
    # THEN the first fix resets the INS, and the fixes after it are fused: roll and pitch held
    # across the jump are doubted by imu.jump_tilt_sigma_rad (with an alignment's 1.7 deg the
    # fixes were rejected for 4.4 s into a second reset, 23.8 m off)
    assert reports[0].outcome == FixOutcome.RESET and nav.resets == 1
    assert not any(r.outcome == FixOutcome.REJECTED for r in reports)
    assert np.max(errors) < 3.0
