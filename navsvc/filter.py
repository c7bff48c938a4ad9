"""The navigation filter's configuration: every setting of ``filter.*``, with its default,
limits, unit and what it does (:func:`navsvc.config.param`), and the cross-field checks.

The filter itself is :class:`navsvc.navigator.Navigator`; its measurement sources are in
:mod:`navsvc.aiding`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .config import build, param, section
from .error_models import FullModel, Noise, PaperModel
from .errors import ConfigError
from .lanes import LaneConfig
from .latency import untold_latency_sigma
from .spoofing import SpoofConfig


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
    delay_s: float = param(0.0, unit="s", lo=0.0, hi=0.5,
                           doc="how late the samples are against the motion (a low-pass filter's group delay: "
                               "ArduPilot's INS_ACCEL_FILTER): the INS is as late, so the fixes meet it this much "
                               "less late than gps.latency_s, the real-time position is carried this much ahead "
                               "along the velocity, and the smoother gives its solution this much earlier")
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
    world_radius_m: float = param(0.0, unit="m", lo=0.0, hi=1e7,
                                  doc="0: the fixes' positions are on the filter's Earth; else on a sphere of this "
                                      "radius (ArduPilot SITL: 6378100 m), where the smoother takes them and gives "
                                      "its solution; the real-time filter takes them on its own (earth_radius_m)")
    refit_latency: bool = param(False, doc="the smoother takes its fixes at the latency fitted to the whole log "
                                           "(navsvc.fix_model) where that fit agrees with what the filter knew; "
                                           "false: at the latency the filter used (told, or learnt online), as "
                                           "the real-time filter took them")
    estimate_latency: bool = param(True, doc="with latency_s 0 (not told), estimate it online (0-0.5 s) from the "
                                             "GPS velocity against the INS's, and use it once settled")
    latency_prior_s: float = param(0.0, unit="s", lo=0.0, hi=0.5,
                                   doc="with latency_s 0 and estimate_latency: the latency used until one is "
                                       "learnt; a live run sets it from the vehicle's HEARTBEAT to what its "
                                       "autopilot assumes of a receiver it does not know (ArduPilot 0.1 s, PX4 "
                                       "0.11 s; others 0)")
    learn_lag: bool = param(True, doc="with latency_s 0 and estimate_latency: once a latency is estimated, what is "
                                      "left of it is a filter state (H: the INS's velocity and acceleration at the "
                                      "fix's time), taken into the latency in use as the fixes teach it")
    lag_walk: float = param(1e-4, unit="s/sqrt(s)", lo=0.0, hi=0.1, doc="the latency state's random walk")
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
    # few vehicles tell it (GPS_POS1_*, EKF2_GPS_POS_*), and an untold 1 m arm is 1 m of error however
    # good the fixes: the emitter's car with 1 cm RTK fixes kept 0.41 m / 1.07 m (h / v) off its truth
    learn_lever_arm: bool = param(True, doc="estimate the antenna's lever arm from the fixes against the INS as the "
                                            "vehicle turns (navsvc.lever_arm), and take it, per axis, where the data "
                                            "refutes the one in use (lever_arm_b, told or 0) beyond its standard error")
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
    learn_earth: bool = param(True, doc="with earth_radius_m 0, learn from the fixes' positions against their "
                                        "velocities whether they lie on a sphere instead (navsvc.fix_earth), and "
                                        "take it where they do")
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
        if 0.0 < cfg.gps.world_radius_m < EARTH_RADIUS_MIN_M:
            raise ConfigError(f"{source}: gps.world_radius_m = {cfg.gps.world_radius_m}: not an Earth (0, or at "
                              f"least {EARTH_RADIUS_MIN_M:g} m)")
        if cfg.imu.max_coast_s < cfg.imu.max_gap_s and cfg.imu.max_coast_s > 0.0:
            raise ConfigError(f"{source}: imu.max_coast_s = {cfg.imu.max_coast_s}: below imu.max_gap_s")
        return cfg


EARTH_RADIUS_MIN_M = 6.0e6  # a sphere's radius below this is a mistake, not a model of the Earth


def error_model(cfg: FilterConfig):
    """The INS error model ``cfg.model`` names, with the IMU's noise and, for the full model,
    the receiver's slow error (``gps.pos_gm_*``, not with the white GNSS model) and the scale
    factors."""
    imu = cfg.imu
    noise = Noise(imu.accel_noise, imu.gyro_noise, imu.accel_bias_sigma, imu.accel_bias_tau_s, imu.gyro_bias_sigma,
                  imu.gyro_bias_tau_s)
    if cfg.model == "paper":
        return PaperModel(noise, cfg.paper.drift_beta, cfg.paper.drift_sigma)
    gp = cfg.gps
    slow = gp.error_model != "white" and gp.pos_gm_h_m + gp.pos_gm_v_m > 0
    gps_bias = (gp.pos_gm_h_m, gp.pos_gm_v_m, gp.pos_gm_tau_s) if slow else None
    # the latency state, from the start: a latency anywhere on the estimator's grid is in its
    # linear reach (0.1 s off at 2 m/s^2 is 1 cm of position)
    lag = (untold_latency_sigma(gp.latency_prior_s), gp.lag_walk) \
        if gp.learn_lag and gp.estimate_latency and gp.latency_s == 0.0 else None
    return FullModel(noise, gps_bias, (imu.accel_scale_sigma, imu.gyro_scale_sigma), lag)
