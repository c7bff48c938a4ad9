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

from . import realistic
from .imudata import ImuData, ImuErrors
from .noise import GaussMarkovStream, RunNormals
from .trajectory import Truth

DEG = math.pi / 180.0
G0 = 9.80665  # standard gravity: the "G" of milli-G fields
PROFILES = ("consumer-model-matched", "consumer", "tactical", "ideal")
MESSAGES = ("raw", "highres", "scaled")

# Documented profiles; the dataclass defaults are the consumer MEMS one.
PROFILE_VALUES: dict[str, dict] = {
    # consumer MEMS whose every error is one the filter models (the old "consumer", kept as an alias)
    "consumer-model-matched": {},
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

    profile: str = param("consumer-model-matched", choices=PROFILES, doc="preset the fields below start from")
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
                                     doc="local Earth field, NED; a scenario that gives none has the WMM's at "
                                         "its origin on the emitter's date (sitl.scenario.model_field_n)")
    mag_noise_gauss: float = param(0.002, unit="gauss", lo=0.0, hi=10.0, doc="white, per sample")
    mag_hard_iron_gauss: tuple = param((0.0, 0.0, 0.0), unit="gauss", doc="constant offset, FRD")
    gyro_range_deg_s: float = param(2000.0, unit="deg/s", lo=1.0, hi=1e5, doc="full scale: readings clip here")
    accel_range_g: float = param(16.0, unit="g", lo=0.1, hi=1000.0, doc="full scale: readings clip here")
    # realistic errors (sitl.realistic; README "Realistic errors"): all off by default
    vibration: str = param("none", choices=realistic.VIBRATIONS, doc="vibration spectrum of the vehicle")
    vibration_scale: float = param(1.0, lo=0.0, hi=100.0, doc="vibration amplitudes times this")
    # vibration = "measured" (a profile written by navsvc calibrate): a line and a floor per axis, in motion
    vibration_accel_m_s2: tuple = param((0.0, 0.0, 0.0), unit="m/s^2", doc="measured: broadband floor, rms per axis")
    vibration_gyro_rad_s: tuple = param((0.0, 0.0, 0.0), unit="rad/s", doc="measured: broadband floor, rms per axis")
    vibration_floor_accel_hz: float = param(0.0, unit="Hz", lo=0.0, hi=1000.0,
                                            doc="measured: the accel floor's band, as the body's motion (0: on the sensed signals, "
                                                "white rows' first difference)")
    vibration_floor_gyro_hz: float = param(0.0, unit="Hz", lo=0.0, hi=1000.0,
                                           doc="measured: the gyro floor's band, as the body's motion (0: on the sensed signals, "
                                               "white rows' first difference)")
    vibration_line_hz: float = param(0.0, unit="Hz", lo=0.0, hi=1000.0, doc="measured: the strongest line")
    vibration_line_accel_m_s2: tuple = param((0.0, 0.0, 0.0), unit="m/s^2", doc="measured: its amplitude per axis")
    vibration_line_gyro_rad_s: tuple = param((0.0, 0.0, 0.0), unit="rad/s", doc="measured: its amplitude per axis")
    misalignment_deg: float = param(0.0, unit="deg", lo=0.0, hi=10.0,
                                    doc="axis misalignment and non-orthogonality, 1 sigma per term")
    mounting_deg: tuple = param((0.0, 0.0, 0.0), unit="deg", doc="IMU in the body (roll, pitch, yaw), not told")
    gyro_g_sens_deg_s_g: float = param(0.0, unit="deg/s/g", lo=0.0, hi=10.0, doc="g-sensitivity, 1 sigma per term")
    temp_gyro_bias_deg_s: float = param(0.0, unit="deg/s", lo=0.0, hi=100.0, doc="warm-up bias change, 1 sigma")
    temp_accel_bias_mg: float = param(0.0, unit="mg", lo=0.0, hi=1000.0, doc="warm-up bias change, 1 sigma")
    temp_tau_s: float = param(180.0, unit="s", lo=1.0, hi=1e5, doc="warm-up time constant")
    gyro_drift_deg_s_min: float = param(0.0, unit="deg/s/min", lo=0.0, hi=100.0,
                                        doc="a drift ramp on every gyro axis alike, reversing every gyro_drift_time_min "
                                            "(ArduPilot SITL's SIM_DRIFT_SPEED; 0: none)")
    gyro_drift_time_min: float = param(5.0, unit="min", lo=0.01, hi=1e4, doc="its half period (SIM_DRIFT_TIME)")
    gyro_drift_start_s: float = param(0.0, unit="s", lo=0.0, hi=1e7,
                                      doc="the ramp's time at the run's start (SITL's: time since boot)")
    accel_lsb_mg: float = param(0.0, unit="mg", lo=0.0, hi=100.0, doc="sensor quantisation (0: none)")
    gyro_lsb_deg_s: float = param(0.0, unit="deg/s", lo=0.0, hi=10.0, doc="sensor quantisation (0: none)")
    time_jitter_us: float = param(0.0, unit="us", lo=0.0, hi=1e5, doc="stamp jitter, 1 sigma (within 1/3 period)")
    drop_pct: float = param(0.0, unit="%", lo=0.0, hi=50.0, doc="samples never sent")
    repeat_pct: float = param(0.0, unit="%", lo=0.0, hi=90.0, doc="samples that repeat the last one sent")
    mag_soft_iron_pct: float = param(0.0, unit="%", lo=0.0, hi=50.0, doc="soft-iron matrix terms, 1 sigma")
    mag_motor_gauss: tuple = param((0.0, 0.0, 0.0), unit="gauss", doc="motor-current field at full throttle, FRD")


class ImuStream:
    """The IMU model over one run of ``n`` samples, a piece at a time (see :mod:`sitl.noise`).

    The legacy draws (turn-on biases, scale factors, then the Gauss-Markov and white
    noise of each sensor, each one ``(n, 3)`` draw after the other) come out of
    ``rng`` in today's order and values whatever the piece size; every error added
    since (the realistic profiles) draws from its own keyed blocks, so switching it
    on leaves the legacy numbers alone.
    """

    def __init__(self, cfg: ImuConfig, n: int, rng: np.random.Generator, key: tuple[int, ...] = (0,)):
        self.cfg, self.n = cfg, n
        self.dt = dt = 1.0 / cfg.rate_hz
        self.g_on = rng.standard_normal(3) * cfg.gyro_bias_sigma_deg_s * DEG
        self.a_on = rng.standard_normal(3) * cfg.accel_bias_sigma_mg * 1e-3 * G0
        self.g_k = rng.standard_normal(3) * cfg.gyro_scale_sigma_pct * 1e-2
        self.a_k = rng.standard_normal(3) * cfg.accel_scale_sigma_pct * 1e-2
        self._g_gm = _gm(rng, n, dt, cfg.gyro_bias_instability_deg_h * DEG / 3600.0, cfg.gyro_bias_tau_s)
        self._a_gm = _gm(rng, n, dt, cfg.accel_bias_instability_mg * 1e-3 * G0, cfg.accel_bias_tau_s)
        self._g_w = _white(rng, n, cfg.gyro_arw_deg_sqrt_h * DEG / 60.0 / math.sqrt(dt))
        self._a_w = _white(rng, n, cfg.accel_vrw_m_s_sqrt_h / 60.0 / math.sqrt(dt))
        self._m_w = _white(rng, n, cfg.mag_noise_gauss)
        self.real = realistic.ImuErrorsModel(cfg, n, key)

    def rows(self, a: int, b: int, gyro_true: np.ndarray, accel_true: np.ndarray,
             mat_nb: np.ndarray | None, truth=None) -> ImuData:
        """Samples ``a`` to ``b`` (exclusive) from the truth's rows there (``truth`` for the
        realistic errors that follow the vehicle: throttle, speed, time)."""
        cfg, m = self.cfg, b - a
        gyro_true, accel_true = gyro_true[:m], accel_true[:m]
        g_bias = self.g_on + self._g_gm.rows(a, b) + np.asarray(cfg.gyro_bias_fixed_rad_s)
        a_bias = self.a_on + self._a_gm.rows(a, b) + np.asarray(cfg.accel_bias_fixed_m_s2)
        g_w, a_w, m_w = self._g_w.rows(a, b), self._a_w.rows(a, b), self._m_w.rows(a, b)
        field_n = np.asarray(cfg.mag_field_n_gauss)
        mag_true = np.tile(field_n, (m, 1)) if mat_nb is None else np.einsum("nji,j->ni", mat_nb[:m], field_n)
        if not self.real.on:
            gyro = (1.0 + self.g_k) * gyro_true + g_bias + g_w
            accel = (1.0 + self.a_k) * accel_true + a_bias + a_w
            mag = mag_true + np.asarray(cfg.mag_hard_iron_gauss) + m_w
            gyro, accel = self.real.clip(gyro, accel)
            return ImuData(gyro, accel, mag, ImuErrors(g_bias, a_bias, self.g_k, self.a_k))
        if truth is None:
            raise ValueError("the realistic IMU errors follow the vehicle: give the truth rows")
        return self.real.measure(a, b, self, gyro_true, accel_true, mag_true, g_bias, a_bias, g_w, a_w, m_w, truth)


class _Zeros:
    def rows(self, a: int, b: int) -> np.ndarray:
        return np.zeros((b - a, 3))


class _ScaledRows:
    def __init__(self, src: RunNormals, scale: float):
        self.src, self.scale = src, scale

    def rows(self, a: int, b: int) -> np.ndarray:
        return self.src.rows(a, b) * self.scale


def _gm(rng, n, dt, sigma, tau):
    if sigma <= 0 or n == 0:
        return _Zeros()
    drive = RunNormals(rng, n, 3)
    return GaussMarkovStream(drive, n, 3, dt, sigma, tau, first=rng.standard_normal(3))


def _white(rng, n, sigma):
    return _ScaledRows(RunNormals(rng, n, 3), sigma) if sigma > 0 else _Zeros()


def simulate(cfg: ImuConfig, gyro_true: np.ndarray, accel_true: np.ndarray, mat_nb: np.ndarray | None,
             rng: np.random.Generator) -> ImuData:
    """Measure the true rates and specific force (N, 3) at ``cfg.rate_hz``, in one piece.

    ``mat_nb`` (N, 3, 3) rotates the Earth field into the body; without it the
    magnetometer reads the field as if the body were level and north-facing.
    The draws come in a fixed order from ``rng``, so a seed fixes the run.
    """
    return ImuStream(cfg, len(gyro_true), rng).rows(0, len(gyro_true), gyro_true, accel_true, mat_nb)
