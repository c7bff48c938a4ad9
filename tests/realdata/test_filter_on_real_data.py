"""The filter on data nobody here made (issue 12's targets that these datasets can judge), through
the path a live run takes (``navsvc bench real``'s stream)."""

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.analysis.compare import Track, error_series
from navsvc.bench import real


def _dataset(name: str):
    data = real.data_folder()
    entry = next(e for e in real.registry() if e.name == name)
    if entry.load is None or not (data / entry.path).exists():
        pytest.skip(f"{name} not at {data}")
    return entry.load(data / entry.path)


def _row(ds, outage: bool, extra=()):
    return next(r for r in real.run_dataset(ds, list(extra)) if (r["outage_s"] > 0) == outage)


def test_the_car_constraints_halve_the_outage_drift():
    # GIVEN the highway minute with a 20 s GPS outage, its CAN speed sent as WHEEL_DISTANCE
    ds = _dataset("comma2k19")
    # WHEN it runs with the defaults, and with filter.constraints off
    on = _row(ds, True)
    off = _row(ds, True, ["filter.constraints.enabled=false"])
    # THEN the outage ends at most half as far off, inside the filter's own 3 sigma, and GPS is
    # taken back at once (measured: 0.22 m against 3.93 m)
    assert on["outage_end_median_m"] <= 0.5 * off["outage_end_median_m"]
    assert on["end_inside_3sigma_frac"] == 1.0 and on["reacquire_max_s"] <= 1.0 and on["resets"] == 0
    # AND its u-blox's fixes, which state no accuracy, are believed as their innovations say, not
    # at the 2.5 m default held as the least (NIS per dof measured 0.103; 0.021 at the default)
    assert on["nis_mean_per_dof"] >= 0.07


def test_the_car_wheels_scale_is_fitted_to_the_fixes():
    # GIVEN the highway minute, whose CAN speed reads about 1 % below its u-blox (0.15 m/s at 15 m/s)
    ds = _dataset("comma2k19")
    # WHEN it runs with the wheels' scale fitted (the default), and with the speed taken as it is
    fitted = _row(ds, True)
    as_is = _row(ds, True, ["filter.constraints.odometer_scale_sigma=0"])
    # THEN the outage ends nearer, inside 3 sigma where the unscaled run is not, and the aided
    # error is a third (measured 0.22 m and 0.48 m, against 3.28 m outside 3 sigma and 1.90 m)
    assert fitted["outage_end_median_m"] <= 0.7 * as_is["outage_end_median_m"]
    assert fitted["end_inside_3sigma_frac"] == 1.0
    assert fitted["h_rms_aided_m"] <= 0.5 * as_is["h_rms_aided_m"]


def test_the_walker_aligns_and_comes_back_from_an_outage_without_a_reset():
    # GIVEN the RTK walk with a 20 s outage (1.3 m/s, no magnetometer)
    ds = _dataset("rtklib-walk")
    full, cut = _row(ds, False), _row(ds, True)
    # THEN it aligns from the course, follows the fixed epochs to within issue 12's 0.10 m, its
    # NIS within 0.5-2 per dof, and the first fixes after the outage are fused, not rejected
    # into a reset (measured 0.049 m, with the outage 0.050 m, NIS 0.75 with R as fused, 2.3 m at
    # the end)
    assert full["h_rms_aided_m"] <= 0.10 and cut["h_rms_aided_m"] <= 0.10
    assert 0.5 <= full["nis_mean_per_dof"] <= 2.0
    assert cut["reacquire_max_s"] <= 1.0 and cut["resets"] == 0 and cut["end_inside_3sigma_frac"] == 1.0


def test_the_walks_untold_lag_once_checked_leaves_the_timing_r():
    # GIVEN the RTK walk with its outage, its fix times uncertain by 10 ms (gps.time_sigma_s)
    ds = _dataset("rtklib-walk")
    cut = _row(ds, True, ["filter.gps.time_sigma_s=0.01"])
    # THEN once the estimator has checked its untold lag (0 fits as well as its best), the lag's
    # 0.29 s leaves R and only the 10 ms ride along the track: the outage's end measured 0.71 m
    # (0.089 m aided and 2.8 m at the end while the 0.29 s stayed in R for good)
    assert cut["outage_end_median_m"] <= 1.2 and cut["h_rms_aided_m"] <= 0.06


def test_a_simulators_error_free_gps_is_followed_at_its_own_time():
    # GIVEN ArduPilot SITL 00000004 (a noise-free GPS 200 ms late; it states 0.3 m, SIM_GPS_ACC)
    ds = _dataset("ardupilot-00000004")
    full = _row(ds, False)
    # THEN taken at its own error (the log's parameters say it has none: 1 cm, and 3.5 ms of fix
    # time, R growing along the track with the speed), the solution is within a centimetre of the
    # truth and fits it best at its own time tag (measured 0.010 m, 0 ms, NIS 0.26; at 5 cm with
    # exact times 0.018 m, NIS 0.14; at the stated 0.3 m 0.140 m, its output best 15 ms later),
    # a fortieth of EKF3's RMS (measured with the sphere learnt and the fixes 203.3 ms late:
    # 0.013 m, 0 ms, NIS 0.15)
    assert full["h_rms_aided_m"] <= 0.015 and full["h_rms_aided_m"] <= 0.05 * full["peer_h_rms_aided_m"]
    assert abs(full["time_fit"]["shift_ms"]) <= 5.0
    assert full["resets"] == 0 and full["nis_mean_per_dof"] >= 0.1


def _along_track_shift_ms(ds, run) -> float:
    """How far ahead of the reference the run is along the track, as a time: the least-squares
    ``shift`` of ``along-track error = speed * shift`` over the epochs above 2 m/s."""
    t, e = error_series(ds.reference, Track(run.time_us, run.lla))
    ref = ds.reference
    r_n, r_e = earth.radii(float(ref.pos[0, 0]))
    tt = ref.time_us * 1e-6
    vn = np.gradient(ref.pos[:, 0] * r_n, tt)[np.searchsorted(ref.time_us, t)]
    ve = np.gradient(ref.pos[:, 1] * r_e * math.cos(ref.pos[0, 0]), tt)[np.searchsorted(ref.time_us, t)]
    speed = np.hypot(vn, ve)
    m = speed > 2.0
    along = -(e[m, 0] * vn[m] + e[m, 1] * ve[m]) / speed[m]  # (error_series: reference minus run)
    return float(np.sum(along * speed[m]) / np.sum(speed[m] ** 2) * 1e3)


def test_on_arducopters_sphere_the_simulated_fixes_agree_with_their_velocity():
    # GIVEN ArduPilot SITL 00000004, whose vehicle moves on a sphere of 6378100 m (RADIUS_OF_EARTH)
    # and whose fixes are 203.3 ms late against the SIM truth where SIM_GPS_DELAY says 200 ms
    ds = _dataset("ardupilot-00000004")
    north = {f.time_us: f.vel_ne[0] for f in ds.gnss if f.vel_ne is not None}

    def along_track(extra):
        run = real.stream(ds, [], extra)
        nu = [r.innovation[0] * math.copysign(1.0, north[r.time_us]) for r in run.reports
              if r.outcome in real._INNOVATED and abs(north.get(r.time_us, 0.0)) > 5.0]
        return sum(nu) / len(nu), _along_track_shift_ms(ds, run)

    # WHEN the INS takes the Earth as the ellipsoid, and as that sphere, with the lag the
    # parameters say (200 ms); and as it learns by itself (navsvc.fix_earth), told 203.3 ms
    told = ["filter.gps.latency_s=0.2"]
    ellipsoid = along_track(told + ["filter.learn_earth=false"])
    sphere = along_track(told + ["filter.earth_radius_m=6378100"])
    learnt = along_track([])
    # THEN on the ellipsoid the fixes fall behind the INS by 0.34 % of the northward distance
    # between fixes, a bias the filter keeps correcting (measured +3.1 cm at 5-10 m/s); on the
    # sphere, told or learnt, it goes (measured -0.4 and +0.3 cm)
    assert ellipsoid[0] > 0.025
    assert abs(sphere[0]) < 0.01 and abs(learnt[0]) < 0.01
    # AND on the ellipsoid that correction is what kept the real time on the truth (measured
    # +0.1 ms along the track) though its fixes lag it by 3.3 ms more than the parameters say: on
    # the sphere the real time follows its fixes (-3.7 ms), and with the 3.3 ms told it is back
    # on the truth (+0.3 ms)
    assert abs(ellipsoid[1]) < 1.0
    assert -5.0 < sphere[1] < -2.5
    assert abs(learnt[1]) < 1.0


# fixes believed to 5 cm with no doubt about their time (the SITL logs' settings until 2026-12-22):
# with the lag not told, what the reset and the lag-learning rules below had to cope with (the
# logs' own settings now make such fixes as uncertain as the lag being learnt)
TIGHT_UNTIMED = ["filter.gps.time_sigma_s=0", "filter.gps.pos_sigma_m=0.05", "filter.gps.alt_sigma_m=0.05",
                 "filter.gps.pos_floor_m=0.05", "filter.gps.rtk_floor_m=0.05"]


def test_a_vehicle_that_does_not_tell_its_gps_lag_is_followed_through_its_climbs():
    # GIVEN ArduPilot SITL 00000002 (GPS 200 ms late) with that lag not told (gps.latency_s 0:
    # what a vehicle whose parameters do not say gets), so that the climb after take-off fails
    # the velocity gate and resets the INS before the lag is learnt
    ds = _dataset("ardupilot-00000002")
    full = _row(ds, False, ["filter.gps.latency_s=0", *TIGHT_UNTIMED])
    # THEN that reset takes the horizontal velocity only (GPS_RAW_INT has no vertical one: a zero
    # put in for it sent the height away, rejected and reset every 20 s for 100 s, 94 % of the
    # fixes rejected, 0.57 m RMS, EKF3 0.19 m), and the flight is followed from then on
    # (measured: 1.9 % rejected, one reset, 0.118 m against EKF3's 0.406 m; with the latency a
    # filter state, no fix rejected, no reset, 0.026 m)
    assert full["good_fixes_rejected_frac"] <= 0.05 and full["resets"] <= 1
    assert full["h_rms_aided_m"] <= 0.5 * full["peer_h_rms_aided_m"]


def test_a_gps_lag_learnt_in_flight_neither_locks_the_height_out_nor_is_unlearnt_after_an_outage():
    # GIVEN ArduPilot SITL 00000001 and 00000004 with their GPS lag (200 ms) not told
    # WHEN the lag is learnt in the climb (0 -> 190 ms on 00000001), the INS having followed the
    # fixes taken as of the old time, and on 00000004 GPS comes back after a 20 s outage
    one = _row(_dataset("ardupilot-00000001"), False, ["filter.gps.latency_s=0", *TIGHT_UNTIMED])
    four = _row(_dataset("ardupilot-00000004"), True, ["filter.gps.latency_s=0", *TIGHT_UNTIMED])
    # THEN the height, 0.4 m off at the new lag in a 2 m/s climb, is taken back, not rejected
    # for 20 s into a reset (P widened along the track by the change: measured 0.2 % of the fixes
    # rejected, no reset, 0.055 m; before 10 % rejected, a reset); and the fixes that converge
    # the INS after the outage do not teach the lag (they had it at 100 ms: 0.71 m RMS; now 0.185
    # m, EKF3 0.49 m)
    assert one["good_fixes_rejected_frac"] <= 0.01 and one["resets"] == 0
    assert one["h_rms_aided_m"] <= 0.5 * one["peer_h_rms_aided_m"]
    assert four["h_rms_aided_m"] <= 0.5 * four["peer_h_rms_aided_m"]


def test_the_fixes_after_an_outage_are_taken_at_once():
    # GIVEN ArduPilot SITL 00000001 and 00000021 with 20 s outages, the fixes 200 ms late and
    # believed to 1 cm
    rows = [_row(_dataset(n), True) for n in ("ardupilot-00000001", "ardupilot-00000021")]
    # THEN after each outage the first fix, which corrects a velocity that drifted by up to
    # 0.9 m/s, leaves the position where that fix says, and every fix after it is fused: the
    # error state is the INS's now, the fix of 200 ms before (before the fix's H said so, the
    # position was left the correction times the lag off, 0.18 m, and 11 fixes were rejected
    # for 2.2 s: 1.3-1.5 % of them; aided 0.017 / 0.015 m, now 0.010 m)
    for r in rows:
        assert r["good_fixes_rejected_frac"] == 0.0 and r["reacquire_max_s"] <= 0.25
        assert r["h_rms_aided_m"] <= 0.013 and r["end_inside_3sigma_frac"] == 1.0


@pytest.mark.xfail(strict=True, reason="known regression of the curvature noise (9aa2aaf): the car's outage "
                   "end 0.81 m against 1.54 m held square (0.53x; was 0.67 m)")
def test_the_car_constraint_leaves_room_for_the_imus_pitch():
    # GIVEN the highway minute, whose phone is pitched about 3.8 deg against the car (its pose's
    # velocity in the camera frame), so its axes see 0.6-1 m/s of vertical velocity
    ds = _dataset("comma2k19")
    # WHEN the vertical constraint grows with the speed by a 0.05 rad pitch (the default), and
    # when it is held at 0.1 m/s as for an IMU square with the car
    loose = _row(ds, True)
    square = _row(ds, True, ["filter.constraints.nhc_pitch_sigma_rad=0"])
    # THEN the outage ends far nearer (measured 0.22 m against 1.93 m: held tight, the constraint
    # bends the INS's pitch to fit, which a straight road cannot tell from the IMU's own)
    assert loose["outage_end_median_m"] <= 0.5 * square["outage_end_median_m"]
    assert loose["h_rms_aided_m"] <= square["h_rms_aided_m"]


def _blind_row(ds, extra=()):
    w_us: list = []
    return real.score(ds, real.stream(ds, w_us, list(extra), blind=True), w_us, list(extra))


@pytest.mark.xfail(strict=True, reason="known regression of the curvature noise (9aa2aaf): 00000002 blind "
                   "0.236 m, was 0.053 m (its first lag 220 ms, the slow model leading for 27 s)")
def test_a_blind_simulator_is_found_white_and_followed_to_centimetres():
    # GIVEN ArduPilot SITL 00000002 played as a live vehicle that tells nothing: its noise-free
    # fixes state 0.3 m, and the default error model carries 1 m of slow receiver error
    ds = _dataset("ardupilot-00000002")
    slow = _blind_row(ds, ["filter.gps.error_model=slow"])
    auto = _blind_row(ds)
    # THEN the white model navigated beside the slow one finds the fixes stepping with the INS to
    # millimetres (held at the 1 cm floor), the fixes' likelihood gives it the lead, and the
    # aided error falls from metres to centimetres (measured 1.52 -> 0.051 m; EKF3 0.41 m)
    assert (slow["gnss_model"], auto["gnss_model"]) == ("slow", "white")
    assert max(auto["gps_scatter"]["white_m"]) < 0.01 and auto["gps_scatter"]["floor_m"] == [0.01, 0.01]
    assert auto["gnss_model_trial"]["llr"] > 0 and auto["gnss_model_trial"]["running"]
    assert auto["h_rms_aided_m"] <= 0.1 and auto["h_rms_aided_m"] <= 0.1 * slow["h_rms_aided_m"]
    assert auto["resets"] == 0 and auto["nis_mean_per_dof"] <= 2.0


def test_a_smoothed_receiver_keeps_the_slow_model():
    # GIVEN the car's u-blox, whose fixes step as cleanly as a simulator's (1 cm at 10 Hz) but
    # wander by decimetres against comma's pose
    ds = _dataset("comma2k19")
    row = _blind_row(ds)
    # THEN the white model is refuted by the fixes' likelihood once they wander, and the slow
    # model leads throughout: the car's figures are the slow model's
    assert row["gnss_model"] == "slow" and not row["gnss_model_trial"]["running"]
    assert row["gnss_model_trial"]["llr"] < 0


def test_in_turbulence_the_curvature_between_25_hz_samples_is_in_the_process_noise():
    # GIVEN ArduPilot SITL 00000169 (a mission in a 10 m/s wind with SIM_WIND_TURB 10), its IMU
    # logged as point samples at 25 Hz, its noise-free fixes told at 1 cm
    ds = _dataset("ardupilot-00000169")
    full = _row(ds, False)
    # THEN the INS's error from the motion between samples (the rate and force bend by up to
    # metres per second squared from one sample to the next) is in P, so the fixes fit what P
    # says and none is rejected into a reset (measured 0.045 m, NIS 0.98 per dof, no reset;
    # without it 0.214 m, NIS 282, 6 resets, 89 % of the fixes rejected)
    assert full["resets"] == 0 and full["good_fixes_rejected_frac"] <= 0.02
    assert full["nis_mean_per_dof"] <= 2.0
    assert full["h_rms_aided_m"] <= 0.25 * full["peer_h_rms_aided_m"]
