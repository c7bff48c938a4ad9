"""The emitter: samples in order, decode-back through pymavlink, schedules, reproducibility."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc import earth
from navsvc.types import GnssFix, ImuSample, TruthSample
from sitl.emitter import START_US, Emitter
from sitl.scenario import load_scenario
from sitl.trajectory import interpolate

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
    assert imu[0].time_us == START_US and imu[1].time_us == START_US + 5000
    assert imu[-1].time_us == START_US + 25_800_000
    assert len(truth) == len(imu)
    assert fixes[0].time_us == START_US + 1_000_000  # first fix at 1/f into the run
    assert all(f.fix_type == 4 and f.vel_d is None and f.vel_ne is not None for f in fixes)
    # present 6.4 s / absent 3.2 s: none in [6.4, 9.6), [16, 19.2), [25.6, ...)
    assert [(f.time_us - START_US) // 1_000_000 for f in fixes] == [*range(1, 7), *range(10, 16), *range(20, 26)]


def test_periodic_outages_happen_exactly_when_scheduled():
    e = Emitter("paper-accx-5hz")
    fixes = [x.time_us for x in e.samples() if isinstance(x, GnssFix)]
    s0 = START_US
    assert e.outage_windows[:3] == [(s0 + 6_400_000, s0 + 9_600_000), (s0 + 16_000_000, s0 + 19_200_000),
                                    (s0 + 25_600_000, s0 + 28_800_000)]
    every = range(s0 + 200_000, s0 + 25_800_001, 200_000)
    expect = [t for t in every if not any(a <= t < b for a, b in e.outage_windows)]
    assert fixes == expect
    assert s0 + 6_200_000 in fixes and s0 + 6_400_000 not in fixes
    assert s0 + 9_400_000 not in fixes and s0 + 9_600_000 in fixes


def test_scheduled_outages_and_nofix_mode():
    e = Emitter(load_scenario("drive-tunnel", {"trajectory": {"duration_s": 260.0}}))
    fixes = [x for x in e.samples() if isinstance(x, GnssFix)]
    a, b = START_US + 200_000_000, START_US + 245_000_000
    assert e.outage_windows == [(a, b)]
    inside = [f for f in fixes if a <= f.time_us < b]
    assert len(inside) == 45 * 5 and all(f.fix_type == 1 and f.vel_ne is None and f.h_acc_m is None
                                          for f in inside)
    assert all(f.fix_type == 3 for f in fixes if not a <= f.time_us < b)
    silent = Emitter(load_scenario("survey-outage", {"trajectory": {"duration_s": 200.0}}))
    t = [x.time_us for x in silent.samples() if isinstance(x, GnssFix)]
    a = START_US + 120_000_000
    assert max(x for x in t if x < a) == a - 200_000 and min(x for x in t if x >= a) == a + 30_000_000


def _fix_offsets(e):
    """Decoded fix position minus truth at the time of validity, NED m."""
    fixes = [x for x in e.samples() if isinstance(x, GnssFix)]
    lat = np.array([f.lat_rad for f in fixes])
    lon = np.array([f.lon_rad for f in fixes])
    alt = np.array([f.alt_m for f in fixes])
    t = np.array([f.time_us for f in fixes])
    tr = interpolate(e.truth, t - round(e.scenario.gnss.latency_s * 1e6))
    r_n, r_e = earth.radii_array(tr["lat"])
    d = np.stack([(lat - tr["lat"]) * (r_n + alt), (lon - tr["lon"]) * (r_e + alt) * np.cos(lat), tr["alt"] - alt], 1)
    return t, d, fixes


def test_glitches_happen_exactly_when_scheduled():
    glitches = [{"start_s": 10.0, "duration_s": 4.0, "kind": "step", "offset_n_m": [20.0, -5.0, 1.0]},
                {"start_s": 20.0, "duration_s": 5.0, "kind": "ramp", "offset_n_m": [0.0, 30.0, 0.0]}]
    e = Emitter(load_scenario("survey-ideal", {"trajectory": {"duration_s": 30.0}, "gnss": {"glitches": glitches}}))
    s0 = START_US
    assert e.glitch_windows == [(s0 + 10_000_000, s0 + 14_000_000), (s0 + 20_000_000, s0 + 25_000_000)]
    t, d, _ = _fix_offsets(e)
    expect = np.zeros_like(d)
    step = (t >= s0 + 10_000_000) & (t < s0 + 14_000_000)
    expect[step] = [20.0, -5.0, 1.0]
    ramp = (t >= s0 + 20_000_000) & (t < s0 + 25_000_000)
    expect[ramp, 1] = 30.0 * (t[ramp] - s0 - 20_000_000) / 5_000_000
    assert np.abs(d - expect).max() < 0.02  # degE7 and mm quantisation


def test_latency_and_lever_arm():
    over = {"trajectory": {"duration_s": 60.0}, "gnss": {"latency_s": 0.2, "lever_arm_b_m": [2.0, 0.0, -1.0]}}
    e = Emitter(load_scenario("survey-ideal", over))
    t, d, fixes = _fix_offsets(e)
    assert t[0] == START_US + 400_000  # valid 0.2 s into the run, delivered 0.2 s later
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
    for m, s in zip(m_imu, imu):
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
        assert math.radians(m.lat * 1e-7) == pytest.approx(f.lat_rad, abs=1e-15)
        assert math.radians(m.lon * 1e-7) == pytest.approx(f.lon_rad, abs=1e-15)
        assert m.alt / 1000 == pytest.approx(f.alt_m, abs=1e-12) and m.alt_ellipsoid == m.alt
        assert abs(m.lat * 1e-7 - math.degrees(g.lat[i])) <= 0.5e-7 and abs(m.alt / 1000 - g.alt[i]) <= 0.0005
        speed, cog = m.vel / 100, math.radians(m.cog / 100)
        assert f.vel_ne == pytest.approx((speed * math.cos(cog), speed * math.sin(cog)), abs=1e-12)
        assert abs(speed - math.hypot(*g.vel_n[i, :2])) <= 0.005
        course = math.degrees(math.atan2(g.vel_n[i, 1], g.vel_n[i, 0]))
        assert abs((course - m.cog / 100 + 180) % 360 - 180) <= 0.005
        assert m.h_acc / 1000 == pytest.approx(f.h_acc_m, abs=1e-12) and abs(f.h_acc_m - g.h_acc_m[i]) <= 0.0005
        assert (m.v_acc / 1000, m.vel_acc / 1000) == pytest.approx((f.v_acc_m, f.vel_acc_m_s), abs=1e-12)
        assert m.eph == round(100 * g.hdop[i]) and m.epv == round(100 * g.vdop[i])
        assert m.satellites_visible == f.satellites == 12
    # SIM_STATE: the truth, timestamped by the IMU message before it
    tr = e.truth
    for i, (m, s) in enumerate(zip(m_sim, truth)):
        step = 1000 if imu_msg == "scaled" else 1
        assert s.time_us == int(tr.time_us[i]) // step * step
        assert math.radians(m.lat_int * 1e-7) == pytest.approx(s.lat_rad, abs=1e-15)
        assert abs(m.lat_int * 1e-7 - math.degrees(tr.lat[i])) <= 0.5e-7
        assert (m.q1, m.q2, m.q3, m.q4) == s.quat_nb
        assert np.abs(np.array(s.quat_nb) - tr.quat_nb[i]).max() < 1e-7
        assert (m.vn, m.ve, m.vd) == s.vel_n and np.abs(np.array(s.vel_n) - tr.vel_n[i]).max() < 1e-5
        assert abs(m.alt - tr.alt[i]) < 1e-4 and abs(m.xgyro - tr.gyro_b[i, 0]) < 1e-6


def test_fix_drops_and_degradations_happen_when_scheduled():
    e = Emitter(load_scenario("multirotor-degraded", {"duration_s": 270.0}))
    fixes = [x for x in e.samples() if isinstance(x, GnssFix)]
    run = [(f.time_us - START_US) / 1e6 for f in fixes]
    for s, f in zip(run, fixes):
        degraded = 120.0 <= s < 180.0
        assert f.satellites == (5 if degraded else 12)
        assert f.h_acc_m == pytest.approx(math.hypot(0.3 * (3 if degraded else 1), 1.0), abs=1e-3)
        assert f.fix_type == (2 if 250.0 <= s < 260.0 else 3)
    assert sum(1 for s in run if 250.0 <= s < 260.0) == 50


def test_magnetometer_reads_the_earth_field_in_the_body():
    over = {"duration_s": 60.0, "imu": {"mag_hard_iron_gauss": [0.05, -0.02, 0.01]}}
    e = Emitter(load_scenario("survey-ideal", over))
    from sitl.trajectory import euler_to_dcm
    field_b = np.einsum("nji,j->ni", euler_to_dcm(e.truth.euler), np.array(e.scenario.imu.mag_field_n_gauss))
    assert np.abs(e.imu.mag_b - field_b - [0.05, -0.02, 0.01]).max() < 1e-12
    # the WMM's field at the origin (44.8 N 20.4 E) on the emitter's date, 2026-01-01: 0.4850 gauss, 5.56 deg east
    assert np.linalg.norm(e.imu.mag_b[0] - [0.05, -0.02, 0.01]) == pytest.approx(0.4850, abs=1e-3)
    north, east, _ = e.scenario.imu.mag_field_n_gauss
    assert math.degrees(math.atan2(east, north)) == pytest.approx(5.56, abs=0.01)


def test_the_emitters_field_is_the_one_navsvc_expects_on_its_date():
    # GIVEN the default survey (its field the WMM's on the day its SYSTEM_TIME says)
    from navsvc import geomag
    from navsvc.geomag import decimal_year
    from navsvc.service import sim_frames
    from sitl.scenario import EMITTER_DATE
    sc = load_scenario("survey")
    _, info = sim_frames("survey", 1)
    # WHEN navsvc runs it, THEN it is told that date (as a live link is told today's) ...
    assert info["date"] == EMITTER_DATE
    # ... and the declination its model gives there is the field's own
    lat, lon = math.radians(sc.trajectory.origin_lat_deg), math.radians(sc.trajectory.origin_lon_deg)
    north, east, _ = sc.imu.mag_field_n_gauss
    assert geomag.declination_rad(lat, lon, sc.trajectory.origin_alt_m, decimal_year(info["date"])) == \
        pytest.approx(math.atan2(east, north), abs=1e-9)
    # a scenario that gives its own field keeps it (bench paper's)
    assert load_scenario("paper").imu.mag_field_n_gauss == (0.222, 0.017, 0.423)


def test_sensor_streams_are_independent():
    a = Emitter(load_scenario("survey", SHORT), seed=5)
    b = Emitter(load_scenario("survey", {**SHORT, "gnss": {"rate_hz": 10.0, "latency_s": 0.1}}), seed=5)
    assert np.array_equal(a.imu.gyro_b, b.imu.gyro_b) and np.array_equal(a.imu.accel_b, b.imu.accel_b)


def test_bad_emitter_arguments():
    from navsvc.errors import ConfigError
    with pytest.raises(ConfigError, match="SCALED_IMU carries whole milliseconds"):
        Emitter(load_scenario("survey", {"imu.rate_hz": 400.0}), imu_msg="scaled")
    with pytest.raises(ConfigError, match=r"sysid = 0: out of range \[1, 255\]"):
        Emitter("paper", sysid=0)
    with pytest.raises(ConfigError, match="seed = -1: must be a whole number >= 0"):
        Emitter("paper", seed=-1)
    with pytest.raises(ConfigError, match="imu message 'fast'"):
        Emitter("paper", imu_msg="fast")


@pytest.mark.parametrize("name,imu_msg,over", [
    ("survey", "raw", {}),
    ("survey", "highres", {}),
    ("survey", "scaled", {}),
    ("drive-tunnel", "raw", {"gnss": {"outages": [{"start_s": 3.0, "end_s": 6.0}]}}),  # no-fix messages
    ("survey-latency", "raw", {"gnss": {"fix_drops": [{"start_s": 2.0, "end_s": 4.0, "fix_type": 2}]}}),
    ("multirotor", "scaled", {"truth": {"message": "hil_state_quaternion", "rate_hz": 50.0}}),
    ("drive", "raw", {"imu": {"rate_hz": 1000.0}, "gnss": {"rate_hz": 10.0}}),
    ("survey", "highres", {"imu": {"rate_hz": 50.0}, "gnss": {"rate_hz": 1.0}}),
])
def test_navsvc_codec_decodes_the_frames_to_exactly_the_samples(name, imu_msg, over):
    """Two independent decodings agree to the bit: the emitter's (from its model arrays) and the codec's."""
    from navsvc.io.codec import Decoder

    e = Emitter(load_scenario(name, {"duration_s": 10.0, **over}), seed=6, imu_msg=imu_msg)
    dec = Decoder()
    got = [d.sample for t, f in e.frames() for d in dec.feed(f) if d.sample is not None]
    assert got == list(e.samples())
    assert not dec.rejected()


def test_hil_state_quaternion_truth_within_its_quantisation():
    e = Emitter(load_scenario("survey", {"duration_s": 5.0, "truth": {"message": "hil_state_quaternion"}}))
    msgs = _parse(e.frames())
    hil = [m for _, m in msgs if m.get_type() == "HIL_STATE_QUATERNION"]
    assert len(hil) == len(e.truth) and not any(m.get_type() == "SIM_STATE" for _, m in msgs)
    truth = [s for s in e.samples() if isinstance(s, TruthSample)]
    tr = e.truth
    for i, (m, s) in enumerate(zip(hil, truth)):
        assert m.time_usec == s.time_us == tr.time_us[i]
        assert abs(m.lat * 1e-7 - math.degrees(tr.lat[i])) <= 0.5e-7 and abs(m.alt / 1000 - tr.alt[i]) <= 0.0005
        assert np.abs(np.array(s.vel_n) - tr.vel_n[i]).max() <= 0.005
        assert np.abs(np.array(s.quat_nb) - tr.quat_nb[i]).max() < 1e-7
        assert m.true_airspeed == round(np.linalg.norm(tr.vel_n[i]) * 100)


def test_reported_accuracies_match_the_errors_over_a_long_run():
    """Over 6 h (360 correlation times) the error spread is what h_acc / v_acc / vel_acc say."""
    sc = load_scenario("multirotor", {"duration_s": 6 * 3600.0, "imu": {"rate_hz": 10.0}})
    e = Emitter(sc, seed=9)
    g = e.gnss
    std = np.std(g.error_n, axis=0)
    assert std[:2] == pytest.approx([g.h_acc_m[0]] * 2, rel=0.1)
    assert std[2] == pytest.approx(g.v_acc_m[0], rel=0.1)
    vel_err = g.vel_n - interpolate(e.truth, g.valid_us)["vel_n"]
    assert np.std(vel_err[:, :2], axis=0) == pytest.approx([g.vel_acc_m_s[0]] * 2, rel=0.05)


@pytest.mark.parametrize("name", ["multirotor", "drive-tunnel", "survey-latency", "realistic-multirotor",
                                  "realistic-pedestrian"])
def test_the_run_is_the_same_whatever_its_pieces(monkeypatch, name):
    # GIVEN one scenario and seed, generated in pieces of 20 s (the default), 0.37 s and 3 s
    import sitl.emitter as emitter_module

    def run(piece_s):
        monkeypatch.setattr(emitter_module, "PIECE_S", piece_s)
        em = Emitter(load_scenario(name, {"duration_s": 25.0}), seed=3)
        return list(em.stream(records=True))
    # THEN every frame and every truth record is the same (the draws do not depend on the pieces)
    whole = run(20.0)
    assert len(whole) > 1000
    assert run(0.37) == whole
    assert run(3.0) == whole


@pytest.mark.parametrize("name,mav_type,kind", [("realistic-car", 10, "car"), ("realistic-pedestrian", 0, "pedestrian"),
                                                ("realistic-plane", 1, "plane"), ("multirotor", 2, "multirotor")])
def test_the_heartbeat_says_what_the_vehicle_is(name, mav_type, kind):
    from navsvc.bench.scenarios import operator_config
    from navsvc.io.codec import vehicle_kind

    # the walker runs the drive's trajectory, but is no ground rover: MAVLink's generic type
    sc = load_scenario(name, {"trajectory": {"duration_s": 2.0}})
    beats = [m for _, m in _parse(Emitter(sc, seed=1).frames()) if m.get_type() == "HEARTBEAT"]
    assert beats and {m.type for m in beats} == {mav_type}
    # and the scenario bench's operator tells the filter what a live run hears (or, for the
    # walker, what its operator knows)
    assert operator_config(sc).vehicle == kind == (vehicle_kind(mav_type) or "pedestrian")


def test_the_alignment_on_the_emitter_says_its_declination_in_its_one_statustext():
    # GIVEN navsvc on the emitter, told its date WHEN it aligns THEN one STATUSTEXT says the
    # alignment and the model's declination (two of one kind at once: the second was suppressed)
    from pymavlink.dialects.v20 import common as mavlink2
    from navsvc.geomag import decimal_year
    from navsvc.service import Pipeline, load_config, sim_frames
    sent = []
    pipe = Pipeline(load_config(), None, sent.append)
    frames, info = sim_frames("survey", 1)
    pipe.set_date(decimal_year(info["date"]))
    for t, frame in frames:
        pipe.feed(frame)
        if t > 5_000_000:
            break
    mav = mavlink2.MAVLink(None)
    texts: dict = {}  # a long text's chunks share an id (0: a text of one frame)
    for k, m in enumerate(m for m in mav.parse_buffer(b"".join(sent)) or [] if m.get_type() == "STATUSTEXT"):
        texts[m.id or -k] = texts.get(m.id or -k, "") + m.text
    aligned = [x for x in texts.values() if x.startswith("aligned")]
    assert len(aligned) == 1 and aligned[0].endswith(", declination 5.6 deg (WMM)")
    assert pipe.counts["statustext_suppressed"] == 0
