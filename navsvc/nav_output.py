"""What the navigator's per-sample output needs from x, P and the INS, cached where they change.

P, x and the INS's bias corrections change only at the covariance epochs, the fixes and the
resets, so the output's 1-sigmas, the cascade scheme's correction and the biases reported are
worked out there (:meth:`OutputCache.refresh`), not at every IMU sample.

:class:`NavOutputs` assembles the navigator's outputs from that cache and the INS (a part of
:class:`navsvc.navigator.Navigator`, its state the navigator's; it reads it and changes nothing
of the estimate, writing only the events it drains and the local frame it makes on first use):
the per-sample solution, the status, the events drained, the position and velocity covariance,
and what the log holds of the filter (``inside``, ``aid_summary``).
"""

from __future__ import annotations

import math

import numpy as np

from . import earth
from .state_layout import ATT, BA, BG, N_FULL, POS, VEL
from .rotation import quat_product, rotvec_to_quat
from .types import FilterStatus, NavEvent, NavSolution

NAN3 = (math.nan, math.nan, math.nan)


def _plus(a, b) -> tuple:
    """The sum of two 3-vectors (a bias and its estimated error), as floats."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


class OutputCache:
    """The 1-sigmas of position, velocity and attitude; the cascade correction (position and
    velocity errors, the attitude's as a quaternion, the time they were estimated at; None in
    the feedback scheme); the output's gyro and accelerometer biases; ``lead_s``: how much later
    than the INS the output's position is (the IMU's delay: the INS is as late as its samples)."""

    __slots__ = ("_to_full", "identity", "_cascade", "sig_pos", "sig_vel", "sig_att", "corr", "bias_out", "lead_s")

    def __init__(self, model, cascade: bool, lead_s: float = 0.0):
        t = self._to_full = model.to_full
        self.identity = bool((t == np.eye(N_FULL, t.shape[1])).all()) and t.shape[1] >= N_FULL  # x: the layout first
        self._cascade = cascade
        self.sig_pos = self.sig_vel = self.sig_att = NAN3
        self.corr = None
        self.bias_out = (NAN3, NAN3)
        self.lead_s = lead_s

    def refresh(self, kf, ins) -> None:
        t = self._to_full
        if self.identity:
            d = kf.P.diagonal()[:ATT.stop].tolist()
        else:
            d = np.einsum("ij,jk,ik->i", t[:ATT.stop], kf.P, t[:ATT.stop]).tolist()
        d = [math.sqrt(max(v, 0.0)) for v in d]
        self.sig_pos = tuple(d[POS])
        self.sig_vel = tuple(d[VEL])
        self.sig_att = tuple(d[ATT])
        gb, ab = ins.gyro_bias_b, ins.accel_bias_b
        if self._cascade:
            c = t @ kf.x
            cq = rotvec_to_quat(c[ATT])
            cl = c.tolist()
            self.corr = (*cl[POS], *cl[VEL], tuple(cq.tolist()), ins.time_us)
            # the output's biases: the INS's plus the estimated errors
            gb = _plus(gb, cl[BG])
            ab = _plus(ab, cl[BA])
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
                "gyro_bias_b": list(_plus(gb, full[BG])),
                "accel_bias_b": list(_plus(ab, full[BA])),
                "accel_scale_b": [1.0 - ga[0], 1.0 - ga[1], 1.0 - ga[2]],
                "gyro_scale_b": [1.0 - gg[0], 1.0 - gg[1], 1.0 - gg[2]]}


class NavOutputs:
    """The outputs of the navigator (a mixin of :class:`navsvc.navigator.Navigator`)."""

    def aid_summary(self) -> dict:
        """Each source that was asked: fused and refused counts and its last test ratio (the
        run's summary; the log has the whole status records)."""
        return {src.status.name: {"fused": src.status.fused_count, "refused": src.status.refused_count,
                                  "test_ratio": src.status.test_ratio}
                for src in self._sources() if src.status.fused_count or src.status.refused_count}

    def status(self) -> FilterStatus:
        t, ratios, o = self._last_imu_us or 0, self._gnss.ratios, self._out
        since = self._fix_clock.since_fused(t)
        return FilterStatus(
            time_us=t, mode=self.mode, aligned=self.ins is not None,
            gps_glitch=self.gnss.reject_since_us is not None or self.gnss.spoofed(),
            time_since_fix_us=None if since is None else max(0, since),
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
        t = self.model.to_full[POS.start:VEL.stop]
        return t @ self.kf.P @ t.T

    def inside(self) -> dict:
        """Named error-state estimates, biases, covariance diagonal, last innovations: for the log."""
        # (an enum's _name_: its .name runs Python code, and this is asked at 10 Hz)
        out = {"mode": self.mode._name_, "model": self.model.name, "scheme": self.config.scheme,
               "rejected": dict(self.rejected)}
        if self.kf is not None:
            out.update(self._out.state_inside(self.model, self.kf, self.ins))
        r = self._last_report
        if r is not None:
            out["innovation"] = list(r.innovation)
            out["innovation_var"] = list(r.innovation_var)
            out["last_fix_outcome"] = r.outcome._name_
        sources = self._sources()
        for src in sources:
            out.update(src.inside())
        for src in sources[1:]:  # (GNSS's are those of every group it has tested, in its inside)
            out["nis_per_dof"].update(src.status.nis)
        if self.aiding:
            out["aid_fused"] = dict(self.aiding)
        out["aid"] = {src.status.name: src.status_dict() for src in sources}
        if self.noise_at_rest is not None:
            out["noise_at_rest"] = {"accel": self.noise_at_rest[0], "gyro": self.noise_at_rest[1]}
        out["r_scale"] = {k: g.r_scale for k, g in self.gnss.gates.items()}
        return out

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
        if o.lead_s:  # the motion the INS will show the IMU's delay later, along its velocity
            lat += vel[0] * o.lead_s / (r_n + alt)
            lon += vel[1] * o.lead_s / ((r_e + alt) * math.cos(lat))
            alt -= vel[2] * o.lead_s
        fused = self._fix_clock.fused_us
        since = None if fused is None else time_us - fused
        gb, ab = o.bias_out
        return NavSolution(time_us, self.mode, lat, lon, alt, self._local(lat, lon, alt), vel, quat,
                           o.sig_pos, o.sig_vel, o.sig_att, gb, ab, since)

    def _local(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """NED about the origin."""
        if self._frame is None:
            self._frame = earth.LocalFrame(self.origin)
        return self._frame.ned(lat, lon, alt)
