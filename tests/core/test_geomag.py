"""The World Magnetic Model wrapper against NOAA's published WMM2025 test values."""

import math

import pytest

pytest.importorskip("pygeomag", reason="navsvc.geomag wraps pygeomag (a base dependency)")

from navsvc import geomag  # noqa: E402
from navsvc.geomag import declination_rad, field_ned  # noqa: E402

# WMM2025_TestValues.txt (NOAA NCEI, WMM2025COF.zip): year, height above the ellipsoid km,
# latitude and longitude deg, declination deg, then X (north), Y (east), Z (down) nT
WMM2025 = [
    (2025.0, 65, 43, 93, 0.50, 24299.852822, 210.517066, 50037.923998),
    (2025.0, 51, -33, 109, -5.49, 21737.778822, -2090.274098, -52710.003920),
    (2025.0, 18, 0, 21, 1.29, 29274.811882, 659.800118, -14316.722540),
    (2025.5, 6, -36, -137, 20.28, 23781.930678, 8786.698927, -32577.518648),
]


@pytest.mark.parametrize("year, h_km, lat, lon, dec, x, y, z", WMM2025)
def test_the_published_wmm2025_values(year, h_km, lat, lon, dec, x, y, z):
    n, e, d = field_ned(math.radians(lat), math.radians(lon), h_km * 1000.0, year)
    # published to 1e-6 nT; the port agrees to well under 1 nT (1e-5 gauss)
    assert (n * 1e5, e * 1e5, d * 1e5) == pytest.approx((x, y, z), abs=0.5)
    assert math.degrees(declination_rad(math.radians(lat), math.radians(lon), h_km * 1000.0, year)) == \
        pytest.approx(dec, abs=0.005)  # published to 0.01 deg


def test_the_shared_px4_logs_declination_is_what_ekf2_took():
    # sample_px4_events.ulg, Zurich 2024-03-18: EKF2_MAG_DECL 3.32 deg, PX4's own WMM table
    dec = math.degrees(declination_rad(math.radians(47.3977), math.radians(8.5456), 488.0, 2024.21))
    assert dec == pytest.approx(3.32, abs=0.15)


def test_years_and_positions_outside_the_model_name_the_argument():
    with pytest.raises(ValueError, match="year"):
        field_ned(0.0, 0.0, 0.0, 2031.0)
    with pytest.raises(ValueError, match="lat_rad"):
        field_ned(2.0, 0.0, 0.0, 2026.0)
    with pytest.raises(ValueError, match="alt_m"):
        field_ned(0.0, 0.0, 1e7, 2026.0)
    # longitudes wrap; the year's own five-year model is used
    assert field_ned(0.1, math.radians(200.0), 0.0, 2026.0) == pytest.approx(field_ned(0.1, math.radians(-160.0), 0.0, 2026.0))
    assert field_ned(0.7, 0.3, 0.0, 2030.0)[0] > 0.1
    assert field_ned(0.7, 0.3, 0.0, 2012.0)[0] > 0.1


def test_load_reads_the_model_of_the_year_ahead_of_its_first_field():
    geomag._model.cache_clear()
    geomag.load(2026.5)
    assert geomag._model.cache_info().currsize == 1
    geomag.field_ned(0.78, 0.35, 100.0, 2026.9)  # the same five-year model: no second read
    assert geomag._model.cache_info().misses == 1
    geomag.load(float("nan"))  # outside the models: nothing read, and field_ned still says why
    geomag.load(2040.0)
    assert geomag._model.cache_info().misses == 1
