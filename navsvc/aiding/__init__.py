"""The navigator's aid sources, one module per source, all on one protocol (:mod:`.source`).

| module | source | due | vehicles |
|---|---|---|---|
| :mod:`.gnss` | GNSS position and velocity | each fix, as it comes | any |
| :mod:`.zupt` | zero velocity | every covariance epoch at rest | car, pedestrian |
| :mod:`.zaru` | zero rate | the same | car, pedestrian |
| :mod:`.nhc` | non-holonomic constraint | ``constraints.rate_hz`` | car |
| :mod:`.odometer` | odometer speed | ``constraints.rate_hz``, a recent wheel speed | any |
| :mod:`.mag` | magnetometer heading | ``mag.rate_hz``, a fresh sample, declination known | any (course check: car, plane) |

The maths of each (its ``y``, ``H``, ``R``) is in :mod:`navsvc.constraints` and
:mod:`navsvc.magnetometer`; here what each needs to be asked in the navigator's one loop.
"""

from .gnss import GnssSource
from .mag import MagHeading
from .nhc import NonHolonomic
from .odometer import Odometer
from .rest import AtRest
from .source import AidSource, AidStatus, Epoch, full_rows
from .zaru import ZeroRate
from .zupt import ZeroVelocity



def epoch_sources(cfg, fused, rejected) -> tuple:
    """The sources of a navigator configured by ``cfg`` (a FilterConfig), reporting into its
    counters ``fused`` and ``rejected``: the odometer (its scale is learnt from the fixes with the
    constraints off too), the magnetometer (None: off), the sources asked at every covariance
    epoch, in the order they are fused (the order is part of the numbers), and the rest detector
    (None: the constraints off), fed every epoch, which the resets also level from."""
    c, gate = cfg.constraints, cfg.gate.gate_prob
    odometer = Odometer(c, gate, fused, rejected)
    mag = MagHeading(cfg.mag, gate, fused, rejected) if cfg.mag.enabled and cfg.model == "full" else None
    sources, rest = [], None
    if c.enabled and cfg.model == "full":  # (the paper's model is kept as published)
        rest = AtRest(c)
        if c.zupt:
            sources += [ZeroVelocity(c, gate, rest, fused, rejected),
                        ZeroRate(c, cfg.imu.gyro_noise, gate, rest, fused, rejected)]
        if c.nhc:
            sources.append(NonHolonomic(c, gate, fused, rejected))
        sources.append(odometer)
    if mag is not None:
        sources.append(mag)
    return odometer, mag, sources, rest


__all__ = ["AidSource", "AidStatus", "AtRest", "Epoch", "GnssSource", "MagHeading", "NonHolonomic", "Odometer",
           "ZeroRate", "ZeroVelocity", "epoch_sources", "full_rows"]
