"""Which Earth the fixes are drawn on, learnt from their own positions against their velocities.

A receiver reports positions and velocities of one solution on the WGS-84 ellipsoid, so that
the position's step between two fixes, in radians, times the ellipsoid's radius of curvature
(plus the height) is the velocity's integral over the same time. A simulator may place its
vehicle on a sphere instead: ArduPilot SITL moves latitude by the north distance over
6378100 m, where the ellipsoid's meridian radius is 6356-6399 km; on the ellipsoid its fixes'
positions then drift from their velocities by up to 0.3 % of the distance flown. An INS held to
both by centimetre fixes can follow only one; the filter's slow receiver-error states take up
the rest and hold the INS metres from the fixes (00000169 told nothing: 1.3 m after 90 s).

Along each axis (north, and east times the latitude's cosine), the radius the fixes imply is
the velocity's distance over the position's angle, summed over fix pairs where the speed along
the axis is at least ``min_speed`` (the sign of the step counts the distance: a lag between the
two, or a turn, cancels over the sum). It is taken over chunks of ``chunk_m`` of distance, and
the mean of ``min_chunks`` or more decides: the ellipsoid is refuted where the mean is off it
by more than ``min_rel`` of the radius and by ``z`` of the chunks' standard error, on every axis
that has chunks, and where both have, they agree (within ``z`` standard errors, or a quarter of
``min_rel``: the ellipsoid's two radii differ by 0.45 %); then the fixes' Earth is a sphere of
that radius, refined by every chunk after. A real receiver's fixes
agree with the ellipsoid to their noise (a car's RTK minute: 0.02 %), and a decision is
final: the ellipsoid is not refuted by noise and a simulator does not move to another Earth.
"""

from __future__ import annotations

import math

from . import earth

AXES = ("north", "east")


class FixEarth:
    """The fixes' radius along each axis, and the sphere it refutes the ellipsoid for.

    Parameters
    ----------
    min_speed : float
        m/s along an axis for a pair of fixes to count on it (below, the step is noise).
    max_dt_s : float
        Fixes further apart are no pair (an outage, a dropped fix).
    chunk_m : float
        Distance along an axis per chunk.
    min_chunks : int
        Chunks on an axis before it may decide.
    min_rel, z : float
        How far from the ellipsoid the mean must be: relative to the radius, and in standard
        errors of the chunks' mean.
    """

    __slots__ = ("min_speed", "max_dt_us", "chunk_m", "min_chunks", "min_rel", "z", "_last", "_open", "_chunks",
                 "sphere_m")

    def __init__(self, min_speed: float = 1.0, max_dt_s: float = 0.5, chunk_m: float = 20.0, min_chunks: int = 3,
                 min_rel: float = 1e-3, z: float = 6.0):
        self.min_speed, self.chunk_m, self.min_chunks, self.min_rel, self.z = min_speed, chunk_m, min_chunks, min_rel, z
        self.max_dt_us = int(max_dt_s * 1e6)
        self._last: tuple | None = None  # (time, lat, lon, alt, v_n, v_e) of the last fix
        self._open = [[0.0, 0.0], [0.0, 0.0]]  # per axis: distance (m), angle (rad) of the open chunk
        self._chunks: list[list[float]] = [[], []]  # per axis: each closed chunk's radius
        self.sphere_m: float | None = None  # the sphere's radius once decided (without the height)

    def add(self, time_us: int, lat: float, lon: float, alt: float, vel_ne) -> float | None:
        """One fix with a velocity (rad, m, m/s NE); the sphere's radius (m, the height
        taken off) when the ellipsoid is refuted and at each chunk after, refined by it; else None."""
        last, self._last = self._last, (time_us, lat, lon, alt, float(vel_ne[0]), float(vel_ne[1]))
        if last is None or not 0 < time_us - last[0] <= self.max_dt_us:
            return None
        dt = (time_us - last[0]) * 1e-6
        steps = (lat - last[1], (lon - last[2]) * math.cos(lat))
        closed = False
        for k in range(2):
            v = 0.5 * (last[4 + k] + self._last[4 + k])
            if abs(v) < self.min_speed or steps[k] == 0.0:
                continue
            acc = self._open[k]
            acc[0] += v * dt * math.copysign(1.0, steps[k])
            acc[1] += abs(steps[k])
            if abs(acc[0]) >= self.chunk_m:
                self._chunks[k].append(acc[0] / acc[1])
                self._open[k] = [0.0, 0.0]
                closed = True
        if not closed:
            return None
        if self.sphere_m is not None:
            self.sphere_m = self._mean() - alt
            return self.sphere_m
        return self._decide(lat, alt)

    def radius(self, axis: int) -> tuple[float, float, int] | None:
        """(mean radius, its standard error, chunks) along ``axis`` (0 north, 1 east), None
        before ``min_chunks``."""
        c = self._chunks[axis]
        n = len(c)
        if n < self.min_chunks:
            return None
        mean = sum(c) / n
        var = sum((r - mean) ** 2 for r in c) / (n - 1)
        return mean, math.sqrt(var / n), n

    def _decide(self, lat: float, alt: float) -> float | None:
        ellipsoid = earth.radii(lat)
        fits = [self.radius(k) for k in range(2)]
        if not any(fits):
            return None
        for (mean, se, _n), r in ((f, r) for f, r in zip(fits, ellipsoid) if f is not None):
            off = abs(mean - (r + alt))
            if off < self.min_rel * r or off < self.z * se:
                return None
        if fits[0] and fits[1] and abs(fits[0][0] - fits[1][0]) > max(self.z * math.hypot(fits[0][1], fits[1][1]),
                                                                      0.25 * self.min_rel * ellipsoid[0]):
            return None  # off the ellipsoid, but no sphere either: no Earth this knows
        self.sphere_m = self._mean() - alt
        return self.sphere_m

    def _mean(self) -> float:
        """The radius of every axis's chunks, each axis weighted by its standard error."""
        weights = [(f[0], 1.0 / max(f[1], 1.0) ** 2) for f in (self.radius(k) for k in range(2)) if f is not None]
        return sum(m * w for m, w in weights) / sum(w for _m, w in weights)
