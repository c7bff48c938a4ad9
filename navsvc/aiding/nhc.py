"""Non-holonomic constraint (NHC): a car does not slide sideways or leave the road, so its
body velocity has no lateral or vertical part (:func:`navsvc.constraints.non_holonomic`)."""

from __future__ import annotations

import math

from ..constraints import non_holonomic
from .constraint import ConstraintSource
from .source import Epoch
from .timer import Every

VEHICLES = ("car",)


class NonHolonomic(ConstraintSource):
    def __init__(self, cfg, gate_prob: float, fused, rejected):
        super().__init__("nhc", {"nhc_lat": 1, "nhc_vert": 1}, gate_prob, VEHICLES, fused, rejected)
        self._cfg = cfg
        self._every = Every(cfg.rate_hz)

    def due(self, ep: Epoch) -> bool:
        return self._every.due(ep.t) and ep.vehicle in self.vehicles

    def form(self, ep: Epoch, kf):
        c, ins = self._cfg, ep.ins
        # an IMU pitched against the car sees that much of the speed as vertical, and a
        # straight road cannot tell that pitch from the INS's: held tight, the constraint
        # bends the INS's pitch to fit (the comma2k19 phone is pitched 3.8 deg)
        vert = math.hypot(c.nhc_vertical_sigma_m_s, c.nhc_pitch_sigma_rad * math.sqrt(sum(v * v for v in ins.vel_n)))
        return self.formed(non_holonomic(ep.to_full, ins.mat_nb(), ins.vel_n, c.nhc_lateral_sigma_m_s, vert), kf)
