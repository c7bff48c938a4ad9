"""The IMU model: turn-on bias, Gauss-Markov bias instability, random walk, scale factor.

Per axis, for the gyro (and likewise the accelerometer)::

    measured = (1 + k) * true + b_on + b_gm(t) + n(t) + b_fixed

``k`` ~ N(0, scale sigma) and ``b_on`` ~ N(0, turn-on sigma) are drawn once per
run, ``b_gm`` is a first-order Gauss-Markov process (sigma, tau), ``n`` is white
noise of density ARW (VRW), and ``b_fixed`` is a deterministic bias (the paper's
Table 1 rows). The magnetometer measures the local Earth field (a constant NED
vector) rotated into the body, plus a hard-iron offset and white noise.

Samples are instantaneous values at the sample times (not averages over the
interval): integrate them with the trapezoidal rule for second-order accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navsvc.config import param

from .noise import gauss_markov, white
from .trajectory import Truth

DEG = math.pi / 180.0
G0 = 9.80665  # standard gravity: the "G" of milli-G fields
PROFILES = ("consumer", "tactical", "ideal")
MESSAGES = ("raw", "highres", "scaled")

# Documented profiles; the dataclass defaults are the consumer MEMS one.
PROFILE_VALUES: dict[str, dict] = {
    "consumer": {},
    "tactical": {"gyro_bias_sigma_deg_s": 0.003, "gyro_bias_instability_deg_h": 0.5,
                 "gyro_bias_tau_s": 600.0, "gyro_arw_deg_sqrt_h": 0.05, "gyro_scale_sigma_pct": 0.01,
                 "accel_bias_sigma_mg": 1.0, "accel_bias_instability_mg": 0.05, "accel_bias_tau_s": 600.0,
                 "accel_vrw_m_s_sqrt_h": 0.02, "accel_scale_sigma_pct": 0.01, "mag_noise_gauss": 0.001},
    "ideal": {"gyro_bias_sigma_deg_s": 0.0, "gyro_bias_instability_deg_h": 0.0, "gyro_arw_deg_sqrt_h": 0.0,
              "gyro_scale_sigma_pct": 0.0, "accel_bias_sigma_mg": 0.0, "accel_bias_instability_mg": 0.0,
              "accel_vrw_m_s_sqrt_h": 0.0, "accel_scale_sigma_pct": 0.0, "mag_noise_gauss": 0.0},
}


@dataclass(frozen=True, slots=True)
class ImuConfig:
    """IMU, accelerometer and magnetometer model (defaults: consumer MEMS)."""

    profile: str = param("consumer", choices=PROFILES, doc="preset the fields below start from")
    rate_hz: float = param(200.0, unit="Hz", lo=1.0, hi=2000.0)
    message: str = param("raw", choices=MESSAGES, doc="RAW_IMU | HIGHRES_IMU | SCALED_IMU")
    gyro_bias_sigma_deg_s: float = param(0.5, unit="deg/s", lo=0.0, hi=100.0, doc="turn-on bias, 1 sigma")
    gyro_bias_instability_deg_h: float = param(10.0, unit="deg/h", lo=0.0, hi=1e5, doc="Gauss-Markov sigma")
    gyro_bias_tau_s: float = param(300.0, unit="s", lo=0.01, hi=1e6)
    gyro_arw_deg_sqrt_h: float = param(0.3, unit="deg/sqrt(h)", lo=0.0, hi=100.0, doc="angle random walk")
    gyro_scale_sigma_pct: float = param(0.5, unit="%", lo=0.0, hi=20.0)
    gyro_bias_fixed_rad_s: tuple = param((0.0, 0.0, 0.0), unit="rad/s", doc="deterministic bias, FRD")
    accel_bias_sigma_mg: float = param(20.0, unit="mg", lo=0.0, hi=1000.0, doc="turn-on bias, 1 sigma")
    accel_bias_instability_mg: float = param(0.2, unit="mg", lo=0.0, hi=1000.0, doc="Gauss-Markov sigma")
    accel_bias_tau_s: float = param(300.0, unit="s", lo=0.01, hi=1e6)
    accel_vrw_m_s_sqrt_h: float = param(0.05, unit="m/s/sqrt(h)", lo=0.0, hi=100.0, doc="velocity random walk")
    accel_scale_sigma_pct: float = param(0.3, unit="%", lo=0.0, hi=20.0)
    accel_bias_fixed_m_s2: tuple = param((0.0, 0.0, 0.0), unit="m/s^2", doc="deterministic bias, FRD")
    mag_field_n_gauss: tuple = param((0.222, 0.017, 0.423), unit="gauss",
                                     doc="local Earth field, NED (default: about 45 N 20 E)")
    mag_noise_gauss: float = param(0.002, unit="gauss", lo=0.0, hi=10.0, doc="white, per sample")
    mag_hard_iron_gauss: tuple = param((0.0, 0.0, 0.0), unit="gauss", doc="constant offset, FRD")


@dataclass(frozen=True, slots=True)
class ImuErrors:
    """The errors drawn for one run (for tests and for judging an estimator)."""

    gyro_bias_b: np.ndarray  # (N, 3) total bias, rad/s (turn-on + Gauss-Markov + fixed)
    accel_bias_b: np.ndarray  # (N, 3) m/s^2
    gyro_scale: np.ndarray  # (3,)
    accel_scale: np.ndarray  # (3,)


@dataclass(frozen=True, slots=True)
class ImuData:
    gyro_b: np.ndarray  # (N, 3) rad/s
    accel_b: np.ndarray  # (N, 3) m/s^2
    mag_b: np.ndarray  # (N, 3) gauss
    errors: ImuErrors


def simulate(cfg: ImuConfig, gyro_true: np.ndarray, accel_true: np.ndarray, mat_nb: np.ndarray | None,
             rng: np.random.Generator) -> ImuData:
    """Measure the true rates and specific force (N, 3) at ``cfg.rate_hz``.

    ``mat_nb`` (N, 3, 3) rotates the Earth field into the body; without it the
    magnetometer reads the field as if the body were level and north-facing.
    The draws come in a fixed order from ``rng``, so a seed fixes the run.
    """
    n = len(gyro_true)
    dt = 1.0 / cfg.rate_hz
    g_on = rng.standard_normal(3) * cfg.gyro_bias_sigma_deg_s * DEG
    a_on = rng.standard_normal(3) * cfg.accel_bias_sigma_mg * 1e-3 * G0
    g_k = rng.standard_normal(3) * cfg.gyro_scale_sigma_pct * 1e-2
    a_k = rng.standard_normal(3) * cfg.accel_scale_sigma_pct * 1e-2
    g_gm = gauss_markov(rng, n, 3, dt, cfg.gyro_bias_instability_deg_h * DEG / 3600.0, cfg.gyro_bias_tau_s)
    a_gm = gauss_markov(rng, n, 3, dt, cfg.accel_bias_instability_mg * 1e-3 * G0, cfg.accel_bias_tau_s)
    g_w = white(rng, n, 3, cfg.gyro_arw_deg_sqrt_h * DEG / 60.0, dt)
    a_w = white(rng, n, 3, cfg.accel_vrw_m_s_sqrt_h / 60.0, dt)
    m_w = rng.standard_normal((n, 3)) * cfg.mag_noise_gauss if cfg.mag_noise_gauss > 0 else np.zeros((n, 3))

    g_bias = g_on + g_gm + np.asarray(cfg.gyro_bias_fixed_rad_s)
    a_bias = a_on + a_gm + np.asarray(cfg.accel_bias_fixed_m_s2)
    gyro = (1.0 + g_k) * gyro_true + g_bias + g_w
    accel = (1.0 + a_k) * accel_true + a_bias + a_w
    field_n = np.asarray(cfg.mag_field_n_gauss)
    mag_true = np.tile(field_n, (n, 1)) if mat_nb is None else np.einsum("nji,j->ni", mat_nb, field_n)
    mag = mag_true + np.asarray(cfg.mag_hard_iron_gauss) + m_w
    return ImuData(gyro, accel, mag, ImuErrors(g_bias, a_bias, g_k, a_k))


def simulate_truth(cfg: ImuConfig, truth: Truth, rng: np.random.Generator) -> ImuData:
    """:func:`simulate` on a trajectory's truth."""
    return simulate(cfg, truth.gyro_b, truth.accel_b, truth.mat_nb(), rng)
