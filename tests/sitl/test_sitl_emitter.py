"""The emitter: samples in order, decode-back through pymavlink, schedules, reproducibility."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.types import GnssFix, ImuSample, TruthSample
from sitl.emitter import Emitter
from sitl.scenario import load_scenario
from sitl.trajectory import interpolate, radii_np

G0 = 9.80665
SHORT = {"trajectory": {"duration_s": 30.0}}


def _parse(frames):
    mav = mavlink2.MAVLink(None)
    out = []
    for t, frame in frames:
        msgs = mav.parse_buffer(frame)
        assert msgs is not None and len(msgs) == 1
        out.append((t, msgs[0]))
    return out


def test_samples_are_in_time_order_and_typed():
    e = Emitter("paper-accx-1hz")
    s = list(e.samples())
    times = [x.time_us for x in s]
    assert times == sorted(times)
    imu = [x for x in s if isinstance(x, ImuSample)]
    fixes = [x for x in s if isinstance(x, GnssFix)]
    truth = [x for x in s if isinstance(x, TruthSample)]
    assert imu[0].time_us == 0 and imu[1].time_us == 5000 and imu[-1].time_us == 25_800_000
    assert len(truth) == len(imu)
    assert fixes[0].time_us == 1_000_000  # first fix at 1/f
    assert all(f.fix_type == 4 and f.vel_d is None and f.vel_ne is not None for f in fixes)
    # present 6.4 s / absent 3.2 s: none in [6.4, 9.6), [16, 19.2), [25.6, ...)
    assert [f.time_us // 1_000_000 for f in fixes] == [1, 2, 3, 4, 5, 6, 10, 11, 12, 13, 14, 15, 20, 21, 22, 23, 24, 25]


def test_periodic_outages_happen_exactly_when_scheduled():
    e = Emitter("paper-accx-5hz")
    fixes = [x.time_us for x in e.samples() if isinstance(x, GnssFix)]
    assert e.outage_windows[:3] == [(6_400_000, 9_600_000), (16_000_000, 19_200_000), (25_600_000, 28_800_000)]
    every = range(200_000, 25_800_001, 200_000)
    expect = [t for t in every if not any(a <= t < b for a, b in e.outage_windows)]
    assert fixes == expect
    assert 6_200_000 in fixes and 6_400_000 not in fixes and 9_400_000 not in fixes and 9_600_000 in fixes


def test_scheduled_outages_and_nofix_mode():
    e = Emitter(load_scenario("drive-tunnel", {"trajectory": {"duration_s": 260.0}}))
    fixes = [x for x in e.samples() if isinstance(x, GnssFix)]
    assert e.outage_windows == [(200_000_000, 245_000_000)]
    inside = [f for f in fixes if 200_000_000 <= f.time_us < 245_000_000]
    assert len(inside) == 45 * 5 and all(f.fix_type == 1 and f.vel_ne is None and f.h_acc_m is None
                                          for f in inside)
    assert all(f.fix_type == 3 for f in fixes if not 200_000_000 <= f.time_us < 245_000_000)
    silent = Emitter(load_scenario("survey-outage", {"trajectory": {"duration_s": 200.0}}))
    t = [x.time_us for x in silent.samples() if isinstance(x, GnssFix)]
    assert max(x for x in t if x < 120_000_000) == 119_800_000 and min(x for x in t if x >= 120_000_000) == 150_000_000


def _fix_offsets(e):
    """Decoded fix position minus truth at the time of validity, NED m."""
    fixes = [x for x in e.samples() if isinstance(x, GnssFix)]
    lat = np.array([f.lat_rad for f in fixes])
    lon = np.array([f.lon_rad for f in fixes])
    alt = np.array([f.alt_m for f in fixes])
    t = np.array([f.time_us for f in fixes])
    tr = interpolate(e.truth, t - round(e.scenario.gnss.latency_s * 1e6))
    r_n, r_e = radii_np(tr["lat"])
    d = np.stack([(lat - tr["lat"]) * (r_n + alt), (lon - tr["lon"]) * (r_e + alt) * np.cos(lat), tr["alt"] - alt], 1)
    return t, d, fixes


def test_glitches_happen_exactly_when_scheduled():
    glitches = [{"start_s": 10.0, "duration_s": 4.0, "kind": "step", "offset_n_m": [20.0, -5.0, 1.0]},
                {"start_s": 20.0, "duration_s": 5.0, "kind": "ramp", "offset_n_m": [0.0, 30.0, 0.0]}]
    e = Emitter(load_scenario("survey-ideal", {"trajectory": {"duration_s": 30.0}, "gnss": {"glitches": glitches}}))
    assert e.glitch_windows == [(10_000_000, 14_000_000), (20_000_000, 25_000_000)]
    t, d, _ = _fix_offsets(e)
    expect = np.zeros_like(d)
    step = (t >= 10_000_000) & (t < 14_000_000)
    expect[step] = [20.0, -5.0, 1.0]
    ramp = (t >= 20_000_000) & (t < 25_000_000)
    expect[ramp, 1] = 30.0 * (t[ramp] - 20_000_000) / 5_000_000
    assert np.abs(d - expect).max() < 0.02  # degE7 and mm quantisation


def test_latency_and_lever_arm():
    over = {"trajectory": {"duration_s": 60.0}, "gnss": {"latency_s": 0.2, "lever_arm_b_m": [2.0, 0.0, -1.0]}}
    e = Emitter(load_scenario("survey-ideal", over))
    t, d, fixes = _fix_offsets(e)
    assert t[0] == 400_000  # valid at 0.2 s, delivered 0.2 s later
    tr = interpolate(e.truth, t - 200_000)
    from sitl.trajectory import euler_to_dcm
    lever = euler_to_dcm(tr["euler"]) @ np.array([2.0, 0.0, -1.0])
    assert np.abs(d - lever).max() < 0.02


def test_noise_statistics_of_the_standard_receiver():
    e = Emitter(load_scenario("survey", {"trajectory": {"duration_s": 600.0}}), seed=3)
    _, d, fixes = _fix_offsets(e)
    assert fixes[0].h_acc_m == pytest.approx(math.hypot(0.3, 1.0), abs=1e-3)
    assert fixes[0].v_acc_m == pytest.approx(math.hypot(0.5, 2.0), abs=1e-3)
    assert fixes[0].vel_acc_m_s == pytest.approx(0.05) and fixes[0].satellites == 12
    # white part: first differences remove most of the slow Gauss-Markov part
    white = np.std(np.diff(d, axis=0), axis=0) / math.sqrt(2)
    assert white[:2] == pytest.approx([0.3, 0.3], rel=0.1) and white[2] == pytest.approx(0.5, rel=0.1)


def test_same_seed_same_bytes_and_other_seed_other_bytes():
    a = b"".join(f for _, f in Emitter(load_scenario("survey", SHORT), seed=7).frames())
    b = b"".join(f for _, f in Emitter(load_scenario("survey", SHORT), seed=7).frames())
    c = b"".join(f for _, f in Emitter(load_scenario("survey", SHORT), seed=8).frames())
    assert a == b and a != c and len(a) > 100_000


@pytest.mark.parametrize("imu_msg", ["raw", "highres", "scaled"])
def test_every_field_decodes_back_through_pymavlink(imu_msg):
    e = Emitter(load_scenario("survey-glitch", {"trajectory": {"duration_s": 12.0}}), seed=2, imu_msg=imu_msg,
                sysid=42, compid=7)
    msgs = _parse(e.frames())
    assert all(m.get_srcSystem() == 42 and m.get_srcComponent() == 7 for _, m in msgs)
    names = [m.get_type() for _, m in msgs]
    imu_name = {"raw": "RAW_IMU", "highres": "HIGHRES_IMU", "scaled": "SCALED_IMU"}[imu_msg]
    assert names[:4] == ["HEARTBEAT", "SYSTEM_TIME", imu_name, "SIM_STATE"]
    assert names.count("HEARTBEAT") == 13 and names.count(imu_name) == 2401 and names.count("GPS_RAW_INT") == 60
    samples = list(e.samples())
    imu = [s for s in samples if isinstance(s, ImuSample)]
    fixes = [s for s in samples if isinstance(s, GnssFix)]
    truth = [s for s in samples if isinstance(s, TruthSample)]
    m_imu = [m for _, m in msgs if m.get_type() == imu_name]
    m_gps = [(t, m) for t, m in msgs if m.get_type() == "GPS_RAW_INT"]
    m_sim = [m for _, m in msgs if m.get_type() == "SIM_STATE"]

    # IMU: the decoded message is the sample, and the sample is the model within its quantisation
    scale_a, scale_g, scale_m = (1.0, 1.0, 1.0) if imu_msg == "highres" else (G0 / 1000, 1e-3, 1e-3)
    for i, (m, s) in enumerate(zip(m_imu, imu)):
        t = m.time_boot_ms * 1000 if imu_msg == "scaled" else m.time_usec
        assert t == s.time_us
        assert s.accel_b == pytest.approx((m.xacc * scale_a, m.yacc * scale_a, m.zacc * scale_a), rel=1e-14)
        assert s.gyro_b == pytest.approx((m.xgyro * scale_g, m.ygyro * scale_g, m.zgyro * scale_g), rel=1e-14)
        assert s.mag_b == pytest.approx((m.xmag * scale_m, m.ymag * scale_m, m.zmag * scale_m), rel=1e-14)
    model_a, model_g = e.imu.accel_b, e.imu.gyro_b
    got_a = np.array([s.accel_b for s in imu])
    got_g = np.array([s.gyro_b for s in imu])
    if imu_msg == "highres":
        assert np.abs(got_a - model_a).max() <= 1e-6 * np.abs(model_a).max()
        assert np.abs(got_g - model_g).max() <= 1e-6 * np.abs(model_g).max() + 1e-12
    else:
        assert np.abs(got_a - model_a).max() <= 0.5 * G0 / 1000 + 1e-12
        assert np.abs(got_g - model_g).max() <= 0.5e-3 + 1e-12
        assert np.abs(got_g - model_g).max() > 0.4e-3  # and quantised, not passed through

    # GPS_RAW_INT: every field including the MAVLink 2 extensions
    g = e.gnss
    for i, ((t, m), f) in enumerate(zip(m_gps, fixes)):
        assert m.time_usec == t == f.time_us
        assert m.fix_type == f.fix_type == 3
        assert (math.radians(m.lat * 1e-7), math.radians(m.lon * 1e-7)) == pytest.approx((f.lat_rad, f.lon_rad), abs=1e-15)
        assert m.alt / 1000 == pytest.approx(f.alt_m, abs=1e-12) and m.alt_ellipsoid == m.alt
        assert abs(m.lat * 1e-7 - math.degrees(g.lat[i])) <= 0.5e-7 and abs(m.alt / 1000 - g.alt[i]) <= 0.0005
        speed, cog = m.vel / 100, math.radians(m.cog / 100)
        assert f.vel_ne == pytest.approx((speed * math.cos(cog), speed * math.sin(cog)), abs=1e-12)
        assert abs(speed - math.hypot(*g.vel_n[i, :2])) <= 0.005
        assert abs((math.degrees(math.atan2(g.vel_n[i, 1], g.vel_n[i, 0])) - m.cog / 100 + 180) % 360 - 180) <= 0.005
        assert m.h_acc / 1000 == pytest.approx(f.h_acc_m, abs=1e-12) and abs(f.h_acc_m - g.h_acc_m[i]) <= 0.0005
        assert (m.v_acc / 1000, m.vel_acc / 1000) == pytest.approx((f.v_acc_m, f.vel_acc_m_s), abs=1e-12)
        assert m.eph == round(100 * g.hdop[i]) and m.epv == round(100 * g.vdop[i])
        assert m.satellites_visible == f.satellites == 12
    # SIM_STATE: the truth, timestamped by the IMU message before it
    tr = e.truth
    for i, (m, s) in enumerate(zip(m_sim, truth)):
        assert s.time_us == int(tr.time_us[i]) // (1000 if imu_msg == "scaled" else 1) * (1000 if imu_msg == "scaled" else 1)
        assert math.radians(m.lat_int * 1e-7) == pytest.approx(s.lat_rad, abs=1e-15) and abs(m.lat_int * 1e-7 - math.degrees(tr.lat[i])) <= 0.5e-7
        assert (m.q1, m.q2, m.q3, m.q4) == s.quat_nb
        assert np.abs(np.array(s.quat_nb) - tr.quat_nb[i]).max() < 1e-7
        assert (m.vn, m.ve, m.vd) == s.vel_n and np.abs(np.array(s.vel_n) - tr.vel_n[i]).max() < 1e-5
        assert abs(m.alt - tr.alt[i]) < 1e-4 and abs(m.xgyro - tr.gyro_b[i, 0]) < 1e-6
