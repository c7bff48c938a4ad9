"""navsvc.fix_earth: which Earth the fixes lie on, from their positions against their velocities."""

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.fix_earth import FixEarth

LAT0, ALT = math.radians(-35.36), 584.0


def _fly(fe, r_north, r_east, heading_deg=0.0, speed=10.0, seconds=300.0, pos_noise=0.0, vel_noise=0.0, seed=1):
    """5 Hz fixes of a vehicle at ``speed`` on ``heading_deg``, its latitude and longitude moved
    by the distance over ``r_north`` and ``r_east`` (None: the ellipsoid's, plus the height);
    every sphere ``fe`` gave, in order."""
    rng = np.random.default_rng(seed)
    lat, lon, out = LAT0, 0.0, []
    vn, ve = speed * math.cos(math.radians(heading_deg)), speed * math.sin(math.radians(heading_deg))
    m, n = earth.radii(LAT0)
    rn = r_north or m + ALT
    re = r_east or n + ALT
    for k in range(int(seconds * 5)):
        lat += vn * 0.2 / rn
        lon += ve * 0.2 / (re * math.cos(lat))
        noise = rng.normal(0.0, pos_noise, 2)
        got = fe.add(k * 200_000, lat + noise[0] / rn, lon + noise[1] / (re * math.cos(lat)), ALT,
                     (vn + rng.normal(0.0, vel_noise), ve + rng.normal(0.0, vel_noise)))
        if got is not None:
            out.append((k * 0.2, got))
    return out


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 180.0, 45.0])
def test_a_simulators_sphere_is_found_on_any_heading(heading_deg):
    # GIVEN fixes on ArduPilot SITL's sphere (6378100 m, the height not added)
    # WHEN 300 s are flown at 10 m/s
    got = _fly(FixEarth(), 6378100.0, 6378100.0, heading_deg)
    # THEN the sphere is taken within 150 m of flight, and refined to within 10 m of its radius
    # (the height, which the INS adds, taken off)
    assert got and got[0][0] * 10.0 <= 150.0
    assert got[-1][1] + ALT == pytest.approx(6378100.0, abs=10.0)


def test_back_and_forth_counts_each_way():
    fe = FixEarth()
    got = _fly(fe, 6378100.0, 6378100.0, 0.0, seconds=10.0) + _fly(fe, 6378100.0, 6378100.0, 180.0, seconds=20.0)
    assert got and got[-1][1] + ALT == pytest.approx(6378100.0, abs=30.0)


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 30.0])
def test_a_real_receivers_noise_never_refutes_the_ellipsoid(heading_deg):
    # GIVEN fixes on the ellipsoid with a stand-alone receiver's noise (0.5 m, 5 cm/s) or an RTK
    # one's (2 cm, 2 cm/s), over 20 min at 10 m/s
    for pos, vel in ((0.5, 0.05), (0.02, 0.02)):
        fe = FixEarth()
        # THEN no sphere is ever taken
        assert _fly(fe, None, None, heading_deg, seconds=1200.0, pos_noise=pos, vel_noise=vel) == []
        assert fe.sphere_m is None


def test_slow_steps_do_not_count():
    assert _fly(FixEarth(), 6378100.0, 6378100.0, 0.0, speed=0.8, seconds=600.0) == []


def test_an_earth_that_is_no_sphere_is_not_taken():
    # off the ellipsoid on both axes, but by radii no one sphere has
    assert _fly(FixEarth(), 6378100.0, 6330000.0, 45.0) == []
