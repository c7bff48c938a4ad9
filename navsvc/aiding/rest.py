"""Is the vehicle at rest? One judgement per covariance epoch, shared by the zero-velocity
and the zero-rate sources (:mod:`navsvc.aiding.zupt`, :mod:`navsvc.aiding.zaru`)."""

from __future__ import annotations

from ..constraints import StillDetector
from .source import Epoch

RECENT_FIX_US = 1_000_000  # a fix this recent that saw the vehicle moving says it is not at rest


class AtRest:
    """The IMU still over a window (:class:`navsvc.constraints.StillDetector`, fed every
    epoch's motion), and the INS and the last fix slow: an IMU cannot tell rest from a smooth
    ride at constant velocity, nor a slow turn from its bias."""

    def __init__(self, cfg):
        self._max_speed = cfg.still_max_speed_m_s
        self._still = StillDetector(cfg.still_window_s, cfg.still_rate_sigma_rad_s, cfg.still_force_sigma_m_s2)
        self._seen: Epoch | None = None
        self._rate: tuple | None = None

    def restart(self) -> None:
        """Forget the window (after a time jump: rest before it says nothing of after it)."""
        self._still.reset()
        self._seen = self._rate = None

    def still_force(self, gravity: float) -> tuple | None:
        """The window's mean specific force (m/s^2, body axes) if the IMU is still over it, else
        None (the IMU alone: the INS's and the fixes' speed are not asked)."""
        return self._still.mean_force() if self._still.still(gravity) is not None else None

    def mean_rate(self, ep: Epoch) -> tuple | None:
        """The window's mean rate if at rest at ``ep``, else None (the detector fed once an epoch)."""
        if ep is self._seen:
            return self._rate
        self._seen = ep
        dt, rate_b, force_b, w2, f2 = ep.motion
        if dt > 0.0:
            self._still.add(dt, rate_b, force_b, w2, f2)
        ins = ep.ins
        rate = self._still.still(ins.gravity)
        vn, ve, vd = ins.vel_n
        fix_t, fix_speed, _ = ep.fix_speed
        slow = self._max_speed
        self._rate = rate if rate is not None and vn * vn + ve * ve + vd * vd <= slow ** 2 and not (
            ep.t - fix_t < RECENT_FIX_US and fix_speed > slow) else None
        return self._rate
