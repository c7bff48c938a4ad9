"""The Earth's main magnetic field from the World Magnetic Model (WMM), through pygeomag.

:func:`field_ned` gives the field a magnetometer at rest should see (NED,
gauss) and :func:`declination_rad` the angle from true to magnetic north
(east positive), for a geodetic position and a decimal year. pygeomag is
NOAA's WMM C code ported to pure Python, with the coefficient files from
WMM2010 to WMM2025; each year is computed with the model of its five-year
span. Pure computation: no I/O beyond reading the package's coefficients
once per model.

The WMM's own accuracy is about 0.3-0.5 deg of declination at mid latitudes
(its uncertainty estimates), and it knows nothing of local anomalies (steel,
motors, magnetised rock): a vehicle's magnetometer sees those too.
"""

from __future__ import annotations

import calendar
import math
from functools import lru_cache

_FIRST_YEAR, _LAST_YEAR = 2010.0, 2030.0  # the span of the models pygeomag ships
_NT_PER_GAUSS = 1e5


@lru_cache(maxsize=8)
def _model(span_start: int):
    from pygeomag import GeoMag

    return GeoMag(base_year=span_start)


def field_ned(lat_rad: float, lon_rad: float, alt_m: float, year: float) -> tuple[float, float, float]:
    """The main field (north, east, down) in gauss at a geodetic position and decimal year.

    Parameters
    ----------
    lat_rad, lon_rad : float
        Geodetic (WGS-84) latitude and longitude, rad.
    alt_m : float
        Height above the WGS-84 ellipsoid, m (a height above sea level is within
        a few nT: the geoid is at most ~100 m from the ellipsoid).
    year : float
        Decimal year, e.g. 2026.5.

    Raises
    ------
    ValueError
        A position or year outside the model (years 2010.0 to 2030.0).
    """
    lat, lon = math.degrees(lat_rad), math.degrees(lon_rad)
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise ValueError(f"lat_rad = {lat_rad!r}: must be within [-pi/2, pi/2]")
    if not math.isfinite(lon):
        raise ValueError(f"lon_rad = {lon_rad!r}: must be finite")
    if not (math.isfinite(alt_m) and -1000.0 <= alt_m <= 850_000.0):
        raise ValueError(f"alt_m = {alt_m!r}: the model holds from -1 km to 850 km")
    if not (math.isfinite(year) and _FIRST_YEAR <= year <= _LAST_YEAR):
        raise ValueError(f"year = {year!r}: the models pygeomag ships cover {_FIRST_YEAR:g} to {_LAST_YEAR:g}")
    lon = (lon + 180.0) % 360.0 - 180.0
    r = _model(_span(year)).calculate(glat=lat, glon=lon, alt=alt_m / 1000.0, time=float(year))
    return (r.x / _NT_PER_GAUSS, r.y / _NT_PER_GAUSS, r.z / _NT_PER_GAUSS)


def _span(year: float) -> int:
    """The first year of the five-year model that holds ``year`` (2030.0 itself is the end of
    WMM2025's span)."""
    return min(int(year // 5 * 5), int(_LAST_YEAR) - 5)


def load(year: float) -> None:
    """Read the model that holds ``year`` now (its coefficients: about 30 ms), so that the first
    field asked of it costs what every later one does (a live run asks at alignment, on its
    sample path). A year outside the models is left to :func:`field_ned` to refuse."""
    if math.isfinite(year) and _FIRST_YEAR <= year <= _LAST_YEAR:
        _model(_span(year))


def declination_rad(lat_rad: float, lon_rad: float, alt_m: float, year: float) -> float:
    """Magnetic declination (true to magnetic north, east positive), rad. See :func:`field_ned`."""
    n, e, _ = field_ned(lat_rad, lon_rad, alt_m, year)
    return math.atan2(e, n)


def decimal_year(date: str) -> float:
    """``YYYY-MM-DD`` as a decimal year (the day's start), for the magnetic model."""
    y, m, d = (int(v) for v in date.split("-"))
    start = calendar.timegm((y, 1, 1, 0, 0, 0))
    return y + (calendar.timegm((y, m, d, 0, 0, 0)) - start) / (calendar.timegm((y + 1, 1, 1, 0, 0, 0)) - start)
