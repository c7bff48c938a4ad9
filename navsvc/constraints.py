"""Vehicle constraints as measurements: what the vehicle cannot be doing, fused like a sensor.

Each model forms ``y = H dx + v`` with ``y`` the INS minus what the constraint says (as in
:mod:`navsvc.measurements`); the navigator gates and fuses them at its covariance epochs:

* **zero velocity** (ZUPT) and **zero rate** (ZARU) while the IMU says the vehicle is at rest
  (:class:`StillDetector`), for any vehicle: the velocity is zero, and the mean rate is the
  Earth's, so what the gyros read beyond it is their bias;
* **non-holonomic** (NHC), for ground vehicles: a car does not slide sideways or leave the
  road, so its body velocity has no lateral or vertical part (a noise allows for skid and for
  an IMU not quite square with the car);
* **odometer speed**: the body forward velocity is what the wheels say.

The INS's body velocity ``v_b = C_bn v_n`` has, with the attitude error of the full model
(``C_nb(ins) = (I - [phi x]) C_nb(true)``), the error ``C_bn dv - C_bn [v_n x] phi``: those are
the rows of H on the velocity and attitude errors.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from . import earth
from .state_layout import ATT, BG, N_FULL, VEL
from .measurements import Group
from .rotation import skew


class StillDetector:
    """At rest, over the last ``window_s``: the spread of the rate and the force, and the mean
    rate, within the resting limits, and the mean force of gravity's size.

    It is fed what the INS integrated between two covariance steps (``Strapdown.motion``),
    so it costs nothing per IMU sample.
    """

    __slots__ = ("window_s", "rate_sigma", "force_sigma", "_steps", "_sum")

    def __init__(self, window_s: float, rate_sigma: float, force_sigma: float):
        self.window_s, self.rate_sigma, self.force_sigma = window_s, rate_sigma, force_sigma
        self._steps: collections.deque = collections.deque()
        self._sum = [0.0] * 9  # dt, rate (3) dt, force (3) dt, |rate|^2 dt, |force|^2 dt

    def reset(self) -> None:
        self._steps.clear()
        self._sum = [0.0] * 9

    def add(self, dt: float, rate_b, force_b, w2: float, f2: float) -> None:
        row = (dt, rate_b[0] * dt, rate_b[1] * dt, rate_b[2] * dt, force_b[0] * dt, force_b[1] * dt,
               force_b[2] * dt, w2 * dt, f2 * dt)
        self._steps.append(row)
        s = self._sum
        for i in range(9):
            s[i] += row[i]
        # keep just over a window (the oldest step goes once the rest still covers one)
        while len(self._steps) > 1 and s[0] - self._steps[0][0] >= self.window_s:
            old = self._steps.popleft()
            for i in range(9):
                s[i] -= old[i]

    def mean_force(self) -> tuple:
        """The mean specific force over the window (m/s^2, body axes)."""
        s = self._sum
        t = s[0] if s[0] > 0.0 else 1.0
        return s[4] / t, s[5] / t, s[6] / t

    def still(self, gravity: float) -> tuple | None:
        """The mean rate over the window if the IMU is at rest there, else None."""
        s = self._sum
        t = s[0]
        if t < self.window_s * 0.999:
            return None
        w = (s[1] / t, s[2] / t, s[3] / t)
        f = (s[4] / t, s[5] / t, s[6] / t)
        w_mean2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
        f_mean2 = f[0] * f[0] + f[1] * f[1] + f[2] * f[2]
        rs, fs = self.rate_sigma, self.force_sigma
        if w_mean2 > rs * rs or s[7] / t - w_mean2 > rs * rs or s[8] / t - f_mean2 > fs * fs:
            return None
        if abs(math.sqrt(f_mean2) - gravity) > 3.0 * fs:
            return None
        return w


def zero_velocity(to_full: np.ndarray, vel_n, sigma: float) -> tuple[list, np.ndarray, list[Group]]:
    """y = v_ins (the velocity is zero)."""
    h = np.zeros((3, N_FULL))
    h[:, VEL] = np.eye(3)
    return list(vel_n), h @ to_full, [Group("zupt", 0, 3, sigma * sigma)]


def zero_rate(to_full: np.ndarray, mean_rate_b, mat_nb: np.ndarray, lat: float,
              sigma: float) -> tuple[list, np.ndarray, list[Group]]:
    """y = mean corrected rate - Earth rate, in the body frame (= the gyro bias not yet corrected)."""
    w_ie_b = mat_nb.T @ np.array(earth.earth_rate_n(lat))
    h = np.zeros((3, N_FULL))
    h[:, BG] = np.eye(3)
    return (np.asarray(mean_rate_b) - w_ie_b).tolist(), h @ to_full, [Group("zaru", 0, 3, sigma * sigma)]


def _body_velocity_rows(mat_nb: np.ndarray, vel_n, rows) -> tuple[np.ndarray, np.ndarray]:
    """The INS body velocity's components ``rows`` and their H (15 columns) on dv and phi."""
    c_bn = mat_nb.T
    v_n = np.asarray(vel_n, dtype=float)
    v_b = c_bn @ v_n
    h = np.zeros((len(rows), N_FULL))
    h[:, VEL] = c_bn[rows]
    h[:, ATT] = -(c_bn @ skew(v_n))[rows]
    return v_b[rows], h


def non_holonomic(to_full: np.ndarray, mat_nb: np.ndarray, vel_n, sigma_lateral: float,
                  sigma_vertical: float) -> tuple[list, np.ndarray, list[Group]]:
    """y = (v_b right, v_b down) of the INS (a ground vehicle has neither)."""
    v, h = _body_velocity_rows(mat_nb, vel_n, [1, 2])
    return v.tolist(), h @ to_full, [Group("nhc_lat", 0, 1, sigma_lateral ** 2),
                                     Group("nhc_vert", 1, 2, sigma_vertical ** 2)]


def odometer_speed(to_full: np.ndarray, mat_nb: np.ndarray, vel_n, speed: float,
                   sigma: float) -> tuple[list, np.ndarray, list[Group]]:
    """y = v_b forward of the INS - the wheels' speed."""
    v, h = _body_velocity_rows(mat_nb, vel_n, [0])
    return [float(v[0]) - speed], h @ to_full, [Group("odometer", 0, 1, sigma * sigma)]
