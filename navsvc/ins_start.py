"""The navigator's start: the INS and the error state begun from a given state or at a fix.

:meth:`InsStart.initialize` starts at a known state (the paper starts at truth);
:meth:`InsStart._align` at the first fix once the IMU is levelled and a heading is known
(:func:`navsvc.alignment.start_at_fix`: from the course, the magnetometer or configured), the
magnetic model's declination read for the date (:meth:`InsStart.set_date`), and Q raised to the
IMU noise measured at rest where it is above the configured (:meth:`InsStart._noise_at_rest`).

Contract: a part of :class:`navsvc.navigator.Navigator` (its state is the navigator's). It makes
``ins`` and ``kf`` (``P0`` from the model's initial covariance, tied to the fix through
:meth:`navsvc.reset.Resets.tie_to_gps`), and sets the mode, ``origin``, the fix clock's last
fused fix, ``_last_imu_us``, ``_last_cov_us``, ``noise_at_rest``, ``_year`` and the count of a
date or place outside the magnetic model in ``rejected`` (``tests/test_navigator_size.py`` holds
what it assigns).
"""

from __future__ import annotations

import math

import numpy as np

from . import geomag
from .alignment import declination, start_at_fix
from .kalman import ErrorStateKalman
from .strapdown import Strapdown
from .types import EventKind, FixOutcome, FixReport, GnssFix, NavEvent, NavMode


class InsStart:
    """The start of the navigator's INS (a mixin of :class:`navsvc.navigator.Navigator`)."""

    def initialize(self, time_us: int, lat_rad: float, lon_rad: float, alt_m: float, vel_n, quat_nb) -> None:
        """Start the INS at a known state, skipping alignment (the paper starts at truth)."""
        a = self.config.align
        self._start(time_us, lat_rad, lon_rad, alt_m, vel_n, quat_nb, a.init_pos_sigma_m, a.init_vel_sigma_m_s,
                    (a.init_att_sigma_rad,) * 3)
        self._last_imu_us = None  # the next sample, at or after time_us, starts the first interval
        self.mode = NavMode.PREDICTION
        self._events.append(NavEvent(time_us, EventKind.ALIGNED, "initialised from a given state"))

    def _start(self, time_us, lat, lon, alt, vel_n, quat_nb, pos_sigma, vel_sigma, att_sigma, gyro_bias=None,
               level_s=0.0, from_fix=False) -> None:
        self.ins = Strapdown(time_us, lat, lon, alt, vel_n, quat_nb, self._gnss.sphere_m)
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

    def _align(self, f: GnssFix) -> FixReport:
        """The INS started from the fix once levelled and a heading is known
        (:func:`navsvc.alignment.start_at_fix`)."""
        lvl, a = self._lvl, self.config.align
        if self._last_imu_us is None or lvl.count == 0:
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, "waiting for IMU data")
        st = start_at_fix(lvl, f, a, self._gnss.meas, lambda: self._declination(f), self._last_imu_us,
                          self._gnss.sphere_m)
        if isinstance(st, str):
            return self._report(f.time_us, FixOutcome.USED_FOR_ALIGNMENT, st)
        self._start(self._last_imu_us, st.lat, st.lon, st.alt, st.vel_n, st.quat_nb, st.pos_sigma, st.vel_sigma,
                    st.att_sigma, st.gyro_bias, st.level_s, from_fix=True)
        self.mode = NavMode.AIDED
        self._fix_clock.fused(f.time_us)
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

    def set_date(self, year: float) -> None:
        """The decimal year (from a wall clock or a log's GPS time), for the magnetic model (read
        now, before the samples: its first use comes at alignment)."""
        self._year = year
        geomag.load(year)
