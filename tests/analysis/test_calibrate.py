"""navsvc calibrate's measurements: analytic and simulated signals of known parameters, then the
shared real data (skipped without it)."""

import math

import numpy as np
import pytest

from navsvc.analysis import calibrate as cal
from navsvc.analysis.compare import Track
from navsvc.bench.real import data_folder
from navsvc.types import GnssFix

DATA = data_folder()
needs_data = pytest.mark.skipif(not (DATA / "ardupilot-sitl" / "00000004.BIN").exists(),
                                reason=f"shared data not at {DATA}")


def test_allan_white_noise_density_is_recovered():
    rng = np.random.default_rng(1)
    rate, density = 100.0, 0.002  # unit/sqrt(Hz)
    x = rng.standard_normal(60_000) * density * math.sqrt(rate)
    got = cal.allan(x, rate)
    assert got["white"] == pytest.approx(density, rel=0.05)
    # white noise only: the deviation keeps falling, its minimum is at the longest taus
    assert got["tau_min_s"] >= 0.1 * len(x) / rate


@pytest.mark.parametrize("sigma, tau_s", [(5e-4, 5.0), (1e-4, 20.0), (2e-3, 60.0)])
def test_an_emitted_gauss_markov_bias_measures_back_as_the_profile_writes_it(sigma, tau_s):
    # GIVEN the emitter's bias instability (its Gauss-Markov generator) over white noise, 1 h at 50 Hz
    from sitl.noise import gauss_markov, white

    rate = 50.0
    rng = np.random.default_rng(3)
    n = int(3600 * rate)
    x = gauss_markov(rng, n, 1, 1 / rate, sigma, tau_s)[:, 0] + white(rng, n, 1, 1e-4, 1 / rate)[:, 0]
    # WHEN calibrate measures it
    got = cal.allan(x, rate)
    # THEN the Gauss-Markov term (what a profile writes) is the one emitted, where the floor
    # coefficient B (what profiles wrote before) is a fraction of it
    assert got["gm_sigma"] == pytest.approx(sigma, rel=0.2)
    assert got["gm_tau_s"] == pytest.approx(tau_s, rel=0.35)
    assert got["white"] == pytest.approx(1e-4, rel=0.2)
    assert got["bias_instability"] < 0.8 * sigma


def test_gauss_markov_allan_curve_peaks_where_the_literature_says():
    taus = np.geomspace(0.01, 1000.0, 20_000)
    avar = cal.gauss_markov_avar(taus, 1.0)
    k = int(np.argmax(avar))
    assert taus[k] == pytest.approx(1.89, rel=0.01) and math.sqrt(avar[k]) == pytest.approx(0.617, rel=0.01)


def test_stationary_span_found_between_motion():
    rate = 50.0
    t = (np.arange(int(40 * rate)) / rate * 1e6).astype(np.int64)
    rng = np.random.default_rng(2)
    accel = np.tile([0.0, 0.0, -9.8], (len(t), 1)) + 0.01 * rng.standard_normal((len(t), 3))
    gyro = 0.001 * rng.standard_normal((len(t), 3))
    moving = (t < 10e6) | (t >= 30e6)
    accel[moving] += 2.0 * np.sin(2 * np.pi * 2.0 * t[moving, None] * 1e-6)
    gyro[moving] += 0.3
    spans = cal.stationary_spans(t, gyro, accel)
    assert len(spans) == 1
    a, b = spans[0]
    assert abs(t[a] * 1e-6 - 10.0) <= 1.0 and abs(t[b - 1] * 1e-6 - 30.0) <= 1.0


def test_gauss_markov_and_white_parts_are_told_apart():
    rng = np.random.default_rng(3)
    dt, tau, sigma_gm, sigma_w = 0.2, 20.0, 0.5, 0.1
    phi = math.exp(-dt / tau)
    n = 50_000
    gm = np.zeros(n)
    w = rng.standard_normal(n) * sigma_gm * math.sqrt(1 - phi * phi)
    for k in range(1, n):
        gm[k] = phi * gm[k - 1] + w[k]
    e = 0.3 + gm + sigma_w * rng.standard_normal(n)
    got = cal._acf_fit(e, dt)
    assert got["bias"] == pytest.approx(0.3, abs=0.05)
    assert got["gm"] == pytest.approx(sigma_gm, rel=0.15)
    assert got["white"] == pytest.approx(sigma_w, rel=0.3)
    assert got["tau_s"] == pytest.approx(tau, rel=0.3)


def _straight_track(n=600, rate=5.0, speed=10.0):
    t = (np.arange(n) / rate * 1e6).astype(np.int64)
    lat0, lon0 = math.radians(45.0), math.radians(10.0)
    lat = lat0 + speed * t * 1e-6 / 6.37e6
    return Track(t, np.stack([lat, np.full(n, lon0), np.full(n, 100.0)], axis=1))


def test_gnss_lag_is_measured():
    ref = _straight_track()
    lag_us = 200_000
    fixes = [GnssFix(int(t) + lag_us, 3, float(p[0]), float(p[1]), float(p[2]), (10.0, 0.0), None, 1.5, 2.0, 0.1, 9)
             for t, p in zip(ref.time_us[5:-5], ref.pos[5:-5])]
    rec = cal.Recording("x", "car", ref.time_us, np.zeros((len(ref), 3)), np.zeros((len(ref), 3)), fixes, ref, "test")
    got = cal.gnss_error(rec, 0.01)
    assert got["lag_s"] == pytest.approx(0.2, abs=0.011)
    assert got["h_rms_m"] < 0.05 < got["h_rms_at_zero_lag_m"]


def test_vibration_line_and_floor_are_measured():
    """A car going straight at constant speed: what its IMU reads beyond gravity is the vibration."""
    rate = 100.0
    ref = _straight_track(n=400, rate=5.0)
    t = (np.arange(int(79 * rate)) / rate * 1e6).astype(np.int64)
    rng = np.random.default_rng(4)
    line = 0.5 * np.sin(2 * np.pi * 12.0 * t * 1e-6)
    accel = np.tile([0.0, 0.0, -9.806], (len(t), 1)) + 0.2 * rng.standard_normal((len(t), 3))
    accel[:, 2] += line
    gyro = 0.01 * rng.standard_normal((len(t), 3))
    rec = cal.Recording("x", "car", t, gyro, accel, [], ref, "test")
    noise = {"timing": cal.imu_timing(t, gyro, accel), "allan": None}
    got = cal.vibration(rec, noise, 0.01)
    sp = got["spectra"]["accel"]
    assert sp["peak_hz"] == pytest.approx(12.0, abs=0.2)
    assert sp["peak_amplitude"][2] == pytest.approx(0.5, rel=0.15)
    assert np.allclose(sp["floor"], 0.2, rtol=0.15)
    assert got["spectra"]["gyro"]["floor"][0] == pytest.approx(0.01, rel=0.2)
    # AND a white floor bounds the white noise by its own density: rms / sqrt(rate) per root hertz
    assert got["spectra"]["accel"]["white_bound"] == pytest.approx(0.2 / math.sqrt(rate), rel=0.15)
    assert got["spectra"]["gyro"]["white_bound"] == pytest.approx(0.01 / math.sqrt(rate), rel=0.15)


def test_white_noise_under_a_low_vibration_band_is_bounded_from_above():
    """A residual in motion of white noise under a 2 Hz band of vibration ten times stronger: the bound is
    the white noise's density, not the band's."""
    from scipy.signal import butter, lfilter

    rate, n = 100.0, 8000
    rng = np.random.default_rng(5)
    b, a = butter(6, 2.0 / (rate / 2))
    band = lfilter(b, a, rng.standard_normal((n, 3)), axis=0)
    x = 0.3 * band / band.std(axis=0) + 0.003 * rng.standard_normal((n, 3))
    sp = cal._spectrum(x, rate, np.zeros(3), "gyro")
    assert sp["band_hz"] < 5.0
    assert sp["white_bound"] == pytest.approx(0.003 / math.sqrt(rate), rel=0.2)


def test_profile_is_a_scenario_the_emitter_loads(tmp_path):
    from sitl.scenario import load_scenario

    result = {"dataset": "d", "vehicle": "car", "sensor": 0,
              "imu": {"timing": {"period_us": 10_000.0, "rate_hz": 100.0, "jitter_us": 20.0, "repeat_frac": 0.01,
                                 "gap_frac": 0.0, "gyro_lsb_rad_s": 0.0012, "accel_lsb_m_s2": math.nan},
                      "stationary_s": [], "allan": None},
              "vibration": {"spectra": {s: {"floor": [0.1, 0.2, 0.3], "peak_amplitude": [0.0, 0.0, 0.4],
                                            "peak_hz": 2.0} for s in ("accel", "gyro")}},
              "gnss": {"axes": {k: {"white": 0.1, "gm": 0.5, "tau_s": 5.0, "bias": 0.0, "sigma": 0.5} for k in "ned"},
                       "rate_hz": 10.0, "mean_course_rad": 0.0,
                       "lag_s": 0.05, "h_rms_m": 0.5, "velocity": {"h_rms_per_axis_m_s": 0.1},
                       "fix_types": {3: 10}, "h_acc_over_error": None, "h_acc_median_m": None}}
    mapping, why = cal.profile([result], "calibrated-test")
    path = tmp_path / "calibrated-test.toml"
    path.write_text(cal.profile_toml(mapping, why))
    sc = load_scenario(str(path))
    assert sc.imu.vibration == "measured" and sc.imu.vibration_line_accel_m_s2 == (0.0, 0.0, 0.4)
    assert sc.gnss.acc_report == 0.0 and sc.gnss.latency_untold_s == 0.05 and sc.gnss.pos_gm_h_m == 0.5
    # no rest, no spectrum to bound it: the preset's white noise (none would leave a quantised gyro at rest
    # reading one count, whose rounding would pass for its bias)
    assert sc.imu.gyro_arw_deg_sqrt_h == 0.3 and sc.imu.accel_vrw_m_s_sqrt_h == 0.05
    assert any("not measured" in w for w in why)


@needs_data
def test_sitl_copter_measured_as_its_simulator_was_set():
    """ArduPilot SITL: GPS without noise (SIM_GPS_NOISE 0), one 5 Hz sample late (SIM_GPS_DELAY 1)."""
    recs, _ = cal.load_recordings(DATA, ["ardupilot-00000004"])
    c = cal.calibrate(recs[0])
    g = c["gnss"]
    assert g["lag_s"] == pytest.approx(0.2, abs=0.011)
    assert g["h_rms_m"] < 0.05 and g["h_rms_at_zero_lag_m"] > 1.0
    assert g["rate_hz"] == pytest.approx(5.0, rel=0.01)
    assert c["imu"]["timing"]["rate_hz"] == pytest.approx(25.0, rel=0.01)
    white = c["imu"]["allan"]["gyro"]["white"]
    assert all(0 <= w < 0.01 for w in white) and max(white) > 0
    # at rest means on the ground (before take-off: 0-5 s of this log), not the hover the IMU's own stillness
    # test lets in, whose control motion read as ARW 1.4 deg/rt h: SITL's own floor is below 0.1
    assert c["imu"]["allan"]["span_s"][1] < 6.0
    assert math.degrees(white[0]) * 60.0 < 0.1
    # and the fixes fit their truth to 1 ms of lag: 203 ms, under a centimetre (2.1 cm at 200 ms)
    assert g["lag_s"] == pytest.approx(0.203, abs=0.0015) and g["h_rms_m"] < 0.01


@needs_data
def test_car_minute_has_no_rest_and_a_quantised_gyro():
    recs, _ = cal.load_recordings(DATA, ["comma2k19"])
    c = cal.calibrate(recs[0])
    assert c["imu"]["allan"] is None  # it never stops
    assert c["imu"]["timing"]["gyro_lsb_rad_s"] == pytest.approx(0.0012, rel=0.1)
    assert 0.2 < c["gnss"]["h_rms_m"] < 1.0
    assert c["gnss"]["h_acc_median_m"] is None


def test_the_emitted_imu_timing_measures_back_as_the_profile_was_written():
    # GIVEN a profile written from an IMU whose periods scatter by 160 us (calibrate measures the period's
    # spread; the emitter's jitter is each stamp's error)
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    from navsvc.types import ImuSample

    result = {"dataset": "d", "vehicle": "copter", "sensor": 0,
              "imu": {"timing": {"period_us": 40_000.0, "rate_hz": 25.0, "jitter_us": 160.0, "repeat_frac": 0.0,
                                 "gap_frac": 0.0, "gyro_lsb_rad_s": math.nan, "accel_lsb_m_s2": math.nan},
                      "stationary_s": [], "allan": None},
              "vibration": {}, "gnss": {}}
    mapping, _ = cal.profile([result], "calibrated-test")
    em = Emitter(load_scenario("multirotor", {"duration_s": 120.0, "imu.rate_hz": 25.0,
                                              "imu.time_jitter_us": mapping["imu"]["time_jitter_us"]}), seed=1)
    imu = [s for s in em.samples() if isinstance(s, ImuSample)]
    t = np.array([s.time_us for s in imu])
    # THEN the emitted IMU's periods scatter as the measured ones did
    got = cal.imu_timing(t, np.array([s.gyro_b for s in imu]), np.array([s.accel_b for s in imu]))["jitter_us"]
    assert got == pytest.approx(160.0, rel=0.1)


def test_a_slow_error_over_a_short_record_keeps_the_steps_it_makes():
    # GIVEN records of a first-order Gauss-Markov error (0.13 m, tau 60 s) plus 3 mm white, 10 Hz, each
    # 60 s long (the comma2k19 minute): about one tau, so its variance about the record's mean is short
    rng = np.random.default_rng(5)
    dt, tau, sigma, n = 0.1, 60.0, 0.13, 600
    phi = math.exp(-dt / tau)
    got = []
    for _ in range(40):
        gm = np.zeros(n)
        gm[0] = sigma * rng.standard_normal()
        drive = rng.standard_normal(n) * sigma * math.sqrt(1 - phi * phi)
        for k in range(1, n):
            gm[k] = phi * gm[k - 1] + drive[k]
        got.append(cal._acf_fit(gm + 0.003 * rng.standard_normal(n), dt))
    # THEN the Gauss-Markov fitted to the increments diffuses as the error does (2 sigma^2 / tau: the steps
    # from fix to fix), where the autocorrelation's makes them half as large again or more; the white part is
    # the white noise's
    rate = 2 * sigma ** 2 / tau
    assert np.median([2 * g["gm_inc"] ** 2 / g["tau_inc_s"] for g in got]) == pytest.approx(rate, rel=0.3)
    assert np.median([2 * g["gm"] ** 2 / g["tau_s"] for g in got]) > 1.5 * rate
    assert np.median([g["white_inc"] for g in got]) == pytest.approx(0.003, rel=0.3)
