"""The magnetometer's heading (:mod:`navsvc.magnetometer`): fused after alignment where the
declination is known, at ``mag.rate_hz``, when a fresh sample's field is the Earth's.

A field whose strength or dip is not the Earth's, or, on a vehicle that moves where it points
(a car, a plane), a heading far from the GPS course, is interference: refused. While the INS
holds its heading better than ``mag.held_sigma_rad`` (the GNSS holds it in motion), the sample
is not fused: its offset from the INS heading is learnt, and taken off when it is fused again.
"""

from __future__ import annotations

import math

import numpy as np

from .. import geomag, magnetometer
from ..kalman import Gate
from ..measurements import Formed, Group
from .source import AidSource, Epoch
from .timer import Every

COURSE_VEHICLES = ("car", "plane")  # they head where they go: the GPS course checks the heading
RECENT_FIX_US = 1_000_000  # the course of a fix this recent


class MagHeading(AidSource):
    def __init__(self, cfg, gate_prob: float, fused, rejected):
        super().__init__("mag", {"mag": Gate(1, gate_prob, gate_prob, 1.0, 1.0)}, fused, rejected)
        self._cfg = cfg
        self._every = Every(cfg.rate_hz)
        self._max_age_us = cfg.max_age_s * 1e6
        self._sample: tuple | None = None  # (time, field) of the latest
        self._used_us = -1
        self._decl: float | None = None  # None: not known, no fusion
        self._field: magnetometer.FieldCheck | None = None
        self.offset = magnetometer.HeadingOffset(cfg.offset_window)

    # ------------------------------------------------------------------ samples

    def add(self, time_us: int, mag_b) -> None:
        self._sample = (time_us, mag_b)

    def add_run(self, time_us: np.ndarray, mag_b: np.ndarray, start: int, stop: int) -> None:
        """The last sample of a run's rows ``start:stop`` (rows of NaN have none)."""
        if not math.isnan(mag_b[stop - 1, 0]):  # (as a rule every sample has one)
            self._sample = (int(time_us[stop - 1]), tuple(mag_b[stop - 1].tolist()))
            return
        have = np.flatnonzero(~np.isnan(mag_b[start:stop, 0]))
        if have.size:
            j = start + int(have[-1])
            self._sample = (int(time_us[j]), tuple(mag_b[j].tolist()))

    def aligned(self, f, decl: float | None, year: float | None) -> None:
        """At alignment: the declination the heading is fused with (in flight only where it is
        known: an unknown one would pull a heading that the GPS has right off by it), and the
        field expected, the model's for a known date (else the first one read)."""
        self._decl = decl
        if decl is None:
            return
        expected = None
        if year is not None:
            try:
                expected = geomag.field_ned(f.lat_rad, f.lon_rad, f.alt_m, year)
            except ValueError:
                pass
        self._field = magnetometer.FieldCheck(self._cfg.strength_tol, self._cfg.dip_tol_rad, expected)

    # ------------------------------------------------------------------ the protocol

    def due(self, ep: Epoch) -> bool:
        t = ep.t
        if self._sample is None or t < self._every.next_us or self._decl is None:
            return False
        tm = self._sample[0]
        if tm <= self._used_us or t - tm > self._max_age_us:
            return False
        self._every.due(t)
        self._used_us = tm
        return True

    def form(self, ep: Epoch, kf) -> Formed | None:
        mag_b, m, t = self._sample[1], self._cfg, ep.t
        if not all(math.isfinite(v) for v in mag_b):
            self.refuse(t, "mag: non-finite value")
            return None
        mat = ep.ins.mat_nb()
        m_n = magnetometer.field_n(mat, mag_b)
        why = self._field.reason(m_n)
        y, H, groups = magnetometer.heading(ep.to_full, m_n, self._decl, m.heading_sigma_rad)
        if why is None and ep.vehicle in COURSE_VEHICLES:
            why = self._off_course(ep, math.atan2(mat[1, 0], mat[0, 0]) - y[0])
        if why is not None:
            self.refuse(t, why)
            return None
        fm = Formed.against(y, H, groups, kf.x, kf.P)
        nu = fm.nu.item(0)
        if fm.hph.item(0, 0) < m.held_sigma_rad ** 2:  # the INS holds its heading: learn, do not fuse
            self.offset.learn(nu)
            self.refuse(t, "mag: heading held by the INS, offset learnt", counted=False)
            return None
        fm.nu[0] = magnetometer.wrap(nu - self.offset.value)
        return fm

    def _off_course(self, ep: Epoch, mag_heading: float) -> str | None:
        fix_t, speed, course = ep.fix_speed
        if ep.t - fix_t < RECENT_FIX_US and speed >= self._cfg.course_min_speed \
                and abs(magnetometer.wrap(mag_heading - course)) > self._cfg.course_tol_rad:
            return "mag: heading far from the GPS course (interference)"
        return None

    def failed(self, g: Group) -> str:
        return "mag: heading failed the gate"

    def inside(self) -> dict:
        return {"mag_heading_offset": self.offset.value} if self.offset.count else {}
