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
import dataclasses
from dataclasses import dataclass

import numpy as np

from . import earth, geomag, magnetometer
from .config import build, param, section
from .errors import ConfigError
from .alignment import Levelling, course_heading, initial_heading, level
from .constraints import StillDetector, non_holonomic, odometer_speed, zero_rate, zero_velocity
from .error_models import ATT, N_FULL, POS, VEL, FullModel, NavPoint, Noise, PaperModel
from .gnss_control import GnssControl, Verdict
from .lanes import LaneConfig
from .spoofing import SpoofConfig
from .latency import LatencyEstimator
from .odometry import OdometerScale
from .kalman import ErrorStateKalman, Gate, ProcessNoiseScale
from .gnss_scatter import FixScatter, Scatter
from .measurements import Formed, GnssPosVel, InsHistory
from .rotation import euler_to_quat, quat_product, quat_to_dcm, quat_to_euler, rotvec_to_quat, skew
from .strapdown import (LIM_DUE, LIM_HAVE_HELD, LIM_HELD, LIM_LAST, N_LIM, N_STATE, OUT_COLS, RUN_BACKWARD, RUN_DUE,
                        RUN_END, RUN_GAP, RUN_NOT_FINITE, RUN_RANGE, RUN_SPIKE, Strapdown, correct, integrate,
                        integrate_one)
from .types import (EventKind, FilterStatus, FixOutcome, FixReport, GnssFix, ImuSample, NavEvent,
                    NavMode, NavSolution, SpeedSample)


VEHICLES = ("auto", "car", "multirotor", "plane", "pedestrian")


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
    jump_tilt_sigma_rad: float = param(0.3, unit="rad", lo=1e-3, hi=1.5,
                                       doc="1-sigma of roll and pitch at the reset after a time jump, the fix "
                                           "moving: the vehicle may have banked or levelled in it")
    max_rate_rad_s: float = param(40.0, unit="rad/s", lo=1.0, hi=1e3, doc="larger rates are rejected")
    max_accel_m_s2: float = param(400.0, unit="m/s^2", lo=10.0, hi=1e4, doc="larger forces are rejected")
    max_rate_step_rad_s: float = param(10.0, unit="rad/s", lo=0.01, hi=1e3,
                                       doc="a rate this far from the last sample's on any axis is a spike: "
                                           "dropped, unless the next sample confirms it")
    max_accel_step_m_s2: float = param(100.0, unit="m/s^2", lo=0.1, hi=1e4,
                                       doc="the same for the specific force")
    noise_from_rest: bool = param(True, doc="the white noises at least what the IMU shows at rest while levelling "
                                           "(at most 10x the configured; never below them: motion adds to the noise)")
    rebase_count: int = param(20, lo=2, hi=10000,
                              doc="consecutive samples before a backward time step is taken as a new timeline")


@dataclass(frozen=True, slots=True)
class GpsConfig:
    pos_sigma_m: float = param(2.5, unit="m", lo=0.01, hi=1000.0, doc="horizontal 1-sigma when the fix has none")
    alt_sigma_m: float = param(5.0, unit="m", lo=0.01, hi=1000.0, doc="vertical 1-sigma when the fix has none")
    vel_sigma_m_s: float = param(0.5, unit="m/s", lo=0.001, hi=100.0, doc="velocity 1-sigma when the fix has none")
    receiver_accuracy: bool = param(True, doc="take the fixes' own accuracies (h_acc, v_acc, s_acc); false: every fix "
                                              "at pos_sigma_m, alt_sigma_m, vel_sigma_m_s (a simulator's error-free "
                                              "GPS, whose stated accuracy is a setting, not its error)")
    # A stand-alone receiver's error is mostly slow (atmosphere, orbits): 1 m / 2 m over a minute is
    # a typical single-frequency budget. Treating it as white would make the filter average it away
    # and report a 1-sigma several times too small; set 0 for DGPS/RTK or a noise-free simulator.
    pos_gm_h_m: float = param(1.0, unit="m", lo=0.0, hi=100.0,
                              doc="correlated (Gauss-Markov) part of the horizontal position error, per axis "
                                  "(the receiver's error budget); 0: fixes are white, no GNSS error states")
    pos_gm_v_m: float = param(2.0, unit="m", lo=0.0, hi=100.0, doc="correlated part of the vertical error")
    pos_gm_tau_s: float = param(60.0, unit="s", lo=1.0, hi=1e5, doc="correlation time of that part")
    pos_floor_m: float = param(0.1, unit="m", lo=0.0, hi=100.0, doc="smallest position sigma believed")
    # the RTK walk (bench real): 1 cm -> 0.137 m aided, 2 cm 0.033 m, 5 cm 0.049 m with the best
    # outage end (2.3 m) and NIS (2.0), 10 cm 0.080 m: a fix's centimetres are not the INS's,
    # whose IMU timing (13 ms at 1.3 m/s is 2 cm) and antenna offset add to them
    rtk_floor_m: float = param(0.05, unit="m", lo=0.0, hi=100.0,
                               doc="the same for an RTK fixed solution (fix type 6)")
    vel_floor_m_s: float = param(0.03, unit="m/s", lo=0.0, hi=10.0, doc="smallest velocity sigma believed")
    latency_s: float = param(0.0, unit="s", lo=0.0, hi=1.0, doc="fix time minus measurement time")
    time_sigma_s: float = param(0.0, unit="s", lo=0.0, hi=0.5,
                                doc="1-sigma of a fix's time once the latency is taken off (its jitter, an error "
                                    "in the latency): R grows along the track by the speed times it, and the "
                                    "velocity's by the acceleration times it (0: the times are exact)")
    estimate_latency: bool = param(True, doc="with latency_s 0 (not told), estimate it online (0-0.5 s) from the "
                                             "GPS velocity against the INS's, and use it once settled")
    error_model: str = param("auto", choices=("auto", "slow", "white"),
                             doc="the receiver's error: slow (its accuracy split into a slow part, pos_gm_*, carried "
                                 "by receiver-error states, and a white rest), white (no slow part: R at what the "
                                 "fixes' steps against the INS's are seen to scatter by, navsvc.gnss_scatter, and no "
                                 "adaptive R); auto: slow, with white navigated beside it on the same data and taking "
                                 "the lead where the fixes' likelihood says so (navsvc.model_trial)")
    scatter_floor_m: float = param(0.01, unit="m", lo=0.0, hi=100.0,
                                   doc="the least position sigma a learnt scatter may bring the floors to (the INS's "
                                       "own centimetre beside the fixes')")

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
    r_scale_min_guessed: float = param(0.1, lo=1e-4, hi=1.0,
                                       doc="smallest adaptive R scale of a fix whose accuracy is a guess (none "
                                           "stated, so gps.pos_sigma_m..., or one made from its DOP); a stated "
                                           "accuracy is the least R believed (1: never below)")
    q_scale_max: float = param(10.0, lo=1.0, hi=1e4,
                               doc="largest scale of the IMU's process noise the innovations may ask for (adaptive Q; "
                                   "1: Q as configured)")
    q_adapt_window: float = param(100.0, unit="fixes", lo=10.0, hi=1e6,
                                  doc="averaging window of the adaptive Q, in fused innovation groups (long: one "
                                      "fix says little of Q, and a right Q must stay as it is)")
    outage_accel_m_s2: float = param(0.1, unit="m/s^2", lo=0.0, hi=100.0,
                                     doc="after an outage, a first fix that fails the gate is fused if it agrees with "
                                         "the INS widened by an unmodelled acceleration error this large over the "
                                         "outage (0: never)")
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
    course_min_speed: float = param(1.0, unit="m/s", lo=0.1, hi=100.0,
                                    doc="speed for a heading from the GPS course (a walker's 1.3 m/s: 8 deg of "
                                        "noise on a 0.15 m/s velocity)")
    use_mag: bool = param(True, doc="heading from the magnetometer when the IMU has one")
    mag_declination_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi,
                                       doc="magnetic declination (0: from the magnetic model, where it may)")
    declination_from_model: bool = param(True, doc="with no declination set, the World Magnetic Model's at the "
                                                   "first fix, when the date is known (a live link's clock)")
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
class ConstraintConfig:
    enabled: bool = param(True, doc="vehicle constraints: zero velocity and rate at rest, no sideways or vertical "
                                    "velocity for a car, odometer speed where a source gives it")
    zupt: bool = param(True, doc="zero-velocity and zero-rate updates while the IMU is at rest (a car or a "
                                 "pedestrian)")
    still_window_s: float = param(0.5, unit="s", lo=0.05, hi=10.0, doc="the IMU is judged at rest over this long")
    still_rate_sigma_rad_s: float = param(0.02, unit="rad/s", lo=1e-5, hi=1.0,
                                          doc="at rest: the rate's spread and its mean below this")
    still_force_sigma_m_s2: float = param(0.08, unit="m/s^2", lo=1e-4, hi=10.0,
                                          doc="at rest: the force's spread below this, its mean within 3x of g")
    still_max_speed_m_s: float = param(0.5, unit="m/s", lo=0.0, hi=10.0,
                                       doc="a zero-velocity update only while the INS (and the last fix) is slower "
                                           "than this")
    zupt_sigma_m_s: float = param(0.02, unit="m/s", lo=1e-4, hi=10.0, doc="1-sigma of a zero-velocity update")
    zaru_floor_rad_s: float = param(2e-4, unit="rad/s", lo=1e-7, hi=1.0,
                                    doc="smallest 1-sigma of a zero-rate update (the window's mean rate)")
    nhc: bool = param(True, doc="non-holonomic constraint for a car: no lateral or vertical body velocity")
    nhc_lateral_sigma_m_s: float = param(0.1, unit="m/s", lo=1e-3, hi=10.0,
                                         doc="1-sigma of the lateral velocity allowed (skid, an IMU not square with "
                                             "the car)")
    nhc_vertical_sigma_m_s: float = param(0.1, unit="m/s", lo=1e-3, hi=10.0, doc="the same, vertical")
    nhc_pitch_sigma_rad: float = param(0.05, unit="rad", lo=0.0, hi=0.5,
                                       doc="1-sigma of the IMU's pitch against the car's axes (a phone, a board "
                                           "not squared up): the vertical one grows by it times the speed")
    odometer_sigma_m_s: float = param(0.1, unit="m/s", lo=1e-3, hi=10.0, doc="1-sigma of an odometer speed")
    odometer_scale_sigma: float = param(0.03, lo=0.0, hi=0.5,
                                        doc="1-sigma of the odometer's scale until it is fitted to the fixes' "
                                            "ground speed (navsvc.odometry); 0: its speed taken as it is, no fit")
    rate_hz: float = param(5.0, unit="Hz", lo=0.1, hi=100.0,
                           doc="rate of the non-holonomic and odometer updates (their errors are not white: "
                               "fused faster, they would be believed too much)")


@dataclass(frozen=True, slots=True)
class MagConfig:
    enabled: bool = param(True, doc="fuse the magnetometer's heading after alignment, when the declination is known "
                                    "(set, or the World Magnetic Model's for a known date); the alignment's heading "
                                    "is align.use_mag")
    rate_hz: float = param(5.0, unit="Hz", lo=0.1, hi=100.0,
                           doc="rate of the heading updates (a local disturbance is not white: fused faster, "
                               "it would be believed too much)")
    heading_sigma_rad: float = param(0.1, unit="rad", lo=1e-4, hi=3.2, doc="1-sigma of a magnetometer heading")
    strength_tol: float = param(0.2, lo=0.01, hi=10.0,
                                doc="a field whose strength is off the expected by more than this fraction is "
                                    "interference, not fused")
    dip_tol_rad: float = param(0.15, unit="rad", lo=1e-3, hi=3.2,
                               doc="the same for the field's dip angle")
    course_tol_rad: float = param(0.5, unit="rad", lo=0.01, hi=3.2,
                                  doc="a car or plane faster than course_min_speed heads where it goes: a magnetic "
                                      "heading further than this from the GPS course is interference")
    course_min_speed: float = param(5.0, unit="m/s", lo=0.1, hi=100.0, doc="speed for that check")
    max_age_s: float = param(0.25, unit="s", lo=0.001, hi=10.0, doc="an older magnetometer sample is not fused")
    held_sigma_rad: float = param(0.02, unit="rad", lo=0.0, hi=3.2,
                                  doc="with the heading known better than this (the GNSS holds it in motion), the "
                                      "magnetometer is not fused: its offset from the INS heading is learnt, and taken "
                                      "off when it is fused again (0: always fused, no offset)")
    offset_window: float = param(50.0, unit="samples", lo=1.0, hi=1e6, doc="averaging window of that offset")


@dataclass(frozen=True, slots=True)
class PaperConfig:
    drift_beta: float = param(1.0 / 300.0, unit="1/s", lo=1e-7, hi=100.0, doc="gyro drift Gauss-Markov rate (beta)")
    drift_sigma: float = param(2e-3, unit="rad/s", lo=1e-9, hi=1.0, doc="gyro drift Gauss-Markov sigma (A)")


@dataclass(frozen=True, slots=True)
class FilterConfig:
    model: str = param("full", choices=("full", "paper"), doc="INS error model")
    vehicle: str = param("auto", choices=VEHICLES,
                         doc="the kind of vehicle, for the constraints and heading sources that suit it; auto: "
                             "as the vehicle's HEARTBEAT says (unknown until one does)")
    scheme: str = param("feedback", choices=("feedback", "cascade"), doc="integration scheme")
    cov_rate_hz: float = param(20.0, unit="Hz", lo=1.0, hi=1000.0, doc="covariance propagation rate")
    earth_radius_m: float = param(0.0, unit="m", lo=0.0, hi=1e7,
                                  doc="0: the WGS-84 ellipsoid; else the Earth is a sphere of this radius, as in "
                                      "a simulator whose positions are on one (ArduPilot SITL: 6378100 m; on "
                                      "the ellipsoid its fixes drift from its velocity by 0.3 % northward)")
    imu: ImuConfig = section(ImuConfig)
    gps: GpsConfig = section(GpsConfig)
    gate: GateConfig = section(GateConfig)
    align: AlignConfig = section(AlignConfig)
    constraints: ConstraintConfig = section(ConstraintConfig)
    mag: MagConfig = section(MagConfig)
    lanes: LaneConfig = section(LaneConfig)
    spoof: SpoofConfig = section(SpoofConfig)
    paper: PaperConfig = section(PaperConfig)

    @classmethod
    def from_mapping(cls, mapping: dict | None, source: str = "config") -> "FilterConfig":
        """Build and check a configuration (ConfigError names the bad field)."""
        cfg = build(cls, mapping, source=source)
        if cfg.gate.downweight_prob > cfg.gate.gate_prob:
            raise ConfigError(f"{source}: gate.downweight_prob = {cfg.gate.downweight_prob}: "
                              f"must not exceed gate.gate_prob = {cfg.gate.gate_prob}")
        if 0.0 < cfg.earth_radius_m < EARTH_RADIUS_MIN_M:
            raise ConfigError(f"{source}: earth_radius_m = {cfg.earth_radius_m}: not an Earth (0, or at least "
                              f"{EARTH_RADIUS_MIN_M:g} m)")
        if cfg.imu.max_coast_s < cfg.imu.max_gap_s and cfg.imu.max_coast_s > 0.0:
            raise ConfigError(f"{source}: imu.max_coast_s = {cfg.imu.max_coast_s}: below imu.max_gap_s")
        return cfg


EARTH_RADIUS_MIN_M = 6.0e6  # a sphere's radius below this is a mistake, not a model of the Earth
_NAN3 = (math.nan, math.nan, math.nan)
LATENCY_SETTLED = 30  # fixes with a velocity change before a latency estimate is used, and between updates
LATENCY_STEP_US = 10_000  # the estimate is used to 10 ms, and changed only by as much
LATENCY_CLEAR = 1.5  # ... and only where the latency in use fits this much worse
TIMING_SPAN_US = 100_000  # the INS's acceleration for a fix's timing R: its velocity change over this
# the latency's own uncertainty in that R where gps.time_sigma_s says the fix times matter: before
# any estimate, that of one anywhere in 0-0.5 s with 0 in use (RMS 0.5 / sqrt 3); once learnt,
# the spread measured on the ArduPilot SITL logs (190-200 ms used, 189-199 ms estimated, where the
# fixes are 200 ms late)
LATENCY_UNKNOWN_SIGMA_S = 0.29
LATENCY_LEARNT_SIGMA_S = 0.03
# fixes learn the latency only this long after GPS came back from an outage: while the INS
# converges its velocity moves with the corrections, not the vehicle (ArduPilot 00000004 after a
# 20 s outage: 220 -> 100 ms, lag 203)
LATENCY_QUIET_US = 10_000_000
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
            slow = gp.error_model != "white" and gp.pos_gm_h_m + gp.pos_gm_v_m > 0
            gps_bias = (gp.pos_gm_h_m, gp.pos_gm_v_m, gp.pos_gm_tau_s) if slow else None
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
        self.gnss = GnssControl(cfg.gate, cfg.spoof)
        self._q_scale = ProcessNoiseScale(cfg.gate.q_adapt_window, cfg.gate.q_scale_max) \
            if cfg.gate.q_scale_max > 1.0 and hasattr(self.model, "scale_imu_noise") else None
        c = cfg.constraints
        self._still = StillDetector(c.still_window_s, c.still_rate_sigma_rad_s, c.still_force_sigma_m_s2)
        self._zaru_sigma = math.sqrt(cfg.imu.gyro_noise ** 2 / c.still_window_s + c.zaru_floor_rad_s ** 2)
        self._cons_period_us = int(round(1e6 / c.rate_hz))
        self._next_cons_us = 0
        self._cons_gates = {name: Gate(dof, cfg.gate.gate_prob, cfg.gate.gate_prob, 1.0, 1.0) for name, dof in
                            (("zupt", 3), ("zaru", 3), ("nhc_lat", 1), ("nhc_vert", 1), ("odometer", 1))}
        self._speed: SpeedSample | None = None
        self._odometer = OdometerScale(c.odometer_scale_sigma) if c.odometer_scale_sigma > 0.0 else None
        self._fix_speed = (-1, 0.0, 0.0)  # (time, ground speed, course) of the last fix with a velocity
        # the magnetometer in flight: the latest sample (time, field), the declination (None: not
        # known, no fusion) and the expected field, both set at alignment
        self._mag_on = cfg.mag.enabled and cfg.model == "full"
        self._mag: tuple | None = None
        self._mag_used_us = -1
        self._next_mag_us = 0
        self._mag_period_us = int(round(1e6 / cfg.mag.rate_hz))
        self._mag_gate = Gate(1, cfg.gate.gate_prob, cfg.gate.gate_prob, 1.0, 1.0)
        self._decl: float | None = None
        self._field: magnetometer.FieldCheck | None = None
        self._mag_offset = magnetometer.HeadingOffset(cfg.mag.offset_window)
        self.mag_fused = 0
        self._mag_ratio = 0.0
        self.noise_at_rest: tuple[float, float] | None = None  # (accel, gyro) white noise measured at levelling
        self.aiding: collections.Counter = collections.Counter()  # constraint updates fused, by kind
        self._constraints_on = c.enabled and cfg.model == "full"  # (the paper's model is kept as published)
        self._gnss_fix = GnssPosVel(self.model, cfg.gps)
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
        self._bridge_q: np.ndarray | None = None  # a bridged gap's noise, for the next covariance step
        self._bridged: tuple | None = None  # the last bridged gap: (end, velocity and attitude 1-sigma added)
        self._backward = 0
        self._last_fix_us: int | None = None
        self._back_us = 0  # the first fix after the last outage
        self._outage_end_us = -LATENCY_QUIET_US  # the same, not counting the first of all
        self._last_fused_us: int | None = None
        self._last_cov_us = 0
        # INS states at the covariance epochs over the last ~2 s, for fixes that refer to the past
        self._history = InsHistory(2.0 + cfg.gps.latency_s, cfg.cov_rate_hz)
        self._latency = LatencyEstimator() if cfg.gps.estimate_latency and cfg.gps.latency_s == 0.0 else None
        self._last_vel_fix: tuple | None = None  # (time, lat, lon, alt) of the last fix, for the latency
        self.gps_latency_estimated_s: float | None = None
        self._latency_known = False  # the estimator has found a least cost and the lag in use fits it
        # the fixes' scatter is learnt for the white error model alone: the slow one keeps its floors
        self._scatter = FixScatter() if cfg.gps.error_model == "white" and cfg.model == "full" else None
        self._scatter_fix: tuple | None = None  # (time, lat, lon, alt) of the last fix, for the scatter
        self._scattered: Scatter | None = None  # what the fixes scatter by, once learnt
        self.fixes_accepted = 0
        self.fixes_rejected = 0
        self.resets = 0
        self._last_gyro = (0.0, 0.0, 0.0)
        self._last_report: FixReport | None = None
        self._ratios = {"pos": 0.0, "vel": 0.0, "hgt": 0.0}
        self._nis: dict[str, float] = {}  # of the last update of each group, per degree of freedom
        self._lvl = Levelling()
        self._sig_pos = self._sig_vel = self._sig_att = _NAN3
        self._corr = None  # cascade output correction, refreshed when x changes
        self._bias_out = (_NAN3, _NAN3)
        self.run_states = np.empty((0, OUT_COLS))
        # the IMU rules' limits and state for the kernel (strapdown.LIM_*): rate, force, the longest
        # gap, (per call) the next stop, the largest steps, the last ordinary sample, and one
        # dropped as a spike that the next may confirm (both add_imu and add_imu_run move them on)
        imu = cfg.imu
        lim = self._run_limits = np.full(N_LIM, math.nan)
        lim[:6] = (self._max_rate, self._max_accel, self._max_gap_us, 0.0, imu.max_rate_step_rad_s,
                   imu.max_accel_step_m_s2)
        lim[LIM_HAVE_HELD] = 0.0
        self._run_why = RUN_END  # why the last add_imu_run stopped (strapdown.RUN_*)
        self._no_ins = np.zeros(N_STATE)  # the state add_imu's samples are judged with before an INS
        self._frame: earth.LocalFrame | None = None  # about the origin, made on first use
        self.vehicle = None if cfg.vehicle == "auto" else cfg.vehicle
        self._year: float | None = None
        self.recorder = None  # a smoother's checkpoints of the run (navsvc.smoother.Recorder); None: none kept

    def set_vehicle(self, kind: str | None) -> None:
        """The kind of vehicle a source says it is (one of VEHICLES but auto, or None: unknown);
        an explicit ``filter.vehicle`` wins."""
        if self.config.vehicle == "auto":
            self.vehicle = kind

    # ------------------------------------------------------------------ inputs

    @property
    def last_gyro_b(self) -> tuple:
        """The latest IMU sample's angular rate as measured (rad/s, FRD; zeros before any)."""
        return self._last_gyro

    def add_imu(self, s: ImuSample) -> NavSolution | None:
        """Integrate one IMU sample.

        Returns
        -------
        NavSolution or None
            The corrected navigation output at ``s.time_us``; None before
            alignment or when the sample is rejected (counted in ``rejected``).
        """
        t, g, a = s.time_us, s.gyro_b, s.accel_b
        last, ins = self._last_imu_us, self.ins
        lim = self._run_limits
        prev = last if last is not None else t - 1  # (no sample before: any time follows)
        # a block of one in the samples' one corridor (strapdown.integrate_one): the rules are
        # there, what they found is acted on here (the steps due are taken below)
        why = integrate_one(self._no_ins if ins is None else ins.s, prev, prev if ins is None else ins.time_us, t,
                            g[0], g[1], g[2], a[0], a[1], a[2], lim, ins is not None)
        if why == RUN_NOT_FINITE or why == RUN_RANGE:
            self.rejected["imu: non-finite value" if why == RUN_NOT_FINITE else "imu: value out of range"] += 1
            return None
        if why == RUN_BACKWARD:
            return self._backward_step(s)
        self._backward = 0
        if why == RUN_SPIKE:
            lim[LIM_HELD:LIM_HAVE_HELD] = (*g, *a)  # the next sample may confirm it
            lim[LIM_HAVE_HELD] = 1.0
            self.rejected["imu: spike"] += 1
            return None
        if why == RUN_GAP:
            self._gap(t, t - last, g, a)
            # after a gap any rate and force may follow: this one is the last ordinary sample
            lim[LIM_LAST:LIM_HELD] = (*g, *a)
            lim[LIM_HAVE_HELD] = 0.0
        elif ins is not None:
            ins.time_us = t  # the kernel integrated it
        self._last_imu_us = t
        self._last_gyro = g
        if s.mag_b is not None and self._mag_on:
            self._mag = (t, s.mag_b)
        if ins is None:
            self._lvl.add(s, self.config.align)
            if self.mode == NavMode.WAITING and self._lvl.ready(self.config.align):
                self.mode = NavMode.ALIGNING
            return None
        self._steps_at(t)
        return self._solution()

    def _steps_at(self, t: int) -> None:
        """What falls due with the sample at ``t``: the covariance step, the GPS timeout."""
        if t - self._last_cov_us >= self._cov_period_us:
            self._ins_error_estimator()
        if self.mode == NavMode.AIDED and t - self._last_fused_us > self._timeout_us:
            self._enter_prediction(t, EventKind.GPS_LOST, f"no GPS fix for {self.config.gps.timeout_s:g} s")

    def add_imu_run(self, time_us: np.ndarray, gyro_b: np.ndarray, accel_b: np.ndarray, start: int, stop: int,
                    mag_b: np.ndarray | None = None) -> int:
        """Integrate samples ``start``..``stop - 1`` of a block for as long as :meth:`add_imu`
        would only integrate them, up to the first at which a covariance step or the GPS
        timeout falls due (one kernel call, no Python per sample).

        Parameters
        ----------
        time_us : int64 array
        gyro_b, accel_b : (n, 3) float arrays
            As in :class:`ImuSample`.
        mag_b : (n, 3) float array, optional
            The magnetometer, NaN where a sample has none.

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
            self._run_why = RUN_END
            return start
        if self.run_states.shape[0] < len(time_us):
            self.run_states = np.empty((len(time_us), OUT_COLS))
        lim = self._run_limits
        lim[LIM_DUE] = self._next_step_us()
        i, self._run_why = integrate(ins.s, last, last, time_us, gyro_b, accel_b, start, stop, lim, self.run_states,
                                     True)
        if i > start:
            t = int(time_us[i - 1])
            ins.time_us = self._last_imu_us = t
            self._backward = 0
            self._last_gyro = tuple(gyro_b[i - 1].tolist())
            if mag_b is not None:
                self._take_mag_run(time_us, mag_b, start, i)
        return i

    def _take_mag_run(self, time_us: np.ndarray, mag_b: np.ndarray, start: int, stop: int) -> None:
        """The last magnetometer sample of those a run took (rows of NaN have none)."""
        if not self._mag_on:
            return
        have = np.flatnonzero(~np.isnan(mag_b[start:stop, 0]))
        if have.size:
            j = start + int(have[-1])
            self._mag = (int(time_us[j]), tuple(mag_b[j].tolist()))

    def _next_step_us(self) -> int:
        due = self._last_cov_us + self._cov_period_us
        if self.mode == NavMode.AIDED:
            due = min(due, self._last_fused_us + self._timeout_us + 1)
        return due

    def steps_due(self) -> bool:
        """Did the last :meth:`add_imu_run` end because a covariance step or the GPS timeout fell
        due at the last sample it took?"""
        return self._run_why == RUN_DUE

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
            # (a receiver that reports no fix once, then fixes again, has not lost GPS: the GPS
            # timeout, not a single report, ends aiding)
            self.rejected["gnss: " + why] += 1
            return self._report(f.time_us, FixOutcome.SKIPPED, why)
        if self._last_fix_us is None or f.time_us - self._last_fix_us > self._timeout_us:
            self._back_us = f.time_us  # fixes come again after an outage (or the first of all)
            if self._last_fix_us is not None:
                self._outage_end_us = f.time_us
        self._last_fix_us = f.time_us
        if self.origin is None:
            self.origin = (f.lat_rad, f.lon_rad, f.alt_m)
        if self.ins is None:
            return self._align(f)
        return self._lkf_update(f)

    def add_speed(self, s: SpeedSample) -> None:
        """An odometer or wheel speed: fused at the next constraint epoch while it is recent."""
        if not (math.isfinite(s.speed_m_s) and 0.0 <= s.speed_m_s < 200.0):
            self.rejected["speed: impossible value"] += 1
            return
        self._speed = s
        if self._odometer is not None:
            self._odometer.add_wheel(s)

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
            time_us=t, mode=self.mode, aligned=self.ins is not None,
            gps_glitch=self.gnss.reject_since_us is not None or self.gnss.spoofed(),
            time_since_fix_us=None if self._last_fused_us is None else max(0, t - self._last_fused_us),
            pos_test_ratio=self._ratios["pos"], vel_test_ratio=self._ratios["vel"], hgt_test_ratio=self._ratios["hgt"],
            pos_horiz_sigma_m=math.hypot(self._sig_pos[0], self._sig_pos[1]), pos_vert_sigma_m=self._sig_pos[2],
            vel_sigma_m_s=math.sqrt(sum(v * v for v in self._sig_vel)), r_scale=self.gnss.gates["pos"].r_scale,
            fixes_accepted=self.fixes_accepted, fixes_rejected=self.fixes_rejected, resets=self.resets,
            ins_suspect=self.gnss.suspect(t), mag_test_ratio=self._mag_ratio, gps_spoofed=self.gnss.spoofed())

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
        out["nis_per_dof"] = dict(self._nis)
        if self._q_scale is not None:
            out["q_scale"] = self._q_scale.scale
        if self.aiding:
            out["constraints_fused"] = dict(self.aiding)
        if self._odometer is not None and self._speed is not None:
            out["odometer_scale"] = self._odometer.scale
            out["odometer_scale_sigma"] = self._odometer.sigma
        if self.mag_fused:
            out["mag_fused"] = self.mag_fused
        if self._latency is not None and self._latency.count:
            out["gps_latency_estimate_s"] = self._latency.estimate()
            out["gps_latency_used_s"] = self._gnss_fix.latency_us * 1e-6
        sc = self._scattered
        if sc is not None:
            out["gps_scatter"] = {"white_m": list(self._scatter.white_sigma()), "floor_m": [sc.sigma_h, sc.sigma_v],
                                  "stated_scale": [sc.scale_h, sc.scale_v], "steps": self._scatter.count}
        if self._mag_offset.count:
            out["mag_heading_offset"] = self._mag_offset.value
        if self.noise_at_rest is not None:
            out["noise_at_rest"] = {"accel": self.noise_at_rest[0], "gyro": self.noise_at_rest[1]}
        out["r_scale"] = {k: g.r_scale for k, g in self.gnss.gates.items()}
        return out

    # ------------------------------------------------------------------ INS and error estimator

    def _start(self, time_us, lat, lon, alt, vel_n, quat_nb, pos_sigma, vel_sigma, att_sigma, gyro_bias=None,
               level_s=0.0, from_fix=False) -> None:
        self.ins = Strapdown(time_us, lat, lon, alt, vel_n, quat_nb, self.config.earth_radius_m)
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
        motion = ins.motion() if self._constraints_on else None
        if self._propagate is not None:
            if not self._propagate(ins.s, self.kf.x, self.kf.P):
                return
            phi = None
        else:
            force_n, dt = ins.take_force()
            if dt <= 0.0:
                return
            rate_b, force_b = ins.take_body_means(dt)
            point = NavPoint(ins.lat, ins.alt, np.array(ins.vel_n), ins.mat_nb(), np.array(force_n), ins.gravity,
                             np.array(force_b), np.array(rate_b), ins.sphere)
            phi, qd = self.model.transition(point, dt)
            self.kf.predict(phi, qd)
        if self._bridge_q is not None:
            self.kf.add_noise(self._bridge_q)
            self._bridge_q = None
        if self.recorder is not None:
            self.recorder.predicted(ins.time_us, self.model.last_phi() if phi is None else phi, self.kf.x, self.kf.P)
        fused = motion is not None and self._constrain(*motion)
        if self._mag_on and self._fuse_mag():
            fused = True
        if fused and not self._cascade:
            self._feedback()
        self._record()
        self._refresh_outputs()

    def _record(self) -> None:
        self._history.record(self.ins)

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
        if self.recorder is not None:
            self.recorder.settled(self.ins.time_us, self.ins.s, self.kf.x, self.kf.P, self.mode)

    def _gap(self, t: int, dt: int, rate_b, force_b) -> None:
        """An IMU gap, ended by the sample ``rate_b``, ``force_b`` at ``t`` (which the INS then
        takes). Up to max_coast_s it is bridged: the step integrates across it with the rate and
        force taken linear between the samples either side, and the covariance step that covers
        the gap adds what that line may miss (:meth:`_bridge_noise`). A longer one is taken as a
        time jump: the INS holds its state, P grows as over max_coast_s, the fix clock restarts,
        and the next fix resets the INS position and velocity to GPS (:meth:`_reset_after_jump`).
        """
        ins = self.ins
        if dt <= self._max_coast_us:
            self.rejected["imu: gap (bridged)"] += 1
            if ins is not None:
                mat_before = ins.mat_nb()
                ins.step(t, rate_b, force_b)
                self._bridge_noise(t, dt * 1e-6, rate_b, force_b, mat_before)
            return
        self.rejected["imu: time jump"] += 1
        if self._last_fused_us is not None:
            # the fix clock is on the old timeline: prediction mode until the next fix
            self._last_fused_us = t - self._timeout_us - 1
        self._last_fix_us = None
        if ins is None:
            self._lvl.reset()
            return
        self.gnss.jumped(dt)
        self._still.reset()  # (rest before the jump says nothing of after it)
        ins.restart(t)
        ins.take_force()
        ins.take_body_means(0.0)
        point = NavPoint(ins.lat, ins.alt, np.array(ins.vel_n), ins.mat_nb(), np.array((0.0, 0.0, -ins.gravity)),
                         ins.gravity, np.zeros(3), np.zeros(3), ins.sphere)
        phi, qd = self.model.transition(point, self._max_coast_us * 1e-6)
        self.kf.predict(phi, qd)
        self._last_cov_us = t
        self._history.clear()
        self._record()
        self._refresh_outputs()
        ins.step(t, rate_b, force_b)  # the first sample of the new interval

    def _bridge_noise(self, end_us: int, dt_s: float, rate_b, force_b, mat_before: np.ndarray) -> None:
        """The attitude and velocity noise of a bridged gap, for the covariance step that covers
        it. The samples are point samples (MAVLink's RAW_IMU, HIGHRES_IMU), not the integrated
        increments an autopilot's own estimator reads, so the motion inside a gap is unseen.
        Where the rate changed by ``dw`` across it, the change may have come anywhere in the gap:
        the line's increment is then off by up to ``dw dt / 2`` each way. Where the body turned
        at either end, the turn may have peaked between them (two samples on a manoeuvre's
        flanks): the line is then off by up to that end's rate times ``dt / 2``. The larger, per
        body axis, is one sigma of the rotation; ``df dt / 2`` of the velocity. The sensors'
        white noise over the gap (Q) is no measure of it: behind MAVProxy a 240 ms gap at the
        start of a 100 deg/s roll left the INS 6 deg off in roll and pitch with an attitude
        sigma of 0.6 deg, and the fixes were rejected for 20 s (ArduPilot SITL 00000004); one
        across the roll's peak, 45 and 53 deg/s at its ends, missed 7 deg. In steady flight it
        adds nothing that matters; a steady 20 deg/s turn gets 2.4 deg of heading sigma."""
        last = self._run_limits[LIM_LAST:LIM_HELD]
        if not np.isfinite(last).all():
            return
        half = 0.5 * dt_s
        q = np.zeros((N_FULL, N_FULL))
        w0, w1 = np.abs(last[:3]), np.abs(rate_b)
        dw = (np.maximum(np.maximum(w0, w1), np.abs(np.subtract(rate_b, last[:3]))) * half) ** 2
        df = (np.subtract(force_b, last[3:]) * half) ** 2
        # the body may have turned across the gap: its axes as before and after it, half each
        # (a 14 deg roll in the gap put some of a pitch error into the heading)
        mats = (mat_before, self.ins.mat_nb())
        for c in mats:
            q[ATT, ATT] += 0.5 * (c * dw) @ c.T
            q[VEL, VEL] += 0.5 * (c * df) @ c.T
        # taken as entering at the gap's middle and carried to its end by F's position-velocity
        # and velocity-attitude terms (a velocity error from the gap has a position error with it)
        carry = np.eye(N_FULL)
        carry[POS, VEL] = half * np.eye(3)
        carry[VEL, ATT] = half * skew(0.25 * (mats[0] + mats[1]) @ np.add(force_b, last[3:]))
        q = carry @ q @ carry.T
        d = q.diagonal()
        self._bridged = (end_us, math.sqrt(d[VEL].max()), math.sqrt(d[ATT].max()))
        t = self.model.to_full
        q = t.T @ q @ t
        self._bridge_q = q if self._bridge_q is None else self._bridge_q + q

    def _before_bridge(self, st: tuple, sig_pos: float, sig_vel: float) -> bool:
        """Is a fix of the time ``st[0]`` (its INS state) one to leave out because a bridged gap
        came between then and now? H carries the error now back to the fix's time by F alone,
        which is wrong across the bridge's noise: a height fix of the middle of a gap made a
        0.5 m/s vertical velocity error 1.4 m/s. Such a fix is left out where what the bridge
        may have added (its velocity sigma, and the attitude's, through gravity, over the fix's
        age) is above the fix's own sigmas; else it is fused, its error below the fix's noise."""
        b = self._bridged
        if b is None or st[0] >= b[0]:
            return False
        age = (self.ins.time_us - st[0]) * 1e-6
        unseen = math.hypot(b[1], self.ins.gravity * b[2] * age)
        return unseen > sig_vel or unseen * age > sig_pos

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
        sig_h, sig_v, sig_vel = self._gnss_fix.sigmas(f)
        decl = self._declination(f)
        heading = initial_heading(lvl, f, a, roll, pitch, moving, sig_vel, 0.0 if decl is None else decl)
        if heading is None:
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, "levelled, waiting for heading")
        q = euler_to_quat(roll, pitch, heading.yaw)
        vel = (0.0, 0.0, 0.0)
        if f.vel_ne is not None:
            vel = (f.vel_ne[0], f.vel_ne[1], f.vel_d if f.vel_d is not None else 0.0)
        lat, lon, alt = f.lat_rad, f.lon_rad, f.alt_m
        r_n, r_e = earth.radii(lat, self.config.earth_radius_m)
        # the fix is of an earlier instant (latency): carry it to the IMU time with its velocity
        late = (self._last_imu_us - (f.time_us - self._gnss_fix.latency_us)) * 1e-6
        off = np.array(vel) * late
        lever_n = self._gnss_fix.lever_n(quat_to_dcm(q))
        if lever_n is not None:
            off -= lever_n
        lat += float(off[0]) / (r_n + alt)
        lon += float(off[1]) / ((r_e + alt) * math.cos(lat))
        alt -= float(off[2])
        self._start(self._last_imu_us, lat, lon, alt, vel, q, sig_h, sig_vel,
                    (a.tilt_sigma_rad, a.tilt_sigma_rad, heading.sigma), lvl.gyro_bias(q, lat), lvl.span_s(),
                    from_fix=True)
        self.mode = NavMode.AIDED
        self._last_fused_us = f.time_us
        self._expect_field(f, decl)
        said = "aligned: levelled, heading from %s %.1f deg" % (heading.source, math.degrees(heading.yaw))
        if decl is not None and a.mag_declination_rad == 0.0:
            # the model's declination in the same event (a second one of its kind would be rate-limited)
            said += ", declination %.1f deg (WMM)" % math.degrees(decl)
        self._events.append(NavEvent(self._last_imu_us, EventKind.ALIGNED, said))
        self._noise_at_rest()
        return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, f"aligned, heading from {heading.source}")

    # ------------------------------------------------------------------ LKF: the fix update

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

    def _lkf_update(self, f: GnssFix) -> FixReport:
        """Fuse one fix: z - H x* - H dx(-), gated per group, adaptive R, Joseph form. The
        measurement is :class:`GnssPosVel`'s; what becomes of it, :class:`GnssControl`'s."""
        ins, kf, ctl, meas = self.ins, self.kf, self.gnss, self._gnss_fix
        if ins.time_us > self._last_cov_us:
            self._ins_error_estimator()
        st, too_old = self._history.at(ins, f.time_us - meas.latency_us)
        if too_old:
            self.rejected["gnss: older than the INS history"] += 1
        y, H = meas.rows(ins, st, f, self._last_gyro)
        r_time = meas.timing(st, self._history.at(ins, st[0] - TIMING_SPAN_US)[0], self._latency_sigma()) \
            if self.config.gps.time_sigma_s > 0.0 else None
        self._bound_receiver_error(f)
        has_vel = f.vel_ne is not None
        learn_latency = self._latency is not None and self.mode == NavMode.AIDED \
            and f.time_us - self._outage_end_us >= LATENCY_QUIET_US
        fix_speed = self._fix_speed
        if has_vel:
            self._fix_speed = (f.time_us, math.hypot(*f.vel_ne), math.atan2(f.vel_ne[1], f.vel_ne[0]))
        if self._scatter is not None:
            self._learn_scatter(f)
        sig_h, sig_v, sig_vel = meas.sigmas(f, self._scattered)
        if self._before_bridge(st, min(sig_h, sig_v), sig_vel):
            self.rejected["gnss: of a time before a bridged IMU gap"] += 1
            return self._report(f.time_us, FixOutcome.SKIPPED, "of a time before a bridged IMU gap")
        gap_s = ctl.take_jump()
        if gap_s is not None:
            # where the INS is, is not known after a time jump (a vehicle that went on moving is
            # anywhere within its speed times the gap), nor its heading if it turned: the fix is
            # not gated against it, it resets it, and the heading is taken anew where it can be
            why = "INS reset to GPS after a time jump of %.1f s" % gap_s
            if self._relearn_heading(f, sig_vel):
                why += ", heading from the GPS course"
            return self._reset_fix(f, np.array(y) - H @ kf.x, sig_h, sig_v, sig_vel, has_vel, why, suspect=False,
                                   jumped=True)
        groups = meas.groups(f, sig_h, sig_v, sig_vel)
        fm, nu_l, hph_l, tests = self._gated(y, H, groups, r_time)
        spoof = ctl.spoof_check(f.time_us, self._local(f.lat_rad, f.lon_rad, f.alt_m), f, nu_l, hph_l, groups,
                                self._events, self.vehicle)
        if spoof is not None and spoof.refuse:
            undo = ctl.undo_since(spoof.onset_us, ins.time_us) if spoof.started and not self._cascade else None
            if undo is not None:  # what the suspect fixes did to the INS is taken back
                d = correct(ins.s, undo, _ZERO3, _ZERO3)
                self._history.shift(*d, *undo[3:6].tolist())
                self._refresh_outputs()
            self._fix_speed = fix_speed  # (a refused speed and course gate no other aid)
            self.fixes_rejected += 1
            if self.mode == NavMode.AIDED:
                self._enter_prediction(ins.time_us, None, "GPS refused")
            return self._report(f.time_us, FixOutcome.REJECTED, f"refused: spoofing suspected ({spoof.why})")
        if spoof is not None and spoof.refuse_vel and has_vel:  # the receiver's velocity alone is suspect
            vn = groups[-1].name
            tests[vn] = dataclasses.replace(tests[vn], passed=False, downweighted=False)
        pos_ok = tests["pos"].passed and tests["hgt"].passed
        gps_cfg = self.config.gps
        if not pos_ok and ctl.receiver_error_stale(kf, self.model.gps_idx, H, fm.nu, gps_cfg.pos_gm_h_m,
                                                   gps_cfg.pos_gm_v_m, sig_h, sig_v):
            self.rejected["gnss: receiver error states re-initialised"] += 1
            self._forget_receiver_error()
            fm, nu_l, hph_l, tests = self._gated(y, H, groups, r_time)
            pos_ok = tests["pos"].passed and tests["hgt"].passed
        widened = False
        since = f.time_us - self._last_fused_us if self._last_fused_us is not None else 0
        # (only where fixes did not come: a glitch, fixes that came and were rejected, is no outage)
        if not pos_ok and self.mode == NavMode.PREDICTION and since > self._timeout_us \
                and f.time_us - self._back_us <= self._timeout_us:
            out = self._widen_for_outage(y, H, groups, since, r_time)
            if out is not None:
                fm, nu_l, hph_l, tests = out
                pos_ok = widened = True
                self.rejected["gnss: P widened to the outage's reach, fused"] += 1
        vel_name = groups[-1].name if has_vel else None
        self._ratios = {"pos": tests["pos"].test_ratio, "hgt": tests["hgt"].test_ratio,
                        "vel": tests[vel_name].test_ratio if has_vel else 0.0}
        self._nis.update((n, r.nis / r.dof) for n, r in tests.items())
        vel_passed = tests[vel_name].passed if has_vel else None
        rejected_s = ctl.velocity_reset_due(vel_passed, pos_ok, f.time_us, nu_l, sig_h)
        if rejected_s is not None:
            return self._reset_fix(f, fm.nu, sig_h, sig_v, sig_vel, True,
                                   "velocity rejected for %.1f s: INS reset to GPS" % rejected_s)
        n_innov = 6 if has_vel else 3
        innov = tuple(nu_l[:n_innov])
        rows, r_diag = [], []
        for g in groups:
            if tests[g.name].passed:
                rows += range(g.lo, g.hi)
                r_diag += [g.r_var * tests[g.name].r_scale] * (g.hi - g.lo)
        if rows:
            kf.update_rows(fm.nu, fm.hph, fm.pht, np.array(rows), np.array(r_diag))
            ctl.learn(nu_l, hph_l, groups, tests)
            if self._q_scale is not None and self.mode == NavMode.AIDED and not widened:
                self._learn_q(nu_l, hph_l, groups, tests, r_time)
        # S as the update had it: R with the adaptive (and down-weighting) scale of its group; a
        # row no group holds (the vertical velocity of a 2-D fix) at its nominal sigma
        r_used = [sig_h * sig_h, sig_h * sig_h, sig_v * sig_v] + [sig_vel * sig_vel] * 3
        for g in groups:
            r_used[g.lo:g.hi] = [g.r_var * tests[g.name].r_scale] * (g.hi - g.lo)
        innov_var = tuple(hph_l[i][i] + r_used[i] for i in range(n_innov))
        t = ins.time_us
        was_glitch = ctl.reject_since_us is not None
        verdict = ctl.position_verdict(pos_ok, f.time_us, nu_l)
        if verdict is Verdict.FUSED:
            self._last_fused_us = f.time_us
            self.fixes_accepted += 1
            if was_glitch or self.mode != NavMode.AIDED:
                self._events.append(NavEvent(t, EventKind.GPS_BACK, "GPS fixes fused again"))
            self.mode = NavMode.AIDED
            down = [g.name for g in groups if tests[g.name].downweighted]
            outcome = FixOutcome.DOWNWEIGHTED if down else FixOutcome.ACCEPTED
            reason = "fused" if not down else "fused with larger R: " + ", ".join(down)
            if vel_passed is False:
                reason += "; velocity rejected"
        elif verdict is Verdict.RESET:
            outcome, reason = FixOutcome.RESET, "rejected for %.1f s: INS reset to GPS" % ctl.rejected_for_s(f.time_us)
            self._reset(f, fm.nu, sig_h, sig_v, sig_vel, vel_passed is False, reason, True,
                        ctl.height_drift(nu_l, f.time_us))
        else:
            self.fixes_rejected += 1
            outcome, reason = FixOutcome.REJECTED, "position failed the gate" + (
                "; velocity fused" if vel_passed else "")
            if verdict is Verdict.GLITCH:
                self._events.append(NavEvent(t, EventKind.GLITCH, "GPS position disagrees with the INS: rejected"))
            elif self.mode == NavMode.AIDED:
                self._enter_prediction(t, None, "GPS position rejected")
        if learn_latency:  # after the update: a new latency applies from the next fix, formed with it
            self._learn_latency(f)
        if self._odometer is not None and verdict is Verdict.FUSED and vel_passed \
                and not tests[vel_name].downweighted:
            self._odometer.learn(st[0], math.hypot(*f.vel_ne))
        if not self._cascade:
            if verdict is Verdict.FUSED and ctl.spoof is not None:
                ctl.fed_back(f.time_us, ins.time_us, self.model.to_full @ kf.x)
            self._feedback()
        self._refresh_outputs()
        rep = FixReport(f.time_us, outcome, reason, tests["pos"].test_ratio, self._ratios["vel"],
                        max(r.r_scale for r in tests.values()), innov, innov_var)
        self._last_report = rep
        return rep

    def _declination(self, f: GnssFix) -> float | None:
        """``align.mag_declination_rad`` where it is set (not 0); else the World Magnetic Model's
        at the fix, once :meth:`set_date` has told the date (the filter has no clock); else None
        (not known: the alignment takes 0)."""
        a = self.config.align
        if a.mag_declination_rad != 0.0:
            return a.mag_declination_rad
        if self._year is None or not a.declination_from_model:
            return None
        try:
            return geomag.declination_rad(f.lat_rad, f.lon_rad, f.alt_m, self._year)
        except ValueError:  # a date or place outside the model
            self.rejected["align: no magnetic model for this date or place"] += 1
            return None

    def _noise_at_rest(self) -> None:
        """The IMU's white noise as measured while levelling at rest, where it is above the
        configured (a noisier sensor than the defaults assume): Q takes it."""
        imu = self.config.imu
        measured = self._lvl.noise_density()
        if not imu.noise_from_rest or measured is None or not hasattr(self.model, "raise_white_noise"):
            return
        self.noise_at_rest = measured
        a = min(measured[0], 10.0 * imu.accel_noise)
        g = min(measured[1], 10.0 * imu.gyro_noise)
        if a > imu.accel_noise or g > imu.gyro_noise:
            self.model.raise_white_noise(a, g)
            self._events.append(NavEvent(self._last_imu_us, EventKind.ALIGNED,
                                         "IMU noise at rest: accel %.2g m/s^2/rtHz, gyro %.2g rad/s/rtHz (set: %.2g, %.2g)"
                                         % (measured[0], measured[1], imu.accel_noise, imu.gyro_noise)))

    def _latency_sigma(self) -> float:
        """How far off the latency in use may be: 0 where it was told, the estimator's spread
        once it has checked the one in use (learnt it, or found it fits as well as its best),
        and before that that of one anywhere on its grid."""
        if self._latency is None:
            return 0.0
        return LATENCY_LEARNT_SIGMA_S if self._latency_known else LATENCY_UNKNOWN_SIGMA_S

    def _learn_latency(self, f: GnssFix) -> None:
        """The GPS position's step since the last fix against the INS's at the latencies of the
        estimator's grid (:mod:`navsvc.latency`): the step, not the position, so that no error
        of the INS position enters; the position's, not the velocity's, for a receiver whose
        velocity is later than its position (time-differenced: half an epoch) has the
        position's latency in its fixes."""
        last, self._last_vel_fix = self._last_vel_fix, (f.time_us, f.lat_rad, f.lon_rad, f.alt_m)
        if last is None or not 0 < f.time_us - last[0] <= 500_000:
            self._latency.restart()
            return
        steps = self._step_against_ins(last, f, self._latency.grid * 1e6, free=True)
        if steps is None:  # the history is younger (the INS restarted after the last fix)
            self._latency.restart()
            return
        step_gps, step_ins = steps
        dt = (f.time_us - last[0]) * 1e-6
        est = self._latency
        if not est.add(step_gps / dt, step_ins / dt) or est.count < LATENCY_SETTLED \
                or est.count % LATENCY_SETTLED:
            return
        tau = est.estimate()
        meas = self._gnss_fix
        self._latency_known = tau is not None
        # the latency configured (0) must fit clearly worse than the estimate before any is
        # used: on the emitter's survey (white metre noise, no latency) the cost is flat, 0.7 %
        # from end to end, and its least at 135 ms is noise; on the emitted walk (a gait,
        # centimetre fixes, no latency) an early check took 70 ms at 1.1x; on the ArduPilot logs
        # 0.2 s fits 1.3-2x better than 0. Once one is used, the estimate is followed to the grid's step.
        if tau is None or abs(tau * 1e6 - meas.latency_us) < LATENCY_STEP_US \
                or (self.gps_latency_estimated_s is None and est.gain(meas.latency_us * 1e-6) < LATENCY_CLEAR):
            return
        new_us = int(round(tau * 1e6 / LATENCY_STEP_US)) * LATENCY_STEP_US
        # the INS was pulled towards fixes taken as of the old time: its position is off by up to
        # its velocity times the change, along the track (in a 2 m/s climb, 0.4 m for 0.19 s:
        # with P as it was, rejected for 20 s, then reset)
        off = np.asarray(self.ins.vel_n) * ((new_us - meas.latency_us) * 1e-6)
        self.kf.P[np.ix_(self._pos_idx, self._pos_idx)] += np.outer(off, off)
        if self.recorder is not None:
            self.recorder.widened(self._pos_idx, np.outer(off, off))
        meas.latency_us = new_us
        self.gps_latency_estimated_s = meas.latency_us * 1e-6
        self._events.append(NavEvent(self._last_imu_us, EventKind.ALIGNED,
                                     "GPS latency estimated: %d ms" % round(meas.latency_us / 1000)))

    def _step_against_ins(self, last: tuple, f: GnssFix, lags_us: np.ndarray, free: bool = False) -> tuple | None:
        """The GPS position's step from ``last`` (time, lat, lon, alt) to ``f`` (NED m, 3), and
        the INS's over the same span taken ``lags_us`` earlier (n x 3, as ``lags_us``, which
        rise), the free INS's where ``free`` (:meth:`InsHistory.free_positions`); None where the
        span is older than the INS history."""
        times = np.concatenate([last[0] - lags_us[::-1], f.time_us - lags_us[::-1]])
        r_n, r_e = self.ins.radii
        scale = np.array([r_n + f.alt_m, (r_e + f.alt_m) * math.cos(f.lat_rad), -1.0])
        pos = (self._history.free_positions if free else self._history.positions)(self.ins, times)
        if pos is None:
            return None
        n = len(lags_us)
        step_gps = np.array([f.lat_rad - last[1], f.lon_rad - last[2], f.alt_m - last[3]]) * scale
        step_ins = pos[n:] - pos[:n]
        return step_gps, (step_ins if free else step_ins * scale)[::-1]

    @property
    def scatter_learnt(self) -> bool:
        """Whether the fixes' scatter is known (:mod:`navsvc.gnss_scatter`) and in use."""
        return self._scattered is not None

    def _learn_scatter(self, f: GnssFix) -> None:
        """The fix's step from the last one against the INS's over the same span (both at their
        measurement times) to :class:`~navsvc.gnss_scatter.FixScatter`, while the INS is aided
        and the latency in use is the one it will keep (a wrong one puts the velocity change
        times its error into every step); once settled, the white sigma it bounds is the fixes'
        (``gps.error_model`` white)."""
        last = self._scatter_fix
        self._scatter_fix = (f.time_us, f.lat_rad, f.lon_rad, f.alt_m)
        if last is None or self.mode != NavMode.AIDED or (self._latency is not None and not self._latency_known):
            return
        steps = self._step_against_ins(last, f, np.array([float(self._gnss_fix.latency_us)]))
        if steps is None or not self._scatter.add(f.time_us - last[0], steps[0], steps[1][0], (f.h_acc_m, f.v_acc_m)):
            return
        learnt = self._scatter.learnt(self.config.gps.scatter_floor_m)
        if learnt is not None:
            self._scattered = learnt


    def _expect_field(self, f: GnssFix, decl: float | None) -> None:
        """At alignment: the declination the magnetometer's heading is fused with (in flight only
        where it is known: an unknown one would pull a heading that the GPS has right off by it),
        and the field expected, the model's for a known date (else the first one read)."""
        self._decl = decl
        if not self._mag_on or decl is None:
            return
        expected = None
        if self._year is not None:
            try:
                expected = geomag.field_ned(f.lat_rad, f.lon_rad, f.alt_m, self._year)
            except ValueError:
                pass
        m = self.config.mag
        self._field = magnetometer.FieldCheck(m.strength_tol, m.dip_tol_rad, expected)

    def _fuse_mag(self) -> bool:
        """The magnetometer's heading, when a fresh sample is due and its field is the Earth's
        (:mod:`navsvc.magnetometer`); True if fused."""
        ins, m = self.ins, self.config.mag
        t = ins.time_us
        if self._mag is None or t < self._next_mag_us or self._decl is None:
            return False
        tm, mag_b = self._mag
        if tm <= self._mag_used_us or t - tm > m.max_age_s * 1e6:
            return False
        self._next_mag_us = t + self._mag_period_us
        self._mag_used_us = tm
        if not all(math.isfinite(v) for v in mag_b):
            self.rejected["mag: non-finite value"] += 1
            return False
        mat = ins.mat_nb()
        m_n = magnetometer.field_n(mat, mag_b)
        why = self._field.reason(m_n)
        y, H, groups = magnetometer.heading(self.model.to_full, m_n, self._decl, m.heading_sigma_rad)
        if why is None and self.vehicle in ("car", "plane"):
            fix_t, speed, course = self._fix_speed
            if t - fix_t < 1_000_000 and speed >= m.course_min_speed:
                mag_heading = math.atan2(mat[1, 0], mat[0, 0]) - y[0]
                if abs(magnetometer.wrap(mag_heading - course)) > m.course_tol_rad:
                    why = "mag: heading far from the GPS course (interference)"
        if why is not None:
            self.rejected[why] += 1
            return False
        kf = self.kf
        fm = Formed.against(y, H, groups, kf.x, kf.P)
        nu_l, hph_l = fm.nu.tolist(), fm.hph.tolist()
        if hph_l[0][0] < m.held_sigma_rad ** 2:  # the INS holds its heading: learn, do not fuse
            self._mag_offset.learn(nu_l[0])
            return False
        fm.nu[0] = nu_l[0] = magnetometer.wrap(nu_l[0] - self._mag_offset.value)
        res = self._mag_gate.test(nu_l, hph_l, groups[0].r_var)
        self._nis["mag"] = res.nis
        self._mag_ratio = res.test_ratio
        if not res.passed:
            self.rejected["mag: heading failed the gate"] += 1
            return False
        kf.update_rows(fm.nu, fm.hph, fm.pht, np.array([0]), np.array([groups[0].r_var]))
        self.mag_fused += 1
        return True

    def set_date(self, year: float) -> None:
        """The decimal year (from a wall clock or a log's GPS time), for the magnetic model (read
        now, before the samples: its first use comes at alignment)."""
        self._year = year
        geomag.load(year)

    def _relearn_heading(self, f: GnssFix, vel_sigma: float) -> bool:
        """After a time jump, the heading from the GPS course, at speed (roll and pitch kept, the
        heading's uncertainty an alignment's from the course). A vehicle can turn any amount in
        a gap; the INS's old heading would then keep it rejecting good fixes for good."""
        a = self.config.align
        # a multirotor's course says nothing of its heading (it flies sideways as well as ahead)
        if self._cascade or self.vehicle == "multirotor" or f.vel_ne is None \
                or math.hypot(*f.vel_ne) < a.course_min_speed:
            return False
        ins = self.ins
        roll, pitch, _ = quat_to_euler(ins.quat_nb).tolist()
        heading = course_heading(f, a, vel_sigma)
        q = euler_to_quat(roll, pitch, heading.yaw)
        ins.qw, ins.qx, ins.qy, ins.qz = q.tolist()
        for i, axis in self._att_idx:
            if axis == 2:
                self._restart_error(i, heading.sigma)
        return True

    def _fix_moving(self, f: GnssFix) -> bool:
        """Whether the fix's velocity says the vehicle moves (faster than
        ``constraints.still_max_speed_m_s``); False for a fix without one."""
        return f.vel_ne is not None and math.hypot(*f.vel_ne) > self.config.constraints.still_max_speed_m_s

    def _restart_error(self, i: int, sigma: float) -> None:
        """Error state ``i`` after its part of the INS was set anew: zero, ``sigma``, no correlations."""
        kf = self.kf
        kf.x[i] = 0.0
        kf.P[i, :] = 0.0
        kf.P[:, i] = 0.0
        kf.P[i, i] = sigma * sigma

    def _constrain(self, dt: float, rate_b, force_b, w2: float, f2: float) -> bool:
        """The constraints due at this covariance epoch (:mod:`navsvc.constraints`); True if any
        was fused."""
        c, ins, to_full = self.config.constraints, self.ins, self.model.to_full
        if dt > 0.0:
            self._still.add(dt, rate_b, force_b, w2, f2)
        t = ins.time_us
        fused = False
        # at rest on the ground only: on the shared copter logs (ArduPilot and PX4 SITL) updates
        # at rest, before take-off and in hover, made the solution worse (0.02 -> 0.19 m from EKF2
        # and its GPS on the PX4 hop; 3x the outage drift on ArduPilot's)
        if c.zupt and self.vehicle in ("car", "pedestrian"):
            rate = self._still.still(ins.gravity)
            # an IMU cannot tell rest from a smooth ride at constant velocity, nor a slow turn from
            # its bias: the INS (and a receiver that saw it moving a moment ago) must say it is slow
            vn, ve, vd = ins.vel_n
            fix_t, fix_speed, _ = self._fix_speed
            if rate is not None and vn * vn + ve * ve + vd * vd <= c.still_max_speed_m_s ** 2 and not (
                    t - fix_t < 1_000_000 and fix_speed > c.still_max_speed_m_s):
                fused |= self._fuse_constraint(*zero_velocity(to_full, (vn, ve, vd), c.zupt_sigma_m_s))
                fused |= self._fuse_constraint(*zero_rate(to_full, rate, ins.mat_nb(), ins.lat, self._zaru_sigma))
        if t >= self._next_cons_us:
            self._next_cons_us = t + self._cons_period_us
            if c.nhc and self.vehicle == "car":
                # an IMU pitched against the car sees that much of the speed as vertical, and a
                # straight road cannot tell that pitch from the INS's: held tight, the constraint
                # bends the INS's pitch to fit (the comma2k19 phone is pitched 3.8 deg)
                vert = math.hypot(c.nhc_vertical_sigma_m_s,
                                  c.nhc_pitch_sigma_rad * math.sqrt(sum(v * v for v in ins.vel_n)))
                fused |= self._fuse_constraint(*non_holonomic(to_full, ins.mat_nb(), ins.vel_n,
                                                              c.nhc_lateral_sigma_m_s, vert))
            sp = self._speed
            if sp is not None and 0 <= t - sp.time_us <= 2 * self._cons_period_us:
                speed, sigma = sp.speed_m_s, c.odometer_sigma_m_s
                if self._odometer is not None:  # the wheels' scale, and how well it is known
                    sigma = math.hypot(sigma, self._odometer.sigma * speed)
                    speed *= self._odometer.scale
                fused |= self._fuse_constraint(*odometer_speed(to_full, ins.mat_nb(), ins.vel_n, speed, sigma))
        return fused

    def _fuse_constraint(self, y: list, H: np.ndarray, groups) -> bool:
        """Gate and fuse one constraint's groups; counted by kind (fused) or reason (refused)."""
        kf = self.kf
        fm = Formed.against(y, H, groups, kf.x, kf.P)
        nu_l, hph_l = fm.nu.tolist(), fm.hph.tolist()
        rows, r_diag = [], []
        for g in groups:
            res = self._cons_gates[g.name].test(nu_l[g.lo:g.hi], [r[g.lo:g.hi] for r in hph_l[g.lo:g.hi]], g.r_var)
            if res.passed:
                rows += range(g.lo, g.hi)
                r_diag += [g.r_var] * (g.hi - g.lo)
                self.aiding[g.name] += 1
            else:
                self.rejected[f"constraint: {g.name} failed the gate"] += 1
        if rows:
            kf.update_rows(fm.nu, fm.hph, fm.pht, np.array(rows), np.array(r_diag))
        return bool(rows)

    def _learn_q(self, nu_l: list, hph_l: list, groups, tests, r_time: np.ndarray | None) -> None:
        """Feed the fused, not down-weighted groups of a fix in steady aiding to the adaptive Q
        (the timing part of R, which ``hph_l`` holds, moved to R's side)."""
        for g in groups:
            res = tests[g.name]
            if res.passed and not res.downweighted:
                sub = [r[g.lo:g.hi] for r in hph_l[g.lo:g.hi]]
                r_total = g.r_var * res.r_scale * (g.hi - g.lo)
                if r_time is not None:
                    sub = (np.array(sub) - r_time[g.lo:g.hi, g.lo:g.hi]).tolist()
                    r_total += float(np.trace(r_time[g.lo:g.hi, g.lo:g.hi]))
                if self._q_scale.learn(nu_l[g.lo:g.hi], sub, r_total):
                    self.model.scale_imu_noise(self._q_scale.scale)

    def _widen_for_outage(self, y: list, H: np.ndarray, groups, since_us: int,
                          r_time: np.ndarray | None) -> tuple | None:
        """After an outage of ``since_us``: would the fix pass against the INS widened by what an
        unmodelled acceleration error (``gate.outage_accel_m_s2``) can have done over it? If so,
        P keeps that widening (the filter was surer than it should have been) and the gated fix
        is returned, to be fused; else P is left as it was and None is returned."""
        a = self.config.gate.outage_accel_m_s2
        if a <= 0.0:
            return None
        kf, t = self.kf, since_us * 1e-6
        saved = kf.P.copy()
        pos_var, vel_var = (0.5 * a * t * t) ** 2, (a * t) ** 2
        for i in self._pos_idx:
            kf.P[i, i] += pos_var
        for i in self._vel_idx:
            kf.P[i, i] += vel_var
        out = self._gated(y, H, groups, r_time)
        if out[3]["pos"].passed and out[3]["hgt"].passed:
            if self.recorder is not None:
                self.recorder.widened(self._pos_idx + self._vel_idx, np.diag([pos_var] * 3 + [vel_var] * 3))
            return out
        kf.P[:, :] = saved
        return None

    def _gated(self, y: list, H: np.ndarray, groups, r_time: np.ndarray | None = None) -> tuple:
        """The measurement formed against the error state (``r_time``: the fix time's part of
        R), and each group's gate verdict."""
        fm = Formed.against(y, H, groups, self.kf.x, self.kf.P, r_time)
        nu_l, hph_l = fm.nu.tolist(), fm.hph.tolist()
        return fm, nu_l, hph_l, self.gnss.gate(nu_l, hph_l, groups)

    def _bound_receiver_error(self, f: GnssFix) -> None:
        """A fix whose stated accuracy is below the receiver's slow error (``gps.pos_gm_*``: an RTK
        or DGPS fix from a receiver configured for stand-alone errors) bounds that error: the
        receiver-error states' spread is cut to the accuracy, their correlations with it (a
        congruence, so P stays positive), else fixes good to centimetres would be taken as good
        to a metre."""
        gps = self.model.gps_idx
        if not gps:
            return
        kf = self.kf
        for i, acc in zip(gps, (f.h_acc_m, f.h_acc_m, f.v_acc_m)):
            if acc is None or not acc > 0.0:
                continue
            var = kf.P[i, i]
            if var > acc * acc:
                k = acc / math.sqrt(var)
                kf.P[i, :] *= k
                kf.P[:, i] *= k
                kf.x[i] *= k
                if self.recorder is not None:
                    self.recorder.rescaled(i, k)

    def _forget_receiver_error(self) -> None:
        """The receiver's slow error back at its prior: a ramp glitch the gate let in snapped back."""
        kf, g, gps = self.kf, self.config.gps, self.model.gps_idx
        kf.x[gps] = 0.0
        kf.P[gps, :] = 0.0
        kf.P[:, gps] = 0.0
        for i, s in zip(gps, (g.pos_gm_h_m, g.pos_gm_h_m, g.pos_gm_v_m)):
            kf.P[i, i] = s * s
        if self.recorder is not None:
            self.recorder.reinitialised(gps, kf.P[gps, gps])

    def _reset_fix(self, f: GnssFix, nu: np.ndarray, sig_h: float, sig_v: float, sig_vel: float, vel_too: bool,
                   reason: str, suspect: bool = True, jumped: bool = False) -> FixReport:
        """A fix that only resets the INS (nothing else of it is fused): its report."""
        self._reset(f, nu, sig_h, sig_v, sig_vel, vel_too, reason, suspect, jumped=jumped)
        if not self._cascade:
            self._feedback()
        self._refresh_outputs()
        return self._report(f.time_us, FixOutcome.RESET, reason)

    def _reset(self, f: GnssFix, nu, sig_h: float, sig_v: float, sig_vel: float, vel_too: bool, reason: str,
               suspect: bool, height_drift: float | None = None, jumped: bool = False) -> None:
        """Reset the INS position (and velocity) to the fix, doubting its attitude: a RESET event
        (``suspect``: one the fixes' rejection forced, which counts against the IMU). After a
        time jump (``jumped``) in motion roll and pitch are doubted by ``imu.jump_tilt_sigma_rad``
        (on the ground, after a gap before take-off, an alignment's sigma stays): held
        across a 4.3 s jump, a survey plane's 27 deg of bank in a turn stayed in the INS on the
        straight leg after it, with an alignment's 1.7 deg of sigma, and the fixes were rejected
        until a second reset 4.4 s later (23.8 m off).

        A fix without a vertical velocity (GPS_RAW_INT has none) gives the horizontal one only.
        Where the rejected run's height drifted (``height_drift``, m/s), that drift is the
        vertical velocity's error, and is taken out; else a car or a walker is taken as not
        climbing, and another vehicle keeps its INS's. A zero put into a climbing copter had its
        height run away, rejected, reset and running away again every ``gate.reset_after_s``
        (ArduPilot SITL with its GPS lag not told: 100 s of 140 lost); its INS's velocity made
        as unsure as the horizontal one was wrong followed the climb's late fixes (12 % of them
        rejected, against 2 % kept as it was)."""
        self._doubt_attitude(self.config.imu.jump_tilt_sigma_rad if jumped and self._fix_moving(f) else None)
        rest = self._level_at_rest(f)
        if self.recorder is not None:
            self.recorder.split()
        has_vd = self._gnss_fix.uses_vel_d(f)
        vel_rows = (3 if has_vd else 2) if vel_too else 0
        vd, kf, i_vd = None, self.kf, self._vel_idx[2]
        if not has_vd and height_drift is not None:
            secs = self.gnss.rejected_for_s(f.time_us)
            # two fixes' noise over the run, and half the drift for one that was not steady
            vd = (height_drift, math.hypot(math.sqrt(2.0) * sig_v / secs, 0.5 * height_drift))
        elif not has_vd and vel_too and self.vehicle in ("car", "pedestrian"):
            vd = (nu[5] + kf.x[i_vd], sig_vel)  # the INS's vertical velocity against 0
        age = max(self.ins.time_us - (f.time_us - self._gnss_fix.latency_us), 0) * 1e-6
        if rest and vel_too:
            # at rest nothing moved since the fix: the INS's velocity now is all error (what it
            # gained since the fix's time came of the tilt just levelled), and it is not climbing;
            # the position carried over the fix's age by it, as it moved the INS meanwhile
            nu, v = np.array(nu, float), self.ins.vel_n
            for k in range(vel_rows):
                nu[3 + k] = v[k] - kf.x[self._vel_idx[k]]
            if vel_rows < 3:
                vd = (v[2], sig_vel)
        self._reset_to_gps(nu, sig_h, sig_v, sig_vel, vel_rows, vd, age)
        self.gnss.forget()
        self._last_fused_us = f.time_us
        self.mode = NavMode.AIDED
        t = self.ins.time_us
        self._events.append(NavEvent(t, EventKind.RESET, reason))
        self.resets += 1
        ev = self.gnss.count_reset(t, suspect)
        if ev is not None:
            self._events.append(ev)

    def _doubt_attitude(self, tilt_sigma: float | None = None) -> None:
        """Make the attitude at least as uncertain as after an alignment from the course (roll
        and pitch ``tilt_sigma`` if given), with no correlations, so that the fixes that follow
        put it right in seconds (on every reset: after a time jump, or when the INS went so wrong
        that the fixes were rejected)."""
        a, kf = self.config.align, self.kf
        tilt = a.tilt_sigma_rad if tilt_sigma is None else tilt_sigma
        sigmas = (tilt, tilt, a.yaw_sigma_course_rad)
        for i, axis in self._att_idx:
            var = max(kf.P[i, i], sigmas[axis] ** 2)
            kf.P[i, :] = 0.0
            kf.P[:, i] = 0.0
            kf.P[i, i] = var

    def _level_at_rest(self, f: GnssFix) -> bool:
        """At a reset to the fix ``f`` with the vehicle at rest (the IMU still over the
        :class:`~navsvc.constraints.StillDetector`'s window, and the fix, if it has a velocity,
        slower than ``constraints.still_max_speed_m_s``: an IMU cannot tell rest from a steady
        cruise), roll and pitch from the window's mean force, as levelling at alignment takes
        them (the heading kept, their sigma a levelling's); True if it did. Doubting the
        attitude gives the tilt an alignment's sigma, which cannot bring back one gone wrong by
        tens of degrees: after the crash in ArduPilot SITL 00000113 (bounces at 260 deg/s and
        15 g, sampled at 25 Hz) the INS lay 21 deg off in pitch on the ground and was reset
        three times in 5 s."""
        if self._cascade or not self._constraints_on or self._still.still(self.ins.gravity) is None:
            return False
        if self._fix_moving(f):
            return False
        ins = self.ins
        roll, pitch = level(self._still.mean_force())
        yaw = quat_to_euler(ins.quat_nb).tolist()[2]
        ins.qw, ins.qx, ins.qy, ins.qz = euler_to_quat(roll, pitch, yaw).tolist()
        for i, axis in self._att_idx:
            if axis < 2:
                self._restart_error(i, self.config.align.tilt_sigma_rad)
        return True

    def _reset_to_gps(self, nu, sig_h, sig_v, sig_vel, vel_rows: int, vd: tuple | None = None,
                      age_s: float = 0.0) -> None:
        """Put the GPS position (and the first ``vel_rows`` of its velocity) into the error state
        with the fix's own covariance; ``vd``: (value, 1-sigma) of the vertical velocity error
        where the fix has none. The fix is of ``age_s`` ago: a velocity error set here was there
        over that time, and the position error now is the fix's plus what it moved since (without
        it a reset after a bridged gap's tilt left the INS 0.5 m off, 2.6 m/s times 0.2 s, and
        the next fixes were rejected for 20 s more)."""
        kf = self.kf
        idx = list(self._pos_idx)
        sig = [sig_h, sig_h, sig_v]
        vals = list(nu[0:3] + kf.x[idx])  # y = nu + H x: the measured INS-minus-GPS difference
        if vel_rows:
            vel = self._vel_idx[:vel_rows]
            idx += vel
            sig += [sig_vel] * vel_rows
            vals += list(nu[3:3 + vel_rows] + kf.x[vel])
        if vd is not None and vel_rows < 3:
            idx.append(self._vel_idx[2])
            sig.append(vd[1])
            vals.append(vd[0])
        for k, i in enumerate(idx[3:]):
            vals[k] += age_s * (vals[3 + k] - kf.x[i])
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
        if self.recorder is not None:
            self.recorder.fed_back(kf.x[:len(m.ins_idx)])
        kf.x[:len(m.ins_idx)] = 0.0  # the INS states come first
        self._history.shift(dlat, dlon, dalt, full.item(3), full.item(4), full.item(5))

    def _enter_prediction(self, t: int, kind: EventKind | None, why: str) -> None:
        self.mode = NavMode.PREDICTION
        if kind is not None:
            self._events.append(NavEvent(t, kind, why))
        self._events.append(NavEvent(t, EventKind.PREDICTION, f"prediction mode: {why}"))

    def _report(self, t: int, outcome: FixOutcome, reason: str) -> FixReport:
        rep = FixReport(t, outcome, reason, 0.0, 0.0, self.gnss.gates["pos"].r_scale, (), ())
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
            quat = quat_product(c[6], quat)
        since = None if self._last_fused_us is None else time_us - self._last_fused_us
        gb, ab = self._bias_out
        return NavSolution(time_us, self.mode, lat, lon, alt, self._local(lat, lon, alt), vel, quat,
                           self._sig_pos, self._sig_vel, self._sig_att, gb, ab, since)

    def _local(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """NED about the origin."""
        if self._frame is None:
            self._frame = earth.LocalFrame(self.origin)
        return self._frame.ned(lat, lon, alt)
