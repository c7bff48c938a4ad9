"""The GNSS receiver model: noise, reported accuracies, outages, glitches, latency.

Position error per NED axis is white plus first-order Gauss-Markov; velocity
error is white. The reported accuracies are the model's own 1-sigma values:
``h_acc`` per horizontal axis (sqrt(white^2 + GM^2)), ``v_acc`` vertical,
``vel_acc`` per horizontal velocity axis; ``eph``/``epv`` are the configured
HDOP/VDOP (x 100 on the wire). Glitches are *not* in the reported accuracy: a
receiver does not know it is glitching.

Timing: fix ``j`` is valid at ``j / rate`` into the run (the first at 1/rate) and is
delivered ``latency_s`` later; the delivered time is the sample's ``time_us``
(the autopilot stamps a fix when it arrives). Outage, glitch, fix-drop and
degradation windows are half-open ``[start, end)`` in validity time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from navsvc import earth, gnss_attacks
from navsvc.config import param

from . import realistic
from .noise import GaussMarkovStream, RunNormals
from .trajectory import Truth, euler_to_dcm, interpolate

PROFILES = ("standard", "dgps", "ideal")

PROFILE_VALUES: dict[str, dict] = {
    "standard": {},
    # the paper's DGPS (notes.md): white only; vertical is not in the paper, 1 m chosen
    "dgps": {"fix_type": 4, "pos_white_h_m": 0.5, "pos_gm_h_m": 0.0, "pos_white_v_m": 1.0, "pos_gm_v_m": 0.0,
             "vel_white_h_m_s": 0.1, "vel_white_v_m_s": 0.1, "hdop": 0.6, "vdop": 1.0, "satellites": 10},
    "ideal": {"pos_white_h_m": 0.0, "pos_gm_h_m": 0.0, "pos_white_v_m": 0.0, "pos_gm_v_m": 0.0,
              "vel_white_h_m_s": 0.0, "vel_white_v_m_s": 0.0},
}


@dataclass(frozen=True, slots=True)
class Window:
    """A half-open time window ``[start_s, end_s)``."""

    start_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    end_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)


@dataclass(frozen=True, slots=True)
class Glitch:
    """A position error the receiver does not report: a step, or a ramp that snaps back."""

    start_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    duration_s: float = param(10.0, unit="s", lo=0.0, hi=1e6)
    kind: str = param("step", choices=("step", "ramp"), doc="ramp: grows linearly to offset, then vanishes")
    offset_n_m: tuple = param((20.0, 0.0, 0.0), unit="m", doc="NED offset (at the end of a ramp)")


@dataclass(frozen=True, slots=True)
class FixDrop:
    """Fixes keep coming with a worse fix_type (2: 2-D, 1: no fix, 0: no GPS)."""

    start_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    end_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    fix_type: int = param(2, lo=0, hi=8)


@dataclass(frozen=True, slots=True)
class Degradation:
    """Fewer satellites and noisier fixes: white noise and reported accuracy scaled."""

    start_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    end_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    noise_scale: float = param(3.0, lo=0.0, hi=1000.0)
    satellites: int = param(5, lo=0, hi=255)


@dataclass(frozen=True, slots=True)
class GnssConfig:
    """GNSS receiver model (defaults: standard 5 Hz GNSS)."""

    profile: str = param("standard", choices=PROFILES, doc="preset the fields below start from")
    rate_hz: float = param(5.0, unit="Hz", lo=0.05, hi=100.0)
    latency_s: float = param(0.0, unit="s", lo=0.0, hi=5.0, doc="delivery delay after the time of validity")
    fix_type: int = param(3, lo=2, hi=8, doc="GPS_FIX_TYPE of a good fix (4 = DGPS)")
    satellites: int = param(12, lo=0, hi=255)
    hdop: float = param(0.9, lo=0.0, hi=99.0)
    vdop: float = param(1.4, lo=0.0, hi=99.0)
    pos_white_h_m: float = param(0.3, unit="m", lo=0.0, hi=1000.0, doc="per horizontal axis")
    pos_gm_h_m: float = param(1.0, unit="m", lo=0.0, hi=1000.0, doc="Gauss-Markov sigma per horizontal axis")
    pos_white_v_m: float = param(0.5, unit="m", lo=0.0, hi=1000.0)
    pos_gm_v_m: float = param(2.0, unit="m", lo=0.0, hi=1000.0)
    pos_gm_tau_s: float = param(60.0, unit="s", lo=0.1, hi=1e6)
    vel_white_h_m_s: float = param(0.05, unit="m/s", lo=0.0, hi=100.0, doc="per horizontal axis")
    vel_white_v_m_s: float = param(0.1, unit="m/s", lo=0.0, hi=100.0)
    lever_arm_b_m: tuple = param((0.0, 0.0, 0.0), unit="m", doc="antenna position from the IMU, FRD")
    outage_mode: str = param("silent", choices=("silent", "nofix"),
                             doc="during an outage: no GPS message, or messages with fix_type 1")
    outage_period_s: float = param(0.0, unit="s", lo=0.0, hi=1e6, doc="periodic outages (0: none)")
    outage_length_s: float = param(0.0, unit="s", lo=0.0, hi=1e6)
    outage_first_s: float = param(0.0, unit="s", lo=0.0, hi=1e6, doc="start of the first periodic outage")
    outages: tuple = param((), doc="[[gnss.outages]] start_s, end_s")
    glitches: tuple = param((), doc="[[gnss.glitches]] start_s, duration_s, kind, offset_n_m")
    fix_drops: tuple = param((), doc="[[gnss.fix_drops]] start_s, end_s, fix_type")
    degradations: tuple = param((), doc="[[gnss.degradations]] start_s, end_s, noise_scale, satellites")
    attacks: tuple = param((), doc="[[gnss.attacks]] kind, start_s, end_s, size, direction_deg, seed "
                                   "(navsvc.gnss_attacks: jamming and spoofing)")
    # realistic errors (sitl.realistic; README "Realistic errors"): all off by default
    multipath_per_h: float = param(0.0, unit="1/h", lo=0.0, hi=360.0, doc="multipath bursts per hour")
    multipath_sigma_m: float = param(3.0, unit="m", lo=0.0, hi=1000.0, doc="burst size (Rayleigh sigma)")
    multipath_mean_s: float = param(8.0, unit="s", lo=0.1, hi=600.0, doc="mean burst length")
    multipath_acc_factor: float = param(1.5, lo=1.0, hi=100.0, doc="h_acc growth in a burst (the error grows more)")
    heavy_tail_dof: int = param(0, lo=0, hi=30, doc="Student-t white position noise (0: Gaussian)")
    fix_mix: str = param("none", choices=("none", "consumer", "rtk"), doc="fix-type changes by time slot")
    fix_slot_s: float = param(30.0, unit="s", lo=1.0, hi=1e5, doc="how long a fix type lasts")
    h_acc_lie_pct: float = param(0.0, unit="%", lo=0.0, hi=100.0, doc="slots whose h_acc/v_acc say 0.4 x the truth")
    latency_untold_s: float = param(0.0, unit="s", lo=0.0, hi=2.0, doc="delivery delay the operator is not told")
    acc_report: float = param(1.0, lo=0.0, hi=1000.0,
                              doc="reported h_acc/v_acc/vel_acc = the model's 1 sigma x this (0: none reported)")


LIST_ITEMS = {"outages": Window, "glitches": Glitch, "fix_drops": FixDrop, "degradations": Degradation,
              "attacks": gnss_attacks.Attack}


@dataclass(frozen=True, slots=True)
class GnssData:
    """The receiver's output, one row per delivered message (SI; geodetic in rad)."""

    time_us: np.ndarray  # delivery time, int64
    valid_us: np.ndarray  # time of validity, int64
    fix_type: np.ndarray  # int
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    vel_n: np.ndarray  # (M, 3)
    h_acc_m: np.ndarray
    v_acc_m: np.ndarray
    vel_acc_m_s: np.ndarray
    hdop: np.ndarray
    vdop: np.ndarray
    satellites: np.ndarray
    error_n: np.ndarray  # (M, 3) position error applied (noise + glitch), NED m
    glitch_n: np.ndarray  # (M, 3) the glitch part of it
    extra: dict = field(default_factory=dict)  # the realistic receiver's draws per fix, (M, ...) arrays by name


_ARRAYS = [f for f in GnssData.__dataclass_fields__ if f != "extra"]


def _us(s: float) -> int:
    return int(round(s * 1e6))


def outage_windows(cfg: GnssConfig, duration_s: float, start_us: int = 0) -> list[tuple[int, int]]:
    """Every outage window, scheduled and periodic, sorted, in ``time_us`` of a run starting at ``start_us``."""
    win = [(_us(w.start_s), _us(w.end_s)) for w in cfg.outages]
    if cfg.outage_period_s > 0 and cfg.outage_length_s > 0:
        k = 0
        while True:
            start = cfg.outage_first_s + k * cfg.outage_period_s
            if start > duration_s:
                break
            win.append((_us(start), _us(start + cfg.outage_length_s)))
            k += 1
    return sorted((a + start_us, b + start_us) for a, b in win)


def glitch_windows(cfg: GnssConfig, start_us: int = 0) -> list[tuple[int, int]]:
    """Every glitch window, sorted, in ``time_us`` of a run starting at ``start_us``."""
    return sorted((_us(g.start_s) + start_us, _us(g.start_s + g.duration_s) + start_us) for g in cfg.glitches)


def _inside(t_us: np.ndarray, windows) -> np.ndarray:
    m = np.zeros(len(t_us), dtype=bool)
    for a, b in windows:
        m |= (t_us >= a) & (t_us < b)
    return m


def take(g: GnssData, index) -> GnssData:
    """The rows ``index`` (a mask, slice or index array) of ``g``."""
    return GnssData(**{f: getattr(g, f)[index] for f in _ARRAYS}, extra={k: v[index] for k, v in g.extra.items()})


def join(parts: list[GnssData]) -> GnssData:
    return GnssData(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in _ARRAYS},
                    extra={k: np.concatenate([p.extra[k] for p in parts]) for k in parts[0].extra})


class GnssStream:
    """The receiver over one run, a piece of validity time at a time (see :mod:`sitl.noise`).

    ``end_us`` is the run's last truth time from its start. The draws (Gauss-Markov,
    white position, white velocity: each ``(n, 3)``, in that order) come from ``rng``
    as one draw of the whole run would give them, whatever the pieces.
    """

    def __init__(self, cfg: GnssConfig, start_us: int, end_us: int, duration_s: float,
                 rng: np.random.Generator, key: tuple[int, ...] = (0,)):
        self.cfg, self.start_us, self.duration_s = cfg, start_us, duration_s
        self.period_us = _us(1.0 / cfg.rate_hz)
        self.latency_us = _us(cfg.latency_s)
        end = min(_us(duration_s), end_us)
        self.n = n = max(0, (end - self.latency_us - _us(cfg.latency_untold_s)) // self.period_us)
        dt = self.period_us * 1e-6
        # Draw everything for every epoch (outages only hide fixes), so that adding an
        # outage does not change the noise of the fixes that remain.
        if n:
            drive = RunNormals(rng, n, 3)
            self._gm = GaussMarkovStream(drive, n, 3, dt, 1.0, cfg.pos_gm_tau_s, first=rng.standard_normal(3))
        self._w_pos = RunNormals(rng, n, 3)
        self._w_vel = RunNormals(rng, n, 3)
        self._outages = outage_windows(cfg, duration_s)
        self.real = realistic.GnssErrorsModel(cfg, key)
        self._next = 0
        for i, a in enumerate(cfg.attacks):
            gnss_attacks.check(a, f"gnss.attacks[{i}]")
        span = max([a.size for a in cfg.attacks if a.kind in ("time", "meacon")] + [0.0])
        self._history = gnss_attacks.FixHistory(span + 2.0) if cfg.attacks else None

    def index_range(self, t0_us: int, t1_us: int | None) -> tuple[int, int]:
        """The fixes valid in ``[t0_us, t1_us)`` of the run's time (``None``: to the end)."""
        p = self.period_us
        ja = max(0, -(-(t0_us - self.start_us) // p) - 1)
        jb = self.n if t1_us is None else min(self.n, max(0, -(-(t1_us - self.start_us) // p) - 1))
        return min(ja, jb), jb

    def fixes(self, ja: int, jb: int, truth: Truth) -> GnssData:
        """Fixes ``ja`` to ``jb`` (exclusive) from ``truth`` rows that span their validity times, in
        delivery order (those an outage hides left out)."""
        if ja != self._next:
            raise ValueError(f"fixes from {ja}: the receiver is at {self._next}")
        self._next = jb
        cfg, m = self.cfg, jb - ja
        valid = np.arange(ja + 1, jb + 1, dtype=np.int64) * self.period_us
        gm = (self._gm.rows(ja, jb) if m else np.zeros((0, 3))) * [cfg.pos_gm_h_m, cfg.pos_gm_h_m, cfg.pos_gm_v_m]
        w_pos = self._w_pos.rows(ja, jb)
        w_vel = self._w_vel.rows(ja, jb)

        scale = np.ones(m)
        sats = np.full(m, cfg.satellites)
        for d in cfg.degradations:
            k = _inside(valid, [(_us(d.start_s), _us(d.end_s))])
            scale[k] = d.noise_scale
            sats[k] = d.satellites
        pw = np.array([cfg.pos_white_h_m, cfg.pos_white_h_m, cfg.pos_white_v_m]) * scale[:, None]
        vw = np.array([cfg.vel_white_h_m_s, cfg.vel_white_h_m_s, cfg.vel_white_v_m_s]) * scale[:, None]

        glitch = np.zeros((m, 3))
        for g in cfg.glitches:
            a, b = _us(g.start_s), _us(g.start_s + g.duration_s)
            k = (valid >= a) & (valid < b)
            frac = np.ones(m) if g.kind == "step" else (valid - a) / max(b - a, 1)
            glitch[k] += np.asarray(g.offset_n_m) * frac[k, None]
        err = gm + w_pos * pw + glitch
        verr = w_vel * vw
        acc_factor, extra = 1.0, {}
        if self.real.on:
            add, acc_factor, fix_real, extra = self.real.apply(ja, valid, w_pos, pw, gm)
            err = err + add
            verr = verr * (extra["noise_scale"][:, None] if cfg.fix_mix != "none" else 1.0)

        tr = interpolate(truth, valid + self.start_us) if m else {k: np.zeros((0, 3)) for k in (
            "vel_n", "euler", "rate_nb_b")} | {k: np.zeros(0) for k in ("lat", "lon", "alt")}
        vel = tr["vel_n"]
        lat, lon, alt = tr["lat"], tr["lon"], tr["alt"]
        lever = np.asarray(cfg.lever_arm_b_m, dtype=float)
        shift = err  # NED offset of the reported position from the IMU's true one
        if np.any(lever):  # the antenna is elsewhere: a true offset, not an error
            mat = euler_to_dcm(tr["euler"])
            shift = err + mat @ lever
            vel = vel + np.einsum("nij,nj->ni", mat, np.cross(tr["rate_nb_b"], lever))
        r_n, r_e = earth.radii_array(lat)
        lat, lon, alt = (lat + shift[:, 0] / (r_n + alt), lon + shift[:, 1] / ((r_e + alt) * np.cos(lat)),
                         alt - shift[:, 2])
        vel = vel + verr
        lost = np.zeros(m, dtype=bool)
        if self._history is not None and m:
            lat, lon, alt, vel, sats, lost, h_grow = self._attacked(valid, lat, lon, alt, vel, sats, ja)

        fix = np.full(m, cfg.fix_type) if not (self.real.on and fix_real is not None) else fix_real
        for d in cfg.fix_drops:
            fix[_inside(valid, [(_us(d.start_s), _us(d.end_s))])] = d.fix_type
        out = _inside(valid, self._outages)
        if cfg.outage_mode == "nofix":
            fix[out] = 1
            sats[out] = 0
            keep = ~lost
        else:
            keep = ~out & ~lost

        h_acc = np.hypot(pw[:, 0], cfg.pos_gm_h_m)
        v_acc = np.hypot(pw[:, 2], cfg.pos_gm_v_m)
        if self._history is not None and m:  # a degraded receiver says its noise has grown
            h_acc, v_acc = np.hypot(h_acc, h_grow), np.hypot(v_acc, h_grow)
        if self.real.on:
            h_acc, v_acc = h_acc * acc_factor, v_acc * acc_factor
        vel_acc = vw[:, 0]
        if cfg.acc_report != 1.0:  # a receiver whose accuracies are not its error's (0: it reports none)
            h_acc, v_acc, vel_acc = (x * cfg.acc_report if cfg.acc_report else np.full(m, np.nan)
                                     for x in (h_acc, v_acc, vel_acc))
        valid = valid + self.start_us
        late = self.latency_us + _us(cfg.latency_untold_s)
        return GnssData(time_us=valid[keep] + late, valid_us=valid[keep], fix_type=fix[keep],
                        lat=lat[keep], lon=lon[keep], alt=alt[keep], vel_n=vel[keep], h_acc_m=h_acc[keep],
                        v_acc_m=v_acc[keep], vel_acc_m_s=vel_acc[keep], hdop=(cfg.hdop * scale)[keep],
                        vdop=(cfg.vdop * scale)[keep], satellites=sats[keep],
                        error_n=err[keep], glitch_n=glitch[keep], extra={k: v[keep] for k, v in extra.items()})

    def _attacked(self, valid: np.ndarray, lat, lon, alt, vel, sats, ja: int):
        """The fixes valid at ``valid`` (us of the run) as ``gnss.attacks`` make them, from the
        genuine ones (which the attacks' history keeps): lat, lon, alt, vel, satellites, lost,
        and the growth of the reported accuracies."""
        t_s = valid * 1e-6
        self._history.push(t_s, lat, lon, alt, vel)
        rows, eff = gnss_attacks.apply(self.cfg.attacks, t_s, np.column_stack([lat, lon, alt, vel]), self._history,
                                       index=np.arange(ja, ja + len(valid)))
        sats = np.where(eff.satellites >= 0, np.minimum(sats, eff.satellites), sats)
        return rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3:6], sats, eff.lost, eff.noise_m


def simulate(cfg: GnssConfig, truth: Truth, duration_s: float, rng: np.random.Generator) -> GnssData:
    """Receiver output over the truth's time span, in delivery order, in one piece.

    Schedules are in seconds of the run, which starts at ``truth.time_us[0]``.
    """
    start = int(truth.time_us[0])
    g = GnssStream(cfg, start, int(truth.time_us[-1]) - start, duration_s, rng)
    return g.fixes(0, g.n, truth)
