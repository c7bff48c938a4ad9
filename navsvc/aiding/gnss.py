"""GNSS position and velocity as an aid source: a fix formed, gated, and what the gate and
the fixes' own history teach (the receiver's latency, its scatter, the process noise).

The maths (``y``, ``H``, ``R`` of a fix) is :class:`navsvc.measurements.GnssPosVel`'s; the
decisions on a gated fix (glitch, reset, spoofing, the timers) are
:class:`navsvc.gnss_control.GnssControl`'s; the navigator fuses or resets with what they say
(:meth:`navsvc.navigator.Navigator._lkf_update`). What this source owns besides:

* the INS at the fix's measurement time (``time_us - latency``) from the INS history;
* the receiver-error states bounded by a fix that states a smaller accuracy, and forgotten when
  good fixes disagree only with them;
* P widened after an outage by what an unmodelled acceleration can have done over it, where
  the first fix then passes;
* the latency estimate (:mod:`navsvc.latency`), the fixes' scatter (:mod:`navsvc.gnss_scatter`)
  and the adaptive process noise (:class:`navsvc.kalman.ProcessNoiseScale`), each learnt from
  the fixes.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..fix_earth import FixEarth
from ..gnss_control import GnssControl
from ..gnss_scatter import FixScatter, Scatter
from ..kalman import ProcessNoiseScale, unaided_reach
from ..latency import MAX_S as LATENCY_MAX_S
from ..latency import LatencyEstimator, untold_latency_sigma
from ..lever_arm import LeverArmEstimator
from ..measurements import Formed, GnssPosVel
from ..rotation import quat_to_dcm, rotvec_to_quat
from ..state_layout import ATT, POS, VEL, rows_of
from ..types import GnssFix
from .source import AidSource, full_rows

LATENCY_SETTLED = 30  # fixes with a velocity change before a latency estimate is used, and between updates
LATENCY_STEP_US = 10_000  # the estimate is used to 10 ms, and changed only by as much
LATENCY_CLEAR = 1.5  # ... and only where the latency in use fits this much worse
TIMING_SPAN_US = 100_000  # the INS's acceleration for a fix's timing R: its velocity change over this
# the latency's own uncertainty in that R where gps.time_sigma_s says the fix times matter: before
# any estimate, that of one anywhere in 0-0.5 s about the one in use (the RMS, 0.29 s about 0); once learnt,
# the spread measured on the ArduPilot SITL logs (190-200 ms used, 189-199 ms estimated, where the
# fixes are 200 ms late)
LATENCY_LEARNT_SIGMA_S = 0.03
LATENCY_SAID_SIGMA_S = 0.01  # the latency state's sigma below which its latency is the one estimated
# vehicles whose fixes tell a latency from an antenna ahead of or behind the IMU: one that moves
# along its heading has both put its fixes off along the track (a walker's 10 cm at 1.4 m/s is
# 70 ms; learnt as a latency, the walk's RTK fixes were fused 2.4x worse and the car minute's 3x);
# one that flies sideways too has the antenna's offset turn with it, not with the track
LAG_SEEN_VEHICLES = ("multirotor",)
LATENCY_PAIR_US = 500_000  # consecutive fixes further apart than this give no step for the latency (or the arm)
LEVER_YAW_SIGMA = 0.05  # rad: a heading known worse than this turns a lever arm's C_nb l: no fix counts for it
# the vehicles whose vertical arm may be learnt: those whose tilt is not their acceleration. A multirotor
# (or a banking plane) tilts as it accelerates, and fixes taken at a slightly wrong time pull the INS's
# attitude with it, which the vertical arm's C_nb l follows: ArduPilot 00000002 told nothing, its latency
# learnt 13 ms short, gave a vertical arm of -0.47 +- 0.05 m (0.00 +- 0.01 m with the latency told; SITL's is 0)
LEVER_VERTICAL = ("car", "pedestrian")


@dataclass(slots=True)
class FixFormed:
    """One fix formed against the INS: the INS at its measurement time ``st``, ``y`` and ``H``,
    the timing part of R, the white sigmas and the groups; once gated, the formed measurement
    ``fm`` (with ``nu_l``, ``hph_l`` as floats) and each group's test."""

    f: GnssFix
    st: tuple
    y: list
    H: np.ndarray
    r_time: np.ndarray | None
    sig_h: float
    sig_v: float
    sig_vel: float
    groups: list
    fix_speed_before: tuple
    time_g: np.ndarray | None = None  # recorded for a smoother: GnssPosVel.time_gradient at the fix
    fm: Formed | None = None
    nu_l: list | None = None
    hph_l: list | None = None
    tests: dict | None = None

    @property
    def vel_name(self) -> str | None:
        return self.groups[-1].name if self.f.vel_ne is not None else None

    def pos_ok(self) -> bool:
        return self.tests["pos"].passed and self.tests["hgt"].passed


class GnssSource(AidSource):
    """GNSS position and velocity (``model``: the error model; ``cfg``: the FilterConfig).

    Not an epoch source: a fix is fused as it comes, so it is formed from the fix
    (:meth:`form`), gated (:meth:`gate_fix`), decided on between the steps (the spoofing
    tests, the receiver's stale error, the outage widening: :class:`GnssControl`'s rules) and
    fused by the navigator's one update path; :meth:`record` and the counts are the base's.
    """

    downweights = True
    counts_refusals = False  # a fix's fate is the navigator's verdict, counted in its fixes_rejected

    def __init__(self, model, cfg, fused: collections.Counter, rejected: collections.Counter):
        self.ctl = GnssControl(cfg.gate, cfg.spoof)
        super().__init__("gnss", self.ctl.gates, fused, rejected)
        self.meas = GnssPosVel(model, cfg.gps, cfg.imu.delay_s)
        self._model, self._gps, self._gate_cfg = model, cfg.gps, cfg.gate
        self._pos_idx = full_rows(model.to_full, rows_of(POS))
        self._vel_idx = full_rows(model.to_full, rows_of(VEL))
        self.q_scale = ProcessNoiseScale(cfg.gate.q_adapt_window, cfg.gate.q_scale_max) \
            if cfg.gate.q_scale_max > 1.0 and hasattr(model, "scale_imu_noise") else None
        self.latency = LatencyEstimator(LATENCY_MAX_S) if cfg.gps.estimate_latency and cfg.gps.latency_s == 0.0 \
            else None
        if self.latency is not None:  # until one is learnt, the vehicle's autopilot's assumption (or 0)
            self.meas.latency_us = int(round(cfg.gps.latency_prior_s * 1e6))
        self._last_vel_fix: tuple | None = None  # (time, lat, lon, alt) of the last fix, for the latency
        self.latency_estimated_s: float | None = None
        self._latency_known = False  # the estimator has found a least cost and the lag in use fits it
        # the fixes' scatter is learnt for the white error model alone: the slow one keeps its floors
        self._scatter = FixScatter() if cfg.gps.error_model == "white" and cfg.model == "full" else None
        self._scatter_fix: tuple | None = None  # (time, lat, lon, alt) of the last fix, for the scatter
        self.sphere_m = cfg.earth_radius_m  # the Earth the INS takes: told, or learnt from the fixes
        self._earth = FixEarth() if cfg.learn_earth and cfg.earth_radius_m == 0.0 and cfg.model == "full" else None
        self.scattered: Scatter | None = None  # what the fixes scatter by, once learnt
        # the antenna's lever arm checked against the fixes (feedback scheme: the arm learnt is fed to the INS's fixes)
        self.lever = LeverArmEstimator() if cfg.gps.learn_lever_arm and cfg.model == "full" \
            and cfg.scheme == "feedback" else None
        self._lever_fix: tuple | None = None  # (time, lat, lon, alt, latency in use) of the last fix, for the arm
        self._lever_blocks = 0
        self._yaw_row = model.to_full[ATT.stop - 1]  # the heading error from the model's state
        self.lever_learnt: tuple | None = None  # (arm, its standard error), body FRD m, once one is taken
        self.fix_speed = (-1, 0.0, 0.0)  # (time, ground speed, course) of the last fix with a velocity
        self.ratios = {"pos": 0.0, "vel": 0.0, "hgt": 0.0}  # of the last fix tested
        self.nis: dict[str, float] = {}  # of the last test of each group, per degree of freedom

    # ------------------------------------------------------------------ forming

    def check(self, f: GnssFix, last_fix_us: int | None) -> str | None:
        """Why a fix is unusable (counted, reported SKIPPED), or None."""
        if f.fix_type < self._gps.min_fix_type:
            return f"fix type {f.fix_type} below {self._gps.min_fix_type}"
        vals = [f.lat_rad, f.lon_rad, f.alt_m]
        if f.vel_ne is not None:
            vals += list(f.vel_ne)
        if f.vel_d is not None:
            vals.append(f.vel_d)
        if not all(math.isfinite(v) for v in vals):
            return "non-finite value"
        if abs(f.lat_rad) > math.pi / 2 or abs(f.lon_rad) > 2 * math.pi or not -2000.0 < f.alt_m < 1e5:
            return "impossible position"
        if f.vel_ne is not None and math.hypot(*f.vel_ne) > 1000.0 or f.vel_d is not None and abs(f.vel_d) > 1000.0:
            return "impossible velocity"
        for acc in (f.h_acc_m, f.v_acc_m, f.vel_acc_m_s):
            if acc is not None and not (acc >= 0.0 and math.isfinite(acc)):
                return "impossible accuracy"
        if last_fix_us is not None and f.time_us <= last_fix_us:
            return "time not increasing"
        return None

    def form(self, f: GnssFix, ins, kf, history, last_gyro, aided: bool, recorder=None,
             vehicle: str | None = None) -> FixFormed:
        """The fix against the INS at its measurement time (``aided``: the navigator is, for
        the scatter's learning); the receiver's slow error bounded by it first. The latency
        state learns from it where the ``vehicle`` flies sideways as well as forward
        (:data:`LAG_SEEN_VEHICLES`)."""
        meas = self.meas
        st, too_old = history.at(ins, f.time_us - meas.ins_latency_us)
        if too_old:
            self._rejected["gnss: older than the INS history"] += 1
        y, H = meas.rows(ins, st, f, last_gyro)
        timed = self._gps.time_sigma_s > 0.0
        lag = self._model.lag_idx if vehicle in LAG_SEEN_VEHICLES else None
        before = history.at(ins, st[0] - TIMING_SPAN_US)[0] if timed or lag or recorder is not None else None
        if lag:  # a fix later than the latency in use by the state's error is off by g times it
            H = H.copy()
            H[:, lag[0]] = meas.time_gradient(st, before)
        r_time = meas.timing(st, before, 0.0 if lag else self.latency_sigma()) if timed else None
        self._bound_receiver_error(f, kf, recorder)
        speed_before = self.fix_speed
        if f.vel_ne is not None:
            self.fix_speed = (f.time_us, math.hypot(*f.vel_ne), math.atan2(f.vel_ne[1], f.vel_ne[0]))
        if self._scatter is not None:
            self._learn_scatter(f, ins, history, aided)
        sig_h, sig_v, sig_vel = meas.sigmas(f, self.scattered)
        return FixFormed(f, st, y, H, r_time, sig_h, sig_v, sig_vel, meas.groups(f, sig_h, sig_v, sig_vel),
                         speed_before, time_g=None if recorder is None else meas.time_gradient(st, before))

    def gate_fix(self, fx: FixFormed, kf) -> FixFormed:
        """``fx`` formed against the error state (the fix time's part of R in S) and gated."""
        fm = Formed.against(fx.y, fx.H, fx.groups, kf.x, kf.P, fx.r_time)
        fx.fm, fx.nu_l, fx.hph_l = fm, fm.nu.tolist(), fm.hph.tolist()
        fx.tests = self.ctl.gate(fx.nu_l, fx.hph_l, fx.groups)
        return fx

    def spoof_check(self, fx: FixFormed, ne, events: list, vehicle: str | None):
        """The spoofing tests' verdict (None: off); the velocity's test failed where it alone is
        suspect."""
        f = fx.f
        spoof = self.ctl.spoof_check(f.time_us, ne, f, fx.nu_l, fx.hph_l, fx.groups, events, vehicle)
        if spoof is not None and not spoof.refuse and spoof.refuse_vel and f.vel_ne is not None:
            vn = fx.vel_name
            fx.tests[vn] = dataclasses.replace(fx.tests[vn], passed=False, downweighted=False)
        return spoof

    def position_passes(self, fx: FixFormed, kf, recorder=None) -> bool:
        """Whether the position and height pass; where they fail only against the receiver's slow
        error, that error is forgotten and the fix gated again."""
        if fx.pos_ok():
            return True
        g = self._gps
        if not self.ctl.receiver_error_stale(kf, self._model.gps_idx, fx.H, fx.fm.nu, g.pos_gm_h_m, g.pos_gm_v_m,
                                             fx.sig_h, fx.sig_v):
            return False
        self._rejected["gnss: receiver error states re-initialised"] += 1
        self._forget_receiver_error(kf, recorder)
        return self.gate_fix(fx, kf).pos_ok()

    def widen_for_outage(self, fx: FixFormed, kf, since_us: int, recorder=None) -> bool:
        """After an outage of ``since_us``: would the fix pass against the INS widened by what an
        unmodelled acceleration error (``gate.outage_accel_m_s2``) can have done over it? If so,
        P keeps that widening (the filter was surer than it should have been) and ``fx`` is
        gated against it, to be fused; else P is left as it was."""
        a = self._gate_cfg.outage_accel_m_s2
        if a <= 0.0:
            return False
        saved = kf.saved()
        pos_var, vel_var = unaided_reach(a, since_us * 1e-6)
        kf.inflate(self._pos_idx, pos_var)
        kf.inflate(self._vel_idx, vel_var)
        trial = self.gate_fix(dataclasses.replace(fx), kf)
        if not trial.pos_ok():
            kf.restore(saved)
            return False
        fx.fm, fx.nu_l, fx.hph_l, fx.tests = trial.fm, trial.nu_l, trial.hph_l, trial.tests
        self._rejected["gnss: P widened to the outage's reach, fused"] += 1
        if recorder is not None:
            recorder.widened(self._pos_idx + self._vel_idx, np.diag([pos_var] * 3 + [vel_var] * 3))
        return True

    def _bound_receiver_error(self, f: GnssFix, kf, recorder) -> None:
        """A fix whose stated accuracy is below the receiver's slow error (``gps.pos_gm_*``: an RTK
        or DGPS fix from a receiver configured for stand-alone errors) bounds that error: the
        receiver-error states' spread is cut to the accuracy, their correlations with it (a
        congruence, so P stays positive), else fixes good to centimetres would be taken as good
        to a metre."""
        for i, acc in zip(self._model.gps_idx, (f.h_acc_m, f.h_acc_m, f.v_acc_m)):
            if acc is None or not acc > 0.0:
                continue
            var = kf.P[i, i]
            if var > acc * acc:
                k = acc / math.sqrt(var)
                kf.scale_state(i, k)
                if recorder is not None:
                    recorder.rescaled(i, k)

    # ------------------------------------------------------------------ the tests, the update

    def tested(self, fx: FixFormed) -> bool | None:
        """The tests into the ratios and NIS the status shows; whether the velocity passed (None:
        the fix has none)."""
        tests, vn = fx.tests, fx.vel_name
        self.ratios = {"pos": tests["pos"].test_ratio, "hgt": tests["hgt"].test_ratio,
                       "vel": tests[vn].test_ratio if vn else 0.0}
        self.nis.update((n, r.nis / r.dof) for n, r in tests.items())
        return tests[vn].passed if vn else None

    def learn(self, fx: FixFormed, learn_q: bool) -> None:
        """A fused fix's groups to their adaptive R; to the process noise too where ``learn_q``
        (steady aiding)."""
        self.ctl.learn(fx.nu_l, fx.hph_l, fx.groups, fx.tests)
        if self.q_scale is not None and learn_q:
            self._learn_q(fx)

    def _learn_q(self, fx: FixFormed) -> None:
        """Feed the fused, not down-weighted groups of a fix in steady aiding to the adaptive Q
        (the timing part of R, which ``hph_l`` holds, moved to R's side)."""
        r_time = fx.r_time
        for g in fx.groups:
            res = fx.tests[g.name]
            if res.passed and not res.downweighted:
                sub = [r[g.lo:g.hi] for r in fx.hph_l[g.lo:g.hi]]
                r_total = g.r_var * res.r_scale * (g.hi - g.lo)
                if r_time is not None:
                    sub = (np.array(sub) - r_time[g.lo:g.hi, g.lo:g.hi]).tolist()
                    r_total += float(np.trace(r_time[g.lo:g.hi, g.lo:g.hi]))
                if self.q_scale.learn(fx.nu_l[g.lo:g.hi], sub, r_total):
                    self._model.scale_imu_noise(self.q_scale.scale)

    def innovations(self, fx: FixFormed) -> tuple[tuple, tuple]:
        """The innovation and its variance per row (position, and velocity where the fix has
        one), S as the update had it: R with the adaptive (and down-weighting) scale of its
        group; a row no group holds (the vertical velocity of a 2-D fix) at its nominal sigma."""
        n = 6 if fx.f.vel_ne is not None else 3
        r_used = [fx.sig_h * fx.sig_h, fx.sig_h * fx.sig_h, fx.sig_v * fx.sig_v] + [fx.sig_vel * fx.sig_vel] * 3
        for g in fx.groups:
            r_used[g.lo:g.hi] = [g.r_var * fx.tests[g.name].r_scale] * (g.hi - g.lo)
        return tuple(fx.nu_l[:n]), tuple(fx.hph_l[i][i] + r_used[i] for i in range(n))

    @staticmethod
    def down_weighted(fx: FixFormed) -> list[str]:
        return [g.name for g in fx.groups if fx.tests[g.name].downweighted]

    def largest_r_scale(self, fx: FixFormed) -> float:
        return max(r.r_scale for r in fx.tests.values())

    # ------------------------------------------------------------------ learnt from the fixes

    def latency_sigma(self) -> float:
        """How far off the latency in use may be: 0 where it was told, the estimator's spread
        once it has checked the one in use (learnt it, or found it fits as well as its best),
        and before that that of one anywhere on its grid."""
        if self.latency is None:
            return 0.0
        if self._latency_known:
            return LATENCY_LEARNT_SIGMA_S
        return untold_latency_sigma(self.meas.latency_us * 1e-6)

    def learn_latency(self, f: GnssFix, ins, kf, history, recorder=None) -> str | None:
        """The GPS position's step since the last fix against the INS's at the latencies of the
        estimator's grid (:mod:`navsvc.latency`): the step, not the position, so that no error
        of the INS position enters; the position's, not the velocity's, for a receiver whose
        velocity is later than its position (time-differenced: half an epoch) has the
        position's latency in its fixes. A message when a new latency is taken into use."""
        last, self._last_vel_fix = self._last_vel_fix, (f.time_us, f.lat_rad, f.lon_rad, f.alt_m)
        est = self.latency
        steps = None
        if last is not None and 0 < f.time_us - last[0] <= LATENCY_PAIR_US:
            steps = self._step_against_ins(last, f, ins, history, est.grid * 1e6, free=True)
        if steps is None:  # no step, or the history is younger (the INS restarted after the last fix)
            est.restart()
            return None
        dt = (f.time_us - last[0]) * 1e-6
        if not est.add(steps[0] / dt, steps[1] / dt) or est.count < LATENCY_SETTLED or est.count % LATENCY_SETTLED:
            return None
        tau = est.estimate()
        meas = self.meas
        self._latency_known = tau is not None
        # the latency configured (0) must fit clearly worse than the estimate before any is
        # used: on the emitter's survey (white metre noise, no latency) the cost is flat, 0.7 %
        # from end to end, and its least at 135 ms is noise; on the emitted walk (a gait,
        # centimetre fixes, no latency) an early check took 70 ms at 1.1x; on the ArduPilot logs
        # 0.2 s fits 1.3-2x better than 0. Once one is used, the estimate is followed to the grid's step.
        # The estimate is the INS's lag behind the fixes: the fixes' latency less the IMU's delay.
        if tau is None or abs(tau * 1e6 - meas.ins_latency_us) < LATENCY_STEP_US \
                or (self.latency_estimated_s is None and est.gain(meas.ins_latency_us * 1e-6) < LATENCY_CLEAR):
            return None
        lag = self._model.lag_idx
        if lag:  # the latency state's, where it knows it better than the estimator tells it
            sd = math.sqrt(kf.P[lag[0], lag[0]])
            if sd < LATENCY_LEARNT_SIGMA_S and abs(tau * 1e6 - meas.ins_latency_us) < 3e6 * sd:
                return None
        new_us = int(round((tau * 1e6 + meas.imu_delay_us) / LATENCY_STEP_US)) * LATENCY_STEP_US
        # the first latency learnt replaces fixes taken as of their stamps, off by the whole of
        # it: the receiver states hold mostly that; a later one moves them by a few centimetres
        # and the states hold mostly the receiver's own slow error, kept (the car minute: forgotten
        # at 50 -> 20 ms too, 0.37 -> 0.51 m)
        self.remodelled(kf, np.asarray(ins.vel_n) * ((new_us - meas.latency_us) * 1e-6),
                        self.latency_estimated_s is None, recorder)
        meas.latency_us = new_us
        self.latency_estimated_s = meas.latency_us * 1e-6
        if lag:  # what is left of it, the state learns from the fixes from now on
            kf.set_states(lag, [LATENCY_LEARNT_SIGMA_S ** 2], [0.0])
            if recorder is not None:
                recorder.reinitialised(lag, kf.P[lag, lag])
        return "GPS latency estimated: %d ms" % round(meas.latency_us / 1000)

    def take_lag(self, kf) -> str | None:
        """The latency state's estimate into the latency in use (to the microsecond, within the
        estimator's grid), the state less as much: the fixes are formed alike before and after,
        so P stays as it is. A message the first time the state knows it to
        :data:`LATENCY_SAID_SIGMA_S`; from then on it is the latency estimated."""
        lag = self._model.lag_idx
        if not lag:
            return None
        meas = self.meas
        new_us = min(max(meas.latency_us + int(round(float(kf.x[lag[0]]) * 1e6)), 0), int(LATENCY_MAX_S * 1e6))
        if new_us != meas.latency_us:
            kf.shift(lag, [(new_us - meas.latency_us) * 1e-6])
            meas.latency_us = new_us
        first = self.latency_estimated_s is None
        if first and kf.P[lag[0], lag[0]] > LATENCY_SAID_SIGMA_S ** 2:
            return None
        self.latency_estimated_s = new_us * 1e-6
        return "GPS latency estimated: %d ms" % round(new_us / 1000) if first else None

    def learn_earth(self, f: GnssFix, ins, kf, recorder=None) -> str | None:
        """A fused fix to :class:`~navsvc.fix_earth.FixEarth`; where it first finds the fixes on a
        sphere, the INS takes that sphere from now on, the fixes are :meth:`remodelled` and a
        message says so; the sphere it refines after, the INS follows."""
        if self._earth is None or f.vel_ne is None:
            return None
        first = self._earth.sphere_m is None
        sphere = self._earth.add(f.time_us, f.lat_rad, f.lon_rad, f.alt_m, f.vel_ne)
        if sphere is None:
            return None
        self.sphere_m = ins.sphere = sphere
        if not first:  # refined by the fixes since: the INS follows, nothing else is learnt anew
            return None
        self.remodelled(kf, np.zeros(3), True, recorder)
        return "GNSS fixes on a sphere of %.1f km, not the WGS-84 ellipsoid (a simulator's Earth): the INS takes it" \
            % (sphere / 1000.0)

    def learn_lever(self, f: GnssFix, ins, kf, history, last_gyro, fused: bool, vehicle: str | None,
                    recorder=None) -> str | None:
        """A fix to :class:`~navsvc.lever_arm.LeverArmEstimator`: its position step since the
        last fused fix less the free INS's, with the attitude at its measurement time (the INS's
        now turned back at the gyro's rate over the fix's age) and the velocity there; the
        vertical arm only for a ``vehicle`` of :data:`LEVER_VERTICAL`; a fix not fused, or with the
        heading not yet known, ends the block. Where the data refutes an axis of the arm in use,
        the estimate is taken for it, the fixes are :meth:`remodelled` by the antenna's move, and
        a message says so the first time an axis is; a decided axis refined after is logged."""
        est, lag = self.lever, self.meas.ins_latency_us
        last, self._lever_fix = self._lever_fix, (f.time_us, f.lat_rad, f.lon_rad, f.alt_m, lag)
        if not fused or float(self._yaw_row @ kf.P @ self._yaw_row) > LEVER_YAW_SIGMA ** 2:
            self._lever_fix = None
            est.restart()
            return None
        step = None
        # (the latency state's refinements, a few ms at most from fix to fix, do not end a block)
        if last is not None and abs(last[4] - lag) < LATENCY_STEP_US and 0 < f.time_us - last[0] <= LATENCY_PAIR_US:
            steps = self._step_against_ins(last, f, ins, history, np.array([float(lag)]), free=True)
            step = None if steps is None else steps[0] - steps[1][0]
        st = history.at(ins, f.time_us - lag)[0]
        age = (ins.time_us - st[0]) * 1e-6
        back = quat_to_dcm(rotvec_to_quat(-age * np.subtract(last_gyro, ins.gyro_bias_b)))
        est.add(st[0], step, ins.mat_nb() @ back, st[4:7])
        if est.blocks == self._lever_blocks:  # decided on as each block closes
            return None
        self._lever_blocks = est.blocks
        old = self.meas.lever_arm_b
        out = est.refutes(old, vertical=vehicle in LEVER_VERTICAL)
        if out is None:
            return None
        axes, first, theta, se = out
        new = old.copy()
        new[axes] = theta[axes]
        self.meas.set_lever_arm(new)
        sigma = self.lever_learnt[1].copy() if self.lever_learnt is not None else np.full(3, np.nan)
        sigma[axes] = se[axes]
        self.lever_learnt = (new, sigma)
        # (the receiver-error states hold what the old arm left, the first time: forgotten)
        self.remodelled(kf, ins.mat_nb() @ (new - old), bool(first), recorder)
        if not first:  # a decided axis refined: the log's gps_lever_arm_b follows it
            return None
        said = ", ".join("%s %+.3f +- %.3f" % ("xyz"[k], theta[k], se[k]) for k in first)
        return "GNSS antenna lever arm learnt (body FRD, m): %s; in use %s" % (
            said, " ".join("%+.3f" % a for a in new))

    def remodelled(self, kf, off: np.ndarray, forget: bool = True, recorder=None) -> None:
        """The fixes are taken differently from now on: a new latency moves each fix's place on
        the track by ``off`` (NED m: the velocity times the change), a new Earth (``off`` 0)
        changes how their positions and velocities fit. The INS was pulled towards fixes taken
        the old way, so its position is doubted by ``off`` (in a 2 m/s climb, 0.4 m for 0.19 s:
        with P as it was, rejected for 20 s, then reset). Where ``forget``, what the
        receiver-error states learnt from those fixes is that way's error, not the receiver's:
        they go back to their prior, and the position, which followed the fixes less them, is
        doubted by what they held too (ArduPilot 00000005 told nothing: they kept 0.7 m for
        20 s after the latency was learnt)."""
        widen = np.outer(off, off)
        gps = self._model.gps_idx
        if gps and forget:
            b = kf.x[gps].copy()
            widen += np.outer(b, b)
            self._forget_receiver_error(kf, recorder)
        kf.inflate_block(self._pos_idx, widen)
        if recorder is not None:
            recorder.widened(self._pos_idx, widen)

    def _forget_receiver_error(self, kf, recorder=None) -> None:
        """The receiver-error states back to zero at their prior (``gps.pos_gm_*``), uncorrelated."""
        gps, g = self._model.gps_idx, self._gps
        kf.set_states(gps, [s * s for s in (g.pos_gm_h_m, g.pos_gm_h_m, g.pos_gm_v_m)], [0.0] * len(gps))
        if recorder is not None:
            recorder.reinitialised(gps, kf.P[gps, gps])

    def _step_against_ins(self, last: tuple, f: GnssFix, ins, history, lags_us: np.ndarray,
                          free: bool = False) -> tuple | None:
        """The GPS position's step from ``last`` (time, lat, lon, alt) to ``f`` (NED m, 3), and
        the INS's over the same span taken ``lags_us`` earlier (n x 3, as ``lags_us``, which
        rise), the free INS's where ``free`` (:meth:`InsHistory.free_positions`); None where the
        span is older than the INS history."""
        times = np.concatenate([last[0] - lags_us[::-1], f.time_us - lags_us[::-1]])
        r_n, r_e = ins.radii
        scale = np.array([r_n + f.alt_m, (r_e + f.alt_m) * math.cos(f.lat_rad), -1.0])
        pos = (history.free_positions if free else history.positions)(ins, times)
        if pos is None:
            return None
        n = len(lags_us)
        step_gps = np.array([f.lat_rad - last[1], f.lon_rad - last[2], f.alt_m - last[3]]) * scale
        step_ins = pos[n:] - pos[:n]
        return step_gps, (step_ins if free else step_ins * scale)[::-1]

    def _learn_scatter(self, f: GnssFix, ins, history, aided: bool) -> None:
        """The fix's step from the last one against the INS's over the same span (both at their
        measurement times) to :class:`~navsvc.gnss_scatter.FixScatter`, while the INS is aided
        and the latency in use is the one it will keep (a wrong one puts the velocity change
        times its error into every step); once settled, the white sigma it bounds is the fixes'
        (``gps.error_model`` white)."""
        last = self._scatter_fix
        self._scatter_fix = (f.time_us, f.lat_rad, f.lon_rad, f.alt_m)
        if last is None or not aided or (self.latency is not None and not self._latency_known):
            return
        steps = self._step_against_ins(last, f, ins, history, np.array([float(self.meas.ins_latency_us)]))
        if steps is None or not self._scatter.add(f.time_us - last[0], steps[0], steps[1][0], (f.h_acc_m, f.v_acc_m)):
            return
        learnt = self._scatter.learnt(self._gps.scatter_floor_m)
        if learnt is not None:
            self.scattered = learnt

    def inside(self) -> dict:
        """What the log shows of the source besides its status record."""
        out = {"test_ratio": dict(self.ratios), "nis_per_dof": dict(self.nis)}
        if self.q_scale is not None:
            out["q_scale"] = self.q_scale.scale
        if self.latency is not None and self.latency.count:
            out["gps_latency_estimate_s"] = self.latency.estimate()
            out["gps_latency_used_s"] = self.meas.latency_us * 1e-6
        if self.lever_learnt is not None:
            out["gps_lever_arm_b"] = {"m": self.lever_learnt[0].tolist(), "sigma_m": self.lever_learnt[1].tolist()}
        sc = self.scattered
        if sc is not None:
            out["gps_scatter"] = {"white_m": list(self._scatter.white_sigma()), "floor_m": [sc.sigma_h, sc.sigma_v],
                                  "stated_scale": [sc.scale_h, sc.scale_v], "steps": self._scatter.count}
        return out
