"""The magnetometer's heading as a measurement, and the checks that keep interference out.

The INS attitude turns the body field into NED (``m_n = C_nb m_b``); its horizontal angle
should be the declination. The measurement is ``y = atan2(m_e, m_n) - declination``: the INS
heading minus the magnetometer's, tilt-compensated by the INS's own roll and pitch. With the
full model's attitude error (``C_nb(ins) = (I - [phi x]) C_nb(true)``) the field turns by
``-phi x m_n``, so the row of H on the attitude error is ``(m_n m_d, m_e m_d, -h^2) / h^2``
(``h`` the horizontal field): level, ``-phi_d``; tilted, a tilt error moves the vertical
field into the horizontal and shows as heading, as it does in the sensor.

A magnetometer sees more than the Earth: motors, power lines, steel. What the Earth's field
cannot be (:class:`FieldCheck`) is not fused: a field strength or a dip angle away from the
expected (the World Magnetic Model's where the date is known, else what the sensor read at
the start), or, on a vehicle that moves where it points, a heading far from the GPS course.

What passes those checks can still be off by a few degrees, and steadily: soft iron, a sensor
not square with the IMU, a motor's field at cruise. Fused while the GNSS holds the heading, it
would pull a heading the GPS has right. So while the heading is known better than the
magnetometer could tell it, the magnetometer is not fused: its offset from the INS heading is
learnt (:class:`HeadingOffset`), and taken off when it is fused again (a hover, an outage).
"""

from __future__ import annotations

import math

import numpy as np

from .state_layout import ATT, N_FULL
from .measurements import Group


def field_n(mat_nb: np.ndarray, mag_b) -> tuple[float, float, float]:
    """The body field in NED by the INS attitude."""
    m = mat_nb @ np.asarray(mag_b, dtype=float)
    return float(m[0]), float(m[1]), float(m[2])


def strength_dip(m_n) -> tuple[float, float]:
    """The field's strength (gauss) and its dip below the horizontal (rad)."""
    h = math.hypot(m_n[0], m_n[1])
    return math.sqrt(h * h + m_n[2] * m_n[2]), math.atan2(m_n[2], h)


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def heading(to_full: np.ndarray, m_n, declination: float, sigma: float) -> tuple[list, np.ndarray, list[Group]]:
    """``y = H dx + v`` for the heading in a field ``m_n`` (NED by the INS attitude)."""
    h2 = m_n[0] * m_n[0] + m_n[1] * m_n[1]
    row = np.zeros((1, N_FULL))
    row[0, ATT] = (m_n[0] * m_n[2] / h2, m_n[1] * m_n[2] / h2, -1.0)
    y = wrap(math.atan2(m_n[1], m_n[0]) - declination)
    return [y], row @ to_full, [Group("mag", 0, 1, sigma * sigma)]


class HeadingOffset:
    """The running mean of the magnetometer's heading minus the INS's, over ``window`` samples."""

    __slots__ = ("alpha", "value", "count")

    def __init__(self, window: float):
        self.alpha = 1.0 / window
        self.value = 0.0
        self.count = 0

    def learn(self, y: float) -> None:
        self.count += 1
        # the first ones average equally, then exponentially
        self.value += wrap(y - self.value) * max(self.alpha, 1.0 / self.count)


class FieldCheck:
    """Is a field the Earth's? Its strength within ``strength_tol`` (a fraction) and its dip
    within ``dip_tol`` (rad) of the expected; the expected is given (a model) or taken from the
    first field checked (the sensor at the start, where no model is known)."""

    __slots__ = ("strength", "dip", "strength_tol", "dip_tol")

    def __init__(self, strength_tol: float, dip_tol: float, expected_n=None):
        self.strength_tol, self.dip_tol = strength_tol, dip_tol
        self.strength = self.dip = None
        if expected_n is not None:
            self.strength, self.dip = strength_dip(expected_n)

    def reason(self, m_n) -> str | None:
        """Why the field is not the Earth's, or None."""
        strength, dip = strength_dip(m_n)
        if not strength > 0.0:
            return "mag: no field"
        if self.strength is None:
            self.strength, self.dip = strength, dip
        if abs(strength / self.strength - 1.0) > self.strength_tol:
            return "mag: field strength not the Earth's (interference)"
        if abs(dip - self.dip) > self.dip_tol:
            return "mag: dip angle not the Earth's (interference)"
        return None
