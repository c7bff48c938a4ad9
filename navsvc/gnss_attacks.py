"""GNSS attacks: jamming and spoofing as what they do to a receiver's fixes.

One home for the attack maths: ``navsvc replay --gps-spoof`` puts an attack into the fixes
of a recorded log, and the emitter (``[[gnss.attacks]]`` of a scenario) into its simulated
receiver's, both through :func:`effect` and :class:`FixHistory`. Times are seconds from the
start of the run (replay: of the log's first sample); an attack acts in ``[start_s, end_s)``.

Kinds and their ``size``:

========== ======== =================================================================================
kind       size     what the receiver reports in the window (tau: seconds since its start)
========== ======== =================================================================================
jam        m        0: no fixes at all. Else degraded: a noise of sigma ``size * tau / T`` m per axis
                    (T the window's length), h_acc and v_acc grown by as much, satellites falling to 4
drag       m/s      position moved at ``size`` along ``direction_deg``, velocity by as much
                    (consistent: the fixes agree with themselves)
drag-pos   m/s      the same position, the velocity left true (a careless spoofer)
accel      m/s^2    position moved by ``size tau^2 / 2``, velocity by ``size tau`` (consistent)
accel-pos  m/s^2    the same position only
step       m        position moved by ``size`` at once, velocity left true
time       s        every fix the receiver's solution of ``size`` s earlier (negative: later),
                    stamped now: consistent in space, late or early in time
meacon     s        the real signal replayed ``size`` (> 0) s late: the fixes of ``size`` s
                    earlier, position and velocity, exactly as they were
========== ======== =================================================================================

A fix "of an earlier time" is taken from :class:`FixHistory` (the genuine fixes, interpolated);
one later than the newest (``time`` with a negative size), or earlier than the history holds,
is carried from the nearest genuine fix with its velocity (first order in the acceleration).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import earth
from .config import param
from .errors import ConfigError

KINDS = ("jam", "drag", "drag-pos", "accel", "accel-pos", "step", "time", "meacon")
# the units of each kind's size (for messages and tables)
SIZE_UNIT = {"jam": "m", "drag": "m/s", "drag-pos": "m/s", "accel": "m/s^2", "accel-pos": "m/s^2", "step": "m",
             "time": "s", "meacon": "s"}
JAM_MIN_SATS = 4  # what a degraded receiver's satellite count falls to


@dataclass(frozen=True, slots=True)
class Attack:
    """One attack on the GNSS fixes, in ``[start_s, end_s)`` of the run."""

    kind: str = param("drag", choices=KINDS)
    start_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    end_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    size: float = param(1.0, lo=-1e4, hi=1e4, doc="m/s (drag), m/s^2 (accel), m (step, jam), s (time, meacon)")
    direction_deg: float = param(0.0, unit="deg", lo=-360.0, hi=360.0,
                                 doc="direction the position is moved to, from north")
    seed: int = param(1, lo=0, hi=2 ** 31 - 1, doc="the draws of a degraded receiver's noise")

    def label(self) -> str:
        return f"{self.kind} {self.size:g} {SIZE_UNIT[self.kind]} at {self.start_s:g}-{self.end_s:g} s"


def check(a: Attack, where: str = "attack") -> Attack:
    """``a`` if it is a usable attack, else ConfigError naming what is wrong."""
    if a.kind not in KINDS:
        raise ConfigError(f"{where}: kind {a.kind!r}: expected one of {', '.join(KINDS)}")
    if not 0.0 <= a.start_s < a.end_s:
        raise ConfigError(f"{where}: expected 0 <= start < end (seconds), got {a.start_s:g}:{a.end_s:g}")
    if a.kind == "meacon" and a.size <= 0.0 or a.kind == "jam" and a.size < 0.0:
        raise ConfigError(f"{where}: a {a.kind}'s size must be {'positive' if a.kind == 'meacon' else '>= 0'}")
    return a


def parse_attack(text: str, seed: int = 1) -> Attack:
    """``KIND:START:END:SIZE[:DIRECTION_DEG]`` (seconds of the log; SIZE in the kind's unit)."""
    parts = text.split(":")
    where = f"--gps-spoof {text!r}"
    if len(parts) not in (4, 5):
        raise ConfigError(f"{where}: expected KIND:START:END:SIZE[:DIRECTION_DEG]")
    try:
        nums = [float(x) for x in parts[1:]]
    except ValueError:
        raise ConfigError(f"{where}: START, END, SIZE and DIRECTION_DEG must be numbers") from None
    if not all(math.isfinite(v) for v in nums):
        raise ConfigError(f"{where}: START, END, SIZE and DIRECTION_DEG must be finite")
    return check(Attack(parts[0].strip().lower(), nums[0], nums[1], nums[2], nums[3] if len(nums) > 3 else 0.0,
                        seed), where)


@dataclass(frozen=True, slots=True)
class Effect:
    """What attacks do to fixes at given times (arrays of their length ``n``).

    ``offset_n`` is added to the position (NED m) and ``dvel_n`` to the velocity; the fix is
    the receiver's of ``delay_s`` earlier; ``noise_m`` is the sigma of a degraded receiver's
    added noise (also added to its accuracies); ``satellites`` caps the count (-1: none);
    ``lost`` drops the fix; ``active`` says an attack acts on it."""

    offset_n: np.ndarray
    dvel_n: np.ndarray
    delay_s: np.ndarray
    noise_m: np.ndarray
    satellites: np.ndarray
    lost: np.ndarray
    active: np.ndarray


def effect(attacks, t_s) -> Effect:
    """The attacks' effect on fixes valid at ``t_s`` (seconds of the run, array)."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    n = len(t)
    off, dv = np.zeros((n, 3)), np.zeros((n, 3))
    delay, noise = np.zeros(n), np.zeros(n)
    sats = np.full(n, -1)
    lost, active = np.zeros(n, bool), np.zeros(n, bool)
    for a in attacks:
        k = (t >= a.start_s) & (t < a.end_s)
        if not k.any():
            continue
        active |= k
        tau = t[k] - a.start_s
        u = np.array([math.cos(math.radians(a.direction_deg)), math.sin(math.radians(a.direction_deg)), 0.0])
        kind, s = a.kind, a.size
        if kind == "jam":
            if s == 0.0:
                lost[k] = True
            else:
                frac = tau / (a.end_s - a.start_s)
                noise[k] += s * frac
                sats[k] = np.maximum(JAM_MIN_SATS, np.round(12 - (12 - JAM_MIN_SATS) * frac)).astype(int)
        elif kind in ("drag", "drag-pos"):
            off[k] += np.outer(s * tau, u)
            if kind == "drag":
                dv[k] += s * u
        elif kind in ("accel", "accel-pos"):
            off[k] += np.outer(0.5 * s * tau * tau, u)
            if kind == "accel":
                dv[k] += np.outer(s * tau, u)
        elif kind == "step":
            off[k] += s * u
        else:  # time, meacon
            delay[k] += s
    return Effect(off, dv, delay, noise, sats, lost, active)


def jam_noise(a: Attack, index) -> np.ndarray:
    """The standard normal draws (n, 3) of attack ``a``'s degraded fixes, by their index in
    the run: the same fixes get the same draws however the run is cut into pieces."""
    idx = np.atleast_1d(np.asarray(index, dtype=np.int64))
    out = np.empty((len(idx), 3))
    for row, j in enumerate(idx.tolist()):
        out[row] = np.random.default_rng((a.seed, int(j))).standard_normal(3)
    return out


class FixHistory:
    """The genuine fixes of the last ``span_s`` (time s, lat, lon, alt, vel N, E, D), for the
    attacks that report an earlier solution. ``vel`` rows without a vertical velocity hold 0."""

    def __init__(self, span_s: float):
        self.span_s = span_s
        self._t = np.zeros(0)
        self._rows = np.zeros((0, 6))

    def push(self, t_s, lat, lon, alt, vel_n) -> None:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if not len(t):
            return
        rows = np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(alt),
                                np.atleast_2d(np.asarray(vel_n, dtype=float))])
        self._t = np.concatenate([self._t, t])
        self._rows = np.concatenate([self._rows, rows])
        keep = self._t >= self._t[-1] - self.span_s
        self._t, self._rows = self._t[keep], self._rows[keep]

    def at(self, t_s, sphere: float = 0.0) -> np.ndarray:
        """(n, 6) rows at ``t_s``: interpolated inside the history, carried with the velocity of
        the nearest genuine fix outside it (an empty history raises ValueError)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if not len(self._t):
            raise ValueError("no genuine fix yet")
        h, r = self._t, self._rows
        out = np.column_stack([np.interp(t, h, r[:, c]) for c in range(6)])
        outside = (t < h[0]) | (t > h[-1])
        if outside.any():
            j = np.where(t[outside] < h[0], 0, len(h) - 1)
            base = r[j]
            dt = t[outside] - h[j]
            out[outside] = move(base, base[:, 3:6] * dt[:, None], sphere)
        return out


def move(rows: np.ndarray, offset_n: np.ndarray, sphere: float = 0.0) -> np.ndarray:
    """``rows`` (n, >= 3: lat, lon, alt, ...) with their positions moved by ``offset_n`` (NED m)."""
    out = np.array(rows, dtype=float, copy=True)
    if sphere > 0.0:
        r_n = r_e = np.full(len(out), sphere)
    else:
        r_n, r_e = earth.radii_array(out[:, 0])
    alt = out[:, 2]
    out[:, 0] = out[:, 0] + offset_n[:, 0] / (r_n + alt)
    out[:, 1] = out[:, 1] + offset_n[:, 1] / ((r_e + alt) * np.cos(out[:, 0]))
    out[:, 2] = alt - offset_n[:, 2]
    return out


def apply(attacks, t_s, rows: np.ndarray, history: FixHistory | None, index=None,
          sphere: float = 0.0) -> tuple[np.ndarray, Effect]:
    """Fixes valid at ``t_s`` (rows of lat, lon, alt, vel N, E, D: the genuine ones, which
    ``history`` has been given) as the attacks make them: (rows, their effect). ``index``
    numbers the fixes in the run for a degraded receiver's draws (default: by time, in ms)."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    eff = effect(attacks, t)
    out = np.array(rows, dtype=float, copy=True)
    late = eff.delay_s != 0.0
    if late.any() and history is not None:
        out[late] = history.at(t[late] - eff.delay_s[late], sphere)
    noise = np.zeros((len(t), 3))
    if eff.noise_m.any():
        idx = np.round(t * 1e3).astype(np.int64) if index is None else np.atleast_1d(index)
        for a in attacks:
            if a.kind == "jam" and a.size > 0.0:
                k = (t >= a.start_s) & (t < a.end_s)
                if k.any():
                    noise[k] += jam_noise(a, idx[k]) * eff.noise_m[k, None]
    out = move(out, eff.offset_n + noise, sphere)
    out[:, 3:6] += eff.dvel_n
    return out, eff


class FixAttacker:
    """The attacks put into a stream of typed fixes one at a time (replay's ``--gps-spoof``)."""

    def __init__(self, attacks, sphere: float = 0.0):
        self.attacks = tuple(attacks)
        self.sphere = sphere
        span = max([a.size for a in self.attacks if a.kind in ("time", "meacon")] + [0.0])
        self._history = FixHistory(span + 2.0)
        self.count = 0  # fixes an attack changed or dropped

    def apply(self, f, t_s: float):
        """``f`` (a :class:`~navsvc.types.GnssFix` valid ``t_s`` into the run) as the attacks
        make it, or None where they drop it."""
        vd = f.vel_d if f.vel_d is not None else 0.0
        vn, ve = f.vel_ne if f.vel_ne is not None else (0.0, 0.0)
        row = np.array([[f.lat_rad, f.lon_rad, f.alt_m, vn, ve, vd]])
        self._history.push(t_s, row[:, 0], row[:, 1], row[:, 2], row[:, 3:6])
        out, eff = apply(self.attacks, t_s, row, self._history, sphere=self.sphere)
        if not eff.active[0]:
            return f
        self.count += 1
        if eff.lost[0]:
            return None
        lat, lon, alt, vn, ve, vd = out[0].tolist()
        grow = float(eff.noise_m[0])
        sats = int(eff.satellites[0])
        return dataclasses.replace(
            f, lat_rad=lat, lon_rad=lon, alt_m=alt,
            vel_ne=(vn, ve) if f.vel_ne is not None else None, vel_d=vd if f.vel_d is not None else None,
            h_acc_m=math.hypot(f.h_acc_m, grow) if f.h_acc_m is not None and grow else f.h_acc_m,
            v_acc_m=math.hypot(f.v_acc_m, grow) if f.v_acc_m is not None and grow else f.v_acc_m,
            satellites=min(f.satellites, sats) if f.satellites is not None and sats >= 0 else f.satellites)
