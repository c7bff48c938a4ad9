"""The magnetometer's heading (navsvc.magnetometer): H against a numerical derivative, the field
checks, and (GIVEN/WHEN/THEN on truthgen's flight) what it does for the heading in an outage."""

import dataclasses
import math

import numpy as np
import pytest

import truthgen
from navsvc import magnetometer
from navsvc.rotation import euler_to_dcm, quat_to_euler, skew, wrap_pi
from test_filter_faults import S, config, flight, fly, horizontal

DECLINATION = math.atan2(0.02, 0.22)  # of truthgen's field


def test_heading_row_is_the_derivative_of_the_field_angle():
    # GIVEN a tilted attitude, a field, and INS attitude errors (C_nb(ins) = (I - [phi x]) C_nb)
    rng = np.random.default_rng(5)
    c_nb = euler_to_dcm(0.3, -0.2, 2.5)
    m_b = c_nb.T @ np.array([0.2, -0.05, 0.45])
    phi = 1e-4 * rng.normal(size=3)

    def y(phi_):
        return magnetometer.heading(np.eye(15), magnetometer.field_n((np.eye(3) - skew(phi_)) @ c_nb, m_b),
                                    0.1, 0.05)[0][0]

    _, h, groups = magnetometer.heading(np.eye(15), magnetometer.field_n((np.eye(3) - skew(phi)) @ c_nb, m_b),
                                        0.1, 0.05)
    # THEN H predicts the change of y to first order, and only the attitude errors enter
    d = 1e-6 * rng.normal(size=3)
    assert h[0, 6:9] @ d == pytest.approx(y(phi + d) - y(phi), rel=1e-3)
    assert not h[0, :6].any() and not h[0, 9:].any()
    assert groups[0].name == "mag" and groups[0].r_var == pytest.approx(0.05 ** 2)


def test_the_field_check_learns_the_first_field_and_rejects_what_is_not_the_earths():
    check = magnetometer.FieldCheck(0.2, 0.15)
    earth_n = (0.22, 0.02, 0.42)
    assert check.reason(earth_n) is None  # learnt
    assert check.reason((0.0, 0.24, 0.40)) is None  # another heading: the same strength and dip
    assert "strength" in check.reason((0.44, 0.04, 0.84))
    assert "dip" in check.reason((0.42, 0.02, 0.22))
    modelled = magnetometer.FieldCheck(0.2, 0.15, expected_n=(0.1, 0.0, 0.1))
    assert "strength" in modelled.reason(earth_n)


def _yaw_errors(run, sols):
    idx = {t: i for i, t in enumerate(run.truth_t)}
    return np.array([wrap_pi(quat_to_euler(s.quat_nb)[2] - run.truth[idx[s.time_us], 6]) for s in sols])


def _outage(mag_on, imu=None, gyro_bias_sigma=None):
    run = flight(mag=True)
    fixes = [f for f in run.fixes if not 60 * S <= f.time_us < 120 * S]
    sections = {"align": {"mag_declination_rad": DECLINATION}, "mag": {"enabled": mag_on}}
    if gyro_bias_sigma is not None:
        sections["imu"] = {"gyro_bias_sigma": gyro_bias_sigma}
    nav, sols, _, _ = fly(run, fixes, imu=imu, cfg=config(**sections))
    t, pe, _ = truthgen.errors(sols, run)
    end = np.searchsorted(t, 119 * S)
    return nav, abs(_yaw_errors(run, sols)[end]), horizontal(pe)[end]


def test_the_magnetometer_holds_a_heading_the_ins_is_unsure_of_through_a_60_s_outage():
    # GIVEN the flight with a magnetometer and no GPS from 60 s to 120 s, and a filter that takes
    # its gyros' bias for unstable (3 mrad/s), so its heading soon grows uncertain in the outage
    # WHEN it is flown with the magnetometer's heading and without
    nav, _, pos_on = _outage(True, gyro_bias_sigma=3e-3)
    _, _, pos_off = _outage(False, gyro_bias_sigma=3e-3)
    # THEN it was fused, and the position at the outage end is better (measured 45 m against 80 m)
    assert nav.mag_fused > 200
    assert not any(k.startswith("mag") for k in nav.rejected)
    assert pos_on < 0.7 * pos_off
    inside = nav.inside()
    assert inside["aid"]["mag"]["fused_count"] == inside["aid_fused"]["mag"] == nav.mag_fused
    assert "mag" in inside["nis_per_dof"]


def test_while_the_ins_holds_its_heading_the_offset_is_learnt_not_fused():
    # GIVEN the same flight with the filter's default gyros: the GNSS, then the gyros, hold the
    # heading to better than mag.held_sigma_rad throughout
    nav, _, pos_on = _outage(True)
    _, _, pos_off = _outage(False)
    # THEN the magnetometer is fused only at the start, its offset learnt near 0, and the
    # position no worse (measured: 27 fused, 27.4 m against 27.6 m)
    assert nav.mag_fused < 60
    assert abs(nav.inside()["mag_heading_offset"]) < math.radians(0.1)
    assert pos_on <= 1.02 * pos_off
    # GIVEN a magnetometer 5 deg off (soft iron, a sensor not square with the IMU) and a filter
    # unsure of its gyros, so that it is fused in the outage
    c, s = math.cos(math.radians(5.0)), math.sin(math.radians(5.0))
    turned = [dataclasses.replace(x, mag_b=(c * x.mag_b[0] - s * x.mag_b[1], s * x.mag_b[0] + c * x.mag_b[1],
                                            x.mag_b[2])) for x in flight(mag=True).imu]
    nav5, _, pos5 = _outage(True, imu=turned, gyro_bias_sigma=3e-3)
    _, _, pos_none = _outage(False, gyro_bias_sigma=3e-3)
    # THEN its offset is learnt while the GNSS holds the heading, taken off in the outage, and
    # the position is no worse than without it (measured: offset 4.9 deg, 73 m against 80 m)
    assert math.degrees(nav5.inside()["mag_heading_offset"]) == pytest.approx(5.0, abs=0.5)
    assert nav5.mag_fused > 200 and pos5 <= pos_none


def test_a_disturbed_field_is_counted_and_not_fused():
    # GIVEN a motor's field (0.3 gauss on the body x axis) from 70 s to 90 s of the outage
    run = flight(mag=True)
    imu = [dataclasses.replace(s, mag_b=(s.mag_b[0] + 0.3, s.mag_b[1], s.mag_b[2]))
           if 70 * S <= s.time_us < 90 * S else s for s in run.imu]
    nav, yaw, pos = _outage(True, imu=imu)
    _, yaw_clean, _ = _outage(True)
    # THEN those samples are refused as interference, counted, and the heading is as good as
    # without them, to a tenth of a degree
    refused = sum(v for k, v in nav.rejected.items() if k.endswith("(interference)"))
    assert 20 * 5 - 1 <= refused <= 20 * 5 + 1  # 20 s at 5 Hz (measured: 47 by strength, 53 by dip)
    assert math.degrees(abs(yaw - yaw_clean)) < 0.1


def test_no_fusion_where_the_declination_is_unknown():
    # GIVEN no declination set and no date (the model cannot say it)
    run = flight(mag=True)
    nav, _, _, _ = fly(run)
    # THEN the magnetometer gave the start's heading but is not fused in flight
    assert nav.mag_fused == 0
