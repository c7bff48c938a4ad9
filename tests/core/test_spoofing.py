"""GNSS attacks (navsvc.gnss_attacks) and the spoofing tests (navsvc.spoofing).

Analytic: each attack's effect in closed form; the detector on synthetic innovations: white
ones (seeded chi-square draws) raise nothing, a persistent bias or a position that leaves its
own velocity does at once, and a refused GNSS is taken back only after agreeing again.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.errors import ConfigError
from navsvc.gnss_attacks import Attack, FixAttacker, FixHistory, apply, effect, parse_attack
from navsvc.spoofing import CUSUM_VEL, POS_VS_VEL, SpoofConfig, SpoofDetector
from navsvc.types import GnssFix

T = np.array([9.0, 10.0, 12.0, 20.0, 30.0])  # seconds of the run; the attacks below act in [10, 30)


def test_drag_moves_position_and_velocity_consistently():
    e = effect([Attack("drag", 10.0, 30.0, 0.5, direction_deg=90.0)], T)
    np.testing.assert_allclose(e.offset_n[:, 1], [0.0, 0.0, 1.0, 5.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(e.dvel_n[:, 1], [0.0, 0.5, 0.5, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(e.offset_n[:, 0], 0.0, atol=1e-12)
    assert e.active.tolist() == [False, True, True, True, False]


def test_position_only_drag_accel_and_step():
    drag = effect([Attack("drag-pos", 10.0, 30.0, 2.0)], T)
    assert not drag.dvel_n.any() and drag.offset_n[3, 0] == pytest.approx(20.0)
    acc = effect([Attack("accel", 10.0, 30.0, 0.1)], T)
    assert acc.offset_n[3, 0] == pytest.approx(0.5 * 0.1 * 100.0) and acc.dvel_n[3, 0] == pytest.approx(1.0)
    assert not effect([Attack("accel-pos", 10.0, 30.0, 0.1)], T).dvel_n.any()
    step = effect([Attack("step", 10.0, 30.0, 2.0)], T)
    np.testing.assert_allclose(step.offset_n[:, 0], [0.0, 2.0, 2.0, 2.0, 0.0])


def test_jamming_removes_or_degrades_the_fixes():
    lost = effect([Attack("jam", 10.0, 30.0, 0.0)], T)
    assert lost.lost.tolist() == [False, True, True, True, False]
    deg = effect([Attack("jam", 10.0, 30.0, 20.0)], T)
    assert not deg.lost.any()
    np.testing.assert_allclose(deg.noise_m, [0.0, 0.0, 2.0, 10.0, 0.0])  # grows to 20 m at the end
    assert deg.satellites[1] > deg.satellites[3] >= 4 and deg.satellites[0] == -1


def test_time_and_meacon_report_an_earlier_solution():
    """A straight track at 10 m/s north: the fix of 0.5 s earlier is 5 m behind, with its velocity."""
    h = FixHistory(5.0)
    t = np.arange(0.0, 20.0, 0.2)
    lat0 = 0.7
    r_n, _ = earth.radii(lat0)
    lat = lat0 + 10.0 * t / r_n
    rows = np.column_stack([lat, np.full_like(t, 0.1), np.full_like(t, 50.0), np.full_like(t, 10.0),
                            np.zeros_like(t), np.zeros_like(t)])
    h.push(t, rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3:6])
    for kind, size in (("time", 0.5), ("meacon", 0.5)):
        out, eff = apply([Attack(kind, 10.0, 30.0, size)], t[-1:], rows[-1:], h)
        assert eff.delay_s[0] == size
        assert (out[0, 0] - rows[-1, 0]) * r_n == pytest.approx(-5.0, abs=1e-6)
        assert out[0, 3] == pytest.approx(10.0)
    # early (a negative delay): carried on with the newest fix's velocity
    out, _ = apply([Attack("time", 10.0, 30.0, -0.3)], t[-1:], rows[-1:], h)
    assert (out[0, 0] - rows[-1, 0]) * (r_n + 50.0) == pytest.approx(3.0, rel=1e-6)


def test_attacks_on_typed_fixes_are_labelled_and_leave_other_fixes_alone():
    att = FixAttacker([Attack("step", 10.0, 20.0, 3.0, direction_deg=0.0)])
    f = GnssFix(0, 3, 0.7, 0.1, 50.0, (1.0, 0.0), None, 1.0, 2.0, 0.3, 12)
    assert att.apply(f, 5.0) is f
    g = att.apply(f, 12.0)
    r_n, _ = earth.radii(0.7)
    assert (g.lat_rad - f.lat_rad) * (r_n + 50.0) == pytest.approx(3.0, rel=1e-9)
    assert g.vel_ne == f.vel_ne and g.vel_d is None and att.count == 1
    jam = FixAttacker([Attack("jam", 10.0, 20.0, 0.0)])
    assert jam.apply(f, 15.0) is None
    assert Attack("drag", 1.0, 2.0, 0.5).label() == "drag 0.5 m/s at 1-2 s"


@pytest.mark.parametrize("text, field", [("drag:1:2", "KIND:START:END:SIZE"), ("warp:1:2:3", "kind 'warp'"),
                                         ("drag:5:2:1", "0 <= start < end"), ("drag:a:2:1", "must be numbers"),
                                         ("meacon:1:2:0", "positive"), ("drag:1:2:nan", "finite")])
def test_a_bad_attack_is_one_line_naming_what_is_wrong(text, field):
    with pytest.raises(ConfigError, match=field):
        parse_attack(text)


def test_parse_attack():
    a = parse_attack("drag-pos:100:160:0.5:45")
    assert (a.kind, a.start_s, a.end_s, a.size, a.direction_deg) == ("drag-pos", 100.0, 160.0, 0.5, 45.0)


# -- the detector ---------------------------------------------------------------------------

PERIOD_US = 200_000
HPH = [[0.01 if i == j else 0.0 for j in range(5)] for i in range(5)]  # the INS's part of S, per row


def _feed(det: SpoofDetector, n: int, rng, t0: int = 0, bias_vel: float = 0.0, drift_m_s: float = 0.0,
          sig_p: float = 0.5, sig_v: float = 0.1, drag: bool = True, step_m: float = 0.0):
    """``n`` fixes of a vehicle at 5 m/s north: innovations white with the S they are judged by,
    plus a velocity bias (with the position it moves when ``drag``: a drag of the position and
    velocity both; else the velocity's alone, a receiver velocity fault); the position moved at
    ``drift_m_s`` north (or by ``step_m`` at once), its velocity not."""
    out = []
    for k in range(n):
        t = t0 + k * PERIOD_US
        s_p, s_v = math.sqrt(0.01 + sig_p ** 2), math.sqrt(0.01 + sig_v ** 2)
        nu = [*(rng.standard_normal(3) * s_p), *(rng.standard_normal(2) * s_v)]
        nu[3] += bias_vel
        if drag:
            nu[0] += bias_vel * (t - t0) * 1e-6
        north = 5.0 * t * 1e-6 + drift_m_s * (t - t0) * 1e-6 + step_m + rng.standard_normal() * 0.1
        out.append(det.fix(t, north, 0.0, (5.0 + rng.standard_normal() * 0.05, 0.0), sig_p, 12, nu, HPH,
                           sig_p ** 2, sig_v ** 2, 2))
    return out


def test_white_innovations_raise_no_alarm():
    rng = np.random.default_rng(7)
    det = SpoofDetector(SpoofConfig(enabled=True))
    verdicts = _feed(det, 20_000, rng)  # 67 minutes of 5 Hz fixes
    assert not any(v.refuse for v in verdicts) and det.detections == 0
    assert det.peak[CUSUM_VEL] < 0.5 and det.peak[POS_VS_VEL] < 0.7


@pytest.mark.parametrize("bias, within", [(1.0, 3), (0.5, 25)])  # 7 and 3.5 sigma: 3 fixes, 5 s
def test_a_velocity_step_is_caught_at_once_and_refused_until_it_ends(bias, within):
    rng = np.random.default_rng(8)
    det = SpoofDetector(SpoofConfig(enabled=True))
    _feed(det, 300, rng)  # 60 s: armed
    attacked = _feed(det, 50, rng, t0=300 * PERIOD_US, bias_vel=bias)
    first = next(i for i, v in enumerate(attacked) if v.refuse)
    assert attacked[first].started and attacked[first].why == CUSUM_VEL and first <= within
    assert attacked[first].onset_us is not None and attacked[first].onset_us < 300 * PERIOD_US + first * PERIOD_US
    assert all(v.refuse for v in attacked[first:])
    # agrees again: taken back after recover_s (5 s: 25 fixes) of agreement, which one fix of the
    # noise's 1 % beyond recover_prob restarts
    back = _feed(det, 300, rng, t0=350 * PERIOD_US)
    ended = next(i for i, v in enumerate(back) if v.ended)
    assert 25 <= ended <= 200 and not any(v.refuse for v in back[ended:])


def test_a_velocity_wrong_alone_narrows_the_refusal_to_the_velocity():
    """A velocity fault starts as a drag does; once the positions have stayed with the INS for
    recover_s while the velocity would have moved them, only the velocity is refused."""
    rng = np.random.default_rng(12)
    det = SpoofDetector(SpoofConfig(enabled=True))
    _feed(det, 300, rng)
    v = _feed(det, 100, rng, t0=300 * PERIOD_US, bias_vel=1.0, drag=False)
    first = next(i for i, x in enumerate(v) if x.refuse)
    narrowed = next(i for i, x in enumerate(v) if x.narrowed)
    assert v[first].started and 25 <= narrowed - first <= 35
    assert all(x.refuse_vel and not x.refuse for x in v[narrowed:]) and det.vel_only
    back = _feed(det, 200, rng, t0=400 * PERIOD_US)
    ended = next(i for i, x in enumerate(back) if x.ended)
    assert 25 <= ended <= 150 and not any(x.refuse or x.refuse_vel for x in back[ended:])


def _step(det, k0: int, n: int, rng, sigma_of, step_m: float = 10.0) -> list:
    """``n`` fixes from fix ``k0`` stepped ``step_m`` north, the INS's position sigma
    ``sigma_of(k)`` (its k-th fix)."""
    hph, out = [row[:] for row in HPH], []
    for k in range(n):
        t = (k0 + k) * PERIOD_US
        hph[0][0] = hph[1][1] = sigma_of(k) ** 2
        nu = [step_m + rng.standard_normal() * 0.5, rng.standard_normal() * 0.5, 0.0, 0.0, 0.0]
        out.append(det.fix(t, 5.0 * t * 1e-6 + step_m, 0.0, (5.0, 0.0), 0.5, 12, nu, hph, 0.25, 0.01, 2))
    return out


def test_a_step_is_refused_while_it_lasts_and_taken_back_at_its_end():
    """A step beyond the INS's reach stays refused however the reach grows (each fix nearer the
    step than no step; the reach widened by the outage's unmodelled acceleration too), while
    the INS's own sigma is under the step; the first fix after it ends is taken back at once."""
    det = SpoofDetector(SpoofConfig(enabled=True), reach_accel_m_s2=0.1)
    rng = np.random.default_rng(13)
    _feed(det, 300, rng)
    step = _step(det, 300, 150, rng, lambda k: min(8.0, 0.1 + 0.1 * k))  # 30 s, the INS's sigma grown to 8 m
    assert step[0].started and all(x.refuse for x in step)
    t = 450 * PERIOD_US
    hph = [row[:] for row in HPH]
    hph[0][0] = hph[1][1] = 64.0
    end = det.fix(t, 5.0 * t * 1e-6, 0.0, (5.0, 0.0), 0.5, 12, [0.3, -0.2, 0.0, 0.0, 0.0], hph, 0.25, 0.01, 2)
    assert end.ended and not end.refuse


def test_a_step_the_ins_can_no_longer_tell_from_its_own_drift_is_taken_back():
    """Once the INS's own position sigma passes twice the step the detection saw, it cannot tell
    the step from its own drift (a small receiver jump taken for a step while the INS, alone,
    drifts): the fixes are taken back once they agree with themselves and the INS's reach for
    ``recover_s``, not at once."""
    det = SpoofDetector(SpoofConfig(enabled=True), reach_accel_m_s2=0.1)
    rng = np.random.default_rng(13)
    _feed(det, 300, rng)
    step = _step(det, 300, 150, rng, lambda k: 0.1 + 0.2 * k)  # the INS's sigma passes 20 m at 20 s
    ended = [k for k, x in enumerate(step) if x.ended]
    assert step[0].started and ended and not step[ended[0]].quiet
    # refused while the sigma was under twice the step, taken back recover_s after it passed it
    # (the step seen is the mean of the first fixes refused: 10 m within their noise)
    assert all(x.refuse for x in step[:95]) and 95 + 25 <= ended[0] <= 99 + 30 and not step[-1].refuse


def test_an_offset_that_moves_back_smoothly_is_no_end_of_the_jump():
    """A meacon's offset turns with the vehicle: the fixes, the real ones of 2 s before, agree
    with their own velocity while their disagreement with the INS slides from the jump seen to
    nothing and on past it. That is the attack going on, not its end (no jump of the fixes back):
    refused while the INS can tell. A jump back to the INS is the end: taken back at once."""
    det = SpoofDetector(SpoofConfig(enabled=True), reach_accel_m_s2=0.1)
    rng = np.random.default_rng(19)
    _feed(det, 300, rng)
    hph = [row[:] for row in HPH]
    out, east = [], 0.0
    for k in range(150):  # 30 s: the offset 10 m north sliding to 10 m south at 0.67 m/s, the INS's sigma 0.1 m
        t = (300 + k) * PERIOD_US
        off = 10.0 - 0.67 * k * PERIOD_US * 1e-6
        turn = 3.0 if 50 <= k < 65 else 0.0  # the vehicle turned 2 s before: a velocity disagreement of 3 m/s for 3 s
        east += turn * PERIOD_US * 1e-6
        nu = [off + rng.standard_normal() * 0.1, east + rng.standard_normal() * 0.1, 0.0, -0.67, turn]
        out.append(det.fix(t, 5.0 * t * 1e-6 + off, east, (5.0 - 0.67, turn), 0.5, 12, nu, hph, 0.01, 0.01, 2))
    # (not an INS diverging either: a suspicion the receiver's own position against its velocity raised)
    assert out[0].started and out[0].why == POS_VS_VEL and all(x.refuse for x in out) and not det.diverged
    t = 450 * PERIOD_US
    end = det.fix(t, 5.0 * t * 1e-6, 0.0, (5.0, 0.0), 0.5, 12, [0.05, -0.02, 0.0, 0.0, 0.0], hph, 0.01, 0.01, 2)
    assert end.ended and not end.refuse and det.diverged == 0


def test_a_ramp_from_nothing_stays_refused_on_a_consistent_ins():
    """A constant-acceleration drag from no offset (0.1 m/s^2), caught by the velocity CUSUM,
    on an INS whose sigma grows as a consistent one's (0.02 m/s + 0.003 m/s per s): the
    disagreement leaves both the offset seen and no offset, which is the ramp going on, not an
    INS to distrust nor one diverging (it drifts no faster than the outage's 0.1 m/s^2 allows):
    refused while it lasts; its end, the fixes jumping back to the INS, taken back after
    ``recover_s``."""
    rng = np.random.default_rng(23)
    det = SpoofDetector(SpoofConfig(enabled=True), reach_accel_m_s2=0.1)
    _feed(det, 300, rng)
    ramp = _refused(det, 300, 150, rng, lambda s: 0.1 * s, sig_rate=0.003, sig_v0=0.02, attack=True)  # 30 s
    first = next(i for i, x in enumerate(ramp) if x.started)
    assert first * PERIOD_US * 1e-6 < 10.0 and all(x.refuse for x in ramp[first:]) and det.diverged == 0
    back = _refused(det, 450, 50, rng, lambda s: 0.0, sig_rate=0.003, sig_v0=0.11)  # the true fixes again
    ended = [k for k, x in enumerate(back) if x.ended]
    assert ended and 25 <= ended[0] <= 30 and not back[ended[0]].ins_fault


def test_a_position_leaving_its_own_velocity_is_caught():
    rng = np.random.default_rng(9)
    det = SpoofDetector(SpoofConfig(enabled=True))
    _feed(det, 300, rng)
    v = _feed(det, 60, rng, t0=300 * PERIOD_US, drift_m_s=0.5, sig_p=50.0)  # innovations blind to it
    first = next(i for i, x in enumerate(v) if x.refuse)
    assert v[first].why == POS_VS_VEL and first * PERIOD_US * 1e-6 < 10.0


def test_a_position_that_jumps_from_its_own_velocity_is_caught_at_once():
    """A 2 m step of a receiver smooth from fix to fix (0.1 m): the one-step residual's limit is
    1 m plus 4 of its median (the window's test held off by a window longer than the run, the
    innovations blind to it here)."""
    rng = np.random.default_rng(14)
    det = SpoofDetector(SpoofConfig(enabled=True, rate_window_s=600.0))
    _feed(det, 300, rng)
    v = _feed(det, 10, rng, t0=300 * PERIOD_US, step_m=2.0, sig_p=50.0)
    assert v[0].started and v[0].why == POS_VS_VEL


def test_nothing_is_judged_before_the_ins_has_converged():
    rng = np.random.default_rng(10)
    det = SpoofDetector(SpoofConfig(enabled=True))
    early = _feed(det, 100, rng, bias_vel=0.5)  # 20 s, under arm_s
    assert not any(v.refuse for v in early)


def test_a_vertical_shock_blames_the_ins_not_the_gps():
    det = SpoofDetector(SpoofConfig(enabled=True))
    rng = np.random.default_rng(11)
    _feed(det, 300, rng)
    hph = [[0.01 if i == j else 0.0 for j in range(6)] for i in range(6)]
    nu = [0.0, 0.0, 0.0, 2.0, 0.0, 3.0]  # a 3 m/s vertical disagreement: a touchdown the IMU missed
    v = det.fix(300 * PERIOD_US, 0.0, 0.0, (5.0, 0.0), 0.5, 12, nu, hph, 0.25, 0.01, 3)
    assert not v.refuse and det.shocks == 1


def test_the_ins_doubting_itself_holds_the_innovation_tests_off():
    """An impact the IMU sampled too slowly (navsvc.gnss_control.GnssControl.imu_steps) or a
    bridged IMU gap: the INS, not the GPS, is suspect; a velocity step right after it is no
    alarm, and the tests judge again arm_s later."""
    rng = np.random.default_rng(15)
    det = SpoofDetector(SpoofConfig(enabled=True))
    _feed(det, 300, rng)
    det.doubt("an IMU step the sampling cannot resolve")
    after = _feed(det, 25, rng, t0=300 * PERIOD_US, bias_vel=1.0)  # 5 s, under arm_s
    assert not any(v.refuse for v in after) and det.doubts == {"an IMU step the sampling cannot resolve": 1}
    _feed(det, 200, rng, t0=325 * PERIOD_US)  # 40 s: armed again
    later = _feed(det, 25, rng, t0=525 * PERIOD_US, bias_vel=1.0)
    assert any(v.started for v in later)


def _refused(det, k0: int, n: int, rng, vel_of, sig_rate: float = 0.02, sig_v0: float = 0.1,
             attack: bool = False) -> list:
    """``n`` fixes from fix ``k0`` whose velocity innovation is ``vel_of(seconds)`` north, the
    INS's velocity sigma grown as an INS alone's (``sig_v0`` + ``sig_rate`` m/s per s), the
    position innovation following the velocity's. The fixes true (the INS drifting), or
    ``attack``: the fixes' own position and velocity moved by the disagreement (a drag, a ramp)."""
    out, moved = [], 0.0
    for k in range(n):
        t = (k0 + k) * PERIOD_US
        s = k * PERIOD_US * 1e-6
        hph = [row[:] for row in HPH]
        hph[3][3] = hph[4][4] = (sig_v0 + sig_rate * s) ** 2
        hph[0][0] = hph[1][1] = (0.5 + 0.5 * sig_rate * s * s) ** 2
        dv = vel_of(s)
        moved += dv * PERIOD_US * 1e-6  # the position innovation follows the velocity's
        nu = [moved + rng.standard_normal() * 0.5, rng.standard_normal() * 0.5, 0.0,
              dv + rng.standard_normal() * 0.1, rng.standard_normal() * 0.1]
        north, vel = 5.0 * t * 1e-6 + (moved if attack else 0.0), 5.0 + (dv if attack else 0.0)
        out.append(det.fix(t, north, 0.0, (vel, 0.0), 0.5, 12, nu, hph, 0.25, 0.01, 2))
    return out


@pytest.mark.parametrize("kind, ins_fault", [("diverging INS", True), ("drag", False), ("accel", False)])
def test_an_ins_that_diverges_while_alone_is_blamed_not_the_gps(kind, ins_fault):
    """While the GPS is refused the INS is alone: a drag (a constant velocity offset) or a
    constant-acceleration drag stays within a factor of its first NIS against the INS's growing
    reach; an INS that diverges (a gyro fault: its velocity error growing as t^2) passes it
    tenfold within seconds, and the suspicion ends as the INS's fault. (The drags stay refused
    while the INS's own velocity sigma, 0.1 m/s + 0.02 m/s per s, is under their 1 m/s.)"""
    rng = np.random.default_rng(16)
    det = SpoofDetector(SpoofConfig(enabled=True), reach_accel_m_s2=0.1)
    _feed(det, 300, rng)
    assert any(x.started for x in _feed(det, 5, rng, t0=300 * PERIOD_US, bias_vel=1.0)) and det.suspect
    vel_of = {"diverging INS": lambda s: 1.0 + 0.5 * s * s, "drag": lambda s: 1.0,
              "accel": lambda s: 1.0 + 0.1 * s}[kind]
    v = _refused(det, 305, 150, rng, vel_of)  # 30 s
    ended = [x for x in v if x.ended]
    if ins_fault:
        assert ended and ended[0].ins_fault and det.diverged == 1 and not v[-1].refuse
    else:
        assert not ended and all(x.refuse for x in v) and det.diverged == 0


@pytest.mark.parametrize("offset, taken_back_s", [(0.5, (15.0, 17.0)), (1.0, None)])
def test_a_wrong_detection_is_taken_back_once_the_ins_cannot_tell(offset, taken_back_s):
    """A detection raised by the INS's own velocity error (``offset`` m/s beyond its P), the INS
    then drifting on in the same direction three times as fast as its P says (a realistic IMU
    alone: 0.2 m/s^2 against a sigma growing 0.06 m/s per s), the fixes true and consistent: the
    fixes are within the INS's reach (its sigma scaled by REACH_SIGMAS), and once its own
    velocity sigma passes twice the offset (15 s for 0.5 m/s) it can no longer tell, so they
    are taken back (they have agreed for recover_s), not as an INS fault (the NIS stays flat).
    The same fixes with an offset the INS still resolves after 25 s (1 m/s: a drag) stay
    refused."""
    rng = np.random.default_rng(21)
    det = SpoofDetector(SpoofConfig(enabled=True), reach_accel_m_s2=0.1)
    _feed(det, 300, rng)
    v = _feed(det, 40, rng, t0=300 * PERIOD_US, bias_vel=offset)
    k0 = 300 + next(i for i, x in enumerate(v) if x.started) + 1
    assert det.suspect
    v = _refused(det, k0, 125, rng, lambda s: offset + 0.2 * s, sig_rate=0.06)  # 25 s
    ended = [k for k, x in enumerate(v) if x.ended]
    assert det.diverged == 0
    if taken_back_s:
        sec = ended[0] * PERIOD_US * 1e-6
        assert taken_back_s[0] <= sec <= taken_back_s[1] and not v[ended[0]].ins_fault and not det.suspect
    else:
        assert not ended and all(x.refuse for x in v)


def test_an_ins_lost_in_a_time_jump_drops_the_suspicion():
    rng = np.random.default_rng(17)
    det = SpoofDetector(SpoofConfig(enabled=True))
    _feed(det, 300, rng)
    v = _feed(det, 20, rng, t0=300 * PERIOD_US, bias_vel=1.0)
    assert det.suspect and any(x.started for x in v)
    assert det.drop() and not det.suspect and not det.drop()
    after = _feed(det, 100, rng, t0=320 * PERIOD_US, bias_vel=1.0)  # the INS converging again: not judged
    assert not any(x.refuse for x in after)
