"""Simulated truth (seeded): a fix time's part of R (``gps.time_sigma_s``) widens the track's
uncertainty along it; it moves neither the real-time nor the smoothed estimate along it. The
smoother fits the fixes' latency to the whole run (:mod:`navsvc.fix_model`) and follows them at it.

The fixes are 200 ms late, told so, with a 25 Hz sampled IMU and centimetre-free fixes as on the
ArduPilot SITL logs. An estimate ahead of or behind the truth by a time shows as an along-track
error proportional to the speed: the least-squares shift of ``along = speed * shift``."""

import dataclasses
import math

import numpy as np
import pytest

import truthgen
from navsvc import earth, smoother
from navsvc.filter import FilterConfig
from navsvc.navigator import Navigator
from navsvc.types import ImuSample

LATENCY_US = 200_000
SIMULATED_GPS = {"pos_gm_h_m": 0.0, "pos_gm_v_m": 0.0, "receiver_accuracy": False, "pos_sigma_m": 0.01,
                 "alt_sigma_m": 0.01, "vel_sigma_m_s": 0.03, "pos_floor_m": 0.01, "rtk_floor_m": 0.01,
                 "latency_s": LATENCY_US * 1e-6, "time_sigma_s": 0.0035, "refit_latency": True}


@pytest.fixture(scope="module")
def run():
    return truthgen.generate(duration_s=100.0, seed=3, imu_hz=25.0, pos_sigma=0.003, alt_sigma=0.003,
                             vel_sigma=0.01, gyro_noise=1e-4, accel_noise=1e-3)


def shifts_ms(run, late_us: int) -> tuple:
    """(real-time shift ms, smoothed shift ms, real-time RMS m, smoothed RMS m, the smoother's
    latency fit) against the truth after 30 s, with the fixes ``late_us`` later than the latency told."""
    fixes = [dataclasses.replace(f, time_us=f.time_us + LATENCY_US + late_us) for f in run.fixes]
    nav = Navigator(FilterConfig.from_mapping({"gps": SIMULATED_GPS}))
    smoother.record(nav)
    t_rt, lla_rt = [], []
    for m in truthgen.merged(run, fixes):
        if isinstance(m, ImuSample):
            s = nav.add_imu(m)
            if s is not None:
                t_rt.append(s.time_us)
                lla_rt.append((s.lat_rad, s.lon_rad, s.alt_m))
        else:
            nav.add_gnss(m)
    sm = smoother.smooth(nav)
    t_true = run.truth_t.astype(float)

    def fit(t, lla):
        t, lla = np.asarray(t, float), np.asarray(lla)
        keep = (t > 30e6) & (t <= t_true[-1])
        t, lla = t[keep], lla[keep]
        lat, lon, alt, vn, ve = (np.interp(t, t_true, run.truth[:, j]) for j in range(5))
        r_n, r_e = earth.radii(float(lat[0]))
        en, ee = (lla[:, 0] - lat) * (r_n + alt), (lla[:, 1] - lon) * (r_e + alt) * np.cos(lat)
        speed = np.hypot(vn, ve)
        along = (en * vn + ee * ve) / speed
        return float(np.sum(along * speed) / np.sum(speed ** 2) * 1e3), math.sqrt(float(np.mean(en ** 2 + ee ** 2)))

    (rt_ms, rt_rms), (sm_ms, sm_rms) = fit(t_rt, lla_rt), fit(sm.time_us, sm.lla)
    return rt_ms, sm_ms, rt_rms, sm_rms, sm.lag


@pytest.fixture(scope="module", params=[0, 3_500, 10_000])
def late(run, request):
    return request.param, shifts_ms(run, request.param)


def test_a_fix_times_r_moves_no_estimate_along_the_track(late):
    # WHEN navigated and smoothed with fixes whose times are as told, 3.5 ms and 10 ms later
    late_us, (rt_ms, sm_ms, _rt_rms, _sm_rms, lag) = late
    # THEN the real time follows the fixes' time as told, and the smoothed their time at the latency
    # it fitted (each measured within 0.1 ms of it): nothing in the update pulls either ahead of
    # what it fuses
    assert rt_ms == pytest.approx(-late_us * 1e-3, abs=0.3)
    assert sm_ms == pytest.approx((lag.lag_s - (LATENCY_US + late_us) * 1e-6) * 1e3, abs=0.3)


def test_the_smoother_fits_the_fixes_latency_to_the_whole_run(late):
    late_us, (_rt_ms, _sm_ms, rt_rms, sm_rms, lag) = late
    # THEN the latency fitted is the fixes' own within twice its sigma (measured 199.7, 201.9 and
    # 208.6 ms, sigma 4.4 ms), and used: within 3 sigma of the latency told (its sigma and
    # gps.time_sigma_s); 20 ms late, the fit (219.2 ms) is not, and the smoother keeps the 200 told
    assert lag.used and lag.filter_lag_s == pytest.approx(LATENCY_US * 1e-6)
    assert abs(lag.lag_s - (LATENCY_US + late_us) * 1e-6) <= 2.0 * lag.sigma_s
    # AND where the fixes are 10 ms later than told the smoothed is a fraction of the real time's
    # error (measured 2.2 against 15 cm; with the times as told, 0.57 against 0.57 cm: the fit's
    # own 0.35 ms at 15 m/s)
    if late_us == 10_000:
        assert sm_rms < 0.2 * rt_rms
