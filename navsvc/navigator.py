"""The INS/GNSS navigator: the INS, its error estimator and the loop over the aid sources.

The structure is the paper's (Stancic, Fig. 3): the **INS** (:class:`navsvc.strapdown.Strapdown`)
integrates every IMU sample; the **INS error estimator** (:meth:`Navigator._ins_error_estimator`)
propagates the error model (``paper`` or ``full``, :mod:`navsvc.error_models`) at ``cov_rate_hz``;
the **LKF**, linearised about the INS trajectory, fuses the measurements of the aid sources
(:mod:`navsvc.aiding`): at each covariance epoch every source due (constraints, magnetometer) in
one loop (:meth:`Navigator._aid`), and each GNSS fix as it comes (:meth:`Navigator._lkf_update`);
each is formed, gated, decided on, and fused through the one update (:meth:`Navigator._fuse`) or
the INS reset to the fix (:class:`navsvc.reset.Resets`). ``P`` is changed only by the filter's
primitives (:class:`navsvc.kalman.ErrorStateKalman`).

This module holds the state and the loop (the error estimator, the fuse loop, the feedback);
the GPS timeout's times are the fix clock's (:class:`navsvc.fix_clock.FixClock`); each other
concept of the navigator is a part in its own module, on the navigator's state:

| part | module | owns |
|---|---|---|
| :class:`~navsvc.imu_intake.ImuIntake` | :mod:`navsvc.imu_intake` | the IMU samples and runs, what falls due with them, gaps and new timelines |
| :class:`~navsvc.fix_update.FixUpdate` | :mod:`navsvc.fix_update` | a GNSS fix formed, gated, decided on, fused or refused; its report |
| :class:`~navsvc.reset.FixResets` | :mod:`navsvc.reset` | the INS reset to a fix, levelled at rest, and the bookkeeping after |
| :class:`~navsvc.ins_start.InsStart` | :mod:`navsvc.ins_start` | the start from a given state or at a fix (alignment, declination, noise at rest) |
| :class:`~navsvc.nav_output.NavOutputs` | :mod:`navsvc.nav_output` | the solution, the status, the events, what the log holds |

Schemes: ``feedback`` (default) resets the estimated errors into the INS after every update, so
the error state stays small and linear on runs of any length; ``cascade`` (the paper's
feedforward) never touches the INS and outputs it corrected by the estimated errors (short runs).
Prediction mode: no fix fused for ``gps.timeout_s``, a fix type below 3, or the fixes rejected:
the output is the INS (corrected), marked PREDICTION, with its predicted 1-sigma.
docs/architecture.md has the loop, the protocol and how to add a measurement.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from . import earth
from .filter import FilterConfig, error_model
from .alignment import Levelling
from .aiding import Epoch, GnssSource, epoch_sources
from .reset import FixResets, Resets
from .error_models import NavPoint
from .state_layout import VEL
from .fix_clock import FixClock
from .fix_update import FixUpdate
from .imu_intake import ImuIntake
from .imugap import GapBridge
from .ins_start import InsStart
from .kalman import ErrorStateKalman
from .measurements import InsHistory
from .nav_output import NavOutputs, OutputCache
from .strapdown import N_STATE, OUT_COLS, RUN_END, ZERO3, Strapdown, correct, run_limits
from .types import EventKind, FixOutcome, FixReport, GnssFix, NavEvent, NavMode, SpeedSample


class Navigator(ImuIntake, FixUpdate, FixResets, InsStart, NavOutputs):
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
        self.model = error_model(cfg)
        self._cascade = cfg.scheme == "cascade"
        self._propagate = getattr(self.model, "propagate", None)  # the model's one-call covariance step, if any
        self._out = OutputCache(self.model, self._cascade, cfg.imu.delay_s)
        self._resets = Resets(self.model, cfg.align)
        self.rejected: collections.Counter = collections.Counter()
        self.aiding: collections.Counter = collections.Counter()  # every source's groups fused, by name
        self._gnss = GnssSource(self.model, cfg, self.aiding, self.rejected)
        self.gnss = self._gnss.ctl  # the decisions on the fixes, and their timers
        self._odometer, self._mag, self._epoch_sources, self._rest = epoch_sources(cfg, self.aiding, self.rejected)
        self.noise_at_rest: tuple[float, float] | None = None  # (accel, gyro) white noise measured at levelling
        self._constraints_on = cfg.constraints.enabled and cfg.model == "full"  # (the paper's model as published)
        self._cov_period_us = int(round(1e6 / cfg.cov_rate_hz))
        self._max_coast_us = int(round(cfg.imu.max_coast_s * 1e6))
        self.origin: tuple[float, float, float] | None = None
        if cfg.align.use_origin:
            self.origin = (math.radians(cfg.align.origin_lat_deg), math.radians(cfg.align.origin_lon_deg),
                           cfg.align.origin_alt_m)
        self.ins: Strapdown | None = None
        self.kf: ErrorStateKalman | None = None
        self.mode = NavMode.WAITING
        self._events: list[NavEvent] = []
        self._last_imu_us: int | None = None
        self._bridge = GapBridge(self.model.to_full)  # the bridged IMU gaps' noise
        self._backward = 0
        self._fix_clock = FixClock(cfg.gps.timeout_s)  # when fixes came and were fused: the GPS timeout
        self._last_cov_us = 0
        # INS states at the covariance epochs over the last ~2 s, for fixes that refer to the past
        self._history = InsHistory(2.0 + cfg.gps.latency_s, cfg.cov_rate_hz)
        self.fixes_accepted = 0
        self.fixes_rejected = 0
        self.resets = 0
        self._last_gyro = (0.0, 0.0, 0.0)
        self._last_report: FixReport | None = None
        self._lvl = Levelling()
        self.run_states = np.empty((0, OUT_COLS))
        self._run_limits = run_limits(cfg.imu)  # the IMU rules' limits and state for the kernel (add_imu moves them on)
        self._run_why = RUN_END  # why the last add_imu_run stopped (strapdown.RUN_*)
        self._run_last = 0  # the row of run_states of the last sample it took
        self._no_ins = np.zeros(N_STATE)  # the state add_imu's samples are judged with before an INS
        self._frame: earth.LocalFrame | None = None  # about the origin, made on first use
        self.vehicle = None if cfg.vehicle == "auto" else cfg.vehicle
        self._year: float | None = None
        self.recorder = None  # a smoother's checkpoints of the run (navsvc.smoother.Recorder); None: none kept

    def _sources(self) -> list:
        """Every source, GNSS first (the odometer also where it is not fused: its scale is learnt)."""
        return [self._gnss] + [s for s in self._epoch_sources if s is not self._odometer] + [self._odometer]

    @property
    def mag_fused(self) -> int:
        """Magnetometer headings fused."""
        return self.aiding["mag"]

    def set_vehicle(self, kind: str | None) -> None:
        """The kind of vehicle a source says it is (one of VEHICLES but auto, or None: unknown);
        an explicit ``filter.vehicle`` wins."""
        if self.config.vehicle == "auto":
            self.vehicle = kind

    # ------------------------------------------------------------------ inputs

    def add_gnss(self, f: GnssFix) -> FixReport:
        """Use one GNSS fix; every fix gets a report of what became of it."""
        why = self._gnss.check(f, self._fix_clock.heard_us)
        if why is not None:
            # (a receiver that reports no fix once, then fixes again, has not lost GPS: the GPS
            # timeout, not a single report, ends aiding)
            self.rejected["gnss: " + why] += 1
            return self._report(f.time_us, FixOutcome.SKIPPED, why)
        self._fix_clock.heard(f.time_us)
        if self.origin is None:
            self.origin = (f.lat_rad, f.lon_rad, f.alt_m)
        if self.ins is None:
            return self._align(f)
        return self._lkf_update(f)

    def add_speed(self, s: SpeedSample) -> None:
        """An odometer or wheel speed: fused at the next constraint epoch while it is recent."""
        self._odometer.add(s)

    # ------------------------------------------------------------------ INS error estimator

    def _ins_error_estimator(self) -> None:
        """One covariance step of the INS error estimator, over the time since the last one."""
        ins = self.ins
        self._last_cov_us = ins.time_us
        motion = ins.motion() if self._constraints_on else None
        if self._propagate is not None:
            if not self.kf.predict_with(self._propagate, ins.s):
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
        q = self._bridge.take()
        if q is not None:
            self.kf.add_noise(q)
        if self.recorder is not None:
            self.recorder.predicted(ins.time_us, self.model.last_phi() if phi is None else phi, self.kf.x, self.kf.P)
        if self._epoch_sources:
            ep = Epoch(ins.time_us, ins, self.model.to_full, self.vehicle, self._gnss.fix_speed, motion)
            if self._rest is not None:
                self._rest.mean_rate(ep)  # the still window fed every epoch (a reset levels from it)
            if self._aid(ep) and not self._cascade:
                self._feedback()
        self._record()
        self._refresh_outputs()

    def _record(self) -> None:
        self._history.record(self.ins)

    def _refresh_outputs(self) -> None:
        """Cache what the per-sample output needs (:class:`navsvc.nav_output.OutputCache`)."""
        self._out.refresh(self.kf, self.ins)
        if self.recorder is not None:
            self.recorder.settled(self.ins.time_us, self.ins.s, self.kf.x, self.kf.P, self.mode)

    # ------------------------------------------------------------------ what the GNSS source learnt

    @property
    def scatter_learnt(self) -> bool:
        """Whether the fixes' scatter is known (:mod:`navsvc.gnss_scatter`) and in use."""
        return self._gnss.scattered is not None

    @property
    def gps_latency_estimated_s(self) -> float | None:
        """The GPS latency in use once estimated online (None: told, or not yet estimated)."""
        return self._gnss.latency_estimated_s

    def latency_sigma(self) -> float:
        """How far off the GPS latency in use may be (s; :meth:`GnssSource.latency_sigma`)."""
        return self._gnss.latency_sigma()

    def _aid(self, ep: Epoch) -> bool:
        """The one fuse loop: each due source in turn is formed, gated and decided on, and the
        groups it takes are fused; True if any was."""
        fused = False
        for src in self._epoch_sources:
            if src.due(ep):
                fm = src.form(ep, self.kf)
                if fm is not None and self._fuse(src, fm, src.gate(fm), ep.t):
                    fused = True
        return fused

    def _fuse(self, src, fm, tests: dict, t: int) -> bool:
        """What ``src`` decides to take of a gated measurement, fused (Joseph form), and its
        status record filled; True if any group was fused. Every source's update goes here."""
        take = src.decide(fm, tests)
        if take:
            rows, r_diag = src.rows(take, tests)
            self.kf.update_rows(fm.nu, fm.hph, fm.pht, rows, r_diag)
        src.record(t, fm, tests, take)
        return bool(take)

    def _feedback(self) -> None:
        """Reset the estimated errors into the INS and the biases into its sensor corrections."""
        kf, m = self.kf, self.model
        full = m.to_full @ kf.x
        # scale-factor errors into the gains: corrected = measured * (1 - k) to first order
        ka = kf.x[m.sa_idx] if m.sa_idx else ZERO3
        kg = kf.x[m.sg_idx] if m.sg_idx else ZERO3
        dlat, dlon, dalt = correct(self.ins.s, full, ka, kg)
        if self.recorder is not None:
            self.recorder.fed_back(kf.x[:len(m.ins_idx)])
        kf.clear_states(len(m.ins_idx))  # the INS states come first
        self._history.shift(dlat, dlon, dalt, *full[VEL].tolist())

    def _enter_prediction(self, t: int, kind: EventKind | None, why: str) -> None:
        self.mode = NavMode.PREDICTION
        if kind is not None:
            self._events.append(NavEvent(t, kind, why))
        self._events.append(NavEvent(t, EventKind.PREDICTION, f"prediction mode: {why}"))
