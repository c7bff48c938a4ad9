"""Zero velocity (ZUPT): at rest, the velocity is zero (:func:`navsvc.constraints.zero_velocity`).

At rest on the ground only: on the shared copter logs (ArduPilot and PX4 SITL) updates at
rest, before take-off and in hover, made the solution worse (0.02 -> 0.19 m from EKF2 and its
GPS on the PX4 hop; 3x the outage drift on ArduPilot's), so its vehicles are a car and a walker.
"""

from __future__ import annotations

from ..constraints import zero_velocity
from .constraint import ConstraintSource
from .rest import AtRest
from .source import Epoch

VEHICLES = ("car", "pedestrian")


class ZeroVelocity(ConstraintSource):
    def __init__(self, cfg, gate_prob: float, rest: AtRest, fused, rejected):
        super().__init__("zupt", {"zupt": 3}, gate_prob, VEHICLES, fused, rejected)
        self._sigma = cfg.zupt_sigma_m_s
        self._rest = rest

    def due(self, ep: Epoch) -> bool:
        rate = self._rest.mean_rate(ep)  # (judged every epoch: the detector's window is fed there)
        return ep.vehicle in self.vehicles and rate is not None

    def form(self, ep: Epoch, kf):
        return self.formed(zero_velocity(ep.to_full, ep.ins.vel_n, self._sigma), kf)
