"""The error state's one layout: which error is where, named once for every model.

The ``full`` layout is 15 errors (INS minus truth; :mod:`navsvc.error_models` states their
definitions and dynamics):

    POS  dp   NED position error, m
    VEL  dv   NED velocity error, m/s
    ATT  phi  attitude error, rad, nav frame (C_nb(ins) = (I - [phi x]) C_nb(true))
    BA   dba  accelerometer bias not yet corrected, m/s^2, body
    BG   dbg  gyro bias not yet corrected, rad/s, body

A model's state is that layout, optionally followed by states the layout does not hold (the
full model's scale-factor errors, the receiver's correlated position error and the latency's
error, in the order of :data:`TAIL`), or a :class:`View` of it: the paper's model keeps its
published order (one block per horizontal channel, then the vertical), each of its states one
error of the layout with a sign. Every model's ``to_full`` (its state to the layout) is made
here, from the names, so an index is written once: measurements build their ``H`` on the
layout's slices, the filter's
corrections and outputs read the layout through ``to_full``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
BA = slice(9, 12)
BG = slice(12, 15)
N_FULL = 15
FULL_NAMES = ("dpos_n", "dpos_e", "dpos_d", "dvel_n", "dvel_e", "dvel_d", "att_n", "att_e", "att_d",
              "accel_bias_x", "accel_bias_y", "accel_bias_z", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z")
# each error's index by its name (upper-cased), for the kernels that fill F element by element:
# numba takes a module's integers as constants, not its slices (tests/core/test_state_layout.py
# holds these to FULL_NAMES)
(DPOS_N, DPOS_E, DPOS_D, DVEL_N, DVEL_E, DVEL_D, ATT_N, ATT_E, ATT_D, ACCEL_BIAS_X, ACCEL_BIAS_Y, ACCEL_BIAS_Z,
 GYRO_BIAS_X, GYRO_BIAS_Y, GYRO_BIAS_Z) = range(N_FULL)

# states a model may hold beyond the layout, in the order it appends them: the accelerometer's
# and the gyro's scale-factor errors (INS states: fed back into its gains), then the GNSS
# receiver's slowly varying position error and the error of the fixes' latency in use, s (true
# minus used; measurement states: ``to_full`` maps them to nothing)
ACCEL_SCALE = ("accel_scale_x", "accel_scale_y", "accel_scale_z")
GYRO_SCALE = ("gyro_scale_x", "gyro_scale_y", "gyro_scale_z")
GPS_BIAS = ("gps_bias_n", "gps_bias_e", "gps_bias_d")
GPS_LAG = ("gps_lag",)
TAIL = (ACCEL_SCALE, GYRO_SCALE, GPS_BIAS, GPS_LAG)


@dataclass(frozen=True)
class View:
    """A model's state as a view of the layout: its ``names`` in its own order, each the layout's
    error ``of`` (a name of :data:`FULL_NAMES`) times ``sign``."""

    names: tuple[str, ...]
    of: tuple[str, ...]
    sign: tuple[float, ...]

    @classmethod
    def of_rows(cls, rows) -> View:
        """From ``(name, layout error, sign)`` rows."""
        names, of, sign = zip(*rows)
        return cls(tuple(names), tuple(of), tuple(float(s) for s in sign))

    def __post_init__(self):
        if not len(self.names) == len(self.of) == len(self.sign):
            raise ValueError("View: names, of and sign differ in length")
        unknown = [e for e in self.of if e not in FULL_NAMES]
        if unknown or len(set(self.of)) != len(self.of) or len(set(self.names)) != len(self.names):
            raise ValueError(f"View: each state one error of the layout, once: {unknown or self.of}")

    @property
    def n(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """The place of the state ``name`` in the model's order."""
        return self.names.index(name)

    def to_full(self) -> np.ndarray:
        """(15, n): the model's state to the layout (zero rows for the errors it does not hold)."""
        t = np.zeros((N_FULL, self.n))
        for k, (e, s) in enumerate(zip(self.of, self.sign)):
            t[FULL_NAMES.index(e), k] = s
        return t


# Stancic's model: per horizontal channel (x north, y east) position, velocity, the tilt about
# the other axis, the gyro drift and the accelerometer bias, then the vertical channel. Its tilts
# are the negatives of the layout's phi-angle errors (its psi turns the other way from our yaw:
# Phi_x = -phi_N, Phi_y = -phi_E); it has no heading error, no vertical gyro drift and no z bias.
PAPER = View.of_rows((
    ("dRx", "dpos_n", 1), ("dVx", "dvel_n", 1), ("Phi_y", "att_e", -1), ("w_x", "gyro_bias_x", 1),
    ("B_x", "accel_bias_x", 1),
    ("dRy", "dpos_e", 1), ("dVy", "dvel_e", 1), ("Phi_x", "att_n", -1), ("w_y", "gyro_bias_y", 1),
    ("B_y", "accel_bias_y", 1),
    ("dRz", "dpos_d", 1), ("dVz", "dvel_d", 1),
))

# the paper's states by their short names in :class:`navsvc.error_models.PaperModel` (by name:
# the order is PAPER's)
P_RX, P_VX, P_PHIY, P_WX, P_BX, P_RY, P_VY, P_PHIX, P_WY, P_BY, P_RZ, P_VZ = (
    PAPER.index(n) for n in ("dRx", "dVx", "Phi_y", "w_x", "B_x", "dRy", "dVy", "Phi_x", "w_y", "B_y", "dRz", "dVz"))


def rows_of(part: slice) -> range:
    """The layout's indices of a slice (``rows_of(VEL)``: 3, 4, 5)."""
    return range(part.start, part.stop)
