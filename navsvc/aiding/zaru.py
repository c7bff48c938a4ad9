"""Zero rate (ZARU): at rest, the mean rate is the Earth's, so what the gyros read beyond it
is their bias (:func:`navsvc.constraints.zero_rate`); at rest as the zero-velocity source
judges it (:class:`navsvc.aiding.rest.AtRest`), for the same vehicles."""

from __future__ import annotations

import math

from ..constraints import zero_rate
from .constraint import ConstraintSource
from .rest import AtRest
from .source import Epoch
from .zupt import VEHICLES


class ZeroRate(ConstraintSource):
    def __init__(self, cfg, gyro_noise: float, gate_prob: float, rest: AtRest, fused, rejected):
        super().__init__("zaru", {"zaru": 3}, gate_prob, VEHICLES, fused, rejected)
        # the window's mean of the gyro's white noise, and the least believed
        self._sigma = math.sqrt(gyro_noise ** 2 / cfg.still_window_s + cfg.zaru_floor_rad_s ** 2)
        self._rest = rest
        self._rate: tuple | None = None

    def due(self, ep: Epoch) -> bool:
        self._rate = self._rest.mean_rate(ep)
        return ep.vehicle in self.vehicles and self._rate is not None

    def form(self, ep: Epoch, kf):
        ins = ep.ins
        return self.formed(zero_rate(ep.to_full, self._rate, ins.mat_nb(), ins.lat, self._sigma), kf)
