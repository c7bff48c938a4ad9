"""An IMU gap bridged: the noise the straight line across it may miss, and the fixes it hides.

Up to ``imu.max_coast_s`` a gap is integrated across with the rate and force taken linear
between the samples either side (:meth:`navsvc.strapdown.Strapdown.step`). The samples are
point samples (MAVLink's RAW_IMU, HIGHRES_IMU), not the integrated increments an autopilot's
own estimator reads, so the motion inside a gap is unseen: :class:`GapBridge` adds what the
line may miss to the covariance step that covers the gap, and says which fixes, of a time
before it, are to be left out.
"""

from __future__ import annotations

import math

import numpy as np

from .state_layout import ATT, N_FULL, POS, VEL
from .rotation import skew


class GapBridge:
    """The noise of the bridged gaps not yet taken by a covariance step (``to_full``: the error
    state to the full model's 15), and the last gap: (end, velocity and attitude 1-sigma added)."""

    __slots__ = ("_to_full", "_q", "bridged")

    def __init__(self, to_full: np.ndarray):
        self._to_full = to_full
        self._q: np.ndarray | None = None
        self.bridged: tuple | None = None

    def add(self, end_us: int, dt_s: float, last: np.ndarray, rate_b, force_b, mat_before: np.ndarray,
            mat_after: np.ndarray) -> None:
        """A gap of ``dt_s`` ended at ``end_us`` by the sample ``rate_b``, ``force_b``; ``last``
        the last ordinary sample before it (rate, force: NaN when there is none).

        Where the rate changed by ``dw`` across it, the change may have come anywhere in the gap:
        the line's increment is then off by up to ``dw dt / 2`` each way. Where the body turned
        at either end, the turn may have peaked between them (two samples on a manoeuvre's
        flanks): the line is then off by up to that end's rate times ``dt / 2``. The larger, per
        body axis, is one sigma of the rotation; ``df dt / 2`` of the velocity. The sensors'
        white noise over the gap (Q) is no measure of it: behind MAVProxy a 240 ms gap at the
        start of a 100 deg/s roll left the INS 6 deg off in roll and pitch with an attitude
        sigma of 0.6 deg, and the fixes were rejected for 20 s (ArduPilot SITL 00000004); one
        across the roll's peak, 45 and 53 deg/s at its ends, missed 7 deg. In steady flight it
        adds nothing that matters; a steady 20 deg/s turn gets 2.4 deg of heading sigma."""
        if not np.isfinite(last).all():
            return
        half = 0.5 * dt_s
        q = np.zeros((N_FULL, N_FULL))
        w0, w1 = np.abs(last[:3]), np.abs(rate_b)
        dw = (np.maximum(np.maximum(w0, w1), np.abs(np.subtract(rate_b, last[:3]))) * half) ** 2
        df = (np.subtract(force_b, last[3:]) * half) ** 2
        # the body may have turned across the gap: its axes as before and after it, half each
        # (a 14 deg roll in the gap put some of a pitch error into the heading)
        mats = (mat_before, mat_after)
        for c in mats:
            q[ATT, ATT] += 0.5 * (c * dw) @ c.T
            q[VEL, VEL] += 0.5 * (c * df) @ c.T
        # taken as entering at the gap's middle and carried to its end by F's position-velocity
        # and velocity-attitude terms (a velocity error from the gap has a position error with it)
        carry = np.eye(N_FULL)
        carry[POS, VEL] = half * np.eye(3)
        carry[VEL, ATT] = half * skew(0.25 * (mats[0] + mats[1]) @ np.add(force_b, last[3:]))
        q = carry @ q @ carry.T
        d = q.diagonal()
        self.bridged = (end_us, math.sqrt(d[VEL].max()), math.sqrt(d[ATT].max()))
        t = self._to_full
        q = t.T @ q @ t
        self._q = q if self._q is None else self._q + q

    def take(self) -> np.ndarray | None:
        """The noise added since the last call (error-state order), for the covariance step."""
        q, self._q = self._q, None
        return q

    def hides(self, st_us: int, ins, sig_pos: float, sig_vel: float) -> bool:
        """Is a fix of the time ``st_us`` one to leave out because a bridged gap came between
        then and now? H carries the error now back to the fix's time by F alone, which is wrong
        across the bridge's noise: a height fix of the middle of a gap made a 0.5 m/s vertical
        velocity error 1.4 m/s. Such a fix is left out where what the bridge may have added (its
        velocity sigma, and the attitude's, through gravity, over the fix's age) is above the
        fix's own sigmas; else it is fused, its error below the fix's noise."""
        b = self.bridged
        if b is None or st_us >= b[0]:
            return False
        age = (ins.time_us - st_us) * 1e-6
        unseen = math.hypot(b[1], ins.gravity * b[2] * age)
        return unseen > sig_vel or unseen * age > sig_pos
