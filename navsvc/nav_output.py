"""What the navigator's per-sample output needs from x, P and the INS, cached where they change.

P, x and the INS's bias corrections change only at the covariance epochs, the fixes and the
resets, so the output's 1-sigmas, the cascade scheme's correction and the biases reported are
worked out there (:meth:`OutputCache.refresh`), not at every IMU sample.
"""

from __future__ import annotations

import math

import numpy as np

from .error_models import ATT
from .rotation import rotvec_to_quat

NAN3 = (math.nan, math.nan, math.nan)


class OutputCache:
    """The 1-sigmas of position, velocity and attitude; the cascade correction (position and
    velocity errors, the attitude's as a quaternion, the time they were estimated at; None in
    the feedback scheme); the output's gyro and accelerometer biases."""

    __slots__ = ("_to_full", "identity", "_cascade", "sig_pos", "sig_vel", "sig_att", "corr", "bias_out")

    def __init__(self, model, cascade: bool):
        t = self._to_full = model.to_full
        self.identity = bool((t == np.eye(15, t.shape[1])).all()) and t.shape[1] >= 15  # x is the 15 first
        self._cascade = cascade
        self.sig_pos = self.sig_vel = self.sig_att = NAN3
        self.corr = None
        self.bias_out = (NAN3, NAN3)

    def refresh(self, kf, ins) -> None:
        t = self._to_full
        if self.identity:
            d = kf.P.diagonal()[:9].tolist()
        else:
            d = np.einsum("ij,jk,ik->i", t[:9], kf.P, t[:9]).tolist()
        d = [math.sqrt(max(v, 0.0)) for v in d]
        self.sig_pos = (d[0], d[1], d[2])
        self.sig_vel = (d[3], d[4], d[5])
        self.sig_att = (d[6], d[7], d[8])
        gb, ab = ins.gyro_bias_b, ins.accel_bias_b
        if self._cascade:
            c = t @ kf.x
            cq = rotvec_to_quat(c[ATT])
            cl = c.tolist()
            self.corr = (*cl[0:6], tuple(cq.tolist()), ins.time_us)
            # the output's biases: the INS's plus the estimated errors
            gb = (gb[0] + cl[12], gb[1] + cl[13], gb[2] + cl[14])
            ab = (ab[0] + cl[9], ab[1] + cl[10], ab[2] + cl[11])
        self.bias_out = (gb, ab)

    def state_inside(self, model, kf, ins) -> dict:
        """The named error state, P's diagonal, the sensor corrections: for the log."""
        names = model.names
        x = kf.x.tolist()
        full = x if self.identity else (model.to_full @ kf.x).tolist()
        gb, ab = ins.gyro_bias_b, ins.accel_bias_b
        # scale-factor corrections applied so far (feedback scheme): corrected = (measured - bias) * (1 - k)
        ga, gg = ins.accel_gain_b, ins.gyro_gain_b
        return {"state": dict(zip(names, x)), "p_diag": dict(zip(names, kf.P.diagonal().tolist())),
                "gyro_bias_b": [gb[0] + full[12], gb[1] + full[13], gb[2] + full[14]],
                "accel_bias_b": [ab[0] + full[9], ab[1] + full[10], ab[2] + full[11]],
                "accel_scale_b": [1.0 - ga[0], 1.0 - ga[1], 1.0 - ga[2]],
                "gyro_scale_b": [1.0 - gg[0], 1.0 - gg[1], 1.0 - gg[2]]}
