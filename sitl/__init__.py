"""sitl: the synthetic vehicle emitter.

Flies a trajectory, simulates the IMU and GNSS receiver a real autopilot
has, and emits what that autopilot sends over MAVLink, with the ground truth.
It encodes MAVLink itself (pymavlink's generated classes), independently of
navsvc's codec, so that a codec bug cannot cancel itself out in tests.
Conventions are navsvc's (see ``navsvc``).
"""

from .emitter import START_US, Emitter
from .scenario import Scenario, list_scenarios, load_scenario

__all__ = ["Emitter", "START_US", "Scenario", "list_scenarios", "load_scenario"]
