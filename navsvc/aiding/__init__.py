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

__all__ = ["AidSource", "AidStatus", "AtRest", "Epoch", "GnssSource", "MagHeading", "NonHolonomic", "Odometer",
           "ZeroRate", "ZeroVelocity", "full_rows"]
