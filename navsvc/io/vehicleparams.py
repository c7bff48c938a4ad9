"""What an autopilot's parameters tell the filter: one table for logs and live vehicles.

The DataFlash importer (a log's ``PARM`` records) and the live parameter
client (``PARAM_VALUE`` answers, :mod:`navsvc.io.vehicle`) both give a
``{name: value}`` mapping to :func:`filter_settings`, so a replay of a
``.BIN`` and a live run against the same vehicle are told the same things.

What is read (first name that says something wins):

- GPS latency: SITL's own lag (``SIM_GPS_LAG_MS``, or ``SIM_GPS_DELAY``
  samples at ``SIM_GPS_HZ``: the simulator's truth), then the autopilot's
  setting: ArduPilot ``GPS1_DELAY_MS`` / ``GPS_DELAY_MS`` (0 means the
  driver's own, which no parameter tells), PX4 ``EKF2_GPS_DELAY`` (ms).
- Antenna lever arm (body FRD, m): antenna position minus IMU position.
  SITL ``SIM_GPS_POS_*`` - ``SIM_IMU_POS_*``; ArduPilot ``GPS_POS1_*`` -
  ``INS_POS1_*``; PX4 ``EKF2_GPS_POS_*`` - ``EKF2_IMU_POS_*``. Set only
  when not zero.
- Declination: ArduPilot ``COMPASS_DEC`` (rad), PX4 ``EKF2_MAG_DECL`` (deg).
- A simulator's GPS without noise or glitches (``SIM_GPS_NOISE`` 0): no
  correlated GNSS error states.
- The IMU rate (measured, not a parameter): below 100 Hz a faster gyro bias wander.
- The IMU's delay: ArduPilot logs and streams its IMU after its low-pass filters, the
  accelerometer's at ``INS_ACCEL_FILTER`` Hz (a two-pole Butterworth filter, whose group delay
  is ``sqrt 2 / (2 pi f)``: 11.3 ms at the default 20 Hz). Used by the smoother only.
- The fixes' world: ArduPilot's simulator (its ``SIM_*`` parameters in the log) moves its
  vehicle on a sphere of 6378100 m, where its fixes' positions are. Used by the smoother only.

What they tell is checked as ``--set`` is, setting by setting (:func:`checked`): a value the
configuration refuses (``COMPASS_DEC`` NaN, an antenna 1e30 m away) is left out with the
configuration's reason, and the others are used.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from ..config import format_override
from ..errors import ConfigError

_AXES = "XYZ"
# antenna and IMU positions, per autopilot: (antenna prefix, IMU prefix); SITL's first (its truth)
_POSITIONS = (("SIM_GPS_POS_", "SIM_IMU_POS_"), ("GPS_POS1_", "INS_POS1_"), ("EKF2_GPS_POS_", "EKF2_IMU_POS_"))

#: every parameter :func:`filter_settings` may read: what a live client asks the vehicle for
PARAM_NAMES: tuple[str, ...] = (
    "SIM_GPS_LAG_MS", "SIM_GPS_DELAY", "SIM_GPS_HZ", "SIM_GPS_NOISE", "SIM_GPS1_NOISE",
    *(f"SIM_GPS_GLITCH_{a}" for a in _AXES),
    "GPS1_DELAY_MS", "GPS_DELAY_MS", "EKF2_GPS_DELAY", "COMPASS_DEC", "EKF2_MAG_DECL", "INS_ACCEL_FILTER",
    *(f"{p}{a}" for pair in _POSITIONS for p in pair for a in _AXES),
)

# A simulator's GPS with no error: no correlated error states, and its fixes taken at their own
# error instead of the accuracy it states (ArduPilot SITL's SIM_GPS_ACC, 0.3 m, is a setting; at
# it the filter kept 0.2 m behind its own fixes at 10 m/s, aided 0.13-0.15 m). Against the SIM
# truth the shared SITL fixes are 0.5 cm off across the track and 0.1-0.3 cm in hover, and fit
# best 203.3 ms late where SIM_GPS_LAG_MS says 200, with 0.9 ms of jitter: 1 cm (the INS's own
# centimetre beside it) and 3.5 ms of fix time (gps.time_sigma_s: R along the track grows with
# the speed). bench real, against 5 cm and exact times: aided 0.010-0.019 m against
# 0.018-0.035 m, NIS 0.18-0.36 against 0.10-0.23; outage ends 1.7-4.3 m against 1.2-4.4 m.
# The velocity stays at 3 cm/s: tighter, the ellipsoid's 0.34 % between the fixes' positions
# and velocities (filter.earth_radius_m) puts NIS 4-10 on the north position.
SIMULATED_GPS = {"gps.pos_gm_h_m": 0.0, "gps.pos_gm_v_m": 0.0, "gps.receiver_accuracy": False,
                 "gps.pos_sigma_m": 0.01, "gps.alt_sigma_m": 0.01, "gps.vel_sigma_m_s": 0.03,
                 "gps.pos_floor_m": 0.01, "gps.rtk_floor_m": 0.01, "gps.time_sigma_s": 0.0035}

# ArduPilot's Location offsets (LOCATION_SCALING_FACTOR), by which its simulator moves the vehicle
ARDUPILOT_SITL_SPHERE_M = 6378100.0

SAMPLED_IMU_HZ = 100.0
SAMPLED_IMU_GYRO_BIAS_SIGMA = 5e-4


def declination_rad(p: dict[str, float]) -> float | None:
    """The autopilot's magnetic declination, if the parameters give it: ArduPilot's
    ``COMPASS_DEC`` (rad), PX4's ``EKF2_MAG_DECL`` (deg)."""
    if p.get("COMPASS_DEC") is not None:
        return p["COMPASS_DEC"]
    d = p.get("EKF2_MAG_DECL")
    return None if d is None else math.radians(d)


# ArduPilot SITL's fixes are later than its lag parameters say: against the SIM truth the shared
# logs' fit best 203.3 ms late where they say 200 (0.9 ms of jitter). Once the INS takes the
# simulator's sphere (navsvc.fix_earth) nothing else hides those 3.3 ms: 3.3 cm at 10 m/s, aided
# 0.010 -> 0.023 m told the parameters' 200 ms, 0.013 m told 203.3
SITL_FIX_LATE_S = 0.0033


def gps_latency_s(p: dict[str, float]) -> float | None:
    """How late the GPS solution is, if the parameters say (None: they do not)."""
    if p.get("SIM_GPS_LAG_MS", 0) > 0:
        return p["SIM_GPS_LAG_MS"] / 1000.0 + SITL_FIX_LATE_S
    if p.get("SIM_GPS_DELAY", 0) > 0 and p.get("SIM_GPS_HZ", 0) > 0:
        return p["SIM_GPS_DELAY"] / p["SIM_GPS_HZ"] + SITL_FIX_LATE_S
    for name in ("GPS1_DELAY_MS", "GPS_DELAY_MS", "EKF2_GPS_DELAY"):
        if p.get(name, 0) > 0:
            return p[name] / 1000.0
    return None


def imu_delay_s(p: dict[str, float]) -> float | None:
    """How late the IMU's samples are against the motion, if the parameters say: the group delay
    of ArduPilot's two-pole low-pass filter at ``INS_ACCEL_FILTER`` Hz (0: no filter), through
    which its IMU is logged and streamed (the smoother's solution is of the motion this long
    before its time: on the SITL logs the fixes fit the INS best 192 ms late where they are 203.3
    ms late against the simulator's truth, 11.3 ms being this delay at 20 Hz)."""
    f = p.get("INS_ACCEL_FILTER")
    if f is None or not f > 0.0 or not math.isfinite(f):
        return None
    return math.sqrt(2.0) / (2.0 * math.pi * f)


def simulated_world_m(p: dict[str, float]) -> float | None:
    """The radius of the sphere a simulator's positions are on, if the parameters say it is one:
    ArduPilot SITL's (its ``SIM_*`` parameters are there), :data:`ARDUPILOT_SITL_SPHERE_M`."""
    return ARDUPILOT_SITL_SPHERE_M if any(k.startswith("SIM_") for k in p) else None


def lever_arm_b(p: dict[str, float]) -> tuple[float, float, float] | None:
    """The antenna's position from the IMU in the body frame (FRD, m), if the parameters give
    one that is not zero."""
    for gps, imu in _POSITIONS:
        if not any(f"{gps}{a}" in p for a in _AXES):
            continue
        arm = tuple(float(p.get(f"{gps}{a}", 0.0)) - float(p.get(f"{imu}{a}", 0.0)) for a in _AXES)
        if any(arm) and all(map(math.isfinite, arm)):
            return arm
        return None  # this autopilot's parameters are present and say zero
    return None


def gps_error_free(p: dict[str, float]) -> bool:
    """A simulator's GPS with neither noise nor glitches (``SIM_GPS_NOISE`` 0): only its lag."""
    noise = p.get("SIM_GPS_NOISE", p.get("SIM_GPS1_NOISE"))
    glitch = any(p.get(f"SIM_GPS_GLITCH_{a}", 0.0) for a in _AXES)
    return noise == 0.0 and not glitch


# What an autopilot assumes of the lag of a receiver it does not know (MAV_AUTOPILOT: ArduPilot's
# AP_GPS::get_lag fallback, PX4's EKF2_GPS_DELAY default), for a vehicle that tells none: the
# latency navsvc uses until it has learnt one (gps.latency_prior_s)
AUTOPILOT_GPS_LAG_S = {3: 0.1, 12: 0.11}
# ... and the delay of the IMU it streams and logs, where its default filter sets one (ArduPilot's
# INS_ACCEL_FILTER, 20 Hz; PX4 streams its IMU unfiltered)
AUTOPILOT_IMU_FILTER = {3: {"INS_ACCEL_FILTER": 20.0}}


def filter_settings(p: dict[str, float], imu_rate_hz: float | None = None,
                    vehicle: str | None = None, autopilot: int | None = None) -> dict[str, object]:
    """Filter configuration the parameters (and the IMU rate) tell, as keys of the filter
    section (``gps.latency_s``...).

    The vehicle's kind where the caller knows it (a log's importer), the declination, the GPS
    latency (or, where none is told, what the HEARTBEAT's ``autopilot`` assumes until one is
    learnt) and lever arm, the IMU's delay (else the one of the autopilot's default filter), a simulator's world, and, for a simulator whose GPS
    has no error, no correlated GNSS error states (modelling 1 m of correlated error
    that is not there costs 0.3-0.8 m on the shared SITL logs) and its fixes at the
    floors' sigmas (:data:`SIMULATED_GPS`). An IMU below 100 Hz
    is a sampled, not an integrated, signal: the motion between samples is lost and
    acts on the INS like a wandering gyro bias, so the gyro bias is let wander faster
    (5e-4 rad/s; with the default 2e-4 the 30 s outages of the shared logs end
    outside the filter's 3-sigma).
    """
    out: dict[str, object] = {}
    if imu_rate_hz is not None and imu_rate_hz < SAMPLED_IMU_HZ:
        out["imu.gyro_bias_sigma"] = SAMPLED_IMU_GYRO_BIAS_SIGMA
    if vehicle is not None:
        out["vehicle"] = vehicle
    for key, rule in (("align.mag_declination_rad", declination_rad), ("gps.latency_s", gps_latency_s),
                      ("imu.delay_s", imu_delay_s), ("gps.world_radius_m", simulated_world_m),
                      ("gps.lever_arm_b", lever_arm_b)):
        value = rule(p)
        if value is not None:
            out[key] = value
    if "gps.latency_s" not in out and autopilot in AUTOPILOT_GPS_LAG_S:
        out["gps.latency_prior_s"] = AUTOPILOT_GPS_LAG_S[autopilot]
    if "imu.delay_s" not in out and autopilot in AUTOPILOT_IMU_FILTER:
        out["imu.delay_s"] = imu_delay_s(AUTOPILOT_IMU_FILTER[autopilot])
    if gps_error_free(p):
        out.update(SIMULATED_GPS)
    return out


def checked(settings: dict[str, object], load: Callable[[Iterable[str]], object]) -> \
        tuple[dict[str, object], dict[str, str]]:
    """The settings (dotted keys: ``filter.gps.latency_s``) a configuration takes, and those it
    refuses with its one-line reason: each tried alone with ``load`` (overrides -> a configuration,
    raising :class:`~navsvc.errors.ConfigError`, as ``--set`` is loaded), then those kept together
    (a check across fields refuses them all, with its reason)."""
    kept: dict[str, object] = {}
    refused: dict[str, str] = {}
    for key, value in settings.items():
        try:
            load([format_override(key, value)])
        except ConfigError as e:
            refused[key] = str(e).removeprefix("--set: ")  # (the vehicle said it, not --set)
        else:
            kept[key] = value
    if kept:
        try:
            load([format_override(k, v) for k, v in kept.items()])
        except ConfigError as e:
            refused.update({k: str(e).removeprefix("--set: ") for k in kept})
            kept = {}
    return kept, refused
