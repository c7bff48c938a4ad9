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

from . import earth, geomag
from .filter import FilterConfig, error_model
from .alignment import Levelling, declination, start_at_fix
from .aiding import Epoch, GnssSource, epoch_sources
from .reset import Resets
from .error_models import NavPoint
from .imugap import GapBridge
from .gnss_control import Verdict
from .kalman import ErrorStateKalman
from .measurements import InsHistory
from .nav_output import OutputCache
from .rotation import quat_product
from .strapdown import (LIM_DUE, LIM_GAP, LIM_HAVE_HELD, LIM_HELD, LIM_JOLT_ATT, LIM_JOLT_VEL, LIM_LAST, N_STATE,
                        OUT_COLS, RUN_BACKWARD, RUN_DUE, RUN_END, RUN_GAP, RUN_NOT_FINITE, RUN_RANGE, RUN_SPIKE,
                        Strapdown, correct, integrate, integrate_one, run_limits)
from .types import (EventKind, FilterStatus, FixOutcome, FixReport, GnssFix, ImuSample, NavEvent,
                    NavMode, NavSolution, SpeedSample)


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
        self.model = error_model(cfg)
        self._cascade = cfg.scheme == "cascade"
        self._propagate = getattr(self.model, "propagate", None)  # the model's one-call covariance step, if any
        self._out = OutputCache(self.model, self._cascade)
        self._resets = Resets(self.model, cfg.align)
        self.rejected: collections.Counter = collections.Counter()
        self.aiding: collections.Counter = collections.Counter()  # every source's groups fused, by name
        self._gnss = GnssSource(self.model, cfg, self.aiding, self.rejected)
        self.gnss = self._gnss.ctl  # the decisions on the fixes, and their timers
        self._odometer, self._mag, self._epoch_sources, self._rest = epoch_sources(cfg, self.aiding, self.rejected)
        self.noise_at_rest: tuple[float, float] | None = None  # (accel, gyro) white noise measured at levelling
        self._constraints_on = cfg.constraints.enabled and cfg.model == "full"  # (the paper's model as published)
        self._timeout_us = int(round(cfg.gps.timeout_s * 1e6))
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
        self._last_fix_us: int | None = None
        self._back_us = 0  # the first fix after the last outage
        self._outage_end_us = -LATENCY_QUIET_US  # the same, not counting the first of all
        self._last_fused_us: int | None = None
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

    def aid_summary(self) -> dict:
        """Each source that was asked: fused and refused counts and its last test ratio (the
        run's summary; the log has the whole status records)."""
        return {src.status.name: {"fused": src.status.fused_count, "refused": src.status.refused_count,
                                  "test_ratio": src.status.test_ratio}
                for src in self._sources() if src.status.fused_count or src.status.refused_count}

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
        if s.mag_b is not None and self._mag is not None:
            self._mag.add(t, s.mag_b)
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
            self._run_last = i - 1
            ins.time_us = self._last_imu_us = t
            self._backward = 0
            self._last_gyro = tuple(gyro_b[i - 1].tolist())
            if mag_b is not None and self._mag is not None:
                self._mag.add_run(time_us, mag_b, start, i)
        return i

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
        """Do what :meth:`steps_due` says is due (as :meth:`add_imu` does before its output); the
        last sample's row of :attr:`run_states` is then the state after them (a feedback reset
        corrects the INS), as :meth:`add_imu`'s output is."""
        self._steps_at(self._last_imu_us)
        self.run_states[self._run_last] = self.ins.nav_state()

    def solution_at(self, time_us: int, state: list[float]) -> NavSolution:
        """The output for a sample taken by :meth:`add_imu_run`: ``state`` is its row of
        :attr:`run_states` as a list (valid until the next call of any other method)."""
        return self._solution_from(time_us, state)

    def add_gnss(self, f: GnssFix) -> FixReport:
        """Use one GNSS fix; every fix gets a report of what became of it."""
        why = self._gnss.check(f, self._last_fix_us)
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
        self._odometer.add(s)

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
        t, ratios, o = self._last_imu_us or 0, self._gnss.ratios, self._out
        return FilterStatus(
            time_us=t, mode=self.mode, aligned=self.ins is not None,
            gps_glitch=self.gnss.reject_since_us is not None or self.gnss.spoofed(),
            time_since_fix_us=None if self._last_fused_us is None else max(0, t - self._last_fused_us),
            pos_test_ratio=ratios["pos"], vel_test_ratio=ratios["vel"], hgt_test_ratio=ratios["hgt"],
            pos_horiz_sigma_m=math.hypot(o.sig_pos[0], o.sig_pos[1]), pos_vert_sigma_m=o.sig_pos[2],
            vel_sigma_m_s=math.sqrt(sum(v * v for v in o.sig_vel)), r_scale=self.gnss.gates["pos"].r_scale,
            fixes_accepted=self.fixes_accepted, fixes_rejected=self.fixes_rejected, resets=self.resets,
            ins_suspect=self.gnss.suspect(t), mag_test_ratio=self._mag.status.test_ratio if self._mag else 0.0,
            gps_spoofed=self.gnss.spoofed())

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
            out.update(self._out.state_inside(self.model, self.kf, self.ins))
        r = self._last_report
        if r is not None:
            out["innovation"] = list(r.innovation)
            out["innovation_var"] = list(r.innovation_var)
            out["last_fix_outcome"] = r.outcome.name
        sources = self._sources()
        for src in sources:
            out.update(src.inside())
        for src in sources[1:]:  # (GNSS's are those of every group it has tested, in its inside)
            out["nis_per_dof"].update(src.status.nis)
        if self.aiding:
            out["aid_fused"] = dict(self.aiding)
        out["aid"] = {src.status.name: src.status.as_dict() for src in sources}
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
            self._resets.tie_to_gps(self.kf)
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

    def _gap(self, t: int, dt: int, rate_b, force_b) -> None:
        """An IMU gap, ended by the sample ``rate_b``, ``force_b`` at ``t`` (which the INS then
        takes). Up to max_coast_s it is bridged: the step integrates across it with the rate and
        force taken linear between the samples either side, and the covariance step that covers
        the gap adds what that line may miss (:class:`navsvc.imugap.GapBridge`). A longer one is taken as a
        time jump: the INS holds its state, P grows as over max_coast_s, the fix clock restarts,
        and the next fix resets the INS position and velocity to GPS (:meth:`_reset_after_jump`).
        """
        ins = self.ins
        if dt <= self._max_coast_us:
            self.rejected["imu: gap (bridged)"] += 1
            self.gnss.ins_doubted("a bridged IMU gap")
            if ins is not None:
                mat_before = ins.mat_nb()
                ins.forget_bends()  # across the gap the bridge noise is what the line misses
                ins.step(t, rate_b, force_b)
                ins.forget_bends()
                self._bridge.add(t, dt * 1e-6, self._run_limits[LIM_LAST:LIM_HELD], rate_b, force_b, mat_before,
                                 ins.mat_nb())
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
        if self._rest is not None:
            self._rest.restart()  # (rest before the jump says nothing of after it)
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
        """The INS started from the fix once levelled and a heading is known
        (:func:`navsvc.alignment.start_at_fix`)."""
        lvl, a = self._lvl, self.config.align
        if self._last_imu_us is None or lvl.count == 0:
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, "waiting for IMU data")
        st = start_at_fix(lvl, f, a, self._gnss.meas, lambda: self._declination(f), self._last_imu_us,
                          self.config.earth_radius_m)
        if isinstance(st, str):
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, st)
        self._start(self._last_imu_us, st.lat, st.lon, st.alt, st.vel_n, st.quat_nb, st.pos_sigma, st.vel_sigma,
                    st.att_sigma, st.gyro_bias, st.level_s, from_fix=True)
        self.mode = NavMode.AIDED
        self._last_fused_us = f.time_us
        decl, heading = st.declination, st.heading
        if self._mag is not None:
            self._mag.aligned(f, decl, self._year)
        said = "aligned: levelled, heading from %s %.1f deg" % (heading.source, math.degrees(heading.yaw))
        if decl is not None and a.mag_declination_rad == 0.0:
            # the model's declination in the same event (a second one of its kind would be rate-limited)
            said += ", declination %.1f deg (WMM)" % math.degrees(decl)
        self._events.append(NavEvent(self._last_imu_us, EventKind.ALIGNED, said))
        self._noise_at_rest()
        return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, f"aligned, heading from {heading.source}")

    # ------------------------------------------------------------------ LKF: the fix update

    def _lkf_update(self, f: GnssFix) -> FixReport:
        """Fuse one fix (:class:`navsvc.aiding.gnss.GnssSource`): formed against the INS at its
        measurement time, gated per group, decided on by :class:`GnssControl`; fused (adaptive
        R, Joseph form) or the INS reset to it."""
        ins, kf, src, ctl = self.ins, self.kf, self._gnss, self.gnss
        if ins.time_us > self._last_cov_us:
            self._ins_error_estimator()
        aided = self.mode == NavMode.AIDED
        learn_latency = src.latency is not None and aided and f.time_us - self._outage_end_us >= LATENCY_QUIET_US
        fx = src.form(f, ins, kf, self._history, self._last_gyro, aided, self.recorder)
        if f.time_us - src.meas.latency_us - ins.time_us > self._run_limits[LIM_GAP]:
            # a fix of a time the IMU has not reached: the IMU is late or silent, the INS stale
            ctl.ins_doubted("a fix ahead of the IMU")
        if self._bridge.hides(fx.st[0], ins, min(fx.sig_h, fx.sig_v), fx.sig_vel):
            self.rejected["gnss: of a time before a bridged IMU gap"] += 1
            return self._report(f.time_us, FixOutcome.SKIPPED, "of a time before a bridged IMU gap")
        gap_s = ctl.take_jump(f.time_us, self._events)
        if gap_s is not None:
            return self._reset_after_jump(fx, gap_s)
        src.gate_fix(fx, kf)
        lim = self._run_limits  # the IMU's steps since the last fix (strapdown.LIM_JOLT_*)
        ctl.imu_steps(float(lim[LIM_JOLT_ATT]), float(lim[LIM_JOLT_VEL]))
        lim[LIM_JOLT_ATT] = lim[LIM_JOLT_VEL] = 0.0
        spoof = src.spoof_check(fx, self._local(f.lat_rad, f.lon_rad, f.alt_m), self._events, self.vehicle)
        if spoof is not None and spoof.refuse:
            return self._refuse_spoofed(fx, spoof)
        pos_ok = src.position_passes(fx, kf, self.recorder)
        since = f.time_us - self._last_fused_us if self._last_fused_us is not None else 0
        # (only where fixes did not come: a glitch, fixes that came and were rejected, is no outage)
        widened = not pos_ok and self.mode == NavMode.PREDICTION and since > self._timeout_us \
            and f.time_us - self._back_us <= self._timeout_us and src.widen_for_outage(fx, kf, since, self.recorder)
        pos_ok = pos_ok or widened
        vel_passed = src.tested(fx)
        rejected_s = ctl.velocity_reset_due(vel_passed, pos_ok, f.time_us, fx.nu_l, fx.sig_h)
        if rejected_s is not None:
            return self._reset_fix(f, fx.fm.nu, fx.sig_h, fx.sig_v, fx.sig_vel, True,
                                   "velocity rejected for %.1f s: INS reset to GPS" % rejected_s)
        if self.recorder is not None:
            self.recorder.fix_prior(kf.x, kf.P)
        if self._fuse(src, fx.fm, fx.tests, f.time_us):
            src.learn(fx, self.mode == NavMode.AIDED and not widened)
            if self.recorder is not None:
                self.recorder.fix_fused(fx.time_g, src.meas.latency_us * 1e-6, (f.lat_rad, f.lon_rad, f.alt_m))
        innov, innov_var = src.innovations(fx)
        verdict, outcome, reason = self._verdict(fx, pos_ok, vel_passed)
        if learn_latency:  # after the update: a new latency applies from the next fix, formed with it
            said = src.learn_latency(f, ins, kf, self._history, self.recorder)
            if said is not None:
                self._events.append(NavEvent(self._last_imu_us, EventKind.ALIGNED, said))
        if verdict is Verdict.FUSED and vel_passed and not fx.tests[fx.vel_name].downweighted:
            self._odometer.learn(fx.st[0], math.hypot(*f.vel_ne))
        if not self._cascade:
            if verdict is Verdict.FUSED and ctl.spoof is not None:
                ctl.fed_back(f.time_us, ins.time_us, self.model.to_full @ kf.x)
            self._feedback()
        self._refresh_outputs()
        rep = FixReport(f.time_us, outcome, reason, fx.tests["pos"].test_ratio, src.ratios["vel"],
                        src.largest_r_scale(fx), innov, innov_var)
        self._last_report = rep
        return rep

    def _verdict(self, fx, pos_ok: bool, vel_passed: bool | None) -> tuple:
        """The position's fate (:meth:`GnssControl.position_verdict`) acted on: the mode, the
        counts, the events, a reset; (verdict, outcome, reason)."""
        f, ctl, t = fx.f, self.gnss, self.ins.time_us
        was_glitch = ctl.reject_since_us is not None
        verdict = ctl.position_verdict(pos_ok, f.time_us, fx.nu_l)
        if verdict is Verdict.FUSED:
            self._last_fused_us = f.time_us
            self.fixes_accepted += 1
            if was_glitch or self.mode != NavMode.AIDED:
                self._events.append(NavEvent(t, EventKind.GPS_BACK, "GPS fixes fused again"))
            self.mode = NavMode.AIDED
            down = self._gnss.down_weighted(fx)
            outcome = FixOutcome.DOWNWEIGHTED if down else FixOutcome.ACCEPTED
            reason = "fused" if not down else "fused with larger R: " + ", ".join(down)
            if vel_passed is False:
                reason += "; velocity rejected"
            return verdict, outcome, reason
        if verdict is Verdict.RESET:
            reason = "rejected for %.1f s: INS reset to GPS" % ctl.rejected_for_s(f.time_us)
            self._reset(f, fx.fm.nu, fx.sig_h, fx.sig_v, fx.sig_vel, vel_passed is False, reason, True,
                        ctl.height_drift(fx.nu_l, f.time_us))
            return verdict, FixOutcome.RESET, reason
        self.fixes_rejected += 1
        reason = "position failed the gate" + ("; velocity fused" if vel_passed else "")
        if verdict is Verdict.GLITCH:
            self._events.append(NavEvent(t, EventKind.GLITCH, "GPS position disagrees with the INS: rejected"))
        elif self.mode == NavMode.AIDED:
            self._enter_prediction(t, None, "GPS position rejected")
        return verdict, FixOutcome.REJECTED, reason

    def _reset_after_jump(self, fx, gap_s: float) -> FixReport:
        """Where the INS is, is not known after a time jump (a vehicle that went on moving is
        anywhere within its speed times the gap), nor its heading if it turned: the first fix
        is not gated against it, it resets it, and the heading is taken anew where it can be."""
        f = fx.f
        why = "INS reset to GPS after a time jump of %.1f s" % gap_s
        if not self._cascade and self._resets.heading_from_course(self.ins, self.kf, f, fx.sig_vel, self.vehicle):
            why += ", heading from the GPS course"
        return self._reset_fix(f, np.array(fx.y) - fx.H @ self.kf.x, fx.sig_h, fx.sig_v, fx.sig_vel,
                               f.vel_ne is not None, why, suspect=False, jumped=True)

    def _refuse_spoofed(self, fx, spoof) -> FixReport:
        """A fix the spoofing tests refuse: what the suspect fixes since the onset did to the
        INS is taken back (feedback scheme), and the INS carries on alone."""
        ins, ctl = self.ins, self.gnss
        undo = ctl.undo_since(spoof.onset_us, ins.time_us) if spoof.started and not self._cascade else None
        if undo is not None:
            d = correct(ins.s, undo, _ZERO3, _ZERO3)
            self._history.shift(*d, *undo[3:6].tolist())
            self._refresh_outputs()
        self._gnss.fix_speed = fx.fix_speed_before  # (a refused speed and course gate no other aid)
        self.fixes_rejected += 1
        if self.mode == NavMode.AIDED:
            self._enter_prediction(ins.time_us, None, "GPS refused")
        # (with the gate's test ratios: a refusal is still the fix's disagreement with this INS,
        # which the lane chooser weighs: an IMU at fault disagrees with GPS in its lane alone)
        vn = fx.vel_name
        return self._report(fx.f.time_us, FixOutcome.REJECTED, f"refused: spoofing suspected ({spoof.why})",
                            fx.tests["pos"].test_ratio, fx.tests[vn].test_ratio if vn is not None else 0.0)

    def _declination(self, f: GnssFix) -> float | None:
        """The declination the alignment and the magnetometer take (:func:`navsvc.alignment.declination`)."""
        try:
            return declination(self.config.align, self._year, f)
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

    def set_date(self, year: float) -> None:
        """The decimal year (from a wall clock or a log's GPS time), for the magnetic model (read
        now, before the samples: its first use comes at alignment)."""
        self._year = year
        geomag.load(year)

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
        until a second reset 4.4 s later (23.8 m off). At rest the INS is levelled
        (:meth:`_level_at_rest`).

        A fix without a vertical velocity (GPS_RAW_INT has none) gives the horizontal one only,
        and the vertical is as :meth:`Resets.vertical` says (``height_drift``: m/s of the
        rejected run's height)."""
        kf, resets = self.kf, self._resets
        resets.doubt_attitude(kf, self.config.imu.jump_tilt_sigma_rad if jumped and self._fix_moving(f) else None)
        rest = self._level_at_rest(f)
        if self.recorder is not None:
            self.recorder.split()
        has_vd = self._gnss.meas.uses_vel_d(f)
        vel_rows = (3 if has_vd else 2) if vel_too else 0
        secs = self.gnss.rejected_for_s(f.time_us) if height_drift is not None else 0.0
        vd = resets.vertical(kf, nu, has_vd, vel_too, height_drift, secs, sig_v, sig_vel, self.vehicle)
        age = max(self.ins.time_us - (f.time_us - self._gnss.meas.latency_us), 0) * 1e-6
        if rest and vel_too:
            nu, vd = resets.at_rest(kf, self.ins, nu, vel_rows, vd, sig_vel)
        resets.to_gps(kf, nu, sig_h, sig_v, sig_vel, vel_rows, vd, age)
        self.gnss.forget()
        self._last_fused_us = f.time_us
        self.mode = NavMode.AIDED
        t = self.ins.time_us
        self._events.append(NavEvent(t, EventKind.RESET, reason))
        self.resets += 1
        ev = self.gnss.count_reset(t, suspect)
        if ev is not None:
            self._events.append(ev)

    def _fix_moving(self, f: GnssFix) -> bool:
        """Whether the fix's velocity says the vehicle moves (faster than
        ``constraints.still_max_speed_m_s``); False for a fix without one."""
        return f.vel_ne is not None and math.hypot(*f.vel_ne) > self.config.constraints.still_max_speed_m_s

    def _level_at_rest(self, f: GnssFix) -> bool:
        """At a reset to the fix ``f`` with the vehicle at rest (the IMU still over the rest
        detector's window, and the fix, if it has a velocity, not moving: an IMU cannot tell rest
        from a steady cruise), the INS levelled from the window's mean force
        (:meth:`Resets.level`); True if it was."""
        if self._cascade or self._rest is None or self._fix_moving(f):
            return False
        force = self._rest.still_force(self.ins.gravity)
        if force is None:
            return False
        self._resets.level(self.ins, self.kf, force)
        return True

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
        kf.clear_states(len(m.ins_idx))  # the INS states come first
        self._history.shift(dlat, dlon, dalt, full.item(3), full.item(4), full.item(5))

    def _enter_prediction(self, t: int, kind: EventKind | None, why: str) -> None:
        self.mode = NavMode.PREDICTION
        if kind is not None:
            self._events.append(NavEvent(t, kind, why))
        self._events.append(NavEvent(t, EventKind.PREDICTION, f"prediction mode: {why}"))

    def _report(self, t: int, outcome: FixOutcome, reason: str, ratio_pos: float = 0.0,
                ratio_vel: float = 0.0) -> FixReport:
        rep = FixReport(t, outcome, reason, ratio_pos, ratio_vel, self.gnss.gates["pos"].r_scale, (), ())
        self._last_report = rep
        return rep

    # ------------------------------------------------------------------ the output

    def _solution(self) -> NavSolution:
        return self._solution_from(self.ins.time_us, self.ins.nav_state())

    def _solution_from(self, time_us: int, st: list[float]) -> NavSolution:
        lat, lon, alt, vn, ve, vd, qw, qx, qy, qz, r_n, r_e = st
        vel = (vn, ve, vd)
        quat = (qw, qx, qy, qz)
        o = self._out
        c = o.corr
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
        gb, ab = o.bias_out
        return NavSolution(time_us, self.mode, lat, lon, alt, self._local(lat, lon, alt), vel, quat,
                           o.sig_pos, o.sig_vel, o.sig_att, gb, ab, since)

    def _local(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """NED about the origin."""
        if self._frame is None:
            self._frame = earth.LocalFrame(self.origin)
        return self._frame.ned(lat, lon, alt)
