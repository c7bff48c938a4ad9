"""Truth trajectories: position, velocity, attitude, angular rate and specific force.

A trajectory is a *motion program*: a list of segments, each holding constant
commands (along-track acceleration, course rate, vertical acceleration, body yaw
rate) for a duration. Commands change through a raised-cosine blend of width
``smooth_s`` centred on each segment boundary (a convolution of the step, so the
integrals -- speed, course, distance -- come out as if the change were
instantaneous). Speed, course and vertical velocity are integrated on the
sample grid; the attitude follows from the vehicle's kind (flat, coordinated
turn, multirotor thrust vector). Body rates come from the Euler rates: the
commanded yaw rate, the analytic derivative of the bank and flight-path laws
(coordinated turn), or, for the thrust vector, second-order central
differences, consistent with a trapezoidal integration (they telescope).

The geodetic position is integrated on WGS-84 from the NED velocity, and the
IMU truth is what an ideal strapdown IMU at the reference point measures:

    gyro_b  = C_bn (w_ie_n + w_en_n) + w_nb_b                 (inertial rate)
    accel_b = C_bn (dv_n/dt + (2 w_ie_n + w_en_n) x v_n - g_n)  (specific force)

with ``g_n = (0, 0, navsvc.earth.gravity(lat, alt))``, so that a correct
WGS-84 NED mechanisation reproduces the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navsvc import earth
from navsvc.config import param

G0 = 9.80665  # standard gravity, m/s^2
KINDS = ("paper", "survey", "multirotor", "drive")  # the motion programs

# Per-kind defaults: a scenario file names a kind and overrides what it wants.
KIND_DEFAULTS: dict[str, dict] = {
    "paper": {"duration_s": 25.8, "speed_m_s": 61.2, "accel_m_s2": -0.63, "turn_start_s": 2.8,
              "turn_duration_s": 10.6, "turn_deg": -270.0, "smooth_s": 0.0, "altitude_m": 0.0},
    "survey": {"duration_s": 600.0, "speed_m_s": 20.0, "altitude_m": 100.0, "leg_length_m": 500.0,
               "turn_radius_m": 80.0, "smooth_s": 2.0},
    "multirotor": {"duration_s": 480.0, "speed_m_s": 8.0, "altitude_m": 30.0, "leg_length_m": 150.0,
                   "accel_m_s2": 1.5, "smooth_s": 1.0},
    "drive": {"duration_s": 600.0, "speed_m_s": 15.0, "accel_m_s2": 1.5, "turn_radius_m": 25.0,
              "smooth_s": 1.0},
}


@dataclass(frozen=True, slots=True)
class TrajectoryConfig:
    """Where and how the vehicle moves. Fields a kind does not use are ignored (see README)."""

    kind: str = param("survey", choices=(*KINDS, "recorded"), doc="the motion program, or a recorded trajectory")
    duration_s: float = param(600.0, unit="s", lo=0.01, hi=86400.0, doc="length of the run")
    origin_lat_deg: float = param(44.8, unit="deg", lo=-85.0, hi=85.0)
    origin_lon_deg: float = param(20.4, unit="deg", lo=-180.0, hi=180.0)
    origin_alt_m: float = param(500.0, unit="m", lo=-500.0, hi=10000.0, doc="ellipsoidal height")
    heading_deg: float = param(0.0, unit="deg", lo=-360.0, hi=360.0, doc="initial course")
    speed_m_s: float = param(20.0, unit="m/s", lo=0.0, hi=300.0, doc="cruise (or initial) speed")
    altitude_m: float = param(100.0, unit="m", lo=0.0, hi=5000.0, doc="flight height above the origin")
    accel_m_s2: float = param(0.0, unit="m/s^2", lo=-10.0, hi=10.0,
                              doc="paper: constant along-track acceleration; others: speed-change rate")
    leg_length_m: float = param(500.0, unit="m", lo=1.0, hi=100000.0)
    turn_radius_m: float = param(80.0, unit="m", lo=1.0, hi=100000.0)
    turn_start_s: float = param(2.8, unit="s", lo=0.0, hi=86400.0, doc="paper: start of the turn")
    turn_duration_s: float = param(10.6, unit="s", lo=0.0, hi=86400.0, doc="paper: length of the turn")
    turn_deg: float = param(-270.0, unit="deg", lo=-3600.0, hi=3600.0, doc="paper: turn angle, + right")
    smooth_s: float = param(2.0, unit="s", lo=0.0, hi=30.0,
                            doc="blend width of command changes (0: steps, paper only)")
    file: str = param("", doc="recorded: the reference to fly (sitl.recorded: an .npz of t_s, lat_deg, lon_deg, "
                              "alt_m, optionally roll_deg, pitch_deg, yaw_deg, noise_m)")


@dataclass(frozen=True, slots=True)
class Segment:
    """Constant commands over ``duration_s``.

    ``course`` (if set) jumps the course half a blend width before the segment,
    where its ramps begin: only valid where the vehicle is at rest.
    """

    duration_s: float
    accel: float = 0.0  # along-track, m/s^2
    course_rate: float = 0.0  # rad/s, + right
    accel_down: float = 0.0  # m/s^2
    yaw_rate: float = 0.0  # body yaw rate, rad/s (multirotor only)
    course: float | None = None  # rad, only where the speed is zero


@dataclass(frozen=True, slots=True)
class Truth:
    """Full-precision truth on the sample grid, arrays of N rows."""

    time_us: np.ndarray  # int64
    lat: np.ndarray  # rad
    lon: np.ndarray  # rad
    alt: np.ndarray  # m, ellipsoidal
    vel_n: np.ndarray  # (N, 3) m/s
    accel_n: np.ndarray  # (N, 3) dv_n/dt, m/s^2
    euler: np.ndarray  # (N, 3) roll, pitch, yaw (yaw unwrapped), rad
    rate_nb_b: np.ndarray  # (N, 3) body rate with respect to NED, rad/s
    quat_nb: np.ndarray  # (N, 4)
    gyro_b: np.ndarray  # (N, 3) inertial rate, rad/s
    accel_b: np.ndarray  # (N, 3) specific force, m/s^2
    origin: tuple[float, float, float]  # rad, rad, m

    def __len__(self) -> int:
        return len(self.time_us)

    def mat_nb(self) -> np.ndarray:
        """(N, 3, 3) body-to-NED DCMs."""
        return euler_to_dcm(self.euler)


# --------------------------------------------------------------------------- programs

def program(cfg: TrajectoryConfig) -> tuple[list[Segment], str]:
    """The motion program of ``cfg.kind`` and its attitude mode."""
    if cfg.kind == "paper":
        return _paper(cfg), "flat"
    if cfg.kind == "survey":
        return _survey(cfg), "coordinated"
    if cfg.kind == "multirotor":
        return _multirotor(cfg), "thrust"
    return _drive(cfg), "flat"


def _paper(cfg: TrajectoryConfig) -> list[Segment]:
    # Flat (unbanked) turn: the paper's 2-D model has the turn in yaw only.
    a = cfg.accel_m_s2
    rate = math.radians(cfg.turn_deg) / cfg.turn_duration_s if cfg.turn_duration_s > 0 else 0.0
    segs = [Segment(cfg.turn_start_s, accel=a)]
    if cfg.turn_duration_s > 0:
        segs.append(Segment(cfg.turn_duration_s, accel=a, course_rate=rate))
    # every program runs a little past the end of the run, so the grid never leaves it
    segs.append(Segment(max(cfg.duration_s - cfg.turn_start_s - cfg.turn_duration_s, 0.0) + 1.0, accel=a))
    return segs


def _survey(cfg: TrajectoryConfig) -> list[Segment]:
    # Lawnmower: straight legs joined by alternating right/left 180-degree turns.
    v, r = cfg.speed_m_s, cfg.turn_radius_m
    if v <= 0:
        return [Segment(cfg.duration_s + 1.0)]
    leg_s = cfg.leg_length_m / v
    turn_s = math.pi * r / v
    segs, t, sign = [], 0.0, 1.0
    while t <= cfg.duration_s:
        segs += [Segment(leg_s), Segment(turn_s, course_rate=sign * v / r)]
        t += leg_s + turn_s
        sign = -sign
    return segs


def _climb(dh: float, rate: float, accel: float) -> list[Segment]:
    """Vertical move of ``dh`` metres (+ down) at ``rate`` m/s with ``accel`` ramps."""
    if dh == 0:
        return []
    s = math.copysign(1.0, dh)
    rate = min(rate, math.sqrt(abs(dh) * accel))
    t_a = rate / accel
    t_c = (abs(dh) - rate * t_a) / rate
    return [Segment(t_a, accel_down=s * accel), Segment(t_c), Segment(t_a, accel_down=-s * accel)]


def _leg(length: float, speed: float, accel: float, course: float | None = None) -> list[Segment]:
    """Straight move from rest to rest: accelerate, cruise, brake."""
    speed = min(speed, math.sqrt(length * accel))
    t_a = speed / accel
    t_c = (length - speed * t_a) / speed
    return [Segment(t_a, accel=accel, course=course), Segment(t_c), Segment(t_a, accel=-accel)]


def _multirotor(cfg: TrajectoryConfig) -> list[Segment]:
    w = max(cfg.smooth_s, 0.5)
    acc = cfg.accel_m_s2 if cfg.accel_m_s2 > 0 else 1.5
    yaw_rate = math.radians(45.0)
    L = cfg.leg_length_m
    segs = [Segment(30.0)]  # static on the ground
    segs += _climb(-cfg.altitude_m, 2.0, 1.0) + [Segment(max(5.0, w))]
    yaw = math.radians(cfg.heading_deg)
    pos = np.zeros(2)
    wps = [(L, 0.0), (L, L), (0.0, L), (0.0, 0.0), (L, L), (0.0, L), (L, 0.0), (0.0, 0.0)]
    for i, (n, e) in enumerate(wps):
        d = np.array([n, e]) - pos
        course = math.atan2(d[1], d[0])
        dyaw = (course - yaw + math.pi) % (2 * math.pi) - math.pi
        if abs(dyaw) > 1e-9:  # turn to face the next waypoint, in place
            t = max(abs(dyaw) / yaw_rate, w)
            segs.append(Segment(t, yaw_rate=dyaw / t))
            segs.append(Segment(w))
        yaw = course
        segs += _leg(float(np.hypot(*d)), cfg.speed_m_s, acc, course=course)
        segs.append(Segment(max(5.0, w)))  # stop and hover: longer than a blend, so the course can change at rest
        pos = np.array([n, e])
        if i == 3:  # a full yaw rotation in place, then a longer hover
            segs += [Segment(10.0, yaw_rate=2 * math.pi / 10.0), Segment(10.0)]
    segs += _climb(cfg.altitude_m, 1.0, 0.5)  # land
    t = sum(s.duration_s for s in segs)
    segs.append(Segment(max(cfg.duration_s - t, 0.0) + 1.0))  # on the ground till the end
    return segs


def _drive(cfg: TrajectoryConfig) -> list[Segment]:
    # A road-like loop: speed changes, turns of both signs at road speeds, stops.
    v, acc, r = cfg.speed_m_s, cfg.accel_m_s2 if cfg.accel_m_s2 > 0 else 1.5, cfg.turn_radius_m
    segs: list[Segment] = []
    speed = 0.0

    def to_speed(target):
        nonlocal speed
        if target != speed:
            segs.append(Segment(abs(target - speed) / acc, accel=math.copysign(acc, target - speed)))
            speed = target

    def turn(deg, at_speed):
        to_speed(at_speed)
        rate = at_speed / r
        segs.append(Segment(math.radians(abs(deg)) / rate, course_rate=math.copysign(rate, deg)))

    t_total = 0.0
    while t_total <= cfg.duration_s:
        segs.append(Segment(10.0))  # stopped (at a light)
        to_speed(v)
        segs.append(Segment(30.0))
        turn(90.0, 0.5 * v)
        to_speed(v)
        segs.append(Segment(20.0))
        turn(-30.0, 0.8 * v)
        segs.append(Segment(5.0))
        turn(30.0, 0.8 * v)
        to_speed(1.3 * v)
        segs.append(Segment(40.0))
        turn(-90.0, 0.5 * v)
        to_speed(v)
        segs.append(Segment(15.0))
        to_speed(0.0)
        t_total = sum(s.duration_s for s in segs)
    return segs


# --------------------------------------------------------------------------- generation

def generate(cfg: TrajectoryConfig, rate_hz: float, start_us: int = 0) -> Truth:
    """Truth of ``cfg``'s motion program at ``rate_hz`` over ``cfg.duration_s`` inclusive; the run
    starts at ``start_us``. (A recorded trajectory is :mod:`sitl.recorded`'s; the emitter picks.)"""
    stream = TruthStream(cfg, rate_hz, start_us)
    return stream.rows(0, len(stream))


class PieceStream:
    """Truth rows at ``rate_hz`` from ``start_us`` over ``duration_s``, asked for a piece at a
    time and in order: what :class:`TruthStream` and :class:`sitl.recorded.RecordedStream` share."""

    def __init__(self, duration_s: float, rate_hz: float, start_us: int):
        self.dt_us = round(1e6 / rate_hz)
        self.n = int(round(duration_s * 1e6)) // self.dt_us + 1
        self.start_us = start_us
        self._next = 0

    def __len__(self) -> int:
        return self.n

    def time_us(self, a: int, b: int) -> np.ndarray:
        return self.start_us + np.arange(a, b, dtype=np.int64) * self.dt_us

    def _advance(self, a: int, b: int) -> None:
        """Rows ``a`` to ``b`` are the next piece: ``a`` must be where the last one ended."""
        if a != self._next:
            raise ValueError(f"truth rows from {a}: the stream is at {self._next}")
        self._next = b


class TruthStream(PieceStream):
    """The truth of :func:`generate`, computed a piece at a time, equal to the whole to the last bit.

    Pieces are asked for in order (:meth:`rows` from where the last one ended). Each
    piece starts its running integrals from the values the last one left at the
    piece's start and sums in the same order as one pass over the whole run would,
    so the piece size changes no bit; a one-sample halo either side gives the
    thrust law's central differences the neighbours they would have had.
    """

    def __init__(self, cfg: TrajectoryConfig, rate_hz: float, start_us: int = 0):
        super().__init__(cfg.duration_s, rate_hz, start_us)
        self.segs, self.mode = program(cfg)
        self.origin = (math.radians(cfg.origin_lat_deg), math.radians(cfg.origin_lon_deg), cfg.origin_alt_m)
        self.kw = dict(alt0=cfg.origin_alt_m + (cfg.altitude_m if cfg.kind in ("paper", "survey") else 0.0),
                       speed0=cfg.speed_m_s if cfg.kind in ("paper", "survey") else 0.0,
                       course0=math.radians(cfg.heading_deg), smooth_s=cfg.smooth_s)
        self._carry: tuple[int, dict] = (0, {})

    def rows(self, a: int, b: int) -> Truth:
        """Rows ``a`` to ``b`` (exclusive) plus row ``b`` when it exists; ``a`` is where the last piece ended."""
        self._advance(a, b)
        # a halo row either side, and the run's last or first three rows at its ends (the one-sided rule)
        lo, hi = max(min(a - 1, self.n - 3), 0), min(max(b + 2, 3), self.n)
        start, carry = self._carry
        if start != lo:
            raise ValueError(f"truth carry at {start}, piece starts at {lo}")
        tr, sums = integrate(self.segs, self.mode, self.time_us(lo, hi), origin=self.origin,
                             t0_us=self.start_us, carry=carry, n_total=self.n, **self.kw)
        k = max(min(b - 1, self.n - 3), 0) - lo  # where the next piece starts
        self._carry = (lo + k, {name: v[k] for name, v in sums.items()})
        return _take(tr, a - lo, min(b + 1, self.n) - lo)


def _take(tr: Truth, i: int, j: int) -> Truth:
    return Truth(**{f: (getattr(tr, f)[i:j] if f != "origin" else tr.origin) for f in Truth.__dataclass_fields__})


def _blend(x: np.ndarray, width: float) -> np.ndarray:
    """Smoothed unit step: the integral of a Hann window of ``width`` centred on 0."""
    if width <= 0:
        return np.where(x > 0, 1.0, np.where(x < 0, 0.0, 0.5))
    s = np.clip(x / width + 0.5, 0.0, 1.0)
    return s - np.sin(2 * np.pi * s) / (2 * np.pi)


def _blend_rate(x: np.ndarray, width: float) -> np.ndarray:
    """Derivative of :func:`_blend` (zero for a step)."""
    if width <= 0:
        return np.zeros_like(x)
    s = np.clip(x / width + 0.5, 0.0, 1.0)
    return (1.0 - np.cos(2 * np.pi * s)) / width


def _commands(segs: list[Segment], t: np.ndarray, width: float, course0: float) -> dict[str, np.ndarray]:
    """Blended commands on ``t``, their time derivatives (``*_dot``) and the set course.

    A segment whose blend is over before ``t`` begins adds its whole step (the blend
    is exactly 1 there, its rate exactly 0) and one that starts after ``t`` ends adds
    nothing, so only the segments around the piece cost array work: a 24 h program
    has thousands of them.
    """
    names = ("accel", "course_rate", "accel_down", "yaw_rate")
    # the first segment's commands hold from before t = 0: no step at the start
    prev = {k: getattr(segs[0], k) for k in names}
    base = dict(prev)
    course_base = course0
    prev_course = course0
    t_lo, t_hi = (float(t[0]), float(t[-1])) if len(t) else (0.0, 0.0)
    margin = 0.5 * width + 1e-6
    start = 0.0
    live = []
    for s in segs:
        if start < t_lo - margin:  # over: the same sums, in the same order, as scalars
            for k in names:
                du = getattr(s, k) - prev[k]
                if du:
                    base[k] = base[k] + du * 1.0
                prev[k] = getattr(s, k)
            if s.course is not None:
                course_base = course_base + (s.course - prev_course) * 1.0
                prev_course = s.course
        elif start <= t_hi + margin:
            live.append((start, s))
        else:
            break
        start += s.duration_s
    out = {k: np.full_like(t, base[k]) for k in names}
    out.update({k + "_dot": np.zeros_like(t) for k in names})
    course = np.full_like(t, course_base)
    for start, s in live:
        for k in names:
            du = getattr(s, k) - prev[k]
            if du:
                out[k] += du * _blend(t - start, width)
                out[k + "_dot"] += du * _blend_rate(t - start, width)
            prev[k] = getattr(s, k)
        if s.course is not None:
            # set where the segment's ramps begin, so the speed is still zero
            course += (s.course - prev_course) * (t >= start - 0.5 * width)
            prev_course = s.course
    out["course_set"] = course
    return out


def _cumtrapz(y: np.ndarray, t: np.ndarray, c: float = 0.0) -> np.ndarray:
    """Running trapezoidal integral of ``y`` from ``c`` at ``t[0]`` (one sequential sum: a piece
    started from the value the last piece left gives the same bits as the whole)."""
    out = np.empty_like(y)
    out[0] = c
    if len(y) > 1:
        np.cumsum(np.concatenate([[c], 0.5 * (y[1:] + y[:-1]) * np.diff(t)]), out=out)
    return out


def _gradient(f: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``np.gradient(f, t, edge_order=2)`` with its non-uniform rule always (numpy switches to the
    uniform one when every step is equal, which a short piece's steps can be and the run's are not)."""
    dx = np.diff(t)
    out = np.empty_like(f)
    dx1, dx2 = dx[:-1], dx[1:]
    a, b, c = -dx2 / (dx1 * (dx1 + dx2)), (dx2 - dx1) / (dx1 * dx2), dx1 / (dx2 * (dx1 + dx2))
    out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
    dx1, dx2 = dx[0], dx[1]
    a, b, c = -(2. * dx1 + dx2) / (dx1 * (dx1 + dx2)), (dx1 + dx2) / (dx1 * dx2), -dx1 / (dx2 * (dx1 + dx2))
    out[0] = a * f[0] + b * f[1] + c * f[2]
    dx1, dx2 = dx[-2], dx[-1]
    a, b, c = dx2 / (dx1 * (dx1 + dx2)), -(dx2 + dx1) / (dx1 * dx2), (2. * dx2 + dx1) / (dx2 * (dx1 + dx2))
    out[-1] = a * f[-3] + b * f[-2] + c * f[-1]
    return out


def euler_to_dcm(euler: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw -> (N, 3, 3) body-to-NED DCMs (ZYX)."""
    r, p, y = euler[:, 0], euler[:, 1], euler[:, 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    m = np.empty((len(euler), 3, 3))
    m[:, 0, 0] = cp * cy
    m[:, 0, 1] = sr * sp * cy - cr * sy
    m[:, 0, 2] = cr * sp * cy + sr * sy
    m[:, 1, 0] = cp * sy
    m[:, 1, 1] = sr * sp * sy + cr * cy
    m[:, 1, 2] = cr * sp * sy - sr * cy
    m[:, 2, 0] = -sp
    m[:, 2, 1] = sr * cp
    m[:, 2, 2] = cr * cp
    return m


def euler_to_quat(euler: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 4) quat_nb, scalar first and non-negative (as navsvc.rotation)."""
    h = 0.5 * euler
    cr, sr = np.cos(h[:, 0]), np.sin(h[:, 0])
    cp, sp = np.cos(h[:, 1]), np.sin(h[:, 1])
    cy, sy = np.cos(h[:, 2]), np.sin(h[:, 2])
    q = np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, :1] < 0, -q, q)


def integrate(segs: list[Segment], mode: str, time_us: np.ndarray, *, origin: tuple[float, float, float],
              alt0: float, speed0: float, course0: float, smooth_s: float, t0_us: int | None = None,
              carry: dict | None = None, n_total: int | None = None) -> tuple[Truth, dict]:
    """Integrate a motion program on the grid ``time_us`` and derive the IMU truth.

    The program starts at ``t0_us`` (default: the grid's first time). A piece of a
    longer run gives ``carry`` (the running integrals at its first row, from the
    last piece) and ``n_total`` (the run's rows):
    the returned running integrals let the caller carry on from any row.

    ``mode`` is the attitude law: ``flat`` (roll = pitch = 0, yaw = course),
    ``coordinated`` (fixed wing: bank for the turn, pitch along the flight path)
    or ``thrust`` (multirotor: body z against the specific force, yaw commanded).
    """
    c0 = carry or {}
    sums: dict[str, np.ndarray] = {}

    def run_sum(name, y):
        sums[name] = _cumtrapz(y, t, c0.get(name, 0.0))
        return sums[name]

    t = (time_us - (time_us[0] if t0_us is None else t0_us)) * 1e-6
    c = _commands(segs, t, smooth_s, course0)
    speed = speed0 + run_sum("speed", c["accel"])
    course = c["course_set"] + run_sum("course", c["course_rate"])
    vel_d = run_sum("vel_d", c["accel_down"])
    cc, sc = np.cos(course), np.sin(course)
    vel_n = np.stack([speed * cc, speed * sc, vel_d], axis=1)
    accel_n = np.stack([c["accel"] * cc - speed * c["course_rate"] * sc,
                        c["accel"] * sc + speed * c["course_rate"] * cc, c["accel_down"]], axis=1)

    # Geodetic position; radii re-evaluated once at the first-pass latitude.
    lat0, lon0, _ = origin
    alt = alt0 - run_sum("alt", vel_d)
    lat = np.full_like(t, lat0)
    for k in range(2):
        r_n, r_e = earth.radii_array(lat)
        lat = lat0 + run_sum(f"lat{k}", vel_n[:, 0] / (r_n + alt))
    r_n, r_e = earth.radii_array(lat)
    lon = lon0 + run_sum("lon", vel_n[:, 1] / ((r_e + alt) * np.cos(lat)))

    g = earth.gravity_array(lat, alt)
    w_ie = earth.RATE * np.stack([np.cos(lat), np.zeros_like(lat), -np.sin(lat)], axis=1)
    w_en = np.stack([vel_n[:, 1] / (r_e + alt), -vel_n[:, 0] / (r_n + alt),
                     -vel_n[:, 1] * np.tan(lat) / (r_e + alt)], axis=1)

    if mode == "flat":
        roll = pitch = roll_rate = pitch_rate = np.zeros_like(t)
        yaw, yaw_rate = course, c["course_rate"]
    elif mode == "coordinated":
        # bank for the turn with standard gravity (any fixed law will do: it is the truth)
        lift = speed * c["course_rate"] / G0
        roll = np.arctan(lift)
        roll_rate = (c["accel"] * c["course_rate"] + speed * c["course_rate_dot"]) / G0 / (1 + lift**2)
        v = np.maximum(speed, 1e-3)
        pitch = np.arctan2(-vel_d, v)
        pitch_rate = (vel_d * c["accel"] - v * c["accel_down"]) / (v**2 + vel_d**2)
        yaw, yaw_rate = course, c["course_rate"]
    elif mode == "thrust":
        yaw = course0 + run_sum("yaw", c["yaw_rate"])
        yaw_rate = c["yaw_rate"]
        f = accel_n - np.stack([np.zeros_like(g), np.zeros_like(g), g], axis=1)  # specific force, nav
        # body z points against f; express it in the yawed frame to read roll and pitch
        z = -f / np.linalg.norm(f, axis=1, keepdims=True)
        cy, sy = np.cos(yaw), np.sin(yaw)
        zx = cy * z[:, 0] + sy * z[:, 1]
        zy = -sy * z[:, 0] + cy * z[:, 1]
        pitch = np.arctan2(zx, z[:, 2])
        roll = np.arctan2(-zy, np.hypot(zx, z[:, 2]))
        # second-order central differences: consistent with a trapezoidal integration (a piece
        # has a halo row either side but at the run's ends, where the one-sided rule applies)
        whole = (n_total if n_total is not None else len(t)) > 2
        roll_rate = _gradient(roll, t) if whole else np.zeros_like(t)
        pitch_rate = _gradient(pitch, t) if whole else np.zeros_like(t)
    else:
        raise ValueError(f"unknown attitude mode {mode!r}")
    return imu_truth(time_us, lat, lon, alt, vel_n, accel_n, np.stack([roll, pitch, yaw], axis=1),
                     (roll_rate, pitch_rate, yaw_rate), origin, g=g, w_ie=w_ie, w_en=w_en), sums


def imu_truth(time_us, lat, lon, alt, vel_n, accel_n, euler, euler_rates, origin, *, g=None, w_ie=None,
              w_en=None) -> Truth:
    """The truth of a motion (position, NED velocity and its derivative, Euler angles and their
    rates) with what an ideal strapdown IMU measures of it (see the module docstring)."""
    if g is None:
        r_n, r_e = earth.radii_array(lat)
        g = earth.gravity_array(lat, alt)
        w_ie = earth.RATE * np.stack([np.cos(lat), np.zeros_like(lat), -np.sin(lat)], axis=1)
        w_en = np.stack([vel_n[:, 1] / (r_e + alt), -vel_n[:, 0] / (r_n + alt),
                         -vel_n[:, 1] * np.tan(lat) / (r_e + alt)], axis=1)
    roll, pitch = euler[:, 0], euler[:, 1]
    roll_rate, pitch_rate, yaw_rate = euler_rates
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    rate_nb_b = np.stack([roll_rate - yaw_rate * sp,
                          pitch_rate * cr + yaw_rate * sr * cp,
                          -pitch_rate * sr + yaw_rate * cr * cp], axis=1)

    mat_nb = euler_to_dcm(euler)
    gyro_b = np.einsum("nji,nj->ni", mat_nb, w_ie + w_en) + rate_nb_b
    grav_n = np.stack([np.zeros_like(g), np.zeros_like(g), g], axis=1)
    f_n = accel_n + np.cross(2 * w_ie + w_en, vel_n) - grav_n
    accel_b = np.einsum("nji,nj->ni", mat_nb, f_n)
    return Truth(time_us=time_us, lat=lat, lon=lon, alt=alt, vel_n=vel_n, accel_n=accel_n, euler=euler,
                 rate_nb_b=rate_nb_b, quat_nb=euler_to_quat(euler), gyro_b=gyro_b, accel_b=accel_b,
                 origin=origin)


def interpolate(truth: Truth, time_us: np.ndarray) -> dict[str, np.ndarray]:
    """Truth at arbitrary times inside the grid: cubic Hermite position, linear elsewhere."""
    t = truth.time_us * 1e-6
    tq = np.asarray(time_us) * 1e-6
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
    h = t[i + 1] - t[i]
    s = (tq - t[i]) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    r_n, r_e = earth.radii_array(truth.lat)
    rates = {"lat": truth.vel_n[:, 0] / (r_n + truth.alt),
             "lon": truth.vel_n[:, 1] / ((r_e + truth.alt) * np.cos(truth.lat)),
             "alt": -truth.vel_n[:, 2]}
    out = {}
    for k, d in rates.items():
        y = getattr(truth, k)
        out[k] = h00 * y[i] + h10 * h * d[i] + h01 * y[i + 1] + h11 * h * d[i + 1]
    for k in ("vel_n", "euler", "rate_nb_b"):
        y = getattr(truth, k)
        out[k] = y[i] + (y[i + 1] - y[i]) * s[:, None]
    return out
