"""The IMU model's output records: the samples of a run and the errors drawn for it.

Apart from :mod:`sitl.imu` so that the realistic error model (:mod:`sitl.realistic`), which
:mod:`sitl.imu` drives, makes the same records without importing its driver.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, slots=True)
class ImuErrors:
    """The errors drawn for one run (for tests and for judging an estimator)."""

    gyro_bias_b: np.ndarray  # (N, 3) total bias, rad/s (turn-on + Gauss-Markov + fixed)
    accel_bias_b: np.ndarray  # (N, 3) m/s^2
    gyro_scale: np.ndarray  # (3,)
    accel_scale: np.ndarray  # (3,)
    extra: dict = field(default_factory=dict)  # the realistic errors over time, (N, ...) arrays by name


@dataclass(frozen=True, slots=True)
class ImuData:
    gyro_b: np.ndarray  # (N, 3) rad/s
    accel_b: np.ndarray  # (N, 3) m/s^2
    mag_b: np.ndarray  # (N, 3) gauss
    errors: ImuErrors
    time_us: np.ndarray | None = None  # the stamps sent, when they are not the sample times (jitter)
    keep: np.ndarray | None = None  # (N,) bool: the samples sent (the others are dropped)
