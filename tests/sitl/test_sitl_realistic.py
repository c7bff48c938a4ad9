"""The realistic errors (sitl/realistic.py): each does what the README says, and is logged with the truth."""

import numpy as np
import pytest
import refnav

from navsvc.types import GnssFix, ImuSample
from sitl.emitter import START_US, Emitter
from sitl.scenario import load_scenario

G0 = 9.80665


def _em(name="survey", seed=2, **over):
    return Emitter(load_scenario(name, {"duration_s": 20.0, **over}), seed=seed)


def test_switching_nothing_on_keeps_the_legacy_numbers():
    # GIVEN the legacy survey, and the same with the realistic fields at their defaults, written out
    plain = list(_em().frames())
    spelled = list(_em(**{"imu.vibration": "none", "imu.misalignment_deg": 0.0, "gnss.fix_mix": "none",
                          "gnss.multipath_per_h": 0.0}).frames())
    # THEN the bytes are the same
    assert plain == spelled


def test_a_vibration_line_above_nyquist_folds_into_the_band():
    # GIVEN a plane at 200 Hz IMU: its 120 Hz prop line folds to 80 Hz, and its 240 Hz harmonic to 40 Hz
    em = _em(**{"imu.vibration": "plane", "imu.vibration_scale": 1.0})
    err = em.imu.errors.extra["vibration_accel_m_s2"][:, 2]
    spec = np.abs(np.fft.rfft(err - err.mean()))
    f = np.fft.rfftfreq(len(err), 1 / 200.0)
    low = f < 60.0
    # THEN the strongest line of the sampled vibration is the prop's alias, the strongest below 60 Hz the harmonic's
    assert f[np.argmax(spec)] == pytest.approx(80.0, abs=0.2)
    assert f[low][np.argmax(spec[low])] == pytest.approx(40.0, abs=0.2)
    assert spec[low].max() > 10 * np.median(spec)


def test_readings_clip_at_the_sensor_range():
    # GIVEN a vibration far beyond +-2 g
    em = _em(**{"imu.vibration": "plane", "imu.vibration_scale": 10.0, "imu.accel_range_g": 2.0})
    # THEN no reading exceeds the range, and the clipped samples are logged
    assert np.abs(em.imu.accel_b).max() <= 2 * G0 + 1e-9
    assert em.imu.errors.extra["clipped"].sum() > 100


def test_repeated_and_dropped_samples_and_jitter():
    em = _em(**{"imu.repeat_pct": 30.0, "imu.drop_pct": 5.0, "imu.time_jitter_us": 400.0})
    imu = [s for s in em.samples() if isinstance(s, ImuSample)]
    n = 20 * 200 + 1
    # THEN about 5 % never arrive, about 30 % of the rest repeat the one before, stamps are off by < 1/3 period
    assert 0.03 * n < n - len(imu) < 0.07 * n
    same = sum(a.gyro_b == b.gyro_b and a.accel_b == b.accel_b for a, b in zip(imu, imu[1:]))
    assert 0.25 * len(imu) < same < 0.35 * len(imu)
    off = [(s.time_us - START_US) % 5000 for s in imu]
    off = [o if o < 2500 else o - 5000 for o in off]
    assert max(map(abs, off)) <= 5000 // 3 and np.std(off) == pytest.approx(400, rel=0.15)


def test_a_jittered_first_stamp_stays_after_boot_and_every_frame_packs():
    # GIVEN a jitter larger than the run's 1 ms start after boot (realistic-plane's was, and its
    # first RAW_IMU failed to pack: a negative time_usec)
    em = _em(**{"imu.time_jitter_us": 3000.0})
    # THEN no stamp is before boot, and every frame is made
    assert min(s.time_us for s in em.samples() if isinstance(s, ImuSample)) >= 1
    assert sum(1 for _ in em.frames()) > 20 * 200


def test_untold_latency_and_fix_types_and_the_truth_records():
    em = _em(**{"gnss.latency_untold_s": 0.1, "gnss.fix_mix": "rtk", "gnss.fix_slot_s": 2.0,
                "gnss.multipath_per_h": 360.0})
    fixes = [s for s in em.samples() if isinstance(s, GnssFix)]
    # THEN every fix arrives 100 ms after its time of validity, which no field of the message says
    assert all((f.time_us - START_US) % 200_000 == 100_000 for f in fixes)
    assert {3, 4, 5, 6} >= {f.fix_type for f in fixes} and len({f.fix_type for f in fixes}) >= 2
    # AND every fix's true error, and what the receiver drew, is in the truth records
    recs = [r for _, r in em.truth_records() if r["kind"] == "gnss"]
    assert len(recs) == len(fixes)
    assert {"error_n_m", "multipath_n_m", "untold_latency_s", "h_acc_lies"} <= set(recs[0])
    drawn = em.drawn_errors()
    assert drawn["gnss_latency_untold_s"] == "0.1" and "gyro_turn_on_bias_rad_s" in drawn


def test_misalignment_mounting_and_warm_up_move_the_readings():
    base = _em(name="survey")
    real = _em(name="survey", **{"imu.mounting_deg": [0.0, 0.0, 10.0], "imu.temp_accel_bias_mg": 50.0})
    # a 10 deg yaw mounting turns the forward specific force into the sensor's y axis
    f_body = base.truth.accel_b
    got = real.imu.accel_b - real.imu.errors.accel_bias_b
    want_y = -np.sin(np.radians(10.0)) * f_body[:, 0] + np.cos(np.radians(10.0)) * f_body[:, 1]
    assert np.abs(got[:, 1] - want_y).mean() < 0.05
    # the warm-up bias is in the logged true bias, and grows
    b = real.imu.errors.accel_bias_b - base.imu.errors.accel_bias_b
    assert np.linalg.norm(b[-1]) > np.linalg.norm(b[10]) > 0


@pytest.mark.parametrize("part", ["line", "floor band"])
def test_a_vibration_line_is_the_bodys_motion_a_strapdown_follows(part):
    # GIVEN the calibrated walker's gait (a 1.6 Hz line of 0.07-0.25 rad/s and 0.3-0.55 m/s^2 per axis), or
    # its floor with the band calibrate measured (2.7 Hz, 0.46-0.70 m/s^2; 1.5 Hz, 0.14-0.15 rad/s), on an
    # otherwise ideal IMU at its 83 Hz, switched on and off as the walker starts and stops
    from navsvc.rotation import quat_to_dcm

    # (the floor at 400 Hz: a random turning of 1-4 deg at 1.5 Hz, sampled at 83 Hz, not integrated, leaves the
    # strapdown 0.2 deg and 0.4 m/s off in the minute, 0.03 deg and 0.02 m/s at 400 Hz: the sampling's, not the
    # emitter's)
    other = ({"imu.vibration_accel_m_s2": [0.0] * 3, "imu.vibration_gyro_rad_s": [0.0] * 3} if part == "line" else
             {"imu.vibration_line_accel_m_s2": [0.0] * 3, "imu.vibration_line_gyro_rad_s": [0.0] * 3,
              "imu.rate_hz": 400.0})
    ideal = {f"imu.{k}": 0.0 for k in ("gyro_arw_deg_sqrt_h", "accel_vrw_m_s_sqrt_h", "gyro_bias_sigma_deg_s",
                                       "accel_bias_sigma_mg", "accel_bias_instability_mg", "gyro_scale_sigma_pct",
                                       "accel_scale_sigma_pct", "mag_noise_gauss", "time_jitter_us", "accel_lsb_mg")}
    em = Emitter(load_scenario("calibrated-pedestrian", {"duration_s": 60.0, "imu.message": "highres", **ideal,
                                                         **other}), seed=1)
    imu = [s for s in em.samples() if isinstance(s, ImuSample)]
    t0 = em.initial_truth()
    out = refnav.integrate(imu, t0.lat_rad, t0.lon_rad, t0.alt_m, t0.vel_n, t0.quat_nb)
    tr = em.truth
    # THEN the truth tilts with the gait (about 1.4 deg in pitch; the floor 0.3 deg) ...
    moving = np.linalg.norm(tr.vel_n, axis=1) > 1.0
    assert np.degrees(np.abs(tr.euler[moving, 1])).max() > (1.0 if part == "line" else 0.2)
    # AND a strapdown on the sensed rates and forces stays with it: no tilt offset where the gait starts
    # or stops (as lines on the sensed signals alone gave: up to amplitude / omega, and 4.7 m/s of velocity
    # error after this minute), the velocity within 0.1 m/s (sampled at 83 Hz, not integrated, the gait
    # leaves about 1 mm/s^2 of drift, as it would in a real IMU sampled so)
    for k in range(0, len(out), 10 * int(round(em.scenario.imu.rate_hz))):
        i = int(np.searchsorted(tr.time_us, out[k][0]))
        e = quat_to_dcm(np.asarray(out[k][5])) @ quat_to_dcm(tr.quat_nb[i]).T
        assert np.degrees(np.abs([e[2, 1], e[0, 2], e[1, 0]])).max() < 0.05
        assert np.abs(np.asarray(out[k][4]) - tr.vel_n[i]).max() < 0.1


def test_the_gyro_drift_ramp_is_sitls_triangle():
    # GIVEN ArduPilot SITL's drift (SIM_DRIFT_SPEED 0.05 deg/s per minute, turning every SIM_DRIFT_TIME 5 min),
    # a run starting 4 minutes after boot
    em = _em("multirotor", duration_s=120.0, **{"imu.profile": "ideal", "imu.gyro_drift_deg_s_min": 0.05,
                                                 "imu.gyro_drift_time_min": 5.0, "imu.gyro_drift_start_s": 240.0})
    t = (em.truth.time_us - em.truth.time_us[0]) * 1e-6
    bias = np.degrees(em.imu.errors.gyro_bias_b)
    # THEN every axis drifts alike: up at 0.05 deg/s per minute to 0.25 deg/s at 5 min, then down
    assert np.allclose(bias, bias[:, :1])
    at = lambda s: bias[int(np.argmin(abs(t - s))), 0]
    assert at(0.0) == pytest.approx(0.20, abs=1e-3) and at(60.0) == pytest.approx(0.25, abs=1e-3)
    assert at(120.0) == pytest.approx(0.20, abs=1e-3)
