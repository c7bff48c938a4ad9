"""Typed, frozen samples that flow between the codec, the filter and the logs.

Every sample is in SI units and the frames of the package conventions
(see ``navsvc``). Vectors are plain tuples of floats so that samples are
immutable and cheap to build in the per-message hot path.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU reading: rates and specific force, not increments."""

    time_us: int
    gyro_b: Vec3  # rad/s, FRD
    accel_b: Vec3  # specific force, m/s^2, FRD
    mag_b: Vec3 | None = None  # gauss, FRD
    sensor_id: int = 0


@dataclass(frozen=True, slots=True)
class SpeedSample:
    """The vehicle's forward speed over ground from its wheels or an odometer."""

    time_us: int
    speed_m_s: float
    sensor_id: int = 0


class FixType(enum.IntEnum):
    """MAVLink GPS_FIX_TYPE values."""

    NO_GPS = 0
    NO_FIX = 1
    FIX_2D = 2
    FIX_3D = 3
    DGPS = 4
    RTK_FLOAT = 5
    RTK_FIXED = 6
    STATIC = 7
    PPP = 8


@dataclass(frozen=True, slots=True)
class GnssFix:
    """One GNSS solution as the receiver reports it.

    Accuracies are 1-sigma; ``None`` where the receiver gave none (the codec
    derives them from HDOP/VDOP when only those are known, and says so by
    ``acc_from_dop``).
    """

    time_us: int
    fix_type: int
    lat_rad: float
    lon_rad: float
    alt_m: float  # height as reported (AMSL for GPS_RAW_INT)
    vel_ne: tuple[float, float] | None  # m/s north, east
    vel_d: float | None  # m/s down; GPS_RAW_INT has none
    h_acc_m: float | None = None
    v_acc_m: float | None = None
    vel_acc_m_s: float | None = None
    satellites: int | None = None
    yaw_rad: float | None = None  # receiver heading (dual antenna), if any
    acc_from_dop: bool = False
    sensor_id: int = 0


@dataclass(frozen=True, slots=True)
class TruthSample:
    """Ground truth from a simulator (the emitter's SIM_STATE, a log's SIM)."""

    time_us: int
    lat_rad: float
    lon_rad: float
    alt_m: float
    vel_n: Vec3
    quat_nb: Quat


class NavMode(enum.IntEnum):
    """What the navigation output is based on."""

    WAITING = 0  # no IMU data yet, or not enough to level
    ALIGNING = 1  # levelling / heading not yet known: no position is output
    AIDED = 2  # INS corrected by a filter that GPS updates
    PREDICTION = 3  # GPS absent: INS corrected by the predicted errors


class FixOutcome(enum.IntEnum):
    """What became of one GNSS fix in the filter."""

    ACCEPTED = 0
    DOWNWEIGHTED = 1  # fused with an inflated R (adaptive scale > 1)
    REJECTED = 2  # failed the innovation gate
    RESET = 3  # a persistent disagreement: the INS was reset to GPS
    SKIPPED = 4  # not usable (fix type, bad values, before alignment)
    USED_FOR_ALIGNMENT = 5


@dataclass(frozen=True, slots=True)
class FixReport:
    """The recorded outcome of one GNSS fix: every fix gets one."""

    time_us: int
    outcome: FixOutcome
    reason: str
    test_ratio_pos: float  # normalised innovation squared / gate, <= 1 passes
    test_ratio_vel: float
    r_scale: float  # adaptive scale applied to the nominal R
    innovation: tuple[float, ...]  # z - h(x): pos N,E,D [m], vel N,E[,D] [m/s]
    innovation_var: tuple[float, ...]  # diagonal of H P H^T + R, R as fused (its adaptive scale in)


@dataclass(frozen=True, slots=True)
class NavSolution:
    """The corrected navigation output at one IMU epoch."""

    time_us: int
    mode: NavMode
    lat_rad: float
    lon_rad: float
    alt_m: float
    pos_n: Vec3  # NED m about the origin
    vel_n: Vec3  # m/s
    quat_nb: Quat
    pos_sigma_m: Vec3  # 1-sigma N, E, D
    vel_sigma_m_s: Vec3
    att_sigma_rad: Vec3  # roll, pitch, yaw 1-sigma
    gyro_bias_b: Vec3  # rad/s, estimated
    accel_bias_b: Vec3  # m/s^2, estimated
    time_since_fix_us: int | None  # since the last fused GNSS fix


class EventKind(enum.Enum):
    ALIGNED = "aligned"
    GPS_LOST = "gps lost"
    PREDICTION = "prediction mode"
    GPS_BACK = "gps back"
    GLITCH = "gps glitch"
    RESET = "reset to gps"
    INS_SUSPECT = "ins suspect"  # resets so frequent that the IMU data, not the GPS, look wrong
    IMU_SWITCH = "imu switch"  # another IMU instance's lane leads
    GNSS_MODEL = "gnss model"  # the receiver's error model the fixes support was chosen (navsvc.model_trial)
    SPOOFING = "gps spoofing"  # the spoofing tests suspect the fixes: GPS refused (navsvc.spoofing)
    SPOOFING_END = "gps spoofing ended"  # the refused fixes agree with the INS again
    JAMMING = "gps jamming"  # the fixes' accuracy grown and satellites lost


@dataclass(frozen=True, slots=True)
class NavEvent:
    """A mode change worth telling a ground station (becomes STATUSTEXT)."""

    time_us: int
    kind: EventKind
    text: str


@dataclass(frozen=True, slots=True)
class FilterStatus:
    """The filter's health, as ESTIMATOR_STATUS and the status line show it."""

    time_us: int
    mode: NavMode
    aligned: bool
    gps_glitch: bool  # the last fixes disagree with the INS beyond the gate
    time_since_fix_us: int | None
    pos_test_ratio: float  # of the last fix, horizontal position
    vel_test_ratio: float
    hgt_test_ratio: float
    pos_horiz_sigma_m: float
    pos_vert_sigma_m: float
    vel_sigma_m_s: float
    r_scale: float  # current adaptive scale of the GPS measurement noise
    fixes_accepted: int
    fixes_rejected: int
    resets: int
    ins_suspect: bool = False  # resets so frequent lately that the IMU data look wrong
    mag_test_ratio: float = 0.0  # of the last magnetometer heading
    gps_spoofed: bool = False  # the spoofing tests suspect the fixes: none is fused


@dataclass(frozen=True, slots=True)
class ReferenceSample:
    """Another navigator's solution found in a log (an autopilot's EKF, its canonical position).

    ``source`` names where it came from, as the log spells it (``XKF1``, ``POS``,
    ``GLOBAL_POSITION_INT``, ...). ``vel_n`` and ``quat_nb`` are ``None`` where
    the source has none.
    """

    time_us: int
    source: str
    lat_rad: float
    lon_rad: float
    alt_m: float
    vel_n: Vec3 | None
    quat_nb: Quat | None = None
