"""Simulated truth (seeded): a fix time's part of R (``gps.time_sigma_s``) widens the track's
uncertainty along it; it moves neither the real-time nor the smoothed estimate along it.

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
                 "latency_s": LATENCY_US * 1e-6, "time_sigma_s": 0.0035}


@pytest.fixture(scope="module")
def run():
    return truthgen.generate(duration_s=100.0, seed=3, imu_hz=25.0, pos_sigma=0.003, alt_sigma=0.003,
                             vel_sigma=0.01, gyro_noise=1e-4, accel_noise=1e-3)


def shifts_ms(run, late_us: int) -> tuple[float, float, float, float]:
    """(real-time shift ms, smoothed shift ms, real-time RMS m, smoothed RMS m) against the truth
    after 30 s, with the fixes ``late_us`` later than the latency told."""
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
    return rt_ms, sm_ms, rt_rms, sm_rms


@pytest.mark.parametrize("late_us", [0, 3_500])
def test_a_fix_times_r_moves_no_estimate_along_the_track(run, late_us):
    # WHEN navigated and smoothed with fixes whose times are as told, and 3.5 ms later than told
    rt_ms, sm_ms, rt_rms, sm_rms = shifts_ms(run, late_us)
    # THEN the real time and the smoothed both follow the fixes' own time (measured within 0.02 ms
    # of it, both ways): nothing in the update pulls either ahead of what it fuses
    want = -late_us * 1e-3
    assert rt_ms == pytest.approx(want, abs=0.3) and sm_ms == pytest.approx(want, abs=0.3)
    # AND with the times as told, the smoothed is the better of the two (measured 0.23 against 0.57 cm)
    if late_us == 0:
        assert sm_rms < 0.7 * rt_rms
