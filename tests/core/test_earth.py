"""Analytic checks of the WGS-84 model."""

import math

import numpy as np
import pytest

from navsvc import earth


def test_normal_gravity_at_equator_and_pole():
    assert earth.gravity(0.0, 0.0) == pytest.approx(9.7803253359, abs=1e-9)
    assert earth.gravity(math.pi / 2, 0.0) == pytest.approx(9.8321849379, abs=1e-6)


def test_gravity_falls_about_3_086e_6_per_metre():
    g0 = earth.gravity(0.8, 0.0)
    assert (g0 - earth.gravity(0.8, 1000.0)) / 1000.0 == pytest.approx(3.086e-6, rel=0.01)


def test_radii_of_curvature():
    r_n, r_e = earth.radii(0.0)
    assert r_e == pytest.approx(earth.A)
    assert r_n == pytest.approx(earth.A * (1 - earth.E2))
    r_n, r_e = earth.radii(math.pi / 2)
    assert r_n == pytest.approx(r_e)


def test_a_sphere_has_one_radius_everywhere():
    assert earth.radii(math.radians(-35.0), 6378100.0) == (6378100.0, 6378100.0)
    assert earth.radii(0.3, 0.0) == earth.radii(0.3)


@pytest.mark.parametrize("lat,lon,alt", [(0.0, 0.0, 0.0), (0.785, -2.1, 1234.5), (-1.2, 3.0, -50.0), (1.55, 0.3, 8000.0)])
def test_ecef_round_trip(lat, lon, alt):
    back = earth.ecef_to_lla(*earth.lla_to_ecef(lat, lon, alt))
    assert back[0] == pytest.approx(lat, abs=1e-12)
    assert back[1] == pytest.approx(lon, abs=1e-12)
    assert back[2] == pytest.approx(alt, abs=1e-6)


def test_ned_round_trip_and_directions():
    origin = (math.radians(44.8), math.radians(20.4), 120.0)
    pos = (1500.0, -700.0, -35.0)
    lla = earth.ned_to_lla(pos, origin)
    back = earth.lla_to_ned(*lla, origin)
    assert back == pytest.approx(pos, abs=1e-6)
    # 1 m north is 1/R_N radians of latitude
    r_n, _ = earth.radii(origin[0])
    north = earth.lla_to_ned(origin[0] + 1.0 / (r_n + origin[2]), origin[1], origin[2], origin)
    assert north == pytest.approx((1.0, 0.0, 0.0), abs=1e-6)


def test_transport_rate_of_eastward_flight():
    w = earth.transport_rate_n(0.0, 0.0, (0.0, 100.0, 0.0))
    assert w[0] == pytest.approx(100.0 / earth.A)
    assert w[1] == 0.0 and w[2] == pytest.approx(0.0)


def test_local_frame_is_lla_to_ned_with_the_origin_worked_out_once():
    # GIVEN an origin and points up to 20 km away, 3 km up or down
    rng = np.random.default_rng(4)
    origin = (math.radians(47.0), math.radians(8.5), 420.0)
    frame = earth.LocalFrame(origin)
    for _ in range(200):
        n, e, d = rng.uniform(-20e3, 20e3), rng.uniform(-20e3, 20e3), rng.uniform(-3e3, 3e3)
        lla = earth.ned_to_lla((n, e, d), origin)
        # THEN both give the point back to well under a millimetre
        assert frame.ned(*lla) == pytest.approx(earth.lla_to_ned(*lla, origin), abs=1e-6)
        assert frame.ned(*lla) == pytest.approx((n, e, d), abs=1e-4)


def test_array_forms_match_the_scalar_ones():
    origin = (math.radians(-35.36), math.radians(149.17), 584.0)
    pts = [(120.0, -340.0, -50.0), (-2000.0, 15.0, 3.0), (0.0, 0.0, 0.0)]
    lla = np.array([earth.ned_to_lla(p, origin) for p in pts])
    np.testing.assert_allclose(earth.lla_to_ned_array(lla[:, 0], lla[:, 1], lla[:, 2], origin), pts, atol=1e-6)
    r_n, r_e = earth.radii_array(lla[:, 0])
    assert (r_n[1], r_e[1]) == earth.radii(lla[1, 0])
    lat, alt = np.array([0.0, 0.3, 0.78, 1.2]), np.array([0.0, 100.0, 500.0, 3000.0])
    assert earth.gravity_array(lat, alt) == pytest.approx([earth.gravity(a, b) for a, b in zip(lat, alt)], rel=1e-15)


def test_ned_offset_of_a_known_offset_and_across_the_antimeridian():
    lat, alt = math.radians(45.0), 100.0
    r_n, r_e = earth.radii(lat)
    for lon in (math.radians(20.0), math.pi - 1e-7):
        lon_sol = lon + 4.0 / ((r_e + alt) * math.cos(lat))
        lon_sol = (lon_sol + math.pi) % (2 * math.pi) - math.pi  # past 180 deg it reads -180 + x
        d = earth.ned_offset(lat + 3.0 / (r_n + alt), lon_sol, alt - 2.0, lat, lon, alt)
        np.testing.assert_allclose(d, [3.0, 4.0, 2.0], atol=1e-6)
