"""The INS/GNSS navigator: alignment, the INS error estimator and its LKF, prediction mode.

The structure is the paper's (Stancic, Fig. 3), with names that follow it:

* the **INS** (:class:`navsvc.strapdown.Strapdown`) integrates every IMU sample;
* the **INS error estimator** propagates the error model (``paper`` or ``full``,
  :mod:`navsvc.error_models`) between fixes: the state at the IMU rate only
  matters for the output, so the covariance is propagated at ``cov_rate_hz``
  with the transition accumulated over the IMU samples in between;
* the **INS error estimator** step is :meth:`Navigator._ins_error_estimator`;
* the **LKF** (:meth:`Navigator._lkf_update`), linearised about the INS
  trajectory, fuses GNSS position and velocity at the fix epochs
  (``dx(+) = dx(-) + K (z - H x* - H dx(-))``, x* being the INS solution, with the
  lever arm and the fix latency modelled in ``H`` and ``x*``), gated and with
  adaptive R (:mod:`navsvc.kalman`).

Measurement modelling: the fix refers to ``time_us - gps.latency_s``; the INS
state at that instant comes from a short history kept at the covariance
epochs (interpolated), so a late fix is compared with where the INS was, not
where it is. The lever arm enters ``H`` through the attitude (and gyro bias,
for the velocity). The receiver's accuracies are taken as totals: their
correlated part (``gps.pos_gm_*``) is carried by three GNSS error states of
the ``full`` model, the rest is white R.

Schemes:

* ``cascade`` (the paper's feedforward): the INS is never touched; the output is
  the INS corrected by the estimated errors. Its linearisation goes stale as the
  INS drifts (attitude errors from gyro bias grow without bound), so it suits
  short runs like the paper's 26 s.
* ``feedback`` (default): after every LKF update the estimated errors are reset
  into the INS and the biases into its sensor corrections, so the error state
  stays small and linear on runs of any length.

Prediction mode: when no fix has been fused for ``gps.timeout_s``, or the fix
type drops below 3, or the fixes are rejected, the output is the INS
corrected by the predicted errors, marked PREDICTION, with the time since the
last fix and the predicted 1-sigma.

Persistent glitch: a fix whose position fails the gate is rejected and the INS
carries on; only when every fix for ``gate.reset_after_s`` has been rejected is
the INS reset to GPS. The default, 20 s, rides out glitches of 10 s or more
(multipath and short spoofing events) while the INS, still calibrated by the
velocity fixes that keep passing, drifts by well under the gate; an INS whose
position really went wrong widens its own gate as P grows, and is caught by
the reset at the latest after that time. When the fixes disagree only with
the GNSS error states (a ramp glitch that crept in, then snapped back), those
states are re-initialised instead, and the fix is fused.

Default scheme: ``feedback``. On the paper's 26 s flight both schemes do
about as well; on the 10-minute survey the cascade's attitude error from an
uncorrected 0.5 deg/s gyro bias leaves the linear range within a minute.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from . import earth
from .config import build, param, section
from .errors import ConfigError
from .error_models import ATT, BG, POS, VEL, FullModel, NavPoint, Noise, PaperModel
from .kalman import ErrorStateKalman, Gate
from .rotation import euler_to_quat, quat_to_dcm, rotvec_to_quat, skew
from .strapdown import LIM_DUE, LIM_FORCE_STEP, LIM_LAST, LIM_RATE_STEP, OUT_COLS, Strapdown, correct, integrate
from .types import (EventKind, FilterStatus, FixOutcome, FixReport, GnssFix, ImuSample, NavEvent,
                    NavMode, NavSolution)


@dataclass(frozen=True, slots=True)
class ImuConfig:
    # defaults: a consumer MEMS IMU (the emitter's "consumer" profile) with margin for scale factors
    accel_noise: float = param(2e-3, unit="m/s^2/sqrt(Hz)", lo=1e-7, hi=1.0, doc="accelerometer white noise (VRW)")
    gyro_noise: float = param(2e-4, unit="rad/s/sqrt(Hz)", lo=1e-8, hi=0.1, doc="gyro white noise (ARW)")
    accel_bias_init_sigma: float = param(0.2, unit="m/s^2", lo=1e-7, hi=20.0, doc="turn-on accelerometer bias 1-sigma")
    gyro_bias_init_sigma: float = param(0.01, unit="rad/s", lo=1e-9, hi=1.0, doc="turn-on gyro bias 1-sigma")
    accel_bias_sigma: float = param(5e-3, unit="m/s^2", lo=1e-9, hi=20.0,
                                    doc="accelerometer bias instability: Gauss-Markov steady-state 1-sigma")
    accel_bias_tau_s: float = param(300.0, unit="s", lo=1.0, hi=1e7, doc="accelerometer bias correlation time")
    gyro_bias_sigma: float = param(2e-4, unit="rad/s", lo=1e-10, hi=1.0,
                                   doc="gyro bias instability: Gauss-Markov steady-state 1-sigma")
    gyro_bias_tau_s: float = param(300.0, unit="s", lo=1.0, hi=1e7, doc="gyro bias correlation time")
    accel_scale_sigma: float = param(0.0, lo=0.0, hi=0.2, doc="accelerometer scale-factor error 1-sigma "
                                     "(0: no scale-factor states)")
    gyro_scale_sigma: float = param(0.005, lo=0.0, hi=0.2, doc="gyro scale-factor error 1-sigma (0: no states)")
    max_gap_s: float = param(0.1, unit="s", lo=1e-3, hi=10.0, doc="longer sample intervals are gaps")
    max_coast_s: float = param(1.0, unit="s", lo=0.0, hi=60.0,
                               doc="gaps up to this are integrated across; longer ones are time jumps")
    max_rate_rad_s: float = param(40.0, unit="rad/s", lo=1.0, hi=1e3, doc="larger rates are rejected")
    max_accel_m_s2: float = param(400.0, unit="m/s^2", lo=10.0, hi=1e4, doc="larger forces are rejected")
    max_rate_step_rad_s: float = param(10.0, unit="rad/s", lo=0.01, hi=1e3,
                                       doc="a rate this far from the last sample's on any axis is a spike: "
                                           "dropped, unless the next sample confirms it")
    max_accel_step_m_s2: float = param(100.0, unit="m/s^2", lo=0.1, hi=1e4,
                                       doc="the same for the specific force")
    rebase_count: int = param(20, lo=2, hi=10000,
                              doc="consecutive samples before a backward time step is taken as a new timeline")


@dataclass(frozen=True, slots=True)
class GpsConfig:
    pos_sigma_m: float = param(2.5, unit="m", lo=0.01, hi=1000.0, doc="horizontal 1-sigma when the fix has none")
    alt_sigma_m: float = param(5.0, unit="m", lo=0.01, hi=1000.0, doc="vertical 1-sigma when the fix has none")
    vel_sigma_m_s: float = param(0.5, unit="m/s", lo=0.001, hi=100.0, doc="velocity 1-sigma when the fix has none")
    # A stand-alone receiver's error is mostly slow (atmosphere, orbits): 1 m / 2 m over a minute is
    # a typical single-frequency budget. Treating it as white would make the filter average it away
    # and report a 1-sigma several times too small; set 0 for DGPS/RTK or a noise-free simulator.
    pos_gm_h_m: float = param(1.0, unit="m", lo=0.0, hi=100.0,
                              doc="correlated (Gauss-Markov) part of the horizontal position error, per axis "
                                  "(the receiver's error budget); 0: fixes are white, no GNSS error states")
    pos_gm_v_m: float = param(2.0, unit="m", lo=0.0, hi=100.0, doc="correlated part of the vertical error")
    pos_gm_tau_s: float = param(60.0, unit="s", lo=1.0, hi=1e5, doc="correlation time of that part")
    pos_floor_m: float = param(0.1, unit="m", lo=0.0, hi=100.0, doc="smallest position sigma believed")
    vel_floor_m_s: float = param(0.03, unit="m/s", lo=0.0, hi=10.0, doc="smallest velocity sigma believed")
    latency_s: float = param(0.0, unit="s", lo=0.0, hi=1.0, doc="fix time minus measurement time")
    lever_arm_b: tuple = param((0.0, 0.0, 0.0), unit="m", doc="antenna position in the body frame (FRD)")
    timeout_s: float = param(1.5, unit="s", lo=0.05, hi=60.0, doc="no fused fix for longer: prediction mode")
    min_fix_type: int = param(3, lo=2, hi=8, doc="lower fix types count as no GPS")
    use_vel_d: bool = param(True, doc="fuse the vertical velocity when the fix has one")


@dataclass(frozen=True, slots=True)
class GateConfig:
    gate_prob: float = param(0.9999, lo=0.5, hi=0.9999999, doc="chi-square gate probability per group")
    downweight_prob: float = param(0.999, lo=0.5, hi=0.9999999,
                                   doc="above this chi-square probability a fix is fused with a larger R")
    adapt_window: float = param(30.0, unit="fixes", lo=1.0, hi=1e5, doc="averaging window of the adaptive R")
    r_scale_max: float = param(25.0, lo=1.0, hi=1e4, doc="largest adaptive R scale")
    reset_after_s: float = param(20.0, unit="s", lo=0.0, hi=3600.0,
                                 doc="continuous position rejection before the INS is reset to GPS")
    vel_reset_after_s: float = param(2.0, unit="s", lo=0.0, hi=3600.0,
                                     doc="continuous velocity rejection, with the position rejected as long and "
                                         "drifting away as the velocity says, before the INS is reset to GPS "
                                         "(the INS is wrong then, not the receiver's Doppler velocity)")


@dataclass(frozen=True, slots=True)
class AlignConfig:
    level_time_s: float = param(1.0, unit="s", lo=0.01, hi=600.0, doc="accelerometer averaging for levelling")
    static_gyro_max: float = param(0.05, unit="rad/s", lo=1e-4, hi=10.0, doc="rates above this restart levelling")
    course_min_speed: float = param(3.0, unit="m/s", lo=0.1, hi=100.0, doc="speed for heading from GPS course")
    use_mag: bool = param(True, doc="heading from the magnetometer when the IMU has one")
    mag_declination_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, doc="magnetic declination")
    tilt_sigma_rad: float = param(0.03, unit="rad", lo=1e-6, hi=1.0, doc="1-sigma of roll and pitch after levelling")
    yaw_sigma_mag_rad: float = param(0.1, unit="rad", lo=1e-6, hi=3.2, doc="1-sigma of a magnetometer heading")
    yaw_sigma_gps_rad: float = param(0.02, unit="rad", lo=1e-6, hi=3.2, doc="1-sigma of a receiver (dual antenna) heading")
    yaw_sigma_course_rad: float = param(0.15, unit="rad", lo=1e-6, hi=3.2, doc="1-sigma of a GPS-course heading")
    init_pos_sigma_m: float = param(0.5, unit="m", lo=1e-3, hi=1e4, doc="1-sigma for initialize()")
    init_vel_sigma_m_s: float = param(0.05, unit="m/s", lo=1e-4, hi=100.0, doc="1-sigma for initialize()")
    init_att_sigma_rad: float = param(0.005, unit="rad", lo=1e-6, hi=3.2, doc="1-sigma for initialize()")
    use_origin: bool = param(False, doc="use the configured origin instead of the first good fix")
    origin_lat_deg: float = param(0.0, unit="deg", lo=-90.0, hi=90.0)
    origin_lon_deg: float = param(0.0, unit="deg", lo=-180.0, hi=180.0)
    origin_alt_m: float = param(0.0, unit="m", lo=-1000.0, hi=100000.0)


@dataclass(frozen=True, slots=True)
class PaperConfig:
    drift_beta: float = param(1.0 / 300.0, unit="1/s", lo=1e-7, hi=100.0, doc="gyro drift Gauss-Markov rate (beta)")
    drift_sigma: float = param(2e-3, unit="rad/s", lo=1e-9, hi=1.0, doc="gyro drift Gauss-Markov sigma (A)")


@dataclass(frozen=True, slots=True)
class FilterConfig:
    model: str = param("full", choices=("full", "paper"), doc="INS error model")
    scheme: str = param("feedback", choices=("feedback", "cascade"), doc="integration scheme")
    cov_rate_hz: float = param(20.0, unit="Hz", lo=1.0, hi=1000.0, doc="covariance propagation rate")
    imu: ImuConfig = section(ImuConfig)
    gps: GpsConfig = section(GpsConfig)
    gate: GateConfig = section(GateConfig)
    align: AlignConfig = section(AlignConfig)
    paper: PaperConfig = section(PaperConfig)

    @classmethod
    def from_mapping(cls, mapping: dict | None, source: str = "config") -> "FilterConfig":
        """Build and check a configuration (ConfigError names the bad field)."""
        cfg = build(cls, mapping, source=source)
        if cfg.gate.downweight_prob > cfg.gate.gate_prob:
            raise ConfigError(f"{source}: gate.downweight_prob = {cfg.gate.downweight_prob}: "
                              f"must not exceed gate.gate_prob = {cfg.gate.gate_prob}")
        if cfg.imu.max_coast_s < cfg.imu.max_gap_s and cfg.imu.max_coast_s > 0.0:
            raise ConfigError(f"{source}: imu.max_coast_s = {cfg.imu.max_coast_s}: below imu.max_gap_s")
        return cfg


_NAN3 = (math.nan, math.nan, math.nan)
_ZERO3 = np.zeros(3)


class Navigator:
    """The navigation filter: feed it IMU samples and GNSS fixes in time order.

    Parameters
    ----------
    config : FilterConfig, optional
        Defaults when omitted.

    Attributes
    ----------
    origin : (lat, lon, alt) or None
        Origin of the local NED ``pos_n`` outputs: the first good fix, or configured.
    rejected : collections.Counter
        Bad or unusable samples, by reason.
    """

    def __init__(self, config: FilterConfig | None = None):
        cfg = config or FilterConfig()
        self.config = cfg
        noise = Noise(cfg.imu.accel_noise, cfg.imu.gyro_noise, cfg.imu.accel_bias_sigma, cfg.imu.accel_bias_tau_s,
                      cfg.imu.gyro_bias_sigma, cfg.imu.gyro_bias_tau_s)
        if cfg.model == "paper":
            self.model = PaperModel(noise, cfg.paper.drift_beta, cfg.paper.drift_sigma)
        else:
            gp = cfg.gps
            gps_bias = (gp.pos_gm_h_m, gp.pos_gm_v_m, gp.pos_gm_tau_s) if gp.pos_gm_h_m + gp.pos_gm_v_m > 0 else None
            self.model = FullModel(noise, gps_bias, (cfg.imu.accel_scale_sigma, cfg.imu.gyro_scale_sigma))
        self._cascade = cfg.scheme == "cascade"
        # the model's one-call covariance step, where it has one
        self._propagate = getattr(self.model, "propagate", None)
        t = self.model.to_full
        self._identity_map = bool((t == np.eye(15, t.shape[1])).all()) and t.shape[1] >= 15
        self._pos_idx = [int(np.argmax(t[i])) for i in range(3)]
        self._vel_idx = [int(np.argmax(t[3 + i])) for i in range(3)]
        # (state, axis) of the attitude errors a reset doubts: none in a model without a heading error
        # (the paper's), whose resets are the designed answer to its unmodelled heading and say
        # nothing of its tilt (doubting it there made bench paper's 5 Hz gyro_z row up to 2.6x worse)
        self._att_idx = [(int(np.argmax(np.abs(t[6 + i]))), i) for i in range(3)] if t[6:9].any(axis=1).all() else []
        g = cfg.gate
        self._gates = {"pos": Gate(2, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max),
                       "hgt": Gate(1, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max),
                       "vel2": Gate(2, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max),
                       "vel3": Gate(3, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max)}
        self._lever = np.array(cfg.gps.lever_arm_b, dtype=float)
        # GNSS position and velocity rows in the model's state: y = INS - GPS = dp - b + noise, dv + noise
        h = np.zeros((6, 15))
        h[0:3, POS] = np.eye(3)
        h[3:6, VEL] = np.eye(3)
        self._H_base = h @ t
        if self.model.gps_idx:
            self._H_base[0:3, self.model.gps_idx] -= np.eye(3)
        self._has_lever = bool(self._lever.any())
        self._latency_us = int(round(cfg.gps.latency_s * 1e6))
        self._timeout_us = int(round(cfg.gps.timeout_s * 1e6))
        self._cov_period_us = int(round(1e6 / cfg.cov_rate_hz))
        self._max_gap_us = int(round(cfg.imu.max_gap_s * 1e6))
        self._max_rate, self._max_accel = cfg.imu.max_rate_rad_s, cfg.imu.max_accel_m_s2
        self._max_coast_us = int(round(cfg.imu.max_coast_s * 1e6))

        self.origin: tuple[float, float, float] | None = None
        if cfg.align.use_origin:
            self.origin = (math.radians(cfg.align.origin_lat_deg), math.radians(cfg.align.origin_lon_deg),
                           cfg.align.origin_alt_m)
        self.rejected: collections.Counter = collections.Counter()
        self.ins: Strapdown | None = None
        self.kf: ErrorStateKalman | None = None
        self.mode = NavMode.WAITING
        self._events: list[NavEvent] = []
        self._last_imu_us: int | None = None
        self._backward = 0
        self._last_fix_us: int | None = None
        self._last_fused_us: int | None = None
        self._last_cov_us = 0
        self._reject_since_us: int | None = None
        self._jump_us: int | None = None  # the length of a time jump not yet followed by a fix
        self._vel_reject_since_us: int | None = None
        self._reject_nu = (0.0, 0.0, 0.0, 0.0)  # horizontal position, velocity innovations then
        # INS states at the covariance epochs over the last ~2 s, for fixes that refer to the past
        self._history: collections.deque = collections.deque(maxlen=int(cfg.cov_rate_hz * (2.0 + cfg.gps.latency_s)) + 2)
        self._hist_off = [0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        self.fixes_accepted = 0
        self.fixes_rejected = 0
        self.resets = 0
        self._suspect_resets: collections.deque = collections.deque()  # times of recent forced resets
        self._suspect_until_us = -1  # the INS is suspect (status) until then
        self._last_gyro = (0.0, 0.0, 0.0)
        self._last_report: FixReport | None = None
        self._ratios = {"pos": 0.0, "vel": 0.0, "hgt": 0.0}
        self._lvl = _Levelling()
        self._sig_pos = self._sig_vel = self._sig_att = _NAN3
        self._corr = None  # cascade output correction, refreshed when x changes
        self._bias_out = (_NAN3, _NAN3)
        self.run_states = np.empty((0, OUT_COLS))
        # add_imu's limits for the kernel (strapdown.LIM_*): rate, force, the longest gap, (per call)
        # the next stop, the largest steps, and the last ordinary sample (both paths move it on)
        imu = cfg.imu
        self._run_limits = np.array([self._max_rate, self._max_accel, self._max_gap_us, 0.0, imu.max_rate_step_rad_s,
                                     imu.max_accel_step_m_s2] + [math.nan] * 6)
        self._held: tuple | None = None  # a sample dropped as a spike, to judge the next by
        self._frame: earth.LocalFrame | None = None  # about the origin, made on first use

    # ------------------------------------------------------------------ inputs

    def add_imu(self, s: ImuSample) -> NavSolution | None:
        """Integrate one IMU sample.

        Returns
        -------
        NavSolution or None
            The corrected navigation output at ``s.time_us``; None before
            alignment or when the sample is rejected (counted in ``rejected``).
        """
        g, a = s.gyro_b, s.accel_b
        gm, am = self._max_rate, self._max_accel
        # one chained comparison per component also rejects NaN (every comparison is False)
        if not (-gm < g[0] < gm and -gm < g[1] < gm and -gm < g[2] < gm
                and -am < a[0] < am and -am < a[1] < am and -am < a[2] < am):
            bad = not all(math.isfinite(v) for v in (*g, *a))
            self.rejected["imu: non-finite value" if bad else "imu: value out of range"] += 1
            return None
        t = s.time_us
        last = self._last_imu_us
        if last is not None:
            dt = t - last
            if dt <= 0:
                return self._backward_step(s)
            self._backward = 0
            if dt > self._max_gap_us:
                self._run_limits[LIM_LAST:] = math.nan  # after a gap, any rate and force may follow
                self._gap(t, dt)
        if self._spike(g, a):
            return None
        self._last_imu_us = t
        self._last_gyro = g
        ins = self.ins
        if ins is None:
            self._lvl.add(s, self.config.align)
            if self.mode == NavMode.WAITING and self._lvl.ready(self.config.align):
                self.mode = NavMode.ALIGNING
            return None
        ins.step(t, g, a)
        self._steps_at(t)
        return self._solution()

    def _spike(self, g, a) -> bool:
        """Whether the sample is dropped as a spike: a rate or force further from the last
        sample's than the step limits allow, not confirmed by the sample dropped just before
        it (two in a row that agree are a real change). The last sample moves on otherwise."""
        lim = self._run_limits
        if _within(g, a, lim[LIM_LAST:].tolist(), lim[LIM_RATE_STEP], lim[LIM_FORCE_STEP]):
            self._held = None
        else:
            held, self._held = self._held, (*g, *a)
            if held is None or not _within(g, a, held, lim[LIM_RATE_STEP], lim[LIM_FORCE_STEP]):
                self.rejected["imu: spike"] += 1
                return True
            self._held = None
        lim[LIM_LAST:] = (*g, *a)
        return False

    def _steps_at(self, t: int) -> None:
        """What falls due with the sample at ``t``: the covariance step, the GPS timeout."""
        if t - self._last_cov_us >= self._cov_period_us:
            self._ins_error_estimator()
        if self.mode == NavMode.AIDED and t - self._last_fused_us > self._timeout_us:
            self._enter_prediction(t, EventKind.GPS_LOST, f"no GPS fix for {self.config.gps.timeout_s:g} s")

    def add_imu_run(self, time_us: np.ndarray, gyro_b: np.ndarray, accel_b: np.ndarray, start: int, stop: int) -> int:
        """Integrate samples ``start``..``stop - 1`` of a block for as long as :meth:`add_imu`
        would only integrate them, up to the first at which a covariance step or the GPS
        timeout falls due (one kernel call, no Python per sample).

        Parameters
        ----------
        time_us : int64 array
        gyro_b, accel_b : (n, 3) float arrays
            As in :class:`ImuSample`.

        Returns
        -------
        int
            The index of the first sample not taken. The state after each sample taken is in
            :attr:`run_states`, for :meth:`solution_at`. When :meth:`steps_due` says so, the
            run ended at a sample where a covariance step or the GPS timeout falls due: make
            the outputs of the samples before it, then call :meth:`take_steps`, then make its
            own. Otherwise the next sample is for :meth:`add_imu` (a gap, a bad value), if any.
        """
        ins, last = self.ins, self._last_imu_us
        if ins is None or last is None or start >= stop:
            return start
        if self.run_states.shape[0] < len(time_us):
            self.run_states = np.empty((len(time_us), OUT_COLS))
        lim = self._run_limits
        lim[LIM_DUE] = self._next_step_us()
        i = integrate(ins.s, last, time_us, gyro_b, accel_b, start, stop, lim, self.run_states)
        if i > start:
            t = int(time_us[i - 1])
            ins.time_us = self._last_imu_us = t
            self._backward = 0
            self._held = None  # the kernel took a sample within the steps
            self._last_gyro = tuple(gyro_b[i - 1].tolist())
        return i

    def _next_step_us(self) -> int:
        due = self._last_cov_us + self._cov_period_us
        if self.mode == NavMode.AIDED:
            due = min(due, self._last_fused_us + self._timeout_us + 1)
        return due

    def steps_due(self) -> bool:
        """Does a covariance step or the GPS timeout fall due at the last sample taken?"""
        return self.ins is not None and self._last_imu_us is not None and self._last_imu_us >= self._next_step_us()

    def take_steps(self) -> None:
        """Do what :meth:`steps_due` says is due (as :meth:`add_imu` does before its output)."""
        self._steps_at(self._last_imu_us)

    def solution_at(self, time_us: int, state: list[float]) -> NavSolution:
        """The output for a sample taken by :meth:`add_imu_run`: ``state`` is its row of
        :attr:`run_states` as a list (valid until the next call of any other method)."""
        return self._solution_from(time_us, state)

    def add_gnss(self, f: GnssFix) -> FixReport:
        """Use one GNSS fix; every fix gets a report of what became of it."""
        why = self._check_fix(f)
        if why is not None:
            self.rejected["gnss: " + why] += 1
            if why.startswith("fix type") and self.mode == NavMode.AIDED:
                self._enter_prediction(f.time_us, EventKind.GPS_LOST, why)
            return self._report(f.time_us, FixOutcome.SKIPPED, why)
        self._last_fix_us = f.time_us
        if self.origin is None:
            self.origin = (f.lat_rad, f.lon_rad, f.alt_m)
        if self.ins is None:
            return self._align(f)
        return self._lkf_update(f)

    def initialize(self, time_us: int, lat_rad: float, lon_rad: float, alt_m: float, vel_n, quat_nb) -> None:
        """Start the INS at a known state, skipping alignment (the paper starts at truth)."""
        a = self.config.align
        self._start(time_us, lat_rad, lon_rad, alt_m, vel_n, quat_nb, a.init_pos_sigma_m, a.init_vel_sigma_m_s,
                    (a.init_att_sigma_rad,) * 3)
        self._last_imu_us = None  # the next sample, at or after time_us, starts the first interval
        self.mode = NavMode.PREDICTION
        self._events.append(NavEvent(time_us, EventKind.ALIGNED, "initialised from a given state"))

    # ------------------------------------------------------------------ outputs

    def status(self) -> FilterStatus:
        t = self._last_imu_us or 0
        return FilterStatus(
            time_us=t, mode=self.mode, aligned=self.ins is not None, gps_glitch=self._reject_since_us is not None,
            time_since_fix_us=None if self._last_fused_us is None else max(0, t - self._last_fused_us),
            pos_test_ratio=self._ratios["pos"], vel_test_ratio=self._ratios["vel"], hgt_test_ratio=self._ratios["hgt"],
            pos_horiz_sigma_m=math.hypot(self._sig_pos[0], self._sig_pos[1]), pos_vert_sigma_m=self._sig_pos[2],
            vel_sigma_m_s=math.sqrt(sum(v * v for v in self._sig_vel)), r_scale=self._gates["pos"].r_scale,
            fixes_accepted=self.fixes_accepted, fixes_rejected=self.fixes_rejected, resets=self.resets,
            ins_suspect=t < self._suspect_until_us)

    def drain_events(self) -> list[NavEvent]:
        """Mode changes since the last call."""
        out, self._events = self._events, []
        return out

    def covariance_pos_vel(self) -> np.ndarray:
        """6x6 covariance of the output's NED position and velocity errors (m, m/s)."""
        if self.kf is None:
            return np.full((6, 6), np.nan)
        t = self.model.to_full[0:6]
        return t @ self.kf.P @ t.T

    def inside(self) -> dict:
        """Named error-state estimates, biases, covariance diagonal, last innovations: for the log."""
        out = {"mode": self.mode.name, "model": self.model.name, "scheme": self.config.scheme,
               "rejected": dict(self.rejected)}
        if self.kf is not None:
            names, ins = self.model.names, self.ins
            x = self.kf.x.tolist()
            out["state"] = dict(zip(names, x))
            out["p_diag"] = dict(zip(names, self.kf.P.diagonal().tolist()))
            full = x if self._identity_map else (self.model.to_full @ self.kf.x).tolist()
            gb, ab = ins.gyro_bias_b, ins.accel_bias_b
            out["gyro_bias_b"] = [gb[0] + full[12], gb[1] + full[13], gb[2] + full[14]]
            out["accel_bias_b"] = [ab[0] + full[9], ab[1] + full[10], ab[2] + full[11]]
            # scale-factor corrections applied so far (feedback scheme): corrected = (measured - bias) * (1 - k)
            ga, gg = ins.accel_gain_b, ins.gyro_gain_b
            out["accel_scale_b"] = [1.0 - ga[0], 1.0 - ga[1], 1.0 - ga[2]]
            out["gyro_scale_b"] = [1.0 - gg[0], 1.0 - gg[1], 1.0 - gg[2]]
        r = self._last_report
        if r is not None:
            out["innovation"] = list(r.innovation)
            out["innovation_var"] = list(r.innovation_var)
            out["last_fix_outcome"] = r.outcome.name
        out["test_ratio"] = dict(self._ratios)
        out["r_scale"] = {k: g.r_scale for k, g in self._gates.items()}
        return out

    # ------------------------------------------------------------------ INS and error estimator

    def _start(self, time_us, lat, lon, alt, vel_n, quat_nb, pos_sigma, vel_sigma, att_sigma, gyro_bias=None,
               level_s=0.0, from_fix=False) -> None:
        self.ins = Strapdown(time_us, lat, lon, alt, vel_n, quat_nb)
        imu = self.config.imu
        gyro_sigma = imu.gyro_bias_init_sigma
        if gyro_bias is not None:
            self.ins.gyro_bias_b = list(gyro_bias)
            # the mean of a resting gyro: its noise averaged over the levelling window, and the drift since
            gyro_sigma = min(gyro_sigma, max(3.0 * imu.gyro_noise / math.sqrt(level_s), 3.0 * imu.gyro_bias_sigma))
        if self.origin is None:
            self.origin = (lat, lon, alt)
        p0 = self.model.initial_covariance((pos_sigma, pos_sigma, 2 * pos_sigma), (vel_sigma,) * 3, att_sigma,
                                           (imu.accel_bias_init_sigma,) * 3, (gyro_sigma,) * 3)
        self.kf = ErrorStateKalman(np.zeros(self.model.n), p0)
        if from_fix:
            self._tie_to_gps()
        self._last_cov_us = time_us
        self._history.clear()
        self._record()
        self._refresh_outputs()

    def _ins_error_estimator(self) -> None:
        """One covariance step of the INS error estimator, over the time since the last one."""
        ins = self.ins
        self._last_cov_us = ins.time_us
        if self._propagate is not None:
            if not self._propagate(ins.s, self.kf.x, self.kf.P):
                return
        else:
            force_n, dt = ins.take_force()
            if dt <= 0.0:
                return
            rate_b, force_b = ins.take_body_means(dt)
            point = NavPoint(ins.lat, ins.alt, np.array(ins.vel_n), ins.mat_nb(), np.array(force_n), ins.gravity,
                             np.array(force_b), np.array(rate_b))
            phi, qd = self.model.transition(point, dt)
            self.kf.predict(phi, qd)
        self._record()
        self._refresh_outputs()

    def _record(self) -> None:
        # stored plus the corrections applied so far, so a feedback reset need not rewrite the history
        ins, o = self.ins, self._hist_off
        self._history.append((ins.time_us, ins.lat + o[1], ins.lon + o[2], ins.alt + o[3], ins.vn + o[4],
                              ins.ve + o[5], ins.vd + o[6]))

    def _refresh_outputs(self) -> None:
        """Cache what the per-sample output needs from P, x and the INS biases (they change only
        here and at fixes)."""
        t = self.model.to_full
        if self._identity_map:
            d = self.kf.P.diagonal()[:9].tolist()
        else:
            d = np.einsum("ij,jk,ik->i", t[:9], self.kf.P, t[:9]).tolist()
        d = [math.sqrt(max(v, 0.0)) for v in d]
        self._sig_pos = (d[0], d[1], d[2])
        self._sig_vel = (d[3], d[4], d[5])
        self._sig_att = (d[6], d[7], d[8])
        gb, ab = self.ins.gyro_bias_b, self.ins.accel_bias_b
        if self._cascade:
            c = t @ self.kf.x
            cq = rotvec_to_quat(c[ATT])
            cl = c.tolist()
            self._corr = (*cl[0:6], tuple(cq.tolist()), self.ins.time_us)
            # the output's biases: the INS's plus the estimated errors
            gb = (gb[0] + cl[12], gb[1] + cl[13], gb[2] + cl[14])
            ab = (ab[0] + cl[9], ab[1] + cl[10], ab[2] + cl[11])
        self._bias_out = (gb, ab)

    def _gap(self, t: int, dt: int) -> None:
        """An IMU gap. Up to max_coast_s it is bridged: the next step integrates across it with
        the rate and force taken linear between the samples either side (the covariance step
        then covers the whole gap). A longer one is taken as a time jump: the INS holds its
        state, P grows as over max_coast_s, the fix clock restarts, and the next fix resets
        the INS position and velocity to GPS (:meth:`_reset_after_jump`).
        """
        ins = self.ins
        if dt <= self._max_coast_us:
            self.rejected["imu: gap (bridged)"] += 1
            return
        self.rejected["imu: time jump"] += 1
        if self._last_fused_us is not None:
            # the fix clock is on the old timeline: prediction mode until the next fix
            self._last_fused_us = t - self._timeout_us - 1
        self._last_fix_us = None
        if ins is None:
            self._lvl.reset()
            return
        self._jump_us = dt
        ins.restart(t)
        ins.take_force()
        ins.take_body_means(0.0)
        point = NavPoint(ins.lat, ins.alt, np.array(ins.vel_n), ins.mat_nb(), np.array((0.0, 0.0, -ins.gravity)),
                         ins.gravity, np.zeros(3), np.zeros(3))
        phi, qd = self.model.transition(point, self._max_coast_us * 1e-6)
        self.kf.predict(phi, qd)
        self._last_cov_us = t
        self._history.clear()
        self._record()
        self._refresh_outputs()

    def _backward_step(self, s: ImuSample) -> None:
        self._backward += 1
        if self._backward < self.config.imu.rebase_count:
            self.rejected["imu: time not increasing"] += 1
            return None
        # the source restarted its clock: follow the new timeline
        self.rejected["imu: new timeline"] += 1
        self._backward = 0
        self._last_imu_us = s.time_us
        self._last_fix_us = None
        if self._last_fused_us is not None:
            self._last_fused_us = s.time_us - self._timeout_us - 1
        if self.ins is not None:
            self.ins.restart(s.time_us)
            self.ins.step(s.time_us, s.gyro_b, s.accel_b)
            self._last_cov_us = s.time_us
            self._history.clear()
            self._record()
        else:
            self._lvl.reset()
        return None

    # ------------------------------------------------------------------ alignment

    def _align(self, f: GnssFix) -> FixReport:
        lvl, a = self._lvl, self.config.align
        if self._last_imu_us is None or lvl.count == 0:
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, "waiting for IMU data")
        speed = math.hypot(*f.vel_ne) if f.vel_ne is not None else 0.0
        moving = speed >= a.course_min_speed
        if not lvl.ready(a) and not moving:
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, "levelling")
        roll, pitch = lvl.level()
        if a.use_mag and lvl.mags:
            m = quat_to_dcm(euler_to_quat(roll, pitch, 0.0)) @ lvl.mag_median()
            yaw, yaw_sigma, src = math.atan2(-m[1], m[0]) + a.mag_declination_rad, a.yaw_sigma_mag_rad, "magnetometer"
        elif f.yaw_rad is not None and math.isfinite(f.yaw_rad):
            yaw, yaw_sigma, src = f.yaw_rad, a.yaw_sigma_gps_rad, "receiver heading"
        elif moving:
            yaw, yaw_sigma, src = math.atan2(f.vel_ne[1], f.vel_ne[0]), a.yaw_sigma_course_rad, "GPS course"
        else:
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, "levelled, waiting for heading")
        q = euler_to_quat(roll, pitch, yaw)
        vel = (0.0, 0.0, 0.0)
        if f.vel_ne is not None:
            vel = (f.vel_ne[0], f.vel_ne[1], f.vel_d if f.vel_d is not None else 0.0)
        lat, lon, alt = f.lat_rad, f.lon_rad, f.alt_m
        r_n, r_e = earth.radii(lat)
        # the fix is of an earlier instant (latency): carry it to the IMU time with its velocity
        late = (self._last_imu_us - (f.time_us - self._latency_us)) * 1e-6
        off = np.array(vel) * late
        if self._has_lever:
            off -= quat_to_dcm(q) @ self._lever
        lat += float(off[0]) / (r_n + alt)
        lon += float(off[1]) / ((r_e + alt) * math.cos(lat))
        alt -= float(off[2])
        sig_h, sig_v, sig_vel = self._fix_sigmas(f)
        # a resting IMU's mean rate is its gyro bias plus the Earth rate: good enough to start from
        # (a single sample, as when a fix comes in motion right after the first, is no mean)
        gyro_bias = lvl.gyro_bias(q, lat) if lvl.static and lvl.t1 > lvl.t0 else None
        self._start(self._last_imu_us, lat, lon, alt, vel, q, sig_h, sig_vel, (a.tilt_sigma_rad, a.tilt_sigma_rad,
                                                                             yaw_sigma), gyro_bias,
                    (lvl.t1 - lvl.t0) * 1e-6, from_fix=True)
        self.mode = NavMode.AIDED
        self._last_fused_us = f.time_us
        self._events.append(NavEvent(self._last_imu_us, EventKind.ALIGNED,
                                     f"aligned: levelled, heading from {src} {math.degrees(yaw):.1f} deg"))
        return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, f"aligned, heading from {src}")

    # ------------------------------------------------------------------ LKF: the fix update

    def _fix_sigmas(self, f: GnssFix) -> tuple[float, float, float]:
        g = self.config.gps
        h = f.h_acc_m if f.h_acc_m is not None and f.h_acc_m > 0 else g.pos_sigma_m
        v = f.v_acc_m if f.v_acc_m is not None and f.v_acc_m > 0 else g.alt_sigma_m
        s = f.vel_acc_m_s if f.vel_acc_m_s is not None and f.vel_acc_m_s > 0 else g.vel_sigma_m_s
        if self.model.gps_idx:
            # the accuracies are totals; the correlated part is carried by the GNSS error states
            h = math.sqrt(max(h * h - g.pos_gm_h_m ** 2, 0.0))
            v = math.sqrt(max(v * v - g.pos_gm_v_m ** 2, 0.0))
        return max(h, g.pos_floor_m), max(v, g.pos_floor_m), max(s, g.vel_floor_m_s)

    def _check_fix(self, f: GnssFix) -> str | None:
        if f.fix_type < self.config.gps.min_fix_type:
            return f"fix type {f.fix_type} below {self.config.gps.min_fix_type}"
        vals = [f.lat_rad, f.lon_rad, f.alt_m]
        if f.vel_ne is not None:
            vals += list(f.vel_ne)
        if f.vel_d is not None:
            vals.append(f.vel_d)
        if not all(math.isfinite(v) for v in vals):
            return "non-finite value"
        if abs(f.lat_rad) > math.pi / 2 or abs(f.lon_rad) > 2 * math.pi or not -2000.0 < f.alt_m < 1e5:
            return "impossible position"
        if f.vel_ne is not None and math.hypot(*f.vel_ne) > 1000.0 or f.vel_d is not None and abs(f.vel_d) > 1000.0:
            return "impossible velocity"
        for acc in (f.h_acc_m, f.v_acc_m, f.vel_acc_m_s):
            if acc is not None and not (acc >= 0.0 and math.isfinite(acc)):
                return "impossible accuracy"
        if self._last_fix_us is not None and f.time_us <= self._last_fix_us:
            return "time not increasing"
        return None

    def _ins_at(self, t_us: int) -> tuple:
        """INS (time, lat, lon, alt, vn, ve, vd) at ``t_us``, from the history, or carried at its
        velocity beyond either end of it."""
        ins = self.ins
        if t_us >= ins.time_us or not self._history:
            return self._carried(t_us, (ins.time_us, ins.lat, ins.lon, ins.alt, ins.vn, ins.ve, ins.vd))
        o = self._hist_off
        newer = (ins.time_us, ins.lat + o[1], ins.lon + o[2], ins.alt + o[3], ins.vn + o[4], ins.ve + o[5],
                 ins.vd + o[6])
        for older in reversed(self._history):
            if older[0] <= t_us:
                span = newer[0] - older[0]
                w = (t_us - older[0]) / span if span > 0 else 0.0
                return tuple(a + w * (b - a) - c for a, b, c in zip(older, newer, o))
            newer = older
        # (after a restart, a fix that refers to the time before it)
        self.rejected["gnss: older than the INS history"] += 1
        return self._carried(t_us, tuple(a - c for a, c in zip(newer, o)))

    def _carried(self, t_us: int, st: tuple) -> tuple:
        """The INS state ``st`` (time, lat, lon, alt, vn, ve, vd) carried to ``t_us`` at its velocity."""
        t0, lat, lon, alt, vn, ve, vd = st
        k = (t_us - t0) * 1e-6
        r_n, r_e = self.ins.radii
        return (t_us, lat + vn * k / (r_n + alt), lon + ve * k / ((r_e + alt) * math.cos(lat)), alt - vd * k,
                vn, ve, vd)

    def _lkf_update(self, f: GnssFix, retry: bool = True) -> FixReport:
        """Fuse one fix: z - H x* - H dx(-), gated per group, adaptive R, Joseph form."""
        ins, kf, cfg = self.ins, self.kf, self.config
        if ins.time_us > self._last_cov_us:
            self._ins_error_estimator()
        t_meas = f.time_us - self._latency_us
        _, lat, lon, alt, vn, ve, vd = self._ins_at(t_meas)
        r_n, r_e = ins.radii
        # measurement: INS at the antenna minus GPS, in NED metres and m/s (= H dx + noise)
        y = [(lat - f.lat_rad) * (r_n + alt), (lon - f.lon_rad) * (r_e + alt) * math.cos(lat), -(alt - f.alt_m)]
        v_ins = [vn, ve, vd]
        H = self._H_base
        if self._has_lever:
            mat_nb = ins.mat_nb()
            arm_n = mat_nb @ self._lever
            rate_b = np.subtract(self._last_gyro, ins.gyro_bias_b)
            arm_v = mat_nb @ np.cross(rate_b, self._lever)
            y = (np.array(y) + arm_n).tolist()
            v_ins = (np.array(v_ins) + arm_v).tolist()
            h_arm = np.zeros((6, 15))
            h_arm[0:3, ATT] = skew(arm_n)
            h_arm[3:6, ATT] = skew(arm_v)
            h_arm[3:6, BG] = -mat_nb @ skew(self._lever)
            H = H + h_arm @ self.model.to_full
        has_vel = f.vel_ne is not None
        use_vd = has_vel and f.vel_d is not None and cfg.gps.use_vel_d
        if has_vel:
            y += [v_ins[0] - f.vel_ne[0], v_ins[1] - f.vel_ne[1], v_ins[2] - (f.vel_d if f.vel_d is not None else 0.0)]
        else:
            y += [0.0, 0.0, 0.0]
        sig_h, sig_v, sig_vel = self._fix_sigmas(f)
        if self._jump_us is not None:
            return self._reset_after_jump(f, np.array(y) - H @ kf.x, sig_h, sig_v, sig_vel, has_vel)
        groups = [("pos", 0, 2, sig_h * sig_h), ("hgt", 2, 3, sig_v * sig_v)]
        if has_vel:
            groups.append(("vel3", 3, 6, sig_vel * sig_vel) if use_vd else ("vel2", 3, 5, sig_vel * sig_vel))
        nu_all = np.array(y) - H @ kf.x
        pht_all = kf.P @ H.T
        hph_all = H @ pht_all
        # the gates on plain floats: a fix's groups are 1 to 3 numbers each
        nu_l, hph_l = nu_all.tolist(), hph_all.tolist()
        rows, r_diag, tests = [], [], {}
        for name, lo, hi, r_var in groups:
            res = self._gates[name].test(nu_l[lo:hi], [r[lo:hi] for r in hph_l[lo:hi]], r_var)
            tests[name] = res
            if res.passed:
                rows += range(lo, hi)
                r_diag += [r_var * res.r_scale] * (hi - lo)
        vel_name = "vel3" if use_vd else "vel2"
        self._ratios = {"pos": tests["pos"].test_ratio, "hgt": tests["hgt"].test_ratio,
                        "vel": tests[vel_name].test_ratio if has_vel else 0.0}
        pos_ok = tests["pos"].passed and tests["hgt"].passed
        if not pos_ok and retry and self._receiver_error_went_stale(nu_all, H, sig_h, sig_v):
            self.rejected["gnss: receiver error states re-initialised"] += 1
            return self._lkf_update(f, retry=False)
        if has_vel and not tests[vel_name].passed:
            since = self._vel_reject_since_us
            if since is None:
                self._vel_reject_since_us = f.time_us
            # (a position that still agrees says the receiver's velocity is what is wrong)
            elif not pos_ok and f.time_us - since >= cfg.gate.vel_reset_after_s * 1e6 \
                    and self._ins_drifted(nu_l, f.time_us, sig_h, cfg.gate.vel_reset_after_s):
                return self._reset_fix(f, nu_all, sig_h, sig_v, sig_vel, True,
                                       "velocity rejected for %.1f s: INS reset to GPS" % ((f.time_us - since) * 1e-6))
        else:
            self._vel_reject_since_us = None
        n_innov = 6 if has_vel else 3
        innov = tuple(nu_l[:n_innov])
        if rows:
            kf.update_rows(nu_all, hph_all, pht_all, np.array(rows), np.array(r_diag))
            for name, lo, hi, r_var in groups:
                if tests[name].passed:
                    self._gates[name].learn(nu_l[lo:hi], [r[lo:hi] for r in hph_l[lo:hi]], r_var)
        innov_var = tuple(hph_l[i][i] + s * s for i, s in zip(range(n_innov),
                                                               (sig_h, sig_h, sig_v, sig_vel, sig_vel, sig_vel)))
        t = ins.time_us
        if pos_ok:
            self._last_fused_us = f.time_us
            self.fixes_accepted += 1
            if self._reject_since_us is not None or self.mode != NavMode.AIDED:
                self._events.append(NavEvent(t, EventKind.GPS_BACK, "GPS fixes fused again"))
            self._reject_since_us = None
            self.mode = NavMode.AIDED
            down = any(r.downweighted for r in tests.values())
            outcome = FixOutcome.DOWNWEIGHTED if down else FixOutcome.ACCEPTED
            reason = "fused" if not down else "fused with larger R: " + ", ".join(
                n for n, r in tests.items() if r.downweighted)
            if has_vel and not tests[vel_name].passed:
                reason += "; velocity rejected"
        else:
            self.fixes_rejected += 1
            outcome, reason = FixOutcome.REJECTED, "position failed the gate" + (
                "; velocity fused" if has_vel and tests[vel_name].passed else "")
            if self._reject_since_us is None:
                self._reject_since_us = f.time_us
                self._reject_nu = (nu_l[0], nu_l[1], nu_l[3], nu_l[4])
                self._events.append(NavEvent(t, EventKind.GLITCH, "GPS position disagrees with the INS: rejected"))
            elif f.time_us - self._reject_since_us >= cfg.gate.reset_after_s * 1e6:
                outcome, reason = FixOutcome.RESET, "rejected for %.1f s: INS reset to GPS" % (
                    (f.time_us - self._reject_since_us) * 1e-6)
                self._reset(f, nu_all, sig_h, sig_v, sig_vel, has_vel and not tests[vel_name].passed, reason, True)
                self.fixes_rejected -= 1
            elif self.mode == NavMode.AIDED:
                self._enter_prediction(t, None, "GPS position rejected")
        if not self._cascade:
            self._feedback()
        self._refresh_outputs()
        res_pos = tests["pos"]
        rep = FixReport(f.time_us, outcome, reason, res_pos.test_ratio, self._ratios["vel"],
                        max(r.r_scale for r in tests.values()), innov, innov_var)
        self._last_report = rep
        return rep

    def _receiver_error_went_stale(self, nu_all, H, sig_h: float, sig_v: float) -> bool:
        """Would the fix pass if the receiver's slow error were forgotten (back to its prior)?

        A ramp glitch the gate let in lives on in the GNSS error states; when the
        receiver snaps back, good fixes then disagree with that estimate, not with
        the INS. If so, the states are re-initialised (and the caller fuses again).
        """
        gps = self.model.gps_idx
        if not gps:
            return False
        kf, g = self.kf, self.config.gps
        nu = nu_all[0:3] - kf.x[gps]  # with x_b = 0 (H has -I on the receiver states)
        h = H[0:3].copy()
        h[:, gps] = 0.0
        hph = h @ kf.P @ h.T + np.diag([g.pos_gm_h_m ** 2, g.pos_gm_h_m ** 2, g.pos_gm_v_m ** 2])
        pos = self._gates["pos"].test(nu[0:2].tolist(), hph[0:2, 0:2].tolist(), sig_h * sig_h)
        hgt = self._gates["hgt"].test(nu[2:3].tolist(), hph[2:3, 2:3].tolist(), sig_v * sig_v)
        if not (pos.passed and hgt.passed):
            return False
        kf.x[gps] = 0.0
        kf.P[gps, :] = 0.0
        kf.P[:, gps] = 0.0
        for i, s in zip(gps, (g.pos_gm_h_m, g.pos_gm_h_m, g.pos_gm_v_m)):
            kf.P[i, i] = s * s
        return True

    def _ins_drifted(self, nu: list, t_us: int, sig_h: float, min_s: float) -> bool:
        """Whether the INS is drifting away from GPS rather than GPS jumping: since the position
        was first rejected (``min_s`` ago at least), its disagreement has grown as the velocity
        disagreement says it would (INS minus GPS, both; within half of that and 1.5 sigma of a
        fix). A glitch that offsets GPS position and velocity together keeps the position
        disagreement steady instead."""
        t0 = self._reject_since_us
        if t0 is None or t_us - t0 < min_s * 1e6:
            return False
        secs = (t_us - t0) * 1e-6
        n0, e0, vn0, ve0 = self._reject_nu
        vn, ve = 0.5 * (vn0 + nu[3]), 0.5 * (ve0 + nu[4])
        off = math.hypot(nu[0] - n0 - vn * secs, nu[1] - e0 - ve * secs)
        return off <= 0.5 * math.hypot(vn, ve) * secs + 1.5 * sig_h

    def _reset_after_jump(self, f: GnssFix, nu: np.ndarray, sig_h: float, sig_v: float, sig_vel: float,
                          has_vel: bool) -> FixReport:
        """The first fix after a time jump: where the INS is, is not known (a vehicle that went on
        moving while no data came is anywhere within its speed times the gap), nor its attitude
        if it turned, so the fix is not gated against it: it resets it."""
        gap_s, self._jump_us = self._jump_us * 1e-6, None
        return self._reset_fix(f, nu, sig_h, sig_v, sig_vel, has_vel,
                               "INS reset to GPS after a time jump of %.1f s" % gap_s, suspect=False)

    def _reset_fix(self, f: GnssFix, nu: np.ndarray, sig_h: float, sig_v: float, sig_vel: float, vel_too: bool,
                   reason: str, suspect: bool = True) -> FixReport:
        """A fix that only resets the INS (nothing else of it is fused): its report."""
        self._reset(f, nu, sig_h, sig_v, sig_vel, vel_too, reason, suspect)
        if not self._cascade:
            self._feedback()
        self._refresh_outputs()
        return self._report(f.time_us, FixOutcome.RESET, reason)

    def _reset(self, f: GnssFix, nu, sig_h: float, sig_v: float, sig_vel: float, vel_too: bool, reason: str,
               suspect: bool) -> None:
        """Reset the INS position (and velocity) to the fix, doubting its attitude: a RESET event
        (``suspect``: one the fixes' rejection forced, which counts against the IMU)."""
        self._doubt_attitude()
        self._reset_to_gps(nu, sig_h, sig_v, sig_vel, vel_too)
        self._reject_since_us = self._vel_reject_since_us = None
        self._last_fused_us = f.time_us
        self.mode = NavMode.AIDED
        self._events.append(NavEvent(self.ins.time_us, EventKind.RESET, reason))
        self._count_reset(self.ins.time_us, suspect)

    def _count_reset(self, t_us: int, suspect: bool) -> None:
        """Count a reset; resets forced by rejected fixes that come _SUSPECT_RESETS within
        _SUSPECT_WINDOW_US say the INS itself is wrong (an IMU in the wrong units or axes, or
        clipping): an INS_SUSPECT event, once per such run of them, and the status says so for
        the window after it. The resets keep the solution near GPS, so without it a broken IMU
        would show only in the counts."""
        self.resets += 1
        if not suspect:
            return
        recent = self._suspect_resets
        recent.append(t_us)
        while recent and t_us - recent[0] > _SUSPECT_WINDOW_US:
            recent.popleft()
        if len(recent) >= _SUSPECT_RESETS:
            recent.clear()
            self._suspect_until_us = t_us + _SUSPECT_WINDOW_US
            self._events.append(NavEvent(t_us, EventKind.INS_SUSPECT,
                                         "%d INS resets in %d s: IMU data suspect" % (
                                             _SUSPECT_RESETS, _SUSPECT_WINDOW_US // 1_000_000)))

    def _doubt_attitude(self) -> None:
        """Make the attitude at least as uncertain as after an alignment from the course, with no
        correlations, so that the fixes that follow put it right in seconds (on every reset: after
        a time jump, or when the INS went so wrong that the fixes were rejected)."""
        a, kf = self.config.align, self.kf
        sigmas = (a.tilt_sigma_rad, a.tilt_sigma_rad, a.yaw_sigma_course_rad)
        for i, axis in self._att_idx:
            var = max(kf.P[i, i], sigmas[axis] ** 2)
            kf.P[i, :] = 0.0
            kf.P[:, i] = 0.0
            kf.P[i, i] = var

    def _reset_to_gps(self, nu, sig_h, sig_v, sig_vel, vel_too: bool) -> None:
        """Put the GPS position (and velocity) into the error state with the fix's own covariance."""
        kf = self.kf
        idx = list(self._pos_idx)
        sig = [sig_h, sig_h, sig_v]
        vals = list(nu[0:3] + kf.x[idx])  # y = nu + H x: the measured INS-minus-GPS difference
        if vel_too:
            idx += self._vel_idx
            sig += [sig_vel] * 3
            vals += list(nu[3:6] + kf.x[self._vel_idx])
        kf.P[idx, :] = 0.0
        kf.P[:, idx] = 0.0
        for i, s, v in zip(idx, sig, vals):
            kf.P[i, i] = s * s
            kf.x[i] = v
        self._tie_to_gps()

    def _tie_to_gps(self) -> None:
        """The INS position was just set from a fix: its error is the fix's, receiver's slow part included.

        (INS = truth + b + w, so cov(dp, b) = P_b: without this P would claim the INS
        knows where it is to the white noise alone.)
        """
        kf, gps = self.kf, self.model.gps_idx
        if not gps:
            return
        kf.x[gps] = 0.0
        p_b = np.diag(kf.P)[gps].copy()
        kf.P[gps, :] = 0.0
        kf.P[:, gps] = 0.0
        for i, j, pb in zip(self._pos_idx, gps, p_b):
            kf.P[j, j] = pb
            kf.P[i, j] = kf.P[j, i] = pb
            kf.P[i, i] += pb

    def _feedback(self) -> None:
        """Reset the estimated errors into the INS and the biases into its sensor corrections."""
        kf, m = self.kf, self.model
        full = m.to_full @ kf.x
        # scale-factor errors into the gains: corrected = measured * (1 - k) to first order
        ka = kf.x[m.sa_idx] if m.sa_idx else _ZERO3
        kg = kf.x[m.sg_idx] if m.sg_idx else _ZERO3
        dlat, dlon, dalt = correct(self.ins.s, full, ka, kg)
        kf.x[:len(m.ins_idx)] = 0.0  # the INS states come first
        o = self._hist_off
        o[1] += dlat
        o[2] += dlon
        o[3] += dalt
        o[4] += full.item(3)
        o[5] += full.item(4)
        o[6] += full.item(5)

    def _enter_prediction(self, t: int, kind: EventKind | None, why: str) -> None:
        self.mode = NavMode.PREDICTION
        if kind is not None:
            self._events.append(NavEvent(t, kind, why))
        self._events.append(NavEvent(t, EventKind.PREDICTION, f"prediction mode: {why}"))

    def _report(self, t: int, outcome: FixOutcome, reason: str) -> FixReport:
        rep = FixReport(t, outcome, reason, 0.0, 0.0, self._gates["pos"].r_scale, (), ())
        self._last_report = rep
        return rep

    # ------------------------------------------------------------------ the output

    def _solution(self) -> NavSolution:
        return self._solution_from(self.ins.time_us, self.ins.nav_state())

    def _solution_from(self, time_us: int, st: list[float]) -> NavSolution:
        lat, lon, alt, vn, ve, vd, qw, qx, qy, qz, r_n, r_e = st
        vel = (vn, ve, vd)
        quat = (qw, qx, qy, qz)
        c = self._corr
        if c is not None:
            # cascade: the INS corrected by the estimated (or, in prediction mode, predicted) errors
            # the errors were estimated at the last covariance step: carry the position ones on
            k = (time_us - c[7]) * 1e-6
            lat -= (c[0] + c[3] * k) / (r_n + alt)
            lon -= (c[1] + c[4] * k) / ((r_e + alt) * math.cos(lat))
            alt += c[2] + c[5] * k
            vel = (vel[0] - c[3], vel[1] - c[4], vel[2] - c[5])
            (pw, px, py, pz), (qw, qx, qy, qz) = c[6], quat
            quat = (pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                    pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw)
        since = None if self._last_fused_us is None else time_us - self._last_fused_us
        gb, ab = self._bias_out
        return NavSolution(time_us, self.mode, lat, lon, alt, self._local(lat, lon, alt), vel, quat,
                           self._sig_pos, self._sig_vel, self._sig_att, gb, ab, since)

    def _local(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """NED about the origin."""
        if self._frame is None:
            self._frame = earth.LocalFrame(self.origin)
        return self._frame.ned(lat, lon, alt)


# the magnetometer samples a heading at alignment is taken from (the most recent)
_MAG_SAMPLES = 512
# this many resets forced by rejected fixes within this window: the INS, not the GPS, is suspect
_SUSPECT_RESETS, _SUSPECT_WINDOW_US = 3, 60_000_000


def _within(g, a, last, rate_step: float, force_step: float) -> bool:
    """Rate ``g`` and force ``a`` each within the steps of ``last`` (6 floats; NaN: no limit)."""
    return not (abs(g[0] - last[0]) > rate_step or abs(g[1] - last[1]) > rate_step
                or abs(g[2] - last[2]) > rate_step or abs(a[0] - last[3]) > force_step
                or abs(a[1] - last[4]) > force_step or abs(a[2] - last[5]) > force_step)


class _Levelling:
    """Running means of the IMU at rest, for levelling and a first gyro bias, and its recent
    magnetometer samples for a heading."""

    __slots__ = ("count", "acc", "gyro", "mags", "t0", "t1", "static")

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.count = 0
        self.acc = [0.0, 0.0, 0.0]
        self.gyro = [0.0, 0.0, 0.0]
        self.mags: collections.deque = collections.deque(maxlen=_MAG_SAMPLES)
        self.t0 = self.t1 = None
        self.static = True

    def add(self, s: ImuSample, a: AlignConfig) -> None:
        g = s.gyro_b
        if math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) > a.static_gyro_max:
            # turning: not at rest; keep a short window so a moving start can still level roughly
            if self.static or self.count > 200:
                self.reset()
            self.static = False
        if self.t0 is None:
            self.t0 = s.time_us
        self.t1 = s.time_us
        self.count += 1
        for i in range(3):
            self.acc[i] += s.accel_b[i]
            self.gyro[i] += g[i]
        if s.mag_b is not None and all(math.isfinite(v) for v in s.mag_b):
            self.mags.append(s.mag_b)

    def ready(self, a: AlignConfig) -> bool:
        return self.count > 0 and (self.t1 - self.t0) >= a.level_time_s * 1e6

    def level(self) -> tuple[float, float]:
        fx, fy, fz = (v / self.count for v in self.acc)
        # at rest the accelerometers read minus gravity: f_b = C_bn (0, 0, -g)
        return math.atan2(-fy, -fz), math.atan2(fx, math.hypot(fy, fz))

    def mag_median(self) -> np.ndarray:
        """Per axis: one corrupt sample (a count pinned at its limit) cannot turn the heading,
        as it could the mean."""
        return np.median(np.array(self.mags), axis=0)

    def gyro_bias(self, quat_nb, lat: float) -> tuple[float, float, float]:
        w_ie_b = quat_to_dcm(quat_nb).T @ np.array(earth.earth_rate_n(lat))
        return tuple(float(v) for v in np.array(self.gyro) / self.count - w_ie_b)
