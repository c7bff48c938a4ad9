"""The navigator's fix update: one GNSS fix formed, gated, decided on, and fused or reset to.

:meth:`FixUpdate._lkf_update` is the LKF's measurement step for a fix: the source
(:class:`navsvc.aiding.gnss.GnssSource`) forms it against the INS at its measurement time and
gates it per group; :class:`navsvc.gnss_control.GnssControl` decides (fused, glitch, reset,
refused as spoofed, the timers); what they say is acted on here: the fusion through the
navigator's one update (``_fuse``), the mode and its events, the counts, the fix's report.

Contract: a part of :class:`navsvc.navigator.Navigator` (its state is the navigator's). It
writes the mode, the fix clock's last fused fix, ``fixes_accepted``, ``fixes_rejected``,
``_last_report``, the counts in ``rejected`` and the IMU steps' jolt sums of ``_run_limits``;
``P`` and ``x`` change only through the filter's primitives (the update, the resets of
:mod:`navsvc.reset`, the feedback). ``tests/test_navigator_size.py`` holds what it assigns.
"""

from __future__ import annotations

import math

import numpy as np

from .gnss_control import Verdict
from .strapdown import LIM_GAP, LIM_JOLT_ATT, LIM_JOLT_VEL, ZERO3, correct
from .types import EventKind, FixOutcome, FixReport, GnssFix, NavEvent, NavMode

class FixUpdate:
    """The GNSS fix update of the navigator (a mixin of :class:`navsvc.navigator.Navigator`)."""

    def _lkf_update(self, f: GnssFix) -> FixReport:
        """Fuse one fix (:class:`navsvc.aiding.gnss.GnssSource`): formed against the INS at its
        measurement time, gated per group, decided on by :class:`GnssControl`; fused (adaptive
        R, Joseph form) or the INS reset to it."""
        ins, kf, src, ctl, clock = self.ins, self.kf, self._gnss, self.gnss, self._fix_clock
        if ins.time_us > self._last_cov_us:
            self._ins_error_estimator()
        aided = self.mode == NavMode.AIDED
        learn_latency = src.latency is not None and aided and clock.settled(f.time_us)
        fx = src.form(f, ins, kf, self._history, self._last_gyro, aided, self.recorder, self.vehicle)
        if f.time_us - src.meas.ins_latency_us - ins.time_us > self._run_limits[LIM_GAP]:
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
        since = clock.since_fused(f.time_us) or 0
        # (only where fixes did not come: a glitch, fixes that came and were rejected, is no outage)
        widened = not pos_ok and self.mode == NavMode.PREDICTION and clock.back_after_outage(f.time_us, since) \
            and src.widen_for_outage(fx, kf, since, self.recorder)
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
                self.recorder.fix_fused(fx.time_g, src.meas.ins_latency_us * 1e-6, (f.lat_rad, f.lon_rad, f.alt_m),
                                        ins.sphere)
        innov, innov_var = src.innovations(fx)
        verdict, outcome, reason = self._verdict(fx, pos_ok, vel_passed)
        self._learn_from_fix(f, verdict is Verdict.FUSED, learn_latency)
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

    def _learn_from_fix(self, f: GnssFix, fused: bool, learn_latency: bool) -> None:
        """After the update, what the fix teaches of the fixes themselves: their Earth (from a
        fused one), their latency and the antenna's lever arm (a new one applies from the next fix,
        formed with it); each
        said once as it is taken into use."""
        src, ins, kf = self._gnss, self.ins, self.kf
        said = [src.take_lag(kf) if fused else None, src.learn_earth(f, ins, kf, self.recorder) if fused else None,
                src.learn_latency(f, ins, kf, self._history, self.recorder) if learn_latency else None,
                src.learn_lever(f, ins, kf, self._history, self._last_gyro, fused and self.mode == NavMode.AIDED,
                                self.vehicle, self.recorder) if src.lever is not None else None]
        for text in said:
            if text is not None:
                self._events.append(NavEvent(self._last_imu_us, EventKind.ALIGNED, text))

    def _verdict(self, fx, pos_ok: bool, vel_passed: bool | None) -> tuple:
        """The position's fate (:meth:`GnssControl.position_verdict`) acted on: the mode, the
        counts, the events, a reset; (verdict, outcome, reason)."""
        f, ctl, t = fx.f, self.gnss, self.ins.time_us
        was_glitch = ctl.reject_since_us is not None
        verdict = ctl.position_verdict(pos_ok, f.time_us, fx.nu_l)
        if verdict is Verdict.FUSED:
            self._fix_clock.fused(f.time_us)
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
            d = correct(ins.s, undo, ZERO3, ZERO3)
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

    def _report(self, t: int, outcome: FixOutcome, reason: str, ratio_pos: float = 0.0,
                ratio_vel: float = 0.0) -> FixReport:
        rep = FixReport(t, outcome, reason, ratio_pos, ratio_vel, self.gnss.gates["pos"].r_scale, (), ())
        self._last_report = rep
        return rep
