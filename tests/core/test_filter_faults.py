"""GIVEN/WHEN/THEN fault tests of the navigator on a small generated flight (see truthgen)."""

import dataclasses
import functools
import math

import numpy as np
import pytest

import truthgen
from navsvc.errors import ConfigError
from navsvc.filter import FilterConfig
from navsvc.navigator import Navigator
from navsvc.rotation import euler_to_quat, quat_to_euler, wrap_pi
from navsvc.types import EventKind, FixOutcome, GnssFix, ImuSample, NavMode

S = 1_000_000
WHITE_GPS = {"gps": {"pos_gm_h_m": 0.0, "pos_gm_v_m": 0.0}}  # truthgen's fixes have white errors only


def config(**sections):
    m = {k: dict(v) for k, v in WHITE_GPS.items()}
    for k, v in sections.items():
        m.setdefault(k, {}).update(v) if isinstance(v, dict) else m.__setitem__(k, v)
    return FilterConfig.from_mapping(m)


@functools.lru_cache(maxsize=None)
def flight(duration_s=150.0, mag=False):
    return truthgen.generate(duration_s=duration_s, seed=7, mag=mag)


def fly(run, fixes=None, imu=None, cfg=None, date=None):
    nav = Navigator(cfg or config())
    if date is not None:
        nav.set_date(date)
    sols, reps, events = [], [], []
    stream = truthgen.merged(dataclasses.replace(run, imu=imu) if imu is not None else run, fixes)
    for m in stream:
        if isinstance(m, ImuSample):
            s = nav.add_imu(m)
            if s is not None:
                sols.append(s)
        else:
            reps.append((m, nav.add_gnss(m)))
        events += nav.drain_events()
    return nav, sols, reps, events


def horizontal(pe):
    return np.hypot(pe[:, 0], pe[:, 1])


def shifted(fix, dn_m):
    """The fix moved dn_m metres north."""
    return dataclasses.replace(fix, lat_rad=fix.lat_rad + dn_m / 6.37e6)


def test_nominal_flight_is_accurate_and_consistent():
    # GIVEN a 150 s flight with a biased, noisy IMU and 5 Hz GPS (0.5 m)
    run = flight()
    # WHEN the navigator flies it
    nav, sols, reps, events = fly(run)
    t, pe, ve = truthgen.errors(sols, run)
    late = t > 30 * S
    # THEN it aligns, fuses every fix, and is better than the GPS it is given
    assert events[0].kind == EventKind.ALIGNED
    assert all(r.outcome in (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED, FixOutcome.USED_FOR_ALIGNMENT)
               for _, r in reps)
    assert np.sqrt(np.mean(horizontal(pe[late]) ** 2)) < 0.5
    assert np.sqrt(np.mean(np.sum(ve[late] ** 2, axis=1))) < 0.1
    # AND it has estimated the biases the IMU was given
    np.testing.assert_allclose(sols[-1].gyro_bias_b, (2e-3, -1e-3, 3e-3), atol=2e-4)
    # (level flight cannot tell a z bias from a z scale error at f_z = -g: compare their sum there)
    k_z = nav.inside()["accel_scale_b"][2]
    effective = np.add(sols[-1].accel_bias_b, (0.0, 0.0, -9.81 * k_z))
    np.testing.assert_allclose(effective, (0.05, -0.08, 0.1), atol=0.02)
    # AND its position errors are inside its own 3-sigma nearly always
    sig = np.array([s.pos_sigma_m for s in sols])[np.isin([s.time_us for s in sols], t)]
    assert np.mean(np.all(np.abs(pe[late]) < 3 * sig[late], axis=1)) > 0.95


def test_no_position_before_alignment():
    # GIVEN IMU data but no fix yet
    run = flight()
    nav = Navigator(config())
    outs = [nav.add_imu(s) for s in run.imu[:300]]
    # THEN there is no output, and the mode says why
    assert all(o is None for o in outs)
    assert nav.status().mode == NavMode.ALIGNING and not nav.status().aligned


def test_gps_lost_for_60_s():
    # GIVEN the flight with every fix between 60 s and 120 s removed
    run = flight()
    fixes = [f for f in run.fixes if not 60 * S <= f.time_us < 120 * S]
    # WHEN the navigator flies it
    nav, sols, reps, events = fly(run, fixes)
    t, pe, _ = truthgen.errors(sols, run)
    by_t = {s.time_us: s for s in sols}
    # THEN it is in prediction mode through the outage, with the time since the fix counting up
    mid = by_t[90 * S]
    assert mid.mode == NavMode.PREDICTION and mid.time_since_fix_us == pytest.approx(30 * S, abs=0.3 * S)
    kinds = [e.kind for e in events]
    assert EventKind.GPS_LOST in kinds and EventKind.PREDICTION in kinds and EventKind.GPS_BACK in kinds
    # AND its predicted sigma grows and covers the error at the outage end
    end = np.searchsorted(t, 120 * S) - 1
    err_end = horizontal(pe)[end]
    sig_end = math.hypot(*by_t[t[end]].pos_sigma_m[:2])
    assert by_t[t[end]].pos_sigma_m[0] > 5 * by_t[59 * S].pos_sigma_m[0]
    assert err_end < 3 * sig_end
    assert err_end < 60.0  # 60 s of a MEMS INS with estimated biases: tens of metres
    # AND on GPS return the output moves by no more than the error it corrects, and converges
    after = np.searchsorted(t, 120 * S + 1)
    jump = math.hypot(*(np.subtract(by_t[t[after]].pos_n, by_t[t[after - 1]].pos_n)[:2]))
    assert jump <= err_end + 1.0
    assert horizontal(pe)[np.searchsorted(t, 130 * S)] < 1.0
    assert by_t[130 * S].mode == NavMode.AIDED


@pytest.mark.parametrize("spoof", [False, True])
def test_a_10_s_30_m_glitch_is_rejected_and_ridden_out(spoof):
    # GIVEN three 10 s 30 m step glitches
    run = flight()
    windows = [(40 * S, 50 * S), (80 * S, 90 * S), (110 * S, 120 * S)]
    inside = lambda t: any(a <= t < b for a, b in windows)
    fixes = [shifted(f, 30.0) if inside(f.time_us) else f for f in run.fixes]
    # WHEN the navigator flies it, with the spoofing tests on or off (the default)
    nav, sols, reps, events = fly(run, fixes, cfg=config(spoof={"enabled": spoof}))
    t, pe, _ = truthgen.errors(sols, run)
    # THEN every glitched fix is rejected, no good one is, and there is no reset
    for f, r in reps:
        if r.outcome == FixOutcome.USED_FOR_ALIGNMENT:
            continue
        assert (r.outcome == FixOutcome.REJECTED) == inside(f.time_us), (f.time_us, r)
    assert nav.status().resets == 0
    kinds = [e.kind for e in events]
    if spoof:  # a step is what a spoofer does: refused as one, and taken back at the first fix after it
        assert kinds.count(EventKind.SPOOFING) == kinds.count(EventKind.SPOOFING_END) == 3
    else:
        assert EventKind.GLITCH in kinds
    # AND the horizontal error never exceeds 5 m
    assert horizontal(pe[t > 10 * S]).max() < 5.0


def test_a_persistent_glitch_ends_in_a_reset_to_gps():
    # GIVEN a 30 m offset from 60 s to the end
    run = flight()
    fixes = [shifted(f, 30.0) if f.time_us >= 60 * S else f for f in run.fixes]
    # WHEN the navigator flies it with the spoofing tests off
    nav, sols, reps, events = fly(run, fixes, cfg=config(spoof={"enabled": False}))
    t, pe, _ = truthgen.errors(sols, run)
    # THEN it rejects for the configured time, then resets once and follows the new GPS
    resets = [(f.time_us, r) for f, r in reps if r.outcome == FixOutcome.RESET]
    assert len(resets) == 1
    assert resets[0][0] == pytest.approx(80 * S, abs=0.5 * S)
    assert EventKind.RESET in [e.kind for e in events]
    late = t > 100 * S
    assert np.abs(pe[late, 0] - 30.0).max() < 1.5
    assert nav.status().mode == NavMode.AIDED


def test_a_persistent_step_is_refused_as_spoofing_and_never_reset_to():
    # GIVEN the same 30 m offset from 60 s to the end
    run = flight()
    fixes = [shifted(f, 30.0) if f.time_us >= 60 * S else f for f in run.fixes]
    # WHEN the navigator flies it with the spoofing tests on
    nav, sols, reps, events = fly(run, fixes, cfg=config(spoof={"enabled": True}))
    t, pe, _ = truthgen.errors(sols, run)
    _, lost, _, _ = fly(run, [f for f in run.fixes if f.time_us < 60 * S])
    t_out, pe_out, _ = truthgen.errors(lost, run)
    sig = {s.time_us: math.hypot(*s.pos_sigma_m[:2]) / math.sqrt(2.0) for s in lost}
    # THEN the step is refused as spoofing while the INS can tell it from its own drift (its own
    # sigma under twice the step: the INS alone is then as if the fixes had stopped at 60 s), no
    # reset takes the INS to it, and once the INS can no longer tell (its sigma past 60 m, its
    # error past 40 m) the fixes are taken back: the step's 30 m then, not the INS alone's drift
    assert nav.resets == 0 and not nav.status().gps_spoofed
    back = next(f.time_us for f, r in reps if f.time_us >= 60.5 * S and not r.reason.startswith("refused"))
    assert all(r.reason.startswith("refused: spoofing") for f, r in reps if 60.5 * S <= f.time_us < back)
    assert sig[max(k for k in sig if k <= back)] >= 55.0 and back > 120 * S
    np.testing.assert_allclose(pe[t < back], pe_out[t_out < back], atol=1e-9)
    end, end_out = horizontal(pe[-1:])[0], horizontal(pe_out[-1:])[0]
    assert end == pytest.approx(30.0, abs=3.0) and end < 0.5 * end_out
    assert any(e.kind == EventKind.SPOOFING_END for e in events)


def test_fix_type_drop_is_prediction_mode():
    # GIVEN fixes with fix type 1 (no fix) from 60 s to 75 s
    run = flight()
    fixes = [dataclasses.replace(f, fix_type=1) if 60 * S <= f.time_us < 75 * S else f for f in run.fixes]
    # WHEN the navigator flies it
    nav, sols, reps, events = fly(run, fixes)
    by_t = {s.time_us: s for s in sols}
    # THEN those fixes are skipped with the reason, the mode is prediction, and the filter recovers
    skipped = [r for f, r in reps if 60 * S <= f.time_us < 75 * S]
    assert all(r.outcome == FixOutcome.SKIPPED and "fix type" in r.reason for r in skipped)
    assert by_t[62 * S].mode == NavMode.PREDICTION
    assert by_t[80 * S].mode == NavMode.AIDED
    assert nav.rejected["gnss: fix type 1 below 3"] == len(skipped)
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 80 * S]).max() < 1.0


def test_nan_samples_and_bad_fixes_are_counted_and_harmless():
    # GIVEN NaN and infinite IMU samples and fixes with impossible values
    run = flight()
    imu = list(run.imu)
    for k in range(5000, 5050):
        imu[k] = dataclasses.replace(imu[k], gyro_b=(math.nan, 0.0, 0.0))
    for k in range(6000, 6010):
        imu[k] = dataclasses.replace(imu[k], accel_b=(0.0, math.inf, -9.8))
    fixes = list(run.fixes)
    fixes[300] = dataclasses.replace(fixes[300], lat_rad=math.nan)
    fixes[310] = dataclasses.replace(fixes[310], alt_m=1e7)
    fixes[320] = dataclasses.replace(fixes[320], vel_ne=(5000.0, 0.0))
    # WHEN the navigator flies it
    nav, sols, reps, _ = fly(run, fixes, imu)
    # THEN each is counted with its reason and the solution stays finite and accurate
    assert nav.rejected["imu: non-finite value"] == 60
    assert nav.rejected["gnss: non-finite value"] == 1
    assert nav.rejected["gnss: impossible position"] == 1
    assert nav.rejected["gnss: impossible velocity"] == 1
    assert all(math.isfinite(s.lat_rad) and math.isfinite(s.pos_sigma_m[0]) for s in sols)
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 30 * S]).max() < 1.0


def test_time_going_backwards_jumping_and_gaps_never_poison_the_state():
    # GIVEN IMU time that steps back for 5 samples, a 0.5 s gap, and a jump of an hour
    run = flight()
    imu = list(run.imu)
    for k in range(4000, 4005):
        imu[k] = dataclasses.replace(imu[k], time_us=imu[k].time_us - 2 * S)
    del imu[5000:5050]  # 0.5 s gap at 50 s
    jump = 3600 * S
    imu = imu[:9000] + [dataclasses.replace(s, time_us=s.time_us + jump) for s in imu[9000:]]
    fixes = [f if f.time_us < 90 * S else dataclasses.replace(f, time_us=f.time_us + jump) for f in run.fixes]
    # WHEN the navigator flies it
    nav, sols, reps, _ = fly(run, fixes, imu)
    # THEN each fault is counted and the solution stays finite, and accurate again after the jump
    assert nav.rejected["imu: time not increasing"] == 5
    assert nav.rejected["imu: gap (bridged)"] == 1
    assert nav.rejected["imu: time jump"] == 1
    assert all(math.isfinite(s.lat_rad) for s in sols)
    shifted_run = dataclasses.replace(run, truth_t=np.where(run.truth_t >= 90 * S, run.truth_t + jump,
                                                           run.truth_t))
    t, pe, _ = truthgen.errors(sols, shifted_run)
    assert horizontal(pe[(t > 30 * S) & (t < 90 * S)]).max() < 2.0
    assert horizontal(pe[t > jump + 100 * S]).max() < 1.0


def test_heading_from_the_magnetometer_at_rest():
    # GIVEN an IMU with a magnetometer, at rest facing north when the first fix comes
    whole = flight(mag=True)
    run = dataclasses.replace(whole, imu=whole.imu[:1000], fixes=[f for f in whole.fixes if f.time_us < 10 * S])
    declination = math.atan2(0.02, 0.22)  # of the generator's field
    nav, sols, reps, events = fly(run, cfg=config(align={"mag_declination_rad": declination}))
    # THEN it aligns before the vehicle moves, from the magnetometer, facing north
    assert "magnetometer" in events[0].text
    assert sols[0].time_us < 3 * S
    q = sols[0].quat_nb
    yaw = math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
    assert abs(yaw) < math.radians(2.0)
    # GIVEN also a few corrupt magnetometer samples while it levels (axes pinned at the count
    # limit, or zero)
    imu = list(run.imu)
    for k, bad in ((30, (-32.768, 0.2, 0.4)), (60, (0.0, 0.0, 0.0)), (90, (0.22, 32.767, 0.4))):
        imu[k] = dataclasses.replace(imu[k], mag_b=bad)
    _, sols2, _, _ = fly(run, imu=imu, cfg=config(align={"mag_declination_rad": declination}))
    # THEN the heading is the same to a hundredth of a degree (with the mean of the samples it
    # was 103 deg off)
    q2 = sols2[0].quat_nb
    yaw2 = math.atan2(2 * (q2[0] * q2[3] + q2[1] * q2[2]), 1 - 2 * (q2[2] ** 2 + q2[3] ** 2))
    assert abs(yaw2 - yaw) < math.radians(0.01)


@pytest.mark.parametrize("model,scheme", [("full", "cascade"), ("paper", "feedback"), ("paper", "cascade")])
def test_other_models_and_schemes_navigate(model, scheme):
    # GIVEN the paper model or the cascade scheme on the first 60 s
    run = truthgen.generate(duration_s=60.0, seed=3, gyro_bias=(0, 0, 0), accel_bias=(0.02, -0.02, 0.0))
    nav, sols, reps, _ = fly(run, cfg=config(model=model, scheme=scheme))
    t, pe, _ = truthgen.errors(sols, run)
    # THEN it navigates within a metre
    assert np.sqrt(np.mean(horizontal(pe[t > 20 * S]) ** 2)) < 1.0


@pytest.mark.parametrize("mapping,field", [({"model": "kalman"}, "model"), ({"gps": {"timeout_s": -1}}, "gps.timeout_s"),
                                           ({"imu": {"gyro_noise": "x"}}, "imu.gyro_noise"),
                                           ({"gate": {"nope": 1}}, "gate.nope"),
                                           ({"gate": {"downweight_prob": 0.99999}}, "gate.downweight_prob")])
def test_bad_configuration_names_the_field(mapping, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        FilterConfig.from_mapping(mapping)


def test_heading_from_the_receiver_at_rest_and_from_the_course_once_moving():
    run = flight()
    # GIVEN fixes that carry a (dual-antenna) heading: aligned at rest
    with_yaw = [dataclasses.replace(f, yaw_rad=float(run.truth[int(f.time_us // 10_000), 6])) for f in run.fixes]
    _, sols, _, events = fly(run, with_yaw)
    assert "receiver heading" in events[0].text and sols[0].time_us < 3 * S
    # GIVEN neither magnetometer nor receiver heading: aligned from the course once above
    # align.course_min_speed
    _, sols, _, events = fly(run)
    assert "GPS course" in events[0].text
    start = sols[0].time_us * 1e-6
    v = FilterConfig().align.course_min_speed
    assert 3.0 + v / 1.5 <= start < 3.0 + v / 1.5 + 0.5  # rest 3 s, then 1.5 m/s^2
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 30 * S]).max() < 1.0


def test_position_only_fixes_still_navigate():
    # GIVEN fixes without velocity (and so no course either: heading from the magnetometer)
    run = flight(mag=True)
    fixes = [dataclasses.replace(f, vel_ne=None, vel_d=None) for f in run.fixes]
    declination = math.atan2(0.02, 0.22)
    nav, sols, reps, _ = fly(run, fixes, cfg=config(align={"mag_declination_rad": declination}))
    t, pe, _ = truthgen.errors(sols, run)
    # THEN every fix is fused on position alone, with an empty velocity part in its report
    used = [r for _, r in reps if r.outcome != FixOutcome.USED_FOR_ALIGNMENT]
    assert all(r.outcome in (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED) for r in used)
    assert all(len(r.innovation) == 3 for r in used)
    assert np.sqrt(np.mean(horizontal(pe[t > 30 * S]) ** 2)) < 0.6


def test_joined_in_flight_with_a_fix_right_after_the_first_sample():
    # GIVEN the flight joined at 40 s, in straight motion: one IMU sample, then a moving fix
    run = flight()
    imu = [s for s in run.imu if s.time_us >= 40 * S]
    fixes = [f for f in run.fixes if f.time_us > imu[0].time_us]
    nav = Navigator(config())
    nav.add_imu(imu[0])
    # WHEN that fix comes (no levelling window: a single sample is no mean gyro rate)
    rep = nav.add_gnss(fixes[0])
    # THEN it aligns from the course, and navigates on as well as after a rest start
    assert rep.outcome == FixOutcome.USED_FOR_ALIGNMENT and "GPS course" in rep.reason
    assert nav.mode == NavMode.AIDED
    sols = []
    for m in truthgen.merged(dataclasses.replace(run, imu=imu[1:]), fixes[1:]):
        if isinstance(m, ImuSample):
            s = nav.add_imu(m)
            if s is not None:
                sols.append(s)
        else:
            nav.add_gnss(m)
    t, pe, _ = truthgen.errors(sols, run)
    assert np.sqrt(np.mean(horizontal(pe[t > 70 * S]) ** 2)) < 0.3


def test_a_3_s_dropout_in_flight_ends_in_a_reset_to_the_next_fix():
    # GIVEN no data at all (IMU and GPS, as when a telemetry link drops) from 60 s to 63 s,
    # while the vehicle flies on
    run = flight()
    imu = [s for s in run.imu if not 60 * S <= s.time_us < 63 * S]
    fixes = [f for f in run.fixes if not 60 * S <= f.time_us < 63 * S]
    # WHEN the navigator flies it
    nav, sols, reps, events = fly(run, fixes, imu)
    # THEN the gap is a time jump, and the first fix after it resets the INS to GPS instead of
    # being rejected for disagreeing with an INS that could not follow the vehicle
    assert nav.rejected["imu: time jump"] == 1
    first = next(r for f, r in reps if f.time_us >= 63 * S)
    assert first.outcome == FixOutcome.RESET and "time jump of 3.0 s" in first.reason
    assert [e.kind for e in events].count(EventKind.RESET) == 1
    assert all(r.outcome != FixOutcome.REJECTED for _, r in reps)
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 64 * S]).max() < 0.6  # 0.26 m without the dropout


def test_single_sample_imu_spikes_are_dropped_and_a_real_step_is_kept():
    # GIVEN the flight with a one-sample spike every 2 s from 20 s on: 20 rad/s on a gyro axis,
    # or 150 m/s^2 on an accelerometer axis (in range, but no vehicle does that in 10 ms)
    run = flight()
    imu = list(run.imu)
    spikes = list(range(2000, len(imu), 200))
    for n, k in enumerate(spikes):
        s = imu[k]
        if n % 2:
            imu[k] = dataclasses.replace(s, gyro_b=(s.gyro_b[0], s.gyro_b[1] + 20.0, s.gyro_b[2]))
        else:
            imu[k] = dataclasses.replace(s, accel_b=(s.accel_b[0] + 150.0, s.accel_b[1], s.accel_b[2]))
    # WHEN the navigator flies it
    nav, sols, reps, _ = fly(run, imu=imu)
    # THEN each spike is dropped and counted, and the flight is as accurate as without them
    assert nav.rejected["imu: spike"] == len(spikes)
    assert all(r.outcome != FixOutcome.REJECTED for _, r in reps)
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 30 * S]).max() < 1.0
    # GIVEN instead a step that lasts (the rate 12 rad/s higher from sample 5000 on)
    stepped = [s if k < 5000 else dataclasses.replace(s, gyro_b=(s.gyro_b[0], s.gyro_b[1], s.gyro_b[2] + 12.0))
               for k, s in enumerate(run.imu)]
    nav, _, _, _ = fly(run, imu=stepped)
    # THEN only its first sample is dropped: the second confirms the change
    assert nav.rejected["imu: spike"] == 1


def test_a_reset_after_rejections_also_relearns_the_attitude():
    # GIVEN a gyro 3 rad/s off for 50 ms at 30 s, let through (step limits off): a 0.15 rad
    # attitude error that makes the fixes fail the gate. (A one-sample 30 rad/s spike gives the
    # same error, but the samples show it bending: the curvature noise then widens the attitude
    # by 0.06 rad, and the fixes are taken without a reset.)
    run = flight()
    imu = list(run.imu)
    for k in range(3000, 3005):
        s = imu[k]
        imu[k] = dataclasses.replace(s, gyro_b=(s.gyro_b[0], s.gyro_b[1] + 3.0, s.gyro_b[2]))
    no_steps = {"max_rate_step_rad_s": 1000.0, "max_accel_step_m_s2": 10000.0}
    # WHEN the velocity, too, is rejected for gate.vel_reset_after_s (2 s) and the position
    # drifts away as the velocity says
    nav, sols, _, events = fly(run, imu=imu, cfg=config(imu=no_steps))
    # THEN the INS is reset to GPS then, not after 20 s, and is right again within seconds
    resets = [e for e in events if e.kind == EventKind.RESET]
    assert len(resets) == 1 and "velocity rejected for" in resets[0].text
    assert resets[0].time_us < 36 * S
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 40 * S]).max() < 1.0
    # WHEN only the position reset is left (vel_reset_after_s 1 h)
    nav, sols, _, _ = fly(run, imu=imu, cfg=config(imu=no_steps, gate={"vel_reset_after_s": 3600.0}))
    # THEN one reset after gate.reset_after_s puts it right for good: the reset doubts the
    # attitude too (with position alone reset, it took 3 resets and was 126 m RMS after 60 s)
    assert nav.resets == 1
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 60 * S]).max() < 1.0


def test_a_height_run_away_with_no_gps_vertical_velocity_is_reset_once_for_good():
    # GIVEN fixes without a vertical velocity (GPS_RAW_INT's), their height good to 0.1 m, and
    # 0.5 s of a 4 m/s^2 vertical force error at 30 s: 2 m/s of vertical velocity error, the
    # height rejected from then on while the horizontal velocity passes
    run = truthgen.generate(duration_s=150.0, seed=7, pos_sigma=0.1, alt_sigma=0.1, vel_sigma=0.03)
    fixes = [dataclasses.replace(f, vel_d=None) for f in run.fixes]
    imu = [s if not 3000 <= k < 3050 else dataclasses.replace(s, accel_b=(s.accel_b[0], s.accel_b[1],
                                                                        s.accel_b[2] + 4.0))
           for k, s in enumerate(run.imu)]
    # WHEN the navigator flies it
    nav, sols, reps, _ = fly(run, fixes, imu)
    # THEN the reset after gate.reset_after_s takes the height's drift over the rejected run out
    # of the vertical velocity too, and the height stays right (before: the velocity left as it
    # was, a reset every 20 s, 4 of them, 20-40 m off in between)
    assert nav.resets == 1
    t, pe, _ = truthgen.errors(sols, run)
    assert np.abs(pe[t > 55 * S, 2]).max() < 0.5


def test_a_force_error_that_locks_the_velocity_out_ends_in_a_reset_within_seconds():
    # GIVEN 0.5 s of a 5 m/s^2 force error at 30 s (an accelerometer clipping, say): 2.5 m/s of
    # velocity error, so that the GPS velocity fails the gate, and the position after it
    run = flight()
    imu = [s if not 3000 <= k < 3050 else dataclasses.replace(s, accel_b=(s.accel_b[0], s.accel_b[1] + 5.0,
                                                                        s.accel_b[2]))
           for k, s in enumerate(run.imu)]
    # WHEN the navigator flies it
    nav, sols, reps, _ = fly(run, imu=imu)
    # THEN once the velocity has been rejected for 2 s and the position for 2 s, drifting as the
    # velocity says, the INS is reset to GPS, and is right again by 40 s (before: 100 fixes
    # rejected, a reset after 20 s, 50 m of error after 40 s)
    assert nav.resets == 1 and sum(r.outcome == FixOutcome.REJECTED for _, r in reps) <= 12
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 40 * S]).max() < 1.0


def _velocity_3_east_from_60_to_90_s(run):
    """The run's fixes with their velocity 3 m/s off east from 60 s to 90 s, the positions right."""
    return [f if not 60 * S <= f.time_us < 90 * S else dataclasses.replace(f, vel_ne=(f.vel_ne[0], f.vel_ne[1] + 3.0))
            for f in run.fixes]


def test_a_receiver_velocity_that_is_wrong_is_ignored_not_reset_to():
    # GIVEN fixes whose velocity is 3 m/s off east from 60 s to 90 s (a receiver fault), the
    # positions right
    run = flight()
    fixes = _velocity_3_east_from_60_to_90_s(run)
    # WHEN the navigator flies it with the spoofing tests off (the glitch policy alone)
    nav, sols, reps, _ = fly(run, fixes, cfg=config(spoof={"enabled": False}))
    # THEN the velocity is rejected and the positions fused: no reset to the wrong velocity
    bad = [r for f, r in reps if 61 * S <= f.time_us < 90 * S]
    assert all("velocity rejected" in r.reason and r.outcome != FixOutcome.REJECTED for r in bad)
    assert nav.resets == 0
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 30 * S]).max() < 1.5


def test_a_receiver_velocity_that_is_wrong_narrows_the_spoofing_refusal_to_the_velocity():
    # GIVEN the same fixes, their velocity 3 m/s off east from 60 s to 90 s
    run = flight()
    fixes = _velocity_3_east_from_60_to_90_s(run)
    # WHEN the navigator flies it with the spoofing tests on
    nav, sols, reps, events = fly(run, fixes, cfg=config(spoof={"enabled": True}))
    # THEN the spoofing tests refuse the fixes at first (a drag starts the same way), and once
    # the positions have stayed with the INS for recover_s (5 s) while the velocity would have
    # moved them 15 m, only the velocity is refused: the positions are fused to the fault's end,
    # no reset to the wrong velocity
    bad = [r for f, r in reps if 66 * S <= f.time_us < 90 * S]
    assert all("velocity rejected" in r.reason and r.outcome != FixOutcome.REJECTED for r in bad)
    assert sum(r.outcome == FixOutcome.REJECTED for f, r in reps) <= 30  # at most 6 s of 5 Hz fixes
    assert EventKind.SPOOFING_END in [e.kind for e in events]
    assert nav.resets == 0
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 30 * S]).max() < 1.5


def test_a_glitch_in_gps_position_and_velocity_together_is_ridden_out_not_reset_to():
    # GIVEN 10 s of fixes 30 m off north with their velocity 3 m/s off north as well
    run = flight()
    fixes = [f if not 60 * S <= f.time_us < 70 * S else
             dataclasses.replace(shifted(f, 30.0), vel_ne=(f.vel_ne[0] + 3.0, f.vel_ne[1])) for f in run.fixes]
    # WHEN the navigator flies it
    nav, sols, reps, _ = fly(run, fixes)
    # THEN both are rejected for the whole glitch: the position disagreement stays steady, which
    # is the GPS jumping, not the INS drifting, so there is no reset into the glitch
    assert nav.resets == 0
    assert all(r.outcome == FixOutcome.REJECTED for f, r in reps if 60 * S <= f.time_us < 70 * S)
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 30 * S]).max() < 2.0


def test_an_imu_in_the_wrong_units_is_reported_not_only_reset_away():
    # GIVEN the flight with its specific force given in g instead of m/s^2 (a unit slip)
    run = flight()
    imu = [dataclasses.replace(s, accel_b=tuple(a / 9.80665 for a in s.accel_b)) for s in run.imu]
    # WHEN the navigator flies it
    nav, sols, reps, events = fly(run, imu=imu)
    # THEN the resets that keep it near GPS are seen for what they are: an INS_SUSPECT event
    suspect = [e for e in events if e.kind == EventKind.INS_SUSPECT]
    assert nav.resets >= 3 and suspect and suspect[0].text == "3 INS resets in 60 s: IMU data suspect"
    assert nav.status().ins_suspect  # and so does the status (ESTIMATOR_STATUS: ACCEL_ERROR)
    assert len(suspect.pop(0).text.encode()) <= 50  # it fits a STATUSTEXT
    # and the nominal flight has none, nor one with three 3 s dropouts in 60 s (three resets,
    # but after time jumps: the data stopped, the IMU is not to blame)
    def gap(t):
        return any(a * S <= t < (a + 3) * S for a in (40, 60, 80))

    nav, _, _, events = fly(run, [f for f in run.fixes if not gap(f.time_us)],
                            [s for s in run.imu if not gap(s.time_us)])
    assert nav.resets == 3 and not [e for e in events if e.kind == EventKind.INS_SUSPECT]
    assert not nav.status().ins_suspect
    nav, _, _, events = fly(run)
    assert not [e for e in events if e.kind == EventKind.INS_SUSPECT] and not nav.status().ins_suspect


def test_a_10_s_dropout_in_a_turn_relearns_the_heading_from_the_course():
    # GIVEN no data from 63 s to 73 s while the vehicle turns through about 77 degrees
    run = flight()
    i0, i1 = np.searchsorted(run.truth_t, [63 * S, 73 * S])
    turned = math.degrees(abs(run.truth[i1, 6] - run.truth[i0, 6]))
    assert turned > 60.0
    imu = [s for s in run.imu if not 63 * S <= s.time_us < 73 * S]
    fixes = [f for f in run.fixes if not 63 * S <= f.time_us < 73 * S]
    # WHEN the navigator flies it
    nav, sols, reps, events = fly(run, fixes, imu)
    # THEN the first fix after the jump resets the INS and takes the heading from the course,
    # and the fixes after it are fused, not rejected into more resets
    first = next(r for f, r in reps if f.time_us >= 73 * S)
    assert first.outcome == FixOutcome.RESET and "heading from the GPS course" in first.reason
    assert nav.resets == 1
    assert sum(r.outcome == FixOutcome.REJECTED for f, r in reps if f.time_us >= 73 * S) == 0
    after = next(s for s in sols if s.time_us > first.time_us)
    yaw_true = run.truth[np.searchsorted(run.truth_t, after.time_us), 6]
    assert abs(wrap_pi(quat_to_euler(after.quat_nb)[2] - yaw_true)) < math.radians(10.0)  # 77 deg kept before
    t, pe, _ = truthgen.errors(sols, run)
    assert horizontal(pe[t > 80 * S]).max() < 1.0


def test_a_single_no_fix_report_does_not_end_aiding():
    # GIVEN one fix of type 0 (no GPS) in the middle of good ones
    run = flight()
    k = next(i for i, f in enumerate(run.fixes) if f.time_us >= 60 * S)
    fixes = list(run.fixes)
    fixes[k] = dataclasses.replace(fixes[k], fix_type=0)
    # WHEN the navigator flies it
    nav, sols, reps, events = fly(run, fixes)
    # THEN that report is skipped and counted, but the mode stays aided and no GPS loss is told
    assert nav.rejected["gnss: fix type 0 below 3"] == 1
    assert all(s.mode == NavMode.AIDED for s in sols if 59 * S <= s.time_us <= 62 * S)
    assert EventKind.GPS_LOST not in [e.kind for e in events]




def test_the_magnetic_declination_comes_from_the_world_magnetic_model_once_the_date_is_known():
    # GIVEN a resting start with a magnetometer (truthgen's field has no declination)
    run = flight(mag=True)
    # WHEN the navigator is told the date, and when it is not
    nav_d, sols_d, _, ev_d = fly(run, date=2026.96)
    nav_u, sols_u, _, ev_u = fly(run)
    # THEN with the date the heading from the magnetometer adds the model's declination at the
    # first fix (about 5 deg east at 45 N 20 E in 2026) and says so; without it the setting (0)
    (text,) = [e.text for e in ev_d if "declination" in e.text]  # said once, in the alignment's event
    assert text.startswith("aligned: levelled, heading from magnetometer")
    deg = float(text.rpartition("declination ")[2].split()[0])
    assert text.endswith(" deg (WMM)") and 4.0 < deg < 7.0
    yaw_d, yaw_u = (quat_to_euler(s[0].quat_nb)[2] for s in (sols_d, sols_u))
    assert math.degrees(wrap_pi(yaw_d - yaw_u)) == pytest.approx(deg, abs=0.05)
    assert not any("declination" in e.text for e in ev_u)



def _bridged(gyro_after, accel_after=(0.0, 0.0, -9.80665), cfg=None, gap=True):
    """A navigator at rest facing north and its covariance's diagonal after a bridged 0.2 s IMU
    gap (to 1.19 s) ended by a sample of ``gyro_after`` and ``accel_after`` (``gap`` False: the
    samples at rest go on through it)."""
    nav = Navigator(cfg or config())
    nav.initialize(0, 0.7, 0.2, 100.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    for k in range(100 if gap else 119):
        nav.add_imu(ImuSample(k * 10_000, (0.0, 0.0, 0.0), (0.0, 0.0, -9.80665)))
    nav.add_imu(ImuSample(1_190_000, gyro_after, accel_after))
    return nav, nav.kf.P.diagonal()


def test_a_bridged_gap_adds_what_the_line_across_it_may_miss():
    # GIVEN a gap of 0.2 s at rest, ended by a sample that rolls at 1 rad/s and is 4 m/s^2 lighter,
    # and the same gap ended by a sample at rest
    nav, after = _bridged((1.0, 0.0, 0.0), (0.0, 0.0, -5.80665))
    _, still = _bridged((0.0, 0.0, 0.0))
    # THEN it is bridged, and the roll the line across it may have missed (1 rad/s x 0.1 s each
    # way) is in the attitude's variance as one sigma, and the force's in the vertical velocity
    assert nav.rejected["imu: gap (bridged)"] == 1
    assert after[6] - still[6] == pytest.approx(0.1 ** 2, rel=0.02)
    assert after[5] - still[5] == pytest.approx(0.4 ** 2, rel=0.02)
    # (carried from the gap's middle: a velocity error from it has a position error with it)
    assert after[2] - still[2] == pytest.approx((0.4 * 0.1) ** 2, rel=0.02)
    # AND a gap whose ends agree at rest leaves the attitude and velocity variance about as the
    # samples through it would have (one covariance step of 0.2 s instead of four of 50 ms)
    _, through = _bridged((0.0, 0.0, 0.0), gap=False)
    assert (still[3:9] < 1.1 * through[3:9]).all()


def test_a_bridged_gap_between_two_samples_of_a_turn_allows_for_its_peak():
    # GIVEN a gap whose ends both pitch at 1 rad/s (a manoeuvre's flanks: it may have peaked
    # between them), against one at rest
    nav = Navigator(config())
    nav.initialize(0, 0.7, 0.2, 100.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    for k in range(99):
        nav.add_imu(ImuSample(k * 10_000, (0.0, 0.0, 0.0), (0.0, 0.0, -9.80665)))
    nav.add_imu(ImuSample(990_000, (0.0, 1.0, 0.0), (0.0, 0.0, -9.80665)))
    nav.add_imu(ImuSample(1_190_000, (0.0, 1.0, 0.0), (0.0, 0.0, -9.80665)))
    _, still = _bridged((0.0, 0.0, 0.0))
    # THEN the pitch may be off by up to the ends' rate times half the gap: 0.1 rad, one sigma
    # (the 10 ms of turning before the gap adds its own little)
    assert nav.kf.P[7, 7] - still[7] == pytest.approx(0.1 ** 2, rel=0.05)


def test_no_fix_of_a_time_before_a_bridged_gap_is_compared_across_its_noise():
    # GIVEN the bridged roll above with fixes 0.1 s late, and a fix of 0.1 s before the gap's
    # end, where the INS was
    nav, _ = _bridged((1.0, 0.0, 0.0), cfg=config(gps={"latency_s": 0.1}))
    ins = nav.ins
    fix = GnssFix(1_190_000, 3, ins.lat, ins.lon, ins.alt, (0.0, 0.0), None, 0.5, 1.0, 0.1, 12)
    # THEN it is left out and counted (the bridge's error then is not the error now carried back)
    assert nav.add_gnss(fix).outcome == FixOutcome.SKIPPED
    assert nav.rejected["gnss: of a time before a bridged IMU gap"] == 1
    # AND a fix of a time after the gap is used
    for k in range(1, 22):
        nav.add_imu(ImuSample(1_190_000 + k * 10_000, (0.0, 0.0, 0.0), (0.0, 0.0, -9.80665)))
    assert nav.add_gnss(dataclasses.replace(fix, time_us=1_400_000)).outcome != FixOutcome.SKIPPED
    # AND where the gap's ends agree, nothing is left out
    nav, _ = _bridged((0.0, 0.0, 0.0), cfg=config(gps={"latency_s": 0.1}))
    assert nav.add_gnss(fix).outcome != FixOutcome.SKIPPED


def test_a_reset_puts_the_ins_where_the_late_fix_says_it_is_now():
    # GIVEN an INS at rest, fixes 0.2 s late, a time jump (the next fix resets the INS), and a
    # fix after it of a vehicle going north at 2 m/s, stamped at the IMU's time
    nav = Navigator(config(gps={"latency_s": 0.2}))
    nav.initialize(0, 0.7, 0.2, 100.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    rest = ((0.0, 0.0, 0.0), (0.0, 0.0, -9.80665))
    for k in range(100):
        nav.add_imu(ImuSample(k * 10_000, *rest))
    for k in range(20):
        nav.add_imu(ImuSample(5 * S + k * 10_000, *rest))
    t = 5 * S + 190_000
    fix = GnssFix(t, 3, 0.7, 0.2, 100.0, (2.0, 0.0), None, 0.05, 0.1, 0.05, 12)
    # WHEN it resets the INS
    assert nav.add_gnss(fix).outcome == FixOutcome.RESET
    # THEN the INS goes north at 2 m/s from where the fix was 0.2 s ago: 0.4 m north of it now
    # (the fix's place, 0.4 m behind, made the next fixes disagree by that)
    r_n, _ = nav.ins.radii
    north = (nav.ins.lat - 0.7) * (r_n + nav.ins.alt)
    assert nav.ins.vn == pytest.approx(2.0, abs=1e-6)
    assert north == pytest.approx(0.4, abs=0.01)


def _reset_at_rest_after_a_jump(fix_speed_m_s):
    """An INS initialised 20 deg off in pitch on an IMU at rest and level, a 5 s time jump, 0.6 s
    more at rest (the still window is 0.5 s), then the fix that resets it: its pitch and velocity."""
    nav = Navigator(config())
    nav.initialize(0, 0.7, 0.2, 100.0, (0.0, 0.0, 0.0), tuple(euler_to_quat(0.0, math.radians(20.0), 0.0)))
    rest = ((0.0, 0.0, 0.0), (0.0, 0.0, -9.80665))
    for k in range(100):
        nav.add_imu(ImuSample(k * 10_000, *rest))
    for k in range(60):
        nav.add_imu(ImuSample(6 * S + k * 10_000, *rest))
    fix = GnssFix(6 * S + 590_000, 3, 0.7, 0.2, 100.0, (fix_speed_m_s, 0.0), None, 0.05, 0.1, 0.05, 12)
    assert nav.add_gnss(fix).outcome == FixOutcome.RESET
    return math.degrees(quat_to_euler(nav.ins.quat_nb)[1]), np.array(nav.ins.vel_n)


def test_a_reset_at_rest_levels_the_ins_from_its_accelerometers():
    # GIVEN an INS whose pitch went 20 deg wrong (a crash's bounces, sampled at 25 Hz, left
    # ArduPilot SITL 00000113 so on the ground), reset while the IMU and the fix say it is at rest
    pitch, vel = _reset_at_rest_after_a_jump(0.0)
    # THEN roll and pitch come from the mean force, as at alignment, and the velocity the INS
    # gained from the tilt meanwhile is taken out in all three axes (it was reset to the fix's
    # difference of 0.2 s ago, and kept its vertical one: three resets in 5 s)
    assert abs(pitch) < 0.01 and np.abs(vel).max() < 1e-6
    # WHEN the fix says it moves (an IMU cannot tell a steady cruise from rest)
    pitch, _ = _reset_at_rest_after_a_jump(2.0)
    # THEN the attitude is left to the fixes that follow
    assert pitch == pytest.approx(20.0, abs=0.01)
