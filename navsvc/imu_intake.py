"""The navigator's IMU intake: each sample or run judged, integrated, and what falls due with it.

One corridor for every sample (:mod:`navsvc.strapdown`'s kernel): :meth:`ImuIntake.add_imu`
takes one sample, :meth:`ImuIntake.add_imu_run` a run of a block in one kernel call up to the
first sample at which a covariance step or the GPS timeout falls due (:meth:`ImuIntake.steps_due`,
:meth:`ImuIntake.take_steps`). What the IMU rules find is acted on here: a bad value or a spike
counted and dropped, a gap bridged or taken as a time jump (:meth:`ImuIntake._gap`), a clock that
went back followed to its new timeline (:meth:`ImuIntake._backward_step`).

Contract: a part of :class:`navsvc.navigator.Navigator` (its state is the navigator's). It moves
the IMU clock (``_last_imu_us``, ``_last_gyro``, ``_backward``, ``run_states``, ``_run_why``,
``_run_last``, the kernel's ``_run_limits``), restarts the fix clock
(:class:`navsvc.fix_clock.FixClock`) and ``_last_cov_us`` on a time jump or a new timeline,
counts the samples it drops in ``rejected``, moves the mode from WAITING to ALIGNING once
levelled, and changes ``P`` only through the filter's primitives (``kf.predict``) and the
navigator's error estimator (``tests/test_navigator_size.py`` holds what it assigns).
"""

from __future__ import annotations

import numpy as np

from .error_models import NavPoint
from .strapdown import (LIM_DUE, LIM_HAVE_HELD, LIM_HELD, LIM_LAST, OUT_COLS, RUN_BACKWARD, RUN_DUE, RUN_END,
                        RUN_GAP, RUN_NOT_FINITE, RUN_RANGE, RUN_SPIKE, integrate, integrate_one)
from .types import EventKind, ImuSample, NavMode, NavSolution


class ImuIntake:
    """The IMU inputs of the navigator (a mixin of :class:`navsvc.navigator.Navigator`)."""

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
        if self.mode == NavMode.AIDED and self._fix_clock.lost(t):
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
            due = min(due, self._fix_clock.lost_at_us())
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
        self._fix_clock.restart(t)  # (the fixes' times are of the old timeline: prediction until the next fix)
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
        self._fix_clock.restart(s.time_us)
        if self.ins is not None:
            self.ins.restart(s.time_us)
            self.ins.step(s.time_us, s.gyro_b, s.accel_b)
            self._last_cov_us = s.time_us
            self._history.clear()
            self._record()
        else:
            self._lvl.reset()
        return None
