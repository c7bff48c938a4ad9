"""Resets of the error state to a fix: what a reset takes from the fix, and what it doubts.

A reset is the navigator's answer where fusing a fix is not (after a time jump, after fixes
rejected for ``gate.reset_after_s``, on an INS drifting away): the GPS position (and what it
measures of the velocity) is put into the error state with the fix's own covariance, the
receiver's slow error tied to it, and the attitude made as uncertain as an alignment's. Every
change to x and P goes through the filter's primitives (:class:`navsvc.kalman.ErrorStateKalman`).

:class:`Resets` holds the rules of one error model; :class:`FixResets` is the navigator's act of
a reset (a part of :class:`navsvc.navigator.Navigator`, its state the navigator's): the rules
applied in order, the INS levelled where the vehicle is at rest, and the bookkeeping after (the
mode, the fix clock, ``resets``, the RESET event, the smoother's split, the fix's report).
"""

from __future__ import annotations

import math

import numpy as np

from .alignment import course_heading, level
from .aiding.source import full_rows
from .rotation import euler_to_quat, quat_to_euler
from .state_layout import ATT, POS, VEL, rows_of
from .types import EventKind, FixOutcome, FixReport, GnssFix, NavEvent, NavMode

LEVEL_VEHICLES = ("car", "pedestrian")  # taken as not climbing where a fix gives no vertical velocity
NO_COURSE_HEADING = ("multirotor",)  # its course says nothing of its heading (it flies sideways as well)


class Resets:
    """The reset rules of one error model (``model``) and alignment configuration (``align``)."""

    def __init__(self, model, align):
        t = model.to_full
        self.pos_idx, self.vel_idx = full_rows(t, rows_of(POS)), full_rows(t, rows_of(VEL))
        # (state, axis) of the attitude errors a reset doubts: none in a model without a heading
        # error (the paper's), whose resets are the designed answer to its unmodelled heading and
        # say nothing of its tilt (doubting it there made bench paper's 5 Hz gyro_z row up to 2.6x worse)
        self.att_idx = [(int(np.argmax(np.abs(t[ATT.start + i]))), i) for i in range(3)] if t[ATT].any(axis=1).all() else []
        self._gps_idx = model.gps_idx
        self._align = align

    def doubt_attitude(self, kf, tilt_sigma: float | None = None) -> None:
        """Make the attitude at least as uncertain as after an alignment from the course (roll
        and pitch ``tilt_sigma`` if given), with no correlations, so that the fixes that follow
        put it right in seconds (on every reset: after a time jump, or when the INS went so wrong
        that the fixes were rejected)."""
        a = self._align
        tilt = a.tilt_sigma_rad if tilt_sigma is None else tilt_sigma
        sigmas = (tilt, tilt, a.yaw_sigma_course_rad)
        for i, axis in self.att_idx:
            kf.set_states([i], [max(kf.P[i, i], sigmas[axis] ** 2)])

    def level(self, ins, kf, force_b) -> None:
        """Roll and pitch of the INS from the mean specific force ``force_b`` of an IMU at rest,
        as levelling at alignment takes them (the heading kept), their errors restarted at zero
        with a levelling's sigma. Doubting the attitude gives the tilt an alignment's sigma,
        which cannot bring back one gone wrong by tens of degrees: after the crash in ArduPilot
        SITL 00000113 (bounces at 260 deg/s and 15 g, sampled at 25 Hz) the INS lay 21 deg off
        in pitch on the ground and was reset three times in 5 s."""
        roll, pitch = level(force_b)
        yaw = quat_to_euler(ins.quat_nb).tolist()[2]
        ins.qw, ins.qx, ins.qy, ins.qz = euler_to_quat(roll, pitch, yaw).tolist()
        tilt = [i for i, axis in self.att_idx if axis < 2]
        kf.set_states(tilt, [self._align.tilt_sigma_rad ** 2] * len(tilt), [0.0] * len(tilt))

    def at_rest(self, kf, ins, nu, vel_rows: int, vd: tuple | None, sig_vel: float) -> tuple:
        """(nu, vd) of a reset with the vehicle at rest: nothing moved since the fix, so the
        INS's velocity now is all error (what it gained since the fix's time came of the tilt
        just levelled), and it is not climbing; :meth:`to_gps` then carries the position over
        the fix's age by it, as it moved the INS meanwhile."""
        nu, v = np.array(nu, float), ins.vel_n
        for k in range(vel_rows):
            nu[3 + k] = v[k] - kf.x[self.vel_idx[k]]
        return nu, ((v[2], sig_vel) if vel_rows < 3 else vd)

    def vertical(self, kf, nu, has_vd: bool, vel_too: bool, height_drift: float | None, rejected_s: float,
                 sig_v: float, sig_vel: float, vehicle: str | None) -> tuple | None:
        """(value, 1-sigma) of the vertical velocity error to reset to where the fix has none, or
        None (kept). Where the rejected run's height drifted (``height_drift``, m/s, over
        ``rejected_s``), that drift is the vertical velocity's error; else a car or a walker is
        taken as not climbing, and another vehicle keeps its INS's. A zero put into a climbing
        copter had its height run away, rejected, reset and running away again every
        ``gate.reset_after_s`` (ArduPilot SITL with its GPS lag not told: 100 s of 140 lost)."""
        if has_vd:
            return None
        if height_drift is not None:
            # two fixes' noise over the run, and half the drift for one that was not steady
            return height_drift, math.hypot(math.sqrt(2.0) * sig_v / rejected_s, 0.5 * height_drift)
        if vel_too and vehicle in LEVEL_VEHICLES:
            return nu[5] + kf.x[self.vel_idx[2]], sig_vel  # the INS's vertical velocity against 0
        return None

    def to_gps(self, kf, nu, sig_h, sig_v, sig_vel, vel_rows: int, vd: tuple | None = None,
               age_s: float = 0.0) -> None:
        """Put the GPS position (and the first ``vel_rows`` of its velocity) into the error state
        with the fix's own covariance; ``vd``: (value, 1-sigma) of the vertical velocity error
        where the fix has none. The fix is of ``age_s`` ago: a velocity error set here was there
        over that time, and the position error now is the fix's plus what it moved since (without
        it a reset after a bridged gap's tilt left the INS 0.5 m off, 2.6 m/s times 0.2 s, and
        the next fixes were rejected for 20 s more)."""
        idx = list(self.pos_idx)
        sig = [sig_h, sig_h, sig_v]
        vals = list(nu[0:3] + kf.x[idx])  # y = nu + H x: the measured INS-minus-GPS difference
        if vel_rows:
            vel = self.vel_idx[:vel_rows]
            idx += vel
            sig += [sig_vel] * vel_rows
            vals += list(nu[3:3 + vel_rows] + kf.x[vel])
        if vd is not None and vel_rows < 3:
            idx.append(self.vel_idx[2])
            sig.append(vd[1])
            vals.append(vd[0])
        for k, i in enumerate(idx[3:]):
            vals[k] += age_s * (vals[3 + k] - kf.x[i])
        kf.set_states(idx, [s * s for s in sig], vals)
        self.tie_to_gps(kf)

    def tie_to_gps(self, kf) -> None:
        """The INS position was just set from a fix: its error is the fix's, the receiver's slow
        part included (INS = truth + b + w, so cov(dp, b) = P_b: without this P would claim the
        INS knows where it is to the white noise alone)."""
        if self._gps_idx:
            kf.tie(self.pos_idx, self._gps_idx)

    def heading_from_course(self, ins, kf, f, vel_sigma: float, vehicle: str | None) -> bool:
        """After a time jump, the heading from the GPS course, at speed (roll and pitch kept, the
        heading's uncertainty an alignment's from the course); True if taken. A vehicle can turn
        any amount in a gap; the INS's old heading would then keep it rejecting good fixes for good."""
        a = self._align
        if vehicle in NO_COURSE_HEADING or f.vel_ne is None or math.hypot(*f.vel_ne) < a.course_min_speed:
            return False
        roll, pitch, _ = quat_to_euler(ins.quat_nb).tolist()
        heading = course_heading(f, a, vel_sigma)
        q = euler_to_quat(roll, pitch, heading.yaw)
        ins.qw, ins.qx, ins.qy, ins.qz = q.tolist()
        yaw = next((i for i, axis in self.att_idx if axis == 2), None)
        if yaw is not None:
            kf.set_states([yaw], [heading.sigma ** 2], [0.0])
        return True


class FixResets:
    """The resets of the navigator to a fix (a mixin of :class:`navsvc.navigator.Navigator`)."""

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
        age = max(self.ins.time_us - (f.time_us - self._gnss.meas.ins_latency_us), 0) * 1e-6
        if rest and vel_too:
            nu, vd = resets.at_rest(kf, self.ins, nu, vel_rows, vd, sig_vel)
        resets.to_gps(kf, nu, sig_h, sig_v, sig_vel, vel_rows, vd, age)
        self.gnss.forget()
        self._fix_clock.fused(f.time_us)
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
