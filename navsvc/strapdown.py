"""Strapdown mechanisation in the local-level NED frame on a WGS-84 Earth.

The IMU reports rates (rad/s) and specific force (m/s^2) at sample instants,
not increments. Between two samples the rates and forces are taken as linear
in time; integrating that model gives the angle and velocity increments with
their exact second-order coning and sculling terms:

    dtheta = (w0 + w1) T / 2            coning   = T^2 / 12 * (w0 x w1)
    dv     = (f0 + f1) T / 2            sculling = T^2 / 12 * (w0 x f1 + f0 x w1)
    dv_b   = dv + dtheta x dv / 2 + sculling       (velocity rotation + sculling)

Attitude: ``q_nb <- q(-w_in T) * q_nb * q(dtheta + coning)`` (the nav frame
rotates at Earth rate plus transport rate). Velocity: the body increment is
rotated into the nav frame at the start of the interval, corrected for the
nav-frame rotation over the interval, and gravity and Coriolis are added.
Position is geodetic (lat, lon, alt), integrated with the mean velocity.

The state is one float64 array with named indices, and the step is a numba
kernel on it: a replay integrates a whole run of samples in one call
(:func:`integrate`), and a live sample goes through the same kernel
(:meth:`Strapdown.step`), so a run and its replay give the same bits. The
kernel's arithmetic is written out on scalars: on small arrays numpy costs
ten times more per call than the arithmetic itself (see shared/measured.md).
Radii and normal gravity change slowly, so they are refreshed every
``SLOW_EVERY`` samples rather than every sample.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import earth
from .rotation import quat_to_dcm

SLOW_EVERY = 8  # samples between refreshes of radii, gravity and Earth rate

# indices into the state array
LAT, LON, ALT, VN, VE, VD, QW, QX, QY, QZ = range(10)  # rad, rad, m, m/s, (w, x, y, z)
W0, F0 = 10, 13  # the previous corrected rate and force: the start of the next interval
HAVE0 = 16  # 1.0 once W0/F0 hold a sample
GYRO_BIAS, ACCEL_BIAS = 17, 20  # subtracted from every sample, rad/s and m/s^2 (feedback scheme)
GYRO_GAIN, ACCEL_GAIN = 23, 26  # 1 - scale-factor correction: corrected = (measured - bias) * gain
DTH_B_SUM, DV_B_SUM, DV_N_SUM, DT_SUM = 29, 32, 35, 38  # increments since the last take_*
R_N, R_E, GRAV, WIE_N, WIE_D, COUNT = 39, 40, 41, 42, 43, 44  # the slowly refreshed terms
W2_SUM, F2_SUM = 45, 46  # time integrals of |rate|^2 and |force|^2 since the last take_motion
SPHERE = 47  # the Earth's radius where it is a sphere, m (0: the WGS-84 ellipsoid): see earth.radii
# the last interval's change of rate and force (body axes), 1.0 in HAVE_D once they hold one, and
# per body axis the sums of (T x the change of that change)^2 since the last covariance step: the
# curvature the linear-in-time model misses (error_models.add_sampling_noise)
D_W, D_F, HAVE_D, CURV_W, CURV_F = 48, 51, 54, 55, 58
N_STATE = 61
# a row of :func:`integrate`'s output per sample: the navigation state, then R_N, R_E
OUT_COLS = 12

@njit(cache=True)
def _refresh(s):
    s[R_N], s[R_E] = earth.radii_jit(s[LAT], s[SPHERE])
    s[GRAV] = earth.gravity_jit(s[LAT], s[ALT])
    s[WIE_N] = earth.RATE * math.cos(s[LAT])
    s[WIE_D] = -earth.RATE * math.sin(s[LAT])


@njit(cache=True)
def _step(s, t, gx, gy, gz, ax, ay, az):
    """Integrate over ``t`` seconds to a sample of measured rate and force (body frame)."""
    w1x = (gx - s[GYRO_BIAS]) * s[GYRO_GAIN]
    w1y = (gy - s[GYRO_BIAS + 1]) * s[GYRO_GAIN + 1]
    w1z = (gz - s[GYRO_BIAS + 2]) * s[GYRO_GAIN + 2]
    f1x = (ax - s[ACCEL_BIAS]) * s[ACCEL_GAIN]
    f1y = (ay - s[ACCEL_BIAS + 1]) * s[ACCEL_GAIN + 1]
    f1z = (az - s[ACCEL_BIAS + 2]) * s[ACCEL_GAIN + 2]
    w0x, w0y, w0z = s[W0], s[W0 + 1], s[W0 + 2]
    f0x, f0y, f0z = s[F0], s[F0 + 1], s[F0 + 2]
    s[W0], s[W0 + 1], s[W0 + 2] = w1x, w1y, w1z
    s[F0], s[F0 + 1], s[F0 + 2] = f1x, f1y, f1z
    if s[HAVE0] == 0.0:
        s[HAVE0] = 1.0
        return 0.0
    _curvature(s, t, w1x - w0x, w1y - w0y, w1z - w0z, f1x - f0x, f1y - f0y, f1z - f0z)

    # increments of the linear-in-time rate and force model
    h, c = 0.5 * t, t * t / 12.0
    ax_, ay_, az_ = (w0x + w1x) * h, (w0y + w1y) * h, (w0z + w1z) * h
    vx, vy, vz = (f0x + f1x) * h, (f0y + f1y) * h, (f0z + f1z) * h
    px = ax_ + c * (w0y * w1z - w0z * w1y)
    py = ay_ + c * (w0z * w1x - w0x * w1z)
    pz = az_ + c * (w0x * w1y - w0y * w1x)
    bx = vx + 0.5 * (ay_ * vz - az_ * vy) + c * (w0y * f1z - w0z * f1y + f0y * w1z - f0z * w1y)
    by = vy + 0.5 * (az_ * vx - ax_ * vz) + c * (w0z * f1x - w0x * f1z + f0z * w1x - f0x * w1z)
    bz = vz + 0.5 * (ax_ * vy - ay_ * vx) + c * (w0x * f1y - w0y * f1x + f0x * w1y - f0y * w1x)

    s[COUNT] += 1.0
    if s[COUNT] >= SLOW_EVERY:
        s[COUNT] = 0.0
        _refresh(s)
    alt = s[ALT]
    r_n = s[R_N] + alt
    r_e = s[R_E] + alt
    vn, ve, vd = s[VN], s[VE], s[VD]
    tan_lat = math.tan(s[LAT])
    wie_n, wie_d = s[WIE_N], s[WIE_D]
    wen_n, wen_e, wen_d = ve / r_e, -vn / r_n, -ve * tan_lat / r_e
    win_n, win_e, win_d = wie_n + wen_n, wen_e, wie_d + wen_d

    # body increment into the nav frame at the start of the interval
    qw, qx, qy, qz = s[QW], s[QX], s[QY], s[QZ]
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    dn = (1 - 2 * (yy + zz)) * bx + 2 * (xy - wz) * by + 2 * (xz + wy) * bz
    de = 2 * (xy + wz) * bx + (1 - 2 * (xx + zz)) * by + 2 * (yz - wx) * bz
    dd = 2 * (xz - wy) * bx + 2 * (yz + wx) * by + (1 - 2 * (xx + yy)) * bz
    # the nav frame turns by w_in T over the interval: take the increment at mid-rotation
    dn, de, dd = (dn - h * (win_e * dd - win_d * de), de - h * (win_d * dn - win_n * dd),
                  dd - h * (win_n * de - win_e * dn))
    s[DTH_B_SUM] += ax_
    s[DTH_B_SUM + 1] += ay_
    s[DTH_B_SUM + 2] += az_
    s[DV_B_SUM] += vx
    s[DV_B_SUM + 1] += vy
    s[DV_B_SUM + 2] += vz
    s[DV_N_SUM] += dn
    s[DV_N_SUM + 1] += de
    s[DV_N_SUM + 2] += dd
    s[DT_SUM] += t
    s[W2_SUM] += (w1x * w1x + w1y * w1y + w1z * w1z) * t
    s[F2_SUM] += (f1x * f1x + f1y * f1y + f1z * f1z) * t
    # Coriolis and transport: (2 w_ie + w_en) x v
    cn, ce, cd = 2 * wie_n + wen_n, wen_e, 2 * wie_d + wen_d
    vn1 = vn + dn - (ce * vd - cd * ve) * t
    ve1 = ve + de - (cd * vn - cn * vd) * t
    vd1 = vd + dd - (cn * ve - ce * vn) * t + s[GRAV] * t
    s[VN], s[VE], s[VD] = vn1, ve1, vd1

    s[LAT] += h * (vn + vn1) / r_n
    s[LON] += h * (ve + ve1) / (r_e * math.cos(s[LAT]))
    s[ALT] -= h * (vd + vd1)

    # attitude: body rotation on the right, nav-frame rotation on the left
    a2 = px * px + py * py + pz * pz
    if a2 < 1e-12:
        rw, rs = 1.0 - a2 / 8.0, 0.5 - a2 / 48.0
    else:
        a = math.sqrt(a2)
        rw, rs = math.cos(0.5 * a), math.sin(0.5 * a) / a
    rx, ry, rz = rs * px, rs * py, rs * pz
    # rotation.quat_product written out: this kernel runs per IMU sample in nopython mode, where
    # a call to the Python helper would not compile
    q1w = qw * rw - qx * rx - qy * ry - qz * rz
    q1x = qw * rx + qx * rw + qy * rz - qz * ry
    q1y = qw * ry - qx * rz + qy * rw + qz * rx
    q1z = qw * rz + qx * ry - qy * rx + qz * rw
    # nav rotation by -w_in T: small, first order is exact to 1e-15 at these rates
    nx, ny, nz = -h * win_n, -h * win_e, -h * win_d
    q2w = q1w - nx * q1x - ny * q1y - nz * q1z
    q2x = nx * q1w + q1x + ny * q1z - nz * q1y
    q2y = ny * q1w + q1y + nz * q1x - nx * q1z
    q2z = nz * q1w + q1z + nx * q1y - ny * q1x
    k = 1.0 / math.sqrt(q2w * q2w + q2x * q2x + q2y * q2y + q2z * q2z)
    s[QW], s[QX], s[QY], s[QZ] = q2w * k, q2x * k, q2y * k, q2z * k
    return t


@njit(cache=True, inline="always")
def _curvature(s, t, dwx, dwy, dwz, dfx, dfy, dfz):
    """Add this interval's curvature to the sums: ``t`` times the change of the sample-to-sample
    change (a second difference), squared, per body axis. Between samples the rate and force are
    taken as linear; over an interval where they bend by a second difference ``d2`` (a quadratic
    through three samples) that misses ``t d2 / 12`` of the increment, which is the noise
    error_models adds for it. Point samples at 25 Hz in turbulence bend most between samples."""
    d = (dwx, dwy, dwz, dfx, dfy, dfz)  # (D_F follows D_W, and CURV_F CURV_W)
    if s[HAVE_D] != 0.0:
        for c in range(6):
            e = (d[c] - s[D_W + c]) * t
            s[CURV_W + c] += e * e
    for c in range(6):
        s[D_W + c] = d[c]
    s[HAVE_D] = 1.0


@njit(cache=True)
def _step1(s, prev_us, time_us, gx, gy, gz, ax, ay, az):
    return _step(s, (time_us - prev_us) * 1e-6, gx, gy, gz, ax, ay, az)


# the layout of integrate's ``limits``
LIM_RATE, LIM_FORCE, LIM_GAP, LIM_DUE, LIM_RATE_STEP, LIM_FORCE_STEP = 0, 1, 2, 3, 4, 5
LIM_LAST = 6  # 6 floats: the last ordinary sample's rate and force (NaN: none to compare with)
LIM_HELD = 12  # 6 floats: a sample dropped as a spike, which the next may confirm
LIM_HAVE_HELD = 18  # 1.0 while LIM_HELD holds one
# the largest step of the rate and of the force between two samples taken, times their interval
# (rad, m/s; the infinity norm), since the caller last set them to 0: what a rate or force the
# sampling cannot resolve (an impact, a flip) may have put into the attitude and velocity
LIM_JOLT_ATT, LIM_JOLT_VEL = 19, 20
N_LIM = 21


def run_limits(imu) -> np.ndarray:
    """The limits array of :func:`integrate` for the ``filter.imu`` settings ``imu``: rate,
    force, the longest gap (µs), (per call) the next stop, the largest steps, no last sample
    and none held yet."""
    lim = np.full(N_LIM, math.nan)
    lim[:6] = (imu.max_rate_rad_s, imu.max_accel_m_s2, int(round(imu.max_gap_s * 1e6)), 0.0, imu.max_rate_step_rad_s,
               imu.max_accel_step_m_s2)
    lim[LIM_HAVE_HELD] = 0.0
    lim[LIM_JOLT_ATT] = lim[LIM_JOLT_VEL] = 0.0
    return lim


# why integrate stopped at the sample it returns (the caller acts on it; nothing checks again)
RUN_END = 0  # ``stop`` reached
RUN_DUE = 1  # the last sample taken is at or after limits[LIM_DUE]: the navigator's steps are due
RUN_NOT_FINITE = 2  # a rate or force is NaN or infinite: dropped
RUN_RANGE = 3  # a rate or force at or beyond its limit: dropped
RUN_BACKWARD = 4  # time not after the previous sample's
RUN_GAP = 5  # a longer step than limits[LIM_GAP] (after it any rate and force may follow: the caller's to take)
RUN_SPIKE = 6  # further from the last ordinary sample than the steps allow, not confirmed by the one held


@njit(cache=True)
def _within(limits, at, gx, gy, gz, ax, ay, az):
    """Rate and force each within the steps of the six floats at ``limits[at:]`` (NaN: no limit)."""
    gs, fs = limits[LIM_RATE_STEP], limits[LIM_FORCE_STEP]
    return not (abs(gx - limits[at]) > gs or abs(gy - limits[at + 1]) > gs or abs(gz - limits[at + 2]) > gs
                or abs(ax - limits[at + 3]) > fs or abs(ay - limits[at + 4]) > fs or abs(az - limits[at + 5]) > fs)


@njit(cache=True, inline="always")
def _take(s, prev_us, ins_us, t, gx, gy, gz, ax, ay, az, limits, step):
    """The rules for one sample (:func:`integrate`); RUN_END when it is taken."""
    gm, am = limits[LIM_RATE], limits[LIM_FORCE]
    # one chained comparison per component also fails NaN (every comparison is False)
    if not (-gm < gx < gm and -gm < gy < gm and -gm < gz < gm
            and -am < ax < am and -am < ay < am and -am < az < am):
        if (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz) and math.isfinite(ax)
                and math.isfinite(ay) and math.isfinite(az)):
            return RUN_RANGE
        return RUN_NOT_FINITE
    dt = t - prev_us
    if dt <= 0:
        return RUN_BACKWARD
    if dt > limits[LIM_GAP]:
        return RUN_GAP
    # (a comparison with NaN, no last sample, is False: no step to judge)
    if _within(limits, LIM_LAST, gx, gy, gz, ax, ay, az):
        limits[LIM_HAVE_HELD] = 0.0
    elif limits[LIM_HAVE_HELD] != 0.0 and _within(limits, LIM_HELD, gx, gy, gz, ax, ay, az):
        limits[LIM_HAVE_HELD] = 0.0
    else:
        return RUN_SPIKE
    if step:
        _step(s, (t - ins_us) * 1e-6, gx, gy, gz, ax, ay, az)
    L = LIM_LAST
    # (NaN, no last sample: max keeps the old value, as NaN compares False)
    dts = dt * 1e-6
    ja = max(abs(gx - limits[L]), abs(gy - limits[L + 1]), abs(gz - limits[L + 2])) * dts
    jv = max(abs(ax - limits[L + 3]), abs(ay - limits[L + 4]), abs(az - limits[L + 5])) * dts
    if ja > limits[LIM_JOLT_ATT]:
        limits[LIM_JOLT_ATT] = ja
    if jv > limits[LIM_JOLT_VEL]:
        limits[LIM_JOLT_VEL] = jv
    limits[L], limits[L + 1], limits[L + 2] = gx, gy, gz
    limits[L + 3], limits[L + 4], limits[L + 5] = ax, ay, az
    return RUN_END


@njit(cache=True)
def integrate(s, prev_us, ins_us, time_us, gyro_b, accel_b, start, stop, limits, out, step):
    """The IMU samples' one corridor: judge samples ``start``.. of a block and integrate each
    ordinary one; returns (the index of the first not taken, or ``stop``; why, ``RUN_*``).

    A live sample is a block of one (:func:`integrate_one`). The rules, in this order, each stated
    here only (in :func:`_take`):
    every rate and force component strictly inside ``limits[LIM_RATE]`` and
    ``limits[LIM_FORCE]`` (``RUN_NOT_FINITE``, ``RUN_RANGE``); a time step in
    (0, ``limits[LIM_GAP]``] us after ``prev_us``, the last sample's time (``RUN_BACKWARD``,
    ``RUN_GAP``); each component within
    ``limits[LIM_RATE_STEP]`` / ``limits[LIM_FORCE_STEP]`` of the last ordinary sample's
    (``limits[LIM_LAST:]``), or, if not, of the sample dropped just before it as a spike
    (``limits[LIM_HELD:]``: two in a row that agree are a real change), else ``RUN_SPIKE``
    (the caller holds it, to judge the next by). Nothing is changed for the sample a run
    stops at but what its reason says. The first sample at or after ``limits[LIM_DUE]`` us
    (the next covariance step or GPS timeout) is taken and ends the run (``RUN_DUE``): the
    navigator's steps due then come before its output. With ``step`` the INS state ``s`` is
    integrated (from ``ins_us``, the state's time, then from sample to sample) and row ``i`` of
    ``out`` gets the state after sample ``i`` (``OUT_COLS``); without (before alignment),
    samples are only judged.
    """
    due = limits[LIM_DUE]
    i = start
    while i < stop:
        t = time_us[i]
        why = _take(s, prev_us, ins_us, t, gyro_b[i, 0], gyro_b[i, 1], gyro_b[i, 2], accel_b[i, 0], accel_b[i, 1],
                    accel_b[i, 2], limits, step)
        if why != RUN_END:
            return i, why
        if step:
            out[i, :10] = s[:10]
            out[i, 10] = s[R_N]
            out[i, 11] = s[R_E]
        prev_us = ins_us = t
        i += 1
        if t >= due:
            return i, RUN_DUE
    return i, RUN_END


@njit(cache=True)
def integrate_one(s, prev_us, ins_us, t, gx, gy, gz, ax, ay, az, limits, step):
    """:func:`integrate` for a block of one sample given as numbers (a live sample: no arrays to
    fill, no due time): RUN_END when it was taken, else why not."""
    return _take(s, prev_us, ins_us, t, gx, gy, gz, ax, ay, az, limits, step)


ZERO3 = np.zeros(3)  # no scale-factor error: :func:`correct`'s ``accel_scale``, ``gyro_scale`` where none is estimated


@njit(cache=True)
def correct(s, d, accel_scale, gyro_scale):
    """Take estimated errors out of the state, in place (the feedback scheme's reset).

    ``d``: position error (NED, m), velocity error (m/s), attitude error (rad, nav frame:
    C(ins) = (I - [phi x]) C(true)), accelerometer and gyro bias not yet corrected, 15 floats;
    ``accel_scale``, ``gyro_scale``: scale-factor errors, the gains become gain * (1 - k).
    Returns the (lat, lon, alt) taken out.
    """
    alt = s[ALT]
    dlat = d[0] / (s[R_N] + alt)
    dlon = d[1] / ((s[R_E] + alt) * math.cos(s[LAT]))
    dalt = -d[2]
    s[LAT] -= dlat
    s[LON] -= dlon
    s[ALT] -= dalt
    s[VN] -= d[3]
    s[VE] -= d[4]
    s[VD] -= d[5]
    # C(true) = (I + [phi x]) C(ins): q <- q(phi) * q, first order (phi is small after every fix)
    px, py, pz = 0.5 * d[6], 0.5 * d[7], 0.5 * d[8]
    qw, qx, qy, qz = s[QW], s[QX], s[QY], s[QZ]
    qw, qx, qy, qz = (qw - px * qx - py * qy - pz * qz, qx + px * qw + py * qz - pz * qy,
                      qy - px * qz + py * qw + pz * qx, qz + px * qy - py * qx + pz * qw)
    k = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    s[QW], s[QX], s[QY], s[QZ] = qw * k, qx * k, qy * k, qz * k
    for i in range(3):
        s[ACCEL_BIAS + i] += d[9 + i]
        s[GYRO_BIAS + i] += d[12 + i]
        s[ACCEL_GAIN + i] *= 1.0 - accel_scale[i]
        s[GYRO_GAIN + i] *= 1.0 - gyro_scale[i]
    return dlat, dlon, dalt


class Strapdown:
    """The INS state (one float64 array, indices above) and its integration step.

    Parameters
    ----------
    time_us : int
        Time of the state.
    lat, lon, alt : float
        Geodetic position, rad, rad, m.
    vel_n : sequence of 3 floats
        NED velocity, m/s.
    quat_nb : sequence of 4 floats
        Attitude, body to nav, (w, x, y, z).
    sphere : float
        The Earth's radius where it is a sphere, m; 0 (the default): the WGS-84 ellipsoid.

    Attributes
    ----------
    s : numpy.ndarray
        The state, ``N_STATE`` floats; the properties read and write it as Python floats.
    """

    __slots__ = ("time_us", "s")

    def __init__(self, time_us: int, lat: float, lon: float, alt: float, vel_n, quat_nb, sphere: float = 0.0):
        self.time_us = int(time_us)
        s = self.s = np.zeros(N_STATE)
        s[SPHERE] = sphere
        s[LAT], s[LON], s[ALT] = lat, lon, alt
        s[VN:VD + 1] = [float(v) for v in vel_n]
        s[QW:QZ + 1] = [float(v) for v in quat_nb]
        s[GYRO_GAIN:GYRO_GAIN + 3] = 1.0
        s[ACCEL_GAIN:ACCEL_GAIN + 3] = 1.0
        self.refresh_earth()

    def refresh_earth(self) -> None:
        """Recompute radii of curvature, normal gravity and Earth rate at the current position."""
        _refresh(self.s)

    @property
    def gravity(self) -> float:
        return self.s.item(GRAV)

    @property
    def sphere(self) -> float:
        """The Earth's radius where it is taken as a sphere, m (0: the WGS-84 ellipsoid)."""
        return self.s.item(SPHERE)

    @sphere.setter
    def sphere(self, radius_m: float) -> None:
        """Take the Earth as a sphere of ``radius_m`` from now on (0: the ellipsoid)."""
        self.s[SPHERE] = radius_m
        self.refresh_earth()

    @property
    def radii(self) -> tuple[float, float]:
        return self.s.item(R_N), self.s.item(R_E)

    def forget_bends(self) -> None:
        """Count no curvature until two more intervals have passed (across a bridged gap, whose
        own noise is the bridge's)."""
        self.s[HAVE_D] = 0.0

    def restart(self, time_us: int) -> None:
        """Forget the previous sample: the next one starts a new interval (after a gap)."""
        self.s[HAVE0] = self.s[HAVE_D] = 0.0
        self.time_us = int(time_us)

    def step(self, time_us: int, gyro_b, accel_b) -> float:
        """Integrate from the previous sample to this one.

        Parameters
        ----------
        time_us : int
            Sample time; must be later than the previous one (the caller checks).
        gyro_b, accel_b : sequence of 3 floats
            Measured rate (rad/s) and specific force (m/s^2), body frame.

        Returns
        -------
        float
            The interval integrated, s (0 for the first sample after a restart).
        """
        t = _step1(self.s, self.time_us, time_us, gyro_b[0], gyro_b[1], gyro_b[2],
                   accel_b[0], accel_b[1], accel_b[2])
        self.time_us = time_us
        return t

    def take_force(self) -> tuple[tuple[float, float, float], float]:
        """Mean nav-frame specific force (m/s^2) since the last call, and the time it covers."""
        s = self.s
        n, e, d, t = s[DV_N_SUM:DT_SUM + 1].tolist()
        out = (n / t, e / t, d / t) if t > 0.0 else (0.0, 0.0, -s.item(GRAV))
        s[DV_N_SUM:DT_SUM + 1] = 0.0
        return out, t

    def motion(self) -> tuple[float, tuple, tuple, float, float]:
        """Since the last covariance step: the time covered, the mean body rate and force, and
        the mean of their squared norms (rad^2/s^2, m^2/s^4), for a stillness detector. The
        squared norms restart here; the means are the covariance step's to take."""
        s = self.s
        a0, a1, a2, v0, v1, v2 = s[DTH_B_SUM:DV_B_SUM + 3].tolist()
        t = s.item(DT_SUM)
        w2, f2 = s.item(W2_SUM), s.item(F2_SUM)
        s[W2_SUM] = s[F2_SUM] = 0.0
        if t <= 0.0:
            return 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0
        return t, (a0 / t, a1 / t, a2 / t), (v0 / t, v1 / t, v2 / t), w2 / t, f2 / t

    def take_body_means(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Mean body rate (rad/s) and specific force (m/s^2) over the last ``t`` seconds of steps."""
        s = self.s
        a0, a1, a2, v0, v1, v2 = s[DTH_B_SUM:DV_B_SUM + 3].tolist()
        s[DTH_B_SUM:DV_B_SUM + 3] = 0.0
        if t <= 0.0:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        return (a0 / t, a1 / t, a2 / t), (v0 / t, v1 / t, v2 / t)

    def nav_state(self) -> list[float]:
        """lat, lon, alt, vn, ve, vd, qw, qx, qy, qz, R_N, R_E: a row as :func:`integrate` writes."""
        s = self.s
        return s[:10].tolist() + [s.item(R_N), s.item(R_E)]

    @property
    def quat_nb(self) -> tuple[float, float, float, float]:
        return tuple(self.s[QW:QZ + 1].tolist())

    @property
    def vel_n(self) -> tuple[float, float, float]:
        return tuple(self.s[VN:VD + 1].tolist())

    def mat_nb(self):
        """Body-to-nav DCM as a numpy array (for the error model, at the covariance rate)."""
        return quat_to_dcm(self.quat_nb)


def _scalar(index: int, doc: str) -> property:
    def get(self) -> float:
        return self.s.item(index)

    def set(self, value: float) -> None:
        self.s[index] = value

    return property(get, set, doc=doc)


def _triple(index: int, doc: str) -> property:
    # a tuple, not a view: a caller cannot change the state by accident through it
    def get(self) -> tuple[float, float, float]:
        return tuple(self.s[index:index + 3].tolist())

    def set(self, value) -> None:
        self.s[index:index + 3] = [float(v) for v in value]

    return property(get, set, doc=doc)


for _name, _i, _doc in (("lat", LAT, "rad"), ("lon", LON, "rad"), ("alt", ALT, "m above the ellipsoid"),
                        ("vn", VN, "m/s"), ("ve", VE, "m/s"), ("vd", VD, "m/s"), ("qw", QW, ""), ("qx", QX, ""),
                        ("qy", QY, ""), ("qz", QZ, "")):
    setattr(Strapdown, _name, _scalar(_i, _doc))
for _name, _i, _doc in (("gyro_bias_b", GYRO_BIAS, "rad/s, subtracted from every sample"),
                        ("accel_bias_b", ACCEL_BIAS, "m/s^2, subtracted from every sample"),
                        ("gyro_gain_b", GYRO_GAIN, "1 - gyro scale-factor correction"),
                        ("accel_gain_b", ACCEL_GAIN, "1 - accelerometer scale-factor correction")):
    setattr(Strapdown, _name, _triple(_i, _doc))
