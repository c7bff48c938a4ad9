"""GNSS control: what becomes of a formed fix. Gating, down-weighting, and the reset policies
with their timers.

The maths (innovation, H, R) is :class:`navsvc.measurements.GnssPosVel`'s; the update is the
navigator's. Here the decisions, each readable on its own:

* **gate** each group (horizontal position, height, velocity) with a chi-square test, and
  down-weight the ones between the soft and the hard threshold (the paper's adaptive R);
* **ride out a glitch**: a position that fails the gate is rejected and the INS carries on;
* **reset after a persistent rejection** (``gate.reset_after_s``): the INS, not the GPS, is
  lost then;
* **reset on a drifting INS** (``gate.vel_reset_after_s``): the velocity and the position both
  rejected, the position moving away as the velocity disagreement says;
* **reset after a time jump**: the first fix after one is not gated, it resets;
* **forget a stale receiver error**: a fix that would pass with the receiver's slow error
  back at its prior re-initialises those states;
* **suspect the IMU** when resets forced by rejected fixes come too often;
* **refuse a spoofed GNSS** (``filter.spoof``, :mod:`navsvc.spoofing`): once its tests
  suspect the fixes, none is fused, the INS carries on, and no reset takes it to them, until
  they agree with the INS again.
"""

from __future__ import annotations

import collections
import enum
import math

import numpy as np

from .kalman import Gate, GroupTest
from .spoofing import SpoofDetector, SpoofVerdict
from .types import EventKind, NavEvent

# this many resets forced by rejected fixes within this window: the INS, not the GPS, is suspect
SUSPECT_RESETS, SUSPECT_WINDOW_US = 3, 60_000_000


class Verdict(enum.Enum):
    FUSED = "fused"
    GLITCH = "first rejection"  # a new run of rejected positions starts
    REJECTED = "rejected"
    RESET = "reset"  # rejected for gate.reset_after_s: reset the INS to GPS


class GnssControl:
    """The decisions on GNSS fixes and their state (gates, timers, recent resets)."""

    def __init__(self, gate_cfg, spoof_cfg=None):
        g = self.cfg = gate_cfg
        self.spoof = SpoofDetector(spoof_cfg, g.outage_accel_m_s2) \
            if spoof_cfg is not None and spoof_cfg.enabled else None
        # (fix time, INS time, the error estimate fed back into the INS) of the fixes fused lately, to
        # undo those a detection finds spoofed
        self._fed: collections.deque = collections.deque()
        self.gates = {"pos": Gate(2, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max),
                      "hgt": Gate(1, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max),
                      "vel2": Gate(2, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max),
                      "vel3": Gate(3, g.gate_prob, g.downweight_prob, g.adapt_window, g.r_scale_max)}
        self._guessed_min = g.r_scale_min_guessed
        self.reject_since_us: int | None = None
        self._reject_nu = (0.0, 0.0, 0.0, 0.0, 0.0)  # position N, E, D and velocity N, E innovations then
        self.vel_reject_since_us: int | None = None
        self.jump_us: int | None = None  # the length of a time jump not yet followed by a fix
        self._suspect_resets: collections.deque = collections.deque()  # times of recent forced resets
        self.suspect_until_us = -1  # the INS is suspect (status) until then

    # ------------------------------------------------------------------ gating

    def gate(self, nu_l: list, hph_l: list, groups) -> dict[str, GroupTest]:
        """Each group's verdict, on plain floats (a fix's groups are 1 to 3 numbers each)."""
        return {g.name: self.gates[g.name].test(nu_l[g.lo:g.hi], [r[g.lo:g.hi] for r in hph_l[g.lo:g.hi]], g.r_var)
                for g in groups}

    def learn(self, nu_l: list, hph_l: list, groups, tests: dict[str, GroupTest]) -> None:
        """Feed the fused groups to their adaptive R: a stated sigma is the least R believed, a
        guessed one may shrink to ``gate.r_scale_min_guessed`` of its variance."""
        for g in groups:
            if tests[g.name].passed:
                self.gates[g.name].learn(nu_l[g.lo:g.hi], [r[g.lo:g.hi] for r in hph_l[g.lo:g.hi]], g.r_var,
                                         self._floor(g))

    def receiver_error_stale(self, kf, gps_idx, H, nu_all, gm_h: float, gm_v: float, sig_h: float,
                             sig_v: float) -> bool:
        """Would the fix pass if the receiver's slow error were forgotten (back to its prior)?

        A ramp glitch the gate let in lives on in the GNSS error states; when the receiver
        snaps back, good fixes then disagree with that estimate, not with the INS.
        """
        if not gps_idx:
            return False
        nu = nu_all[0:3] - kf.x[gps_idx]  # with x_b = 0 (H has -I on the receiver states)
        h = H[0:3].copy()
        h[:, gps_idx] = 0.0
        hph = h @ kf.P @ h.T + np.diag([gm_h ** 2, gm_h ** 2, gm_v ** 2])
        pos = self.gates["pos"].test(nu[0:2].tolist(), hph[0:2, 0:2].tolist(), sig_h * sig_h)
        hgt = self.gates["hgt"].test(nu[2:3].tolist(), hph[2:3, 2:3].tolist(), sig_v * sig_v)
        return pos.passed and hgt.passed

    # ------------------------------------------------------------------ reset policies

    def velocity_reset_due(self, vel_passed: bool | None, pos_ok: bool, t_us: int, nu_l: list,
                           sig_h: float) -> float | None:
        """Seconds of rejected velocity when the drifting-INS reset is due, else None
        (``vel_passed`` None: the fix has no velocity). A position that still agrees says the
        receiver's velocity is what is wrong: no reset then."""
        if vel_passed is None or vel_passed:
            self.vel_reject_since_us = None
            return None
        since = self.vel_reject_since_us
        if since is None:
            self.vel_reject_since_us = t_us
            return None
        after = self.cfg.vel_reset_after_s
        if not pos_ok and t_us - since >= after * 1e6 and self._ins_drifted(nu_l, t_us, sig_h, after):
            return (t_us - since) * 1e-6
        return None

    def _ins_drifted(self, nu: list, t_us: int, sig_h: float, min_s: float) -> bool:
        """Whether the INS is drifting away from GPS rather than GPS jumping: since the position
        was first rejected (``min_s`` ago at least), its disagreement has grown as the velocity
        disagreement says it would (INS minus GPS, both; within half of that and 1.5 sigma of a
        fix). A glitch that offsets GPS position and velocity together keeps the position
        disagreement steady instead."""
        t0 = self.reject_since_us
        if t0 is None or t_us - t0 < min_s * 1e6:
            return False
        secs = (t_us - t0) * 1e-6
        n0, e0, _d0, vn0, ve0 = self._reject_nu
        vn, ve = 0.5 * (vn0 + nu[3]), 0.5 * (ve0 + nu[4])
        off = math.hypot(nu[0] - n0 - vn * secs, nu[1] - e0 - ve * secs)
        return off <= 0.5 * math.hypot(vn, ve) * secs + 1.5 * sig_h

    def position_verdict(self, pos_ok: bool, t_us: int, nu_l: list) -> Verdict:
        """The position's fate, and the glitch timer it moves."""
        if pos_ok:
            self.reject_since_us = None
            return Verdict.FUSED
        if self.reject_since_us is None:
            self.reject_since_us = t_us
            self._reject_nu = (nu_l[0], nu_l[1], nu_l[2], nu_l[3], nu_l[4])
            return Verdict.GLITCH
        if t_us - self.reject_since_us >= self.cfg.reset_after_s * 1e6:
            return Verdict.RESET
        return Verdict.REJECTED

    def rejected_for_s(self, t_us: int) -> float:
        return (t_us - self.reject_since_us) * 1e-6

    def height_drift(self, nu_l: list, t_us: int) -> float | None:
        """How fast the height innovation moved (m/s, down) since the position was first
        rejected: the INS's vertical velocity error over that run, which a fix without a
        vertical velocity does not show otherwise (None under a second of rejections)."""
        t0 = self.reject_since_us
        if t0 is None or t_us - t0 < 1_000_000:
            return None
        return (nu_l[2] - self._reject_nu[2]) / ((t_us - t0) * 1e-6)

    def forget(self) -> None:
        """The INS was reset to GPS: no rejection runs on, and the spoofing tests wait for it to converge."""
        self.reject_since_us = self.vel_reject_since_us = None
        if self.spoof is not None:
            self.spoof.disarm()

    def imu_steps(self, att_rad: float, vel_m_s: float) -> None:
        """The largest steps of the IMU's rate and force between two samples since the last fix,
        times their interval (what the sampling cannot resolve may be in the INS): beyond
        ``spoof.jolt_att_rad`` or ``spoof.jolt_vel_m_s`` the INS, not the GNSS, is suspect."""
        sp = self.spoof
        if sp is not None and (att_rad > sp.cfg.jolt_att_rad or vel_m_s > sp.cfg.jolt_vel_m_s):
            self.ins_doubted("an IMU step the sampling cannot resolve")

    def ins_doubted(self, why: str) -> None:
        """The INS may have taken an error its covariance does not hold (an impact or flip the IMU
        sampled too slowly, a bridged IMU gap): the spoofing tests wait for it to converge again."""
        if self.spoof is not None:
            self.spoof.doubt(why)

    def jumped(self, dt_us: int) -> None:
        self.jump_us = dt_us
        if self.spoof is not None:
            self.spoof.disarm()

    def take_jump(self, t_us: int, events: list) -> float | None:
        """Seconds of a time jump the next fix must reset after (once), else None. A spoofing
        suspicion held is dropped then (told in ``events``): the INS was lost, and is reset to
        the fixes, with nothing to judge them against until it converges again."""
        if self.jump_us is None:
            return None
        gap_s, self.jump_us = self.jump_us * 1e-6, None
        if self.spoof is not None and self.spoof.drop():
            events.append(NavEvent(t_us, EventKind.SPOOFING_END, "INS lost in an IMU time jump and reset to GPS: "
                                   "the spoofing suspicion dropped"))
        return gap_s

    # ------------------------------------------------------------------ spoofing

    def spoof_check(self, t_us: int, ne, f, nu_l: list, hph_l: list, groups, events: list,
                    vehicle: str | None = None) -> SpoofVerdict | None:
        """The spoofing tests' verdict on fix ``f`` (local position ``ne``, its innovations and
        groups as gated), None with the tests off; a suspicion's start and end, and a receiver
        newly degraded, go to ``events`` (each becomes a STATUSTEXT). ``vehicle``: its kind, if known."""
        if self.spoof is None:
            return None
        by = {g.name: g for g in groups}
        vel = by.get("vel3") or by.get("vel2")
        pos = by["pos"]
        h_acc = f.h_acc_m if f.h_acc_m else math.sqrt(pos.r_var)
        vel_only = self.spoof.vel_only
        v = self.spoof.fix(t_us, ne[0], ne[1], f.vel_ne, h_acc, f.satellites, nu_l, hph_l,
                           pos.r_var, vel.r_var if vel else None, vel.hi - vel.lo if vel else 0,
                           shocks=vehicle not in ("car", "pedestrian"),
                           scale_floor=(1.0, self._floor(vel) if vel else 1.0))
        if v.started:
            # no reset may take the INS to the refused fixes
            self.reject_since_us = self.vel_reject_since_us = None
            if not v.quiet:
                events.append(NavEvent(t_us, EventKind.SPOOFING, f"GPS spoofing suspected ({v.why}): GPS refused"))
        elif v.narrowed:
            events.append(NavEvent(t_us, EventKind.SPOOFING_END, "GPS position agrees with the INS again: fused; "
                                   "its velocity, which disagrees with it, still refused"))
        elif v.ended and v.ins_fault:
            events.append(NavEvent(t_us, EventKind.SPOOFING_END, "the INS diverges from GPS faster than it can "
                                   "drift: the INS is at fault, not GPS; GPS fused again"))
        elif v.ended and vel_only:
            events.append(NavEvent(t_us, EventKind.GPS_BACK, "GPS velocity agrees with the INS again: fused"))
        elif v.ended and not v.quiet:
            events.append(NavEvent(t_us, EventKind.SPOOFING_END, "GPS agrees with the INS again: spoofing ended"))
        if v.jam_started:
            events.append(NavEvent(t_us, EventKind.JAMMING, "GPS jamming suspected: accuracy grown, satellites lost"))
        return v

    def _floor(self, group) -> float:
        """The least scale of a group's adaptive R: 1 for a stated accuracy,
        ``gate.r_scale_min_guessed`` for a guessed one. The spoofing CUSUM of the velocity judges
        by it too (a velocity's scatter is its white noise); the position's is held at 1 (a
        guessed position sigma holds the receiver's slow error, which its states take from the
        innovations: their small scatter fix to fix is no measure of how far a fix may be off)."""
        return 1.0 if group.stated else self._guessed_min

    def fed_back(self, fix_us: int, ins_us: int, correction) -> None:
        """A fused fix's correction (15 floats: position, velocity, attitude, accelerometer and gyro
        bias errors, as fed back into the INS), kept a minute (or ``spoof.rate_window_s``) to be
        undone if the fix turns out spoofed."""
        if self.spoof is None:
            return
        fed = self._fed
        fed.append((fix_us, ins_us, np.array(correction[:15], dtype=float)))
        keep = int(max(self.spoof.cfg.rate_window_s, 60.0) * 1e6)
        while fed and fix_us - fed[0][0] > keep:
            fed.popleft()

    def undo_since(self, onset_us: int, now_us: int) -> np.ndarray | None:
        """The correction that takes back what the fixes fused after ``onset_us`` did to the INS (15
        floats to feed back, as :meth:`fed_back` took them), None if there are none: each fix's
        position, attitude and bias correction, and its velocity correction with the position it
        has moved since (to first order: no rotation, no bias integrated)."""
        out = np.zeros(15)
        n = 0
        for fix_us, ins_us, d in self._fed:
            if fix_us <= onset_us:
                continue
            out -= d
            out[0:3] -= d[3:6] * ((now_us - ins_us) * 1e-6)
            n += 1
        self._fed.clear()
        return out if n else None

    def spoofed(self) -> bool:
        return self.spoof is not None and self.spoof.suspect

    # ------------------------------------------------------------------ the IMU suspect

    def count_reset(self, t_us: int, suspect: bool) -> NavEvent | None:
        """A reset forced by rejected fixes (``suspect``) counts against the IMU: when
        SUSPECT_RESETS come within SUSPECT_WINDOW_US (an IMU in the wrong units or axes, or
        clipping), an INS_SUSPECT event, once per such run of them, and :meth:`suspect` says so
        for the window after it. The resets keep the solution near GPS, so without it a broken
        IMU would show only in the counts."""
        if not suspect:
            return None
        recent = self._suspect_resets
        recent.append(t_us)
        while recent and t_us - recent[0] > SUSPECT_WINDOW_US:
            recent.popleft()
        if len(recent) < SUSPECT_RESETS:
            return None
        recent.clear()
        self.suspect_until_us = t_us + SUSPECT_WINDOW_US
        return NavEvent(t_us, EventKind.INS_SUSPECT, "%d INS resets in %d s: IMU data suspect" % (
            SUSPECT_RESETS, SUSPECT_WINDOW_US // 1_000_000))

    def suspect(self, t_us: int) -> bool:
        return t_us < self.suspect_until_us
