"""INS error models: the state, its dynamics F, noise Q and how it maps onto the INS.

Every model maps its state onto one common error vector (the ``full`` layout,
named once in :mod:`navsvc.state_layout`) through ``to_full``, so the filter
applies corrections, builds measurements and reports covariances the same way
for every model: the full model is the layout and its tail, the paper's a view.

Error definitions (INS minus truth), ``full`` layout, 15 states:

    POS  dp   NED position error, m (dlat (R_N + h), dlon (R_E + h) cos lat, -dh)
    VEL  dv   NED velocity error, m/s
    ATT  phi  attitude error, rad: C_nb(ins) = (I - [phi x]) C_nb(true), nav frame
    BA   dba  accelerometer bias not yet corrected (true bias - applied correction), m/s^2, body
    BG   dbg  gyro bias not yet corrected, rad/s, body
    (optional) accelerometer and gyro scale-factor errors (true - corrected, per axis),
    then the GNSS receiver's correlated position error (measurement states)

Dynamics (phi-angle form, after Titterton & Weston ch. 12; terms below
1e-9 per second at vehicle speeds are dropped):

    dp'  = dv
    dv'  = [f_n x] phi + C_nb dba - (2 w_ie + w_en) x dv + (0, 0, 2 g / R) dp_D
    phi' = -w_in x phi + d(w_in)/d(dv) dv + d(w_ie)/d(dp) dp - C_nb dbg
    dba' = -dba / tau_a,  dbg' = -dbg / tau_g  (first-order Gauss-Markov)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import earth
from . import strapdown as sd
from .state_layout import (ACCEL_BIAS_X, ACCEL_SCALE, ATT, ATT_D, ATT_E, ATT_N, BA, BG, DPOS_D, DPOS_N, DVEL_D,
                           DVEL_E, DVEL_N, FULL_NAMES, GPS_BIAS, GPS_LAG, GYRO_BIAS_X, GYRO_SCALE, N_FULL, P_BX, P_BY,
                           P_PHIX, P_PHIY, P_RX, P_RY, P_RZ, P_VX, P_VY, P_VZ, P_WX, P_WY, PAPER, POS, VEL)


@dataclass(frozen=True, slots=True)
class NavPoint:
    """The INS state an error model is linearised about (one covariance step)."""

    lat: float
    alt: float
    vel_n: np.ndarray  # (3,)
    mat_nb: np.ndarray  # (3, 3)
    force_n: np.ndarray  # (3,) mean specific force over the step, nav frame
    gravity: float
    force_b: np.ndarray | None = None  # (3,) mean specific force, body (for scale factors)
    rate_b: np.ndarray | None = None  # (3,) mean angular rate, body
    sphere: float = 0.0  # the Earth's radius where the INS takes it as a sphere, m (0: the WGS-84 ellipsoid)

    def earth_radii(self) -> tuple[float, float]:
        return earth.radii(self.lat, self.sphere)


@dataclass(frozen=True, slots=True)
class Noise:
    """Continuous noise and bias models shared by the error models (SI units)."""

    accel_noise: float  # velocity random walk, m/s^2/sqrt(Hz)
    gyro_noise: float  # angle random walk, rad/s/sqrt(Hz)
    accel_bias_sigma: float  # steady-state sigma of the Gauss-Markov bias, m/s^2
    accel_bias_tau_s: float
    gyro_bias_sigma: float  # rad/s
    gyro_bias_tau_s: float


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _discretise(f: np.ndarray, q_c: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Second-order transition and first-order process noise for a short step (<= 0.1 s)."""
    fdt = f * dt
    phi = fdt @ fdt
    phi *= 0.5
    phi += fdt
    phi += _EYE[f.shape[0]]
    return phi, q_c * dt


_EYE = {n: np.eye(n) for n in range(10, 28)}


@njit(cache=True)
def _fill_full(f, lat, alt, r_n, r_e, vn, ve, force_n, gravity, mat_nb, force_b, rate_b, sa, sg):
    """The variable terms of the full model's F into ``f`` (a copy of the template), with the
    Earth's radii at ``lat`` (``r_n``, ``r_e``: :func:`navsvc.earth.radii`, the INS's Earth).
    ``sa``, ``sg``: first index of the accelerometer and gyro scale-factor states, -1 if none."""
    r_n += alt
    r_e += alt
    sl, cl = math.sin(lat), math.cos(lat)
    tl = sl / cl
    # w_ie + w_en (attitude) and 2 w_ie + w_en (Coriolis), NED
    wn, we, wd = earth.RATE * cl + ve / r_e, -vn / r_n, -earth.RATE * sl - ve * tl / r_e
    cn, cd = wn + earth.RATE * cl, wd - earth.RATE * sl
    fn, fe, fd = force_n[0], force_n[1], force_n[2]
    # VEL-VEL: -[(2 w_ie + w_en) x]
    f[DVEL_N, DVEL_E], f[DVEL_N, DVEL_D], f[DVEL_E, DVEL_N] = cd, -we, -cd
    f[DVEL_E, DVEL_D], f[DVEL_D, DVEL_N], f[DVEL_D, DVEL_E] = cn, we, -cn
    # VEL-ATT: [f_n x]
    f[DVEL_N, ATT_E], f[DVEL_N, ATT_D], f[DVEL_E, ATT_N] = -fd, fe, fd
    f[DVEL_E, ATT_D], f[DVEL_D, ATT_N], f[DVEL_D, ATT_E] = -fn, -fe, fn
    f[DVEL_D, DPOS_D] = 2.0 * gravity / math.sqrt(r_n * r_e)
    # ATT-ATT: -[(w_ie + w_en) x]
    f[ATT_N, ATT_E], f[ATT_N, ATT_D], f[ATT_E, ATT_N] = wd, -we, -wd
    f[ATT_E, ATT_D], f[ATT_D, ATT_N], f[ATT_D, ATT_E] = wn, we, -wn
    # ATT-VEL: the transport rate's change with the velocity
    f[ATT_N, DVEL_E] = 1.0 / r_e
    f[ATT_E, DVEL_N] = -1.0 / r_n
    f[ATT_D, DVEL_E] = -tl / r_e
    # Earth rate seen at a latitude off by dp_N / R_N
    f[ATT_N, DPOS_N] = -earth.RATE * sl / r_n
    f[ATT_D, DPOS_N] = -earth.RATE * cl / r_n
    for i in range(3):
        for j in range(3):
            f[DVEL_N + i, ACCEL_BIAS_X + j] = mat_nb[i, j]  # VEL-BA
            f[ATT_N + i, GYRO_BIAS_X + j] = -mat_nb[i, j]  # ATT-BG
            if sa >= 0:
                f[DVEL_N + i, sa + j] = mat_nb[i, j] * force_b[j]
            if sg >= 0:
                f[ATT_N + i, sg + j] = -mat_nb[i, j] * rate_b[j]


@njit(cache=True)
def _full_propagate(s, template, q_c, sa, sg, x, P, work):
    dt = s[sd.DT_SUM]
    if dt <= 0.0:
        s[sd.DTH_B_SUM:sd.DT_SUM + 1] = 0.0
        return False
    # the means over the step: nav-frame force, body rate and body force
    force_n = s[sd.DV_N_SUM:sd.DV_N_SUM + 3] / dt
    rate_b = s[sd.DTH_B_SUM:sd.DTH_B_SUM + 3] / dt
    force_b = s[sd.DV_B_SUM:sd.DV_B_SUM + 3] / dt
    s[sd.DTH_B_SUM:sd.DT_SUM + 1] = 0.0
    w, qx, qy, qz = s[sd.QW], s[sd.QX], s[sd.QY], s[sd.QZ]
    m = np.empty((3, 3))
    m[0, 0], m[0, 1], m[0, 2] = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)
    m[1, 0], m[1, 1], m[1, 2] = 2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)
    m[2, 0], m[2, 1], m[2, 2] = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
    f, phi, tmp = work[0], work[1], work[2]
    f[:, :] = template
    r_n, r_e = earth.radii_jit(s[sd.LAT], s[sd.SPHERE])
    _fill_full(f, s[sd.LAT], s[sd.ALT], r_n, r_e, s[sd.VN], s[sd.VE], force_n, s[sd.GRAV], m, force_b, rate_b, sa, sg)
    n = f.shape[0]
    # Phi = I + F dt + (F dt)^2 / 2. F and Phi are sparse: each product sums over the nonzero
    # columns of a row only (in increasing order, as a dense loop skipping zeros would).
    cols = np.empty((n, n), np.int64)
    count = np.empty(n, np.int64)
    for i in range(n):
        c = 0
        for k in range(n):
            phi[i, k] = f[i, k] * dt
            if phi[i, k] != 0.0:
                cols[i, c] = k
                c += 1
        count[i] = c
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for c in range(count[i]):
                k = cols[i, c]
                acc += phi[i, k] * f[k, j]
            tmp[i, j] = acc * dt
    for i in range(n):
        c = 0
        for j in range(n):
            phi[i, j] += 0.5 * tmp[i, j]
            if i == j:
                phi[i, i] += 1.0
            if phi[i, j] != 0.0:
                cols[i, c] = j
                c += 1
        count[i] = c
    xn = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for c in range(count[i]):
            k = cols[i, c]
            acc += phi[i, k] * x[k]
        xn[i] = acc
    x[:] = xn
    # P <- Phi P Phi^T + Q dt
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for c in range(count[i]):
                k = cols[i, c]
                acc += phi[i, k] * P[k, j]
            tmp[i, j] = acc
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for c in range(count[j]):
                k = cols[j, c]
                acc += tmp[i, k] * phi[j, k]
            P[i, j] = P[j, i] = acc + q_c[i, j] * dt
    add_sampling_noise(s, m, P, 3, 6)
    return True


@njit(cache=True)
def add_sampling_noise(s, m, P, vel, att):
    """Add to ``P`` (velocity block at ``vel``, attitude at ``att``) what the INS's
    linear-in-time sample model missed since the last covariance step, and restart the sums.

    Point samples (MAVLink's RAW_IMU, HIGHRES_IMU; ArduPilot's logged IMU at 25 Hz) do not hold
    the motion between them. Over an interval of ``T`` where three samples bend by a second
    difference ``d2``, the increment the linear model integrates is off by ``T d2 / 12`` (exact
    for a quadratic), a velocity or an angle. The strapdown sums ``(T d2)^2`` per body axis
    (``strapdown.CURV_F``, ``CURV_W``); divided by 144 and turned into the nav frame by ``m``
    (body to nav), they are the step's noise. In smooth flight at 25 Hz, or at 400 Hz, it is
    far below the sensors' white noise; in turbulence at 25 Hz (ArduPilot SITL's SIM_WIND_TURB)
    the white noise was 50 times short of what the fixes showed."""
    k = 1.0 / 144.0
    for i in range(3):
        for j in range(3):
            qv = 0.0
            qa = 0.0
            for c in range(3):
                mm = m[i, c] * m[j, c]
                qv += mm * s[sd.CURV_F + c]
                qa += mm * s[sd.CURV_W + c]
            P[vel + i, vel + j] += k * qv
            P[att + i, att + j] += k * qa
    for c in range(3):
        s[sd.CURV_F + c] = 0.0
        s[sd.CURV_W + c] = 0.0


# the IMU's share of the full model's Q (velocity and angle random walk, the biases' instability)
_IMU_Q = slice(VEL.start, BG.stop)


def _in_imu_q(part: slice) -> slice:
    """Where a part of the layout lies in the IMU's share of Q."""
    return slice(part.start - _IMU_Q.start, part.stop - _IMU_Q.start)


class FullModel:
    """The 3-D error model: position, velocity, attitude incl. heading, accelerometer and gyro biases
    (15 states), plus, when ``gps_bias`` is given, the GNSS position error's slowly varying part.

    A receiver's position error is mostly correlated over tens of seconds (the
    ionosphere, multipath geometry), not white: fused as white, 5 Hz fixes would
    shrink P far below the real error. Three first-order Gauss-Markov states
    (``gps_bias = (sigma_h, sigma_v, tau_s)``) carry that part, so the reported
    sigma stays honest (NEES) and an outage does not inherit a false confidence.
    They are measurement states: ``to_full`` maps them to nothing, and the
    feedback scheme never resets them into the INS (``ins_idx``).

    ``lag = (sigma_s, walk)`` appends one more measurement state: the error of the fixes'
    latency in use (s, true minus used; 1-sigma ``sigma_s`` at the start, a random walk of
    ``walk`` s/sqrt(s)), whose ``H`` is the INS's velocity and acceleration at the fix's time.
    """

    name = "full"

    def __init__(self, noise: Noise, gps_bias: tuple[float, float, float] | None = None,
                 scale_sigma: tuple[float, float] = (0.0, 0.0), lag: tuple[float, float] | None = None):
        self.noise = noise
        names = list(FULL_NAMES)
        self.sa_idx, self.sg_idx = [], []
        self._scale_sigma = ()
        # scale-factor errors: a 0.5 % gyro scale error turns every 180-degree turn into 16 mrad of heading
        if scale_sigma[0] > 0:
            self.sa_idx = list(range(len(names), len(names) + 3))
            names += ACCEL_SCALE
            self._scale_sigma += (scale_sigma[0],) * 3
        if scale_sigma[1] > 0:
            self.sg_idx = list(range(len(names), len(names) + 3))
            names += GYRO_SCALE
            self._scale_sigma += (scale_sigma[1],) * 3
        self.ins_idx = list(range(len(names)))
        self.gps_idx = list(range(len(names), len(names) + 3)) if gps_bias else []
        if gps_bias:
            names += GPS_BIAS
        self.lag_idx = [len(names)] if lag else []
        if lag:
            names += GPS_LAG
        n = len(names)
        self.n = n
        self.names = tuple(names)
        self.to_full = np.eye(N_FULL, n)
        self._q_c = np.zeros((n, n))
        vel, att, ba, bg = (np.arange(s.start, s.stop) for s in (VEL, ATT, BA, BG))
        self._q_c[vel, vel] = noise.accel_noise ** 2
        self._q_c[att, att] = noise.gyro_noise ** 2
        self._q_c[ba, ba] = 2.0 * noise.accel_bias_sigma ** 2 / noise.accel_bias_tau_s
        self._q_c[bg, bg] = 2.0 * noise.gyro_bias_sigma ** 2 / noise.gyro_bias_tau_s
        self._q_imu_base = self._q_c.diagonal()[_IMU_Q].copy()
        self._q_k = 1.0
        self._template = np.zeros((n, n))
        self._template[POS, VEL] = np.eye(3)
        self._template[ba, ba] = -1.0 / noise.accel_bias_tau_s
        self._template[bg, bg] = -1.0 / noise.gyro_bias_tau_s
        self._sa = self.sa_idx[0] if self.sa_idx else -1
        self._sg = self.sg_idx[0] if self.sg_idx else -1
        self._work = np.zeros((3, n, n))  # F, Phi and Phi P for the kernel
        self._gps_sigma = ()
        if gps_bias:
            sig_h, sig_v, tau = gps_bias
            self._gps_sigma = (sig_h, sig_h, sig_v)
            for i, sig in zip(self.gps_idx, self._gps_sigma):
                self._template[i, i] = -1.0 / tau
                self._q_c[i, i] = 2.0 * sig * sig / tau
        self._lag_sigma = ()
        if lag:
            self._lag_sigma = (lag[0],)
            self._q_c[self.lag_idx[0], self.lag_idx[0]] = lag[1] ** 2

    def raise_white_noise(self, accel_noise: float, gyro_noise: float) -> None:
        """The velocity and angle random walks at least these (a noise measured at rest); the
        adaptive scale applies on top."""
        base = self._q_imu_base
        vel, att = _in_imu_q(VEL), _in_imu_q(ATT)
        base[vel] = np.maximum(base[vel], accel_noise ** 2)
        base[att] = np.maximum(base[att], gyro_noise ** 2)
        self.scale_imu_noise(self._q_k)

    def scale_imu_noise(self, k: float) -> None:
        """Scale the IMU's share of Q (velocity and angle random walk, bias instability; not the
        receiver's) by ``k`` against the configured one: the adaptive process noise."""
        self._q_k = k
        d = self._q_imu_base * k
        i = np.arange(_IMU_Q.start, _IMU_Q.stop)
        self._q_c[i, i] = d

    def jacobian(self, p: NavPoint) -> np.ndarray:
        """F, the continuous-time error dynamics at ``p``."""
        f = self._template.copy()
        zero = np.zeros(3)
        r_n, r_e = p.earth_radii()
        _fill_full(f, p.lat, p.alt, r_n, r_e, p.vel_n[0], p.vel_n[1], np.asarray(p.force_n, dtype=float), p.gravity,
                   np.asarray(p.mat_nb, dtype=float), zero if p.force_b is None else np.asarray(p.force_b, float),
                   zero if p.rate_b is None else np.asarray(p.rate_b, float), self._sa, self._sg)
        return f

    def propagate(self, ins_s: np.ndarray, x: np.ndarray, P: np.ndarray) -> bool:
        """One covariance step about the INS state array ``ins_s`` (:mod:`navsvc.strapdown`)
        over the time its increment sums cover, in place: ``x <- Phi x``, ``P <- Phi P Phi^T + Qd``,
        with the sums reset. The same F as :meth:`jacobian` and the same Phi and Qd as
        :meth:`transition`, in one kernel call. False (nothing done) if no time has passed.
        """
        return _full_propagate(ins_s, self._template, self._q_c, self._sa, self._sg, x, P, self._work)

    def last_phi(self) -> np.ndarray:
        """The transition of the last :meth:`propagate` (a view, valid until the next one)."""
        return self._work[1]

    def transition(self, p: NavPoint, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Qd) over ``dt`` seconds about ``p``."""
        return _discretise(self.jacobian(p), self._q_c, dt)

    def initial_covariance(self, pos_sigma, vel_sigma, att_sigma, accel_bias_sigma, gyro_bias_sigma) -> np.ndarray:
        """Diagonal P0 from 1-sigma vectors (3 each) in the full layout (GNSS error states at their sigma)."""
        d = np.concatenate([pos_sigma, vel_sigma, att_sigma, accel_bias_sigma, gyro_bias_sigma, self._scale_sigma,
                            self._gps_sigma, self._lag_sigma])
        return np.diag(np.asarray(d, dtype=float) ** 2)


# The paper's model: one block per horizontal channel (x = north, y = east), then the simple
# vertical channel; its state is a view of the layout (state_layout.PAPER, P_* its places).
PAPER_NAMES = PAPER.names


class PaperModel:
    """Stancic's simplified 2-D strapdown error model, equations (1)-(5) as published.

    Ten states, five per horizontal channel (x north, y east): position error dR,
    velocity error dV, tilt Phi, first-order Gauss-Markov gyro drift w (body x, y),
    constant accelerometer bias B (body x, y), coupled through the heading psi::

        dRx' = dVx                         dRy' = dVy
        dVx' = -g Phi_y + Bx cos psi + By sin psi
        dVy' = +g Phi_x + By cos psi - Bx sin psi
        Phi_y' = +dVx / R_E - wx sin psi + wy cos psi
        Phi_x' = -dVy / R_E + wy sin psi + wx cos psi
        w' = -beta w + A sqrt(2 beta) W(t)          B' = 0

    The paper's psi turns the other way from our yaw (its equations rotate body
    to nav by -psi): psi = -yaw. With that, its tilts are the negatives of our
    phi-angle errors (Phi_x = -phi_N, Phi_y = -phi_E), which the view (``to_full``) encodes.
    There is no heading error and no vertical gyro drift: that is the model.

    Vertical channel (the paper is 2-D): two extra decoupled states dRz, dVz
    (down position and velocity error, dRz' = dVz, dVz' = accelerometer noise),
    so the filter is the paper's 10-state LKF plus an independent 2-state
    vertical filter; the block-diagonal F and Q keep the two exactly separate.
    """

    name = "paper"
    n = PAPER.n
    names = PAPER_NAMES
    gps_idx: list = []  # the paper's DGPS error is white
    lag_idx: list = []  # and its fixes' times are as told
    sa_idx: list = []  # nor does it model scale factors
    sg_idx: list = []
    ins_idx = list(range(PAPER.n))

    def __init__(self, noise: Noise, drift_beta: float, drift_sigma: float):
        self.noise = noise
        self.beta = drift_beta
        self.drift_sigma = drift_sigma  # the paper's A
        self.to_full = PAPER.to_full()
        q = np.zeros((self.n, self.n))
        q[P_VX, P_VX] = q[P_VY, P_VY] = q[P_VZ, P_VZ] = noise.accel_noise ** 2
        q[P_PHIX, P_PHIX] = q[P_PHIY, P_PHIY] = noise.gyro_noise ** 2
        q[P_WX, P_WX] = q[P_WY, P_WY] = drift_sigma ** 2 * 2.0 * drift_beta
        # B' = 0 exactly in the paper; a whisper of noise keeps P from collapsing numerically
        q[P_BX, P_BX] = q[P_BY, P_BY] = (1e-3 * noise.accel_bias_sigma) ** 2 / noise.accel_bias_tau_s
        self._q_c = q

    def jacobian(self, p: NavPoint) -> np.ndarray:
        r_n, r_e = p.earth_radii()
        radius = math.sqrt(r_n * r_e) + p.alt
        yaw = math.atan2(p.mat_nb[1, 0], p.mat_nb[0, 0])
        psi = -yaw
        c, s, g = math.cos(psi), math.sin(psi), p.gravity
        f = np.zeros((self.n, self.n))
        f[P_RX, P_VX] = 1.0
        f[P_VX, P_PHIY] = -g
        f[P_VX, P_BX] = c
        f[P_VX, P_BY] = s
        f[P_PHIY, P_VX] = 1.0 / radius
        f[P_PHIY, P_WX] = -s
        f[P_PHIY, P_WY] = c
        f[P_RY, P_VY] = 1.0
        f[P_VY, P_PHIX] = g
        f[P_VY, P_BY] = c
        f[P_VY, P_BX] = -s
        f[P_PHIX, P_VY] = -1.0 / radius
        f[P_PHIX, P_WY] = s
        f[P_PHIX, P_WX] = c
        f[P_WX, P_WX] = f[P_WY, P_WY] = -self.beta
        f[P_RZ, P_VZ] = 1.0
        return f

    def transition(self, p: NavPoint, dt: float) -> tuple[np.ndarray, np.ndarray]:
        return _discretise(self.jacobian(p), self._q_c, dt)

    def initial_covariance(self, pos_sigma, vel_sigma, att_sigma, accel_bias_sigma, gyro_bias_sigma) -> np.ndarray:
        d = np.zeros(self.n)
        d[[P_RX, P_RY, P_RZ]] = pos_sigma
        d[[P_VX, P_VY, P_VZ]] = vel_sigma
        d[P_PHIX], d[P_PHIY] = att_sigma[0], att_sigma[1]
        d[P_WX], d[P_WY] = gyro_bias_sigma[0], gyro_bias_sigma[1]
        d[P_BX], d[P_BY] = accel_bias_sigma[0], accel_bias_sigma[1]
        return np.diag(d ** 2)
