"""The WGS-84 Earth: radii of curvature, normal gravity, Earth and transport rates,
and conversions between geodetic coordinates, ECEF and local NED about an origin.

Plain floats in, plain floats (or tuples) out: these run once per IMU sample. The few
``*_array`` forms take numpy arrays, for the analysis of whole tracks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

A = 6378137.0  # semi-major axis, m
F = 1.0 / 298.257223563  # flattening
E2 = F * (2.0 - F)  # first eccentricity squared
B = A * (1.0 - F)  # semi-minor axis, m
RATE = 7.292115e-5  # Earth rotation rate, rad/s
GM = 3.986004418e14  # m^3/s^2
# Somigliana normal gravity constants
GAMMA_E = 9.7803253359  # at the equator, m/s^2
K_SOM = 0.00193185265241
M_SOM = RATE**2 * A**2 * B / GM
MEAN_RADIUS = 6371008.8  # m, for Schuler-period figures


def radii(lat: float, sphere: float = 0.0) -> tuple[float, float]:
    """(meridian radius R_N, prime-vertical radius R_E) at geodetic latitude, m: the WGS-84
    ellipsoid's, or both ``sphere`` where that is not 0 (a simulator's spherical Earth)."""
    if sphere > 0.0:
        return sphere, sphere
    s2 = math.sin(lat) ** 2
    d = 1.0 - E2 * s2
    r_e = A / math.sqrt(d)
    r_n = r_e * (1.0 - E2) / d
    return r_n, r_e


def gravity(lat: float, alt: float) -> float:
    """Normal gravity magnitude (down positive) at latitude and height above the ellipsoid, m/s^2.

    Somigliana's formula with the second-order free-air height correction.
    """
    s2 = math.sin(lat) ** 2
    g0 = GAMMA_E * (1.0 + K_SOM * s2) / math.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + M_SOM - 2.0 * F * s2) * alt + 3.0 / A**2 * alt * alt)


# the same two compiled, for the numba kernels (strapdown, error model)
radii_jit = njit(cache=True)(radii)
gravity_jit = njit(cache=True)(gravity)


# the array forms loop over the compiled scalar ones: one formula, not a numpy copy of it
@njit(cache=True)
def _radii_each(lat):
    r_n, r_e = np.empty_like(lat), np.empty_like(lat)
    for i in range(lat.shape[0]):
        r_n[i], r_e[i] = radii_jit(lat[i], 0.0)
    return r_n, r_e


def radii_array(lat) -> tuple[np.ndarray, np.ndarray]:
    """:func:`radii` of an array of latitudes: ``(R_N, R_E)``, each of ``lat``'s shape."""
    lat = np.asarray(lat, dtype=float)
    r_n, r_e = _radii_each(np.ascontiguousarray(lat.reshape(-1)))
    return r_n.reshape(lat.shape), r_e.reshape(lat.shape)


@njit(cache=True)
def _gravity_each(lat, alt):
    g = np.empty_like(lat)
    for i in range(lat.shape[0]):
        g[i] = gravity_jit(lat[i], alt[i])
    return g


def gravity_array(lat, alt) -> np.ndarray:
    """:func:`gravity` of arrays of latitude and height (broadcast together)."""
    lat, alt = np.broadcast_arrays(np.asarray(lat, dtype=float), np.asarray(alt, dtype=float))
    return _gravity_each(np.ascontiguousarray(lat.reshape(-1)), np.ascontiguousarray(alt.reshape(-1))).reshape(lat.shape)


def earth_rate_n(lat: float) -> tuple[float, float, float]:
    """Earth rotation rate in the NED frame, rad/s."""
    return (RATE * math.cos(lat), 0.0, -RATE * math.sin(lat))


def transport_rate_n(lat: float, alt: float, vel_n: tuple[float, float, float]) -> tuple[float, float, float]:
    """Rotation rate of NED with respect to the Earth for a vehicle moving at vel_n, rad/s."""
    r_n, r_e = radii(lat)
    vn, ve, _ = vel_n
    return (ve / (r_e + alt), -vn / (r_n + alt), -ve * math.tan(lat) / (r_e + alt))


def lla_to_ecef(lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    _, r_e = radii(lat)
    cl = math.cos(lat)
    return ((r_e + alt) * cl * math.cos(lon), (r_e + alt) * cl * math.sin(lon),
            (r_e * (1.0 - E2) + alt) * math.sin(lat))


def lla_to_ecef_array(lat, lon, alt) -> np.ndarray:
    """:func:`lla_to_ecef` of arrays: ``(3, n)`` metres."""
    lat, lon, alt = (np.asarray(v, dtype=float) for v in (lat, lon, alt))
    _, r_e = radii_array(lat)
    cl = np.cos(lat)
    return np.stack([(r_e + alt) * cl * np.cos(lon), (r_e + alt) * cl * np.sin(lon),
                     (r_e * (1.0 - E2) + alt) * np.sin(lat)])


def ecef_to_lla(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Geodetic latitude, longitude (rad) and height (m) from ECEF, by Bowring's iteration."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    lat = math.atan2(z, p * (1.0 - E2))
    for _ in range(5):
        _, r_e = radii(lat)
        alt = p / math.cos(lat) - r_e if abs(lat) < 1.3 else z / math.sin(lat) - r_e * (1.0 - E2)
        lat_new = math.atan2(z, p * (1.0 - E2 * r_e / (r_e + alt)))
        if abs(lat_new - lat) < 1e-13:
            lat = lat_new
            break
        lat = lat_new
    _, r_e = radii(lat)
    alt = p / math.cos(lat) - r_e if abs(lat) < 1.3 else z / math.sin(lat) - r_e * (1.0 - E2)
    return lat, lon, alt


def _mat_ne(lat: float, lon: float) -> tuple[tuple[float, float, float], ...]:
    """Rows of the ECEF->NED rotation at (lat, lon)."""
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return ((-sl * co, -sl * so, cl), (-so, co, 0.0), (-cl * co, -cl * so, -sl))


def lla_to_ned(lat: float, lon: float, alt: float, origin: tuple[float, float, float]) -> tuple[float, float, float]:
    """Local NED position (m) of a geodetic point about ``origin = (lat, lon, alt)``."""
    x, y, z = lla_to_ecef(lat, lon, alt)
    x0, y0, z0 = lla_to_ecef(*origin)
    d = (x - x0, y - y0, z - z0)
    r = _mat_ne(origin[0], origin[1])
    return tuple(r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2] for i in range(3))


def lla_to_ned_array(lat, lon, alt, origin: tuple[float, float, float]) -> np.ndarray:
    """:func:`lla_to_ned` of arrays: ``(n, 3)`` NED metres about ``origin = (lat, lon, alt)``."""
    d = lla_to_ecef_array(lat, lon, alt) - np.array(lla_to_ecef(*origin))[:, None]
    return (np.array(_mat_ne(origin[0], origin[1])) @ d).T


@njit(cache=True)
def ned_offset(lat: float, lon: float, alt: float, lat_ref: float, lon_ref: float, alt_ref: float,
               ) -> tuple[float, float, float]:
    """NED metres of a geodetic point from a reference point, in the NED frame at the reference.

    Linearised about the reference: for the metres-sized differences it is used for (a
    solution against its truth) it is exact to ~1e-6 of them and needs no ECEF round trip.
    Compiled, so that the numba kernel of :func:`navsvc.truth.minus_truth` calls it too.
    """
    r_n, r_e = radii_jit(lat_ref)
    d_lon = lon - lon_ref
    if abs(d_lon) > math.pi:  # across the antimeridian (tested, not wrapped always: exact otherwise)
        d_lon -= math.copysign(2.0 * math.pi, d_lon)
    return ((lat - lat_ref) * (r_n + alt_ref), d_lon * (r_e + alt_ref) * math.cos(lat_ref), alt_ref - alt)


class LocalFrame:
    """Local NED about a fixed ``origin = (lat, lon, alt)``, with the origin's ECEF point and
    rotation worked out once (:func:`lla_to_ned` redoes them on every call)."""

    __slots__ = ("origin", "_ecef0", "_r")

    def __init__(self, origin: tuple[float, float, float]):
        self.origin = origin
        self._ecef0 = lla_to_ecef(*origin)
        self._r = _mat_ne(origin[0], origin[1])

    def ned(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """Local NED position (m) of a geodetic point."""
        (x0, y0, z0), r = self._ecef0, self._r
        sl, cl = math.sin(lat), math.cos(lat)
        # R_E inline, not through radii(): this runs for every solution, reuses sin(lat), and
        # its exact arithmetic is what the golden replay's positions were made with
        r_e = A / math.sqrt(1.0 - E2 * sl * sl)
        k = (r_e + alt) * cl
        dx, dy, dz = k * math.cos(lon) - x0, k * math.sin(lon) - y0, (r_e * (1.0 - E2) + alt) * sl - z0
        return (r[0][0] * dx + r[0][1] * dy + r[0][2] * dz, r[1][0] * dx + r[1][1] * dy,
                r[2][0] * dx + r[2][1] * dy + r[2][2] * dz)


def ned_to_lla(pos_n: tuple[float, float, float], origin: tuple[float, float, float]) -> tuple[float, float, float]:
    """Geodetic point (rad, rad, m) at local NED ``pos_n`` about ``origin``."""
    r = _mat_ne(origin[0], origin[1])
    x0, y0, z0 = lla_to_ecef(*origin)
    n, e, d = pos_n
    return ecef_to_lla(x0 + r[0][0] * n + r[1][0] * e + r[2][0] * d,
                       y0 + r[0][1] * n + r[1][1] * e + r[2][1] * d,
                       z0 + r[0][2] * n + r[1][2] * e + r[2][2] * d)
