"""Odometer speed: the body forward velocity is what the wheels say
(:func:`navsvc.constraints.odometer_speed`), at their scale as fitted to the fixes' ground speed
(:class:`navsvc.odometry.OdometerScale`), for any vehicle whose source gives a wheel speed."""

from __future__ import annotations

import math

from ..constraints import odometer_speed
from ..odometry import OdometerScale
from ..types import SpeedSample
from .constraint import ConstraintSource
from .source import Epoch
from .timer import Every

MAX_SPEED_M_S = 200.0  # a wheel speed at or above this is not a vehicle's


class Odometer(ConstraintSource):
    def __init__(self, cfg, gate_prob: float, fused, rejected):
        super().__init__("odometer", {"odometer": 1}, gate_prob, None, fused, rejected)
        self._sigma = cfg.odometer_sigma_m_s
        self._every = Every(cfg.rate_hz)
        self.speed: SpeedSample | None = None
        self.scale = OdometerScale(cfg.odometer_scale_sigma) if cfg.odometer_scale_sigma > 0.0 else None

    def add(self, s: SpeedSample) -> None:
        """A wheel speed, fused at the next epoch due while it is recent; an impossible one counted."""
        if not (math.isfinite(s.speed_m_s) and 0.0 <= s.speed_m_s < MAX_SPEED_M_S):
            self._rejected["speed: impossible value"] += 1
            return
        self.speed = s
        if self.scale is not None:
            self.scale.add_wheel(s)

    def learn(self, time_us: int, ground_speed: float) -> None:
        """A fused fix's ground speed at its measurement time, for the scale."""
        if self.scale is not None:
            self.scale.learn(time_us, ground_speed)

    def due(self, ep: Epoch) -> bool:
        sp = self.speed
        return self._every.due(ep.t) and sp is not None and 0 <= ep.t - sp.time_us <= 2 * self._every.period_us

    def form(self, ep: Epoch, kf):
        ins = ep.ins
        speed, sigma = self.speed.speed_m_s, self._sigma
        if self.scale is not None:  # the wheels' scale, and how well it is known
            sigma = math.hypot(sigma, self.scale.sigma * speed)
            speed *= self.scale.scale
        return self.formed(odometer_speed(ep.to_full, ins.mat_nb(), ins.vel_n, speed, sigma), kf)

    def inside(self) -> dict:
        """The fitted scale, for the log (empty before a wheel speed or without a fit)."""
        if self.scale is None or self.speed is None:
            return {}
        return {"odometer_scale": self.scale.scale, "odometer_scale_sigma": self.scale.sigma}
