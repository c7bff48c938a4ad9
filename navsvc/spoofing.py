"""GNSS spoofing and jamming detection: tests that a slow attack cannot hide from.

A spoofer that drags the fixes off slowly passes every per-fix chi-square gate: each fix
disagrees with the INS by a little, the filter follows, and its adaptive R learns to expect
it. What it cannot hide is that the little is always of the same sign, and that the receiver's
own position and velocity stop agreeing when only one of them is moved. Two tests, on plain
floats (no I/O, no filter state: :class:`navsvc.gnss_control.GnssControl` feeds them):

* **innovation CUSUM** (Page's one-sided test) on the normalised innovation squared of the
  horizontal position and of the velocity, each per degree of freedom, against the *nominal*
  R (the adaptive scale would learn the attack): ``g = max(0, g + min(nis / dof, cap) - k)``,
  alarm when ``g > h``. Under no attack nis / dof has mean 1, so ``k`` above 1 makes ``g``
  drift to 0; an attack whose every fix sits ``sqrt(k)`` sigma or more off climbs at once.
  ``cap`` keeps one wild fix (which the gate rejects anyway) from raising the alarm alone.
* **position against velocity**: the receiver's displacement minus the integral of its own
  velocity, over a window of ``rate_window_s`` (a position drifting off alone: drag-pos,
  accel-pos) and over the last step between two fixes (a jump: a step, a time or meacon jump,
  which a receiver whose own error is smooth from fix to fix shows clearly). Each is judged
  against its own median: the receiver's noise does not open it.

The innovation tests do not judge while the INS cannot be trusted: for ``arm_s`` after
alignment, a reset, a time jump or a gap in the fixes (an outage, or jamming), after a fix
whose vertical velocity disagrees beyond its gate (a touchdown or a crash the IMU missed, on a
vehicle that flies: the filter then resets the INS, not the GPS), and after the INS doubts
itself (:meth:`SpoofDetector.doubt`: an IMU step its sampling cannot resolve, a bridged IMU
gap, a fix ahead of the IMU). A suspicion held ends as the INS's fault when the INS, alone,
diverges from the fixes faster than its covariance grows (an attack only moves the fixes; a
gyro fault or an impact missed drifts as t^2; judged against what the outage's unmodelled
acceleration can have done, and not for a suspicion the receiver's own position against its
velocity raised). A spoofer that moves the vertical velocity as
well, or attacks through the vehicle's impacts, holds the tests off that way: limits of these
tests (docs/31.md).

A detection makes the suspect GNSS refused (the caller stops fusing it): the INS coasts, as
in an outage. It is taken back once its fixes agree with the INS carried through the attack
(each fix's position and velocity within ``recover_prob`` of the INS's own P, grown while
alone, its sigma scaled by ``REACH_SIGMAS`` for a realistic IMU: not with the fixes' own
recent past, since an attack whose offset keeps moving is consistent with itself without
being genuine), for ``recover_s``, with themselves (position against velocity, over the
fixes since the last that did not agree), and the attack's signature has gone: the velocity
disagreement the detection saw halved at least (where it was beyond the noise of its mean),
or the fixes jumped back to nearer the INS (an attack's end). Where the detection saw the
positions jump beyond the INS's reach (a step, a glitch), each fix must also be nearer to no
jump than to the jump seen (a held step stays refused however far the reach grows): the
fixes jumped back, or the INS drifted to them with no refused fix's velocity beyond its
reach (an offset that slides back with the vehicle, a meacon's, is no end); and the first fix
that agrees is taken back at once (a glitch that ends is re-acquired at its end); that end is
told once no fix at the jump's offset has come back for ``recover_s`` (one that does resumes
the suspicion untold: a spoofer interleaving its fixes with the real ones). The innovation
tests then wait ``arm_s`` again while the INS converges on the fixes.

A suspicion the velocity raised narrows to the velocity when, for ``recover_s``, the
positions stay with the INS while the velocity innovations would have moved them (a drag
moves the receiver's position with its velocity; a receiver velocity fault moves the velocity
alone): the positions are fused again, the velocity refused until it agrees for ``recover_s``.

Degradation (jamming that does not yet remove the fixes): the reported accuracy grown to
``jam_acc_factor`` times its median of the last minute with satellites lost. It is told, not
refused: the filter weights such fixes by their own accuracy already.

Thresholds: chosen for no alarm on any of the clean shared datasets and emitter runs of
``navsvc bench spoof`` (docs/31.md gives the figures); with nis / dof chi-square under no
attack, ``k = 4, h = 40`` gives a false alarm per fix below 1e-7 (the sum of 10 or more fixes
each above 4 sigma^2 per dof).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass

from .config import param
from .kalman import chi2_quantile, quad_inv, unaided_reach

# a fix's vertical velocity innovation beyond this chi-square probability is a shock the IMU missed
SHOCK_PROB = 0.9999
# how far back the velocity innovations are kept (an attack's onset to its detection)
RECENT_US = 60_000_000
# a detected velocity disagreement below this (m/s) is no offset to wait for the end of (a position attack's)
VEL_OFFSET_MIN = 0.05
# a velocity disagreement that would have moved the position less than this (m) is no receiver velocity fault
VEL_FAULT_MIN_M = 2.0
# while refused, a velocity NIS (against the INS's grown P) this many times the least seen since the
# detection, and the gate's, on DIVERGE_FIXES fixes in a row: the INS diverges, the GNSS did not do it
DIVERGE_FACTOR, DIVERGE_FIXES, DIVERGE_PROB = 10.0, 5, 0.9999
# a detected offset (velocity, or a jump's position) within this many of the INS's own sigmas (its
# P alone) is one it can no longer tell from its own error: a test between the two is wrong 40 %
# of the time (a coin toss), and refusing on would hold a wrong detection for ever while it drifts
UNTOLD_SIGMAS = 0.5
# a realistic IMU alone drifts up to three times faster than its P says (the realistic plane's and
# pedestrian's refused fixes sat at NIS 10-30 against it): a refused fix is within the INS's reach
# when it is within recover_prob of the INS's own sigma scaled by this (up to 6 sigma off at 0.99)
REACH_SIGMAS = 2.0
# residuals of the position-against-velocity test that set its scale before it judges
RATE_LEARN = 50
# the statistics a detection can name
CUSUM_POS, CUSUM_VEL, POS_VS_VEL = "position innovations", "velocity innovations", "position against velocity"


@dataclass(frozen=True, slots=True)
class SpoofConfig:
    """GNSS spoofing detection and what is done on it (``filter.spoof``)."""

    enabled: bool = param(False, doc="detect spoofing and refuse the suspect GNSS (off by default: docs/31.md; "
                                     "off, the glitch policy alone resets the INS to a held step after "
                                     "gate.reset_after_s)")
    cusum_k: float = param(4.0, lo=1.0, hi=1e4, doc="innovation CUSUM's allowance, NIS per degree of freedom")
    cusum_h: float = param(40.0, lo=1.0, hi=1e6, doc="innovation CUSUM's alarm threshold")
    cusum_cap: float = param(25.0, lo=1.0, hi=1e6, doc="largest NIS per degree of freedom one fix adds")
    rate_window_s: float = param(10.0, unit="s", lo=0.5, hi=600.0,
                                 doc="window of the position-against-velocity test")
    rate_floor_m: float = param(1.0, unit="m", lo=0.0, hi=1e4,
                                doc="least disagreement of the receiver's displacement with its velocity flagged")
    rate_median_factor: float = param(4.0, lo=0.0, hi=100.0,
                                      doc="... plus this many of that disagreement's own median (over scale_window_s)")
    scale_window_s: float = param(120.0, unit="s", lo=1.0, hi=1e5,
                                  doc="window of the innovations' own consistency scale, which the CUSUM divides by "
                                      "(at least 1: a filter whose NIS runs high on a dataset is judged against that)")
    arm_s: float = param(30.0, unit="s", lo=0.0, hi=3600.0,
                         doc="the innovation tests wait this long after alignment, a reset or a time jump (the INS "
                             "is judged only once it has converged)")
    max_gap_s: float = param(1.5, unit="s", lo=0.05, hi=60.0,
                             doc="a longer gap between fixes restarts the tests (the innovation tests after arm_s)")
    undo_max_s: float = param(6.0, unit="s", lo=0.0, hi=60.0,
                              doc="a detection takes back what the fixes since its test began to climb fed into the "
                                  "INS, up to this long before it (longer undoes good fixes too)")
    recover_s: float = param(5.0, unit="s", lo=0.0, hi=600.0,
                             doc="how long fixes must agree again before the GNSS is taken back")
    recover_prob: float = param(0.99, lo=0.5, hi=0.9999999,
                                doc="chi-square probability within which a refused fix agrees with the INS")
    jam_acc_factor: float = param(3.0, lo=1.0, hi=1000.0,
                                  doc="reported accuracy grown this much over its median: degraded (jamming)")
    jam_sat_drop: int = param(3, lo=1, hi=100, doc="... with this many satellites fewer than their median")
    jolt_att_rad: float = param(0.02, unit="rad", lo=0.0, hi=10.0,
                                doc="a step of the IMU's rate between two samples, times their interval, beyond "
                                    "this makes the INS suspect, not the GNSS: the innovation tests wait arm_s")
    jolt_vel_m_s: float = param(0.3, unit="m/s", lo=0.0, hi=1e3,
                                doc="... and a step of its specific force, times their interval, beyond this")


@dataclass(frozen=True, slots=True)
class SpoofVerdict:
    """What the detector says of one fix: ``refuse`` it (spoofing suspected, detected now or
    before); ``started``/``ended`` on the fix where a suspicion begins or ends; ``why`` names
    the test (``onset_us`` when it began to climb); ``jamming`` while the fixes look degraded."""

    refuse: bool
    started: bool = False
    ended: bool = False
    why: str = ""
    jamming: bool = False
    jam_started: bool = False
    onset_us: int | None = None  # on ``started``: when the test began to climb (the fixes after it are suspect)
    refuse_vel: bool = False  # the fix's position may be fused, its velocity not (a receiver velocity fault)
    quiet: bool = False  # a start or end not to be told (the start of the same attack again, an end not yet sure)
    narrowed: bool = False  # on the fix where a suspicion narrows to the velocity (the position agrees again)
    ins_fault: bool = False  # on ``ended``: the INS diverged from the fixes (it, not the GNSS, was at fault)


_FINE = SpoofVerdict(False)


class SpoofDetector:
    """The tests over a run of fixes and the suspicion they raise (one GNSS receiver)."""

    def __init__(self, cfg: SpoofConfig, reach_accel_m_s2: float = 0.0):
        self.cfg = cfg
        # the unmodelled acceleration error an INS alone can drift by (gate.outage_accel_m_s2, the
        # outage's): one that diverges from the refused fixes faster is at fault, not the GNSS
        self._reach_accel = reach_accel_m_s2
        self._alone_us = 0  # the INS alone since then (the suspicion's onset, what the fixes fed in undone)
        self.g = {CUSUM_POS: 0.0, CUSUM_VEL: 0.0}
        self._onset = {CUSUM_POS: 0, CUSUM_VEL: 0}  # the last fix at which each CUSUM was 0
        self.scale = {CUSUM_POS: 1.0, CUSUM_VEL: 1.0}
        self._floor = {CUSUM_POS: 1.0, CUSUM_VEL: 1.0}  # the least scale (fix's scale_floor)
        self._scale_n = 0
        self._armed_us: int | None = None  # the innovation tests run from then (None: from arm_s after the next fix)
        self.suspect = False
        self.why = ""
        self.detections = 0
        self._since_us: int | None = None  # the first of the fixes agreeing again while suspect
        # (t us, position innovation N, E, velocity innovation N, E) of the last fixes
        self._recent: collections.deque = collections.deque()
        self._offset = (0.0, 0.0)  # the mean velocity innovation from the detected attack's onset to its detection
        self._pos_offset = (0.0, 0.0)  # ... and the mean horizontal position innovation
        self._jumped = False  # the detected positions were beyond the INS's reach
        self._offset_seen = False  # the detected velocity offset is beyond the noise of its mean
        self.vel_only = False  # the suspicion narrowed to the velocity: positions fused again
        self._fault_since_us: int | None = None  # the positions agree with the INS since then (while suspect)
        self._end_pending_us: int | None = None  # taken back then, the end not told yet
        self._last_us: int | None = None
        self._last_fix: tuple | None = None  # (t s, north m, east m, velocity N, E or None) of the last fix
        self._step = (0.0, 0.0)  # the last fix's displacement from the one before less its velocity's integral (m)
        self._held_nu = (0.0, 0.0)  # the horizontal position innovation of the last fix refused
        self._back = False  # the fixes jumped back nearer the INS since (a jump's end)
        self._fixes_moved = False  # a refused fix's velocity was beyond the INS's reach (the attack's offset moves)
        self._prev_us: int | None = None
        self._track: collections.deque = collections.deque()  # (t s, north m, east m, vel N, vel E)
        self._acc: collections.deque = collections.deque()  # (t us, h_acc, satellites)
        self.jamming = False
        self._recover_pos = chi2_quantile(cfg.recover_prob, 2)
        self._shock = chi2_quantile(SHOCK_PROB, 1)
        self.shocks = 0  # fixes whose vertical velocity said the INS, not the GPS, was off
        self.doubts: dict[str, int] = {}  # the INS's own doubts (ins_doubted) by why
        self._rate_past: collections.deque = collections.deque()  # (t s, residual m) over scale_window_s
        self._jump_past: collections.deque = collections.deque()  # ... of one step between fixes
        self._rate_low_us = 0  # the last fix at which the position-against-velocity test was below half its threshold
        self.peak = {CUSUM_POS: 0.0, CUSUM_VEL: 0.0, POS_VS_VEL: 0.0}  # largest statistic / threshold seen
        self._nis_least = math.inf  # the least NIS of the refused fixes since the detection (velocity, else position)
        self._diverging = 0  # refused fixes in a row whose NIS says the INS diverges
        self.diverged = 0  # suspicions ended because the INS, not the GNSS, diverged

    def reset(self) -> None:
        """Forget the tests' past (a gap in the fixes)."""
        self.g = {CUSUM_POS: 0.0, CUSUM_VEL: 0.0}
        self._track.clear()
        self._last_us = None

    def disarm(self) -> None:
        """The INS was reset or jumped: the innovation tests wait ``arm_s`` from the next fix."""
        self.reset()
        self._armed_us = None

    def drop(self) -> bool:
        """The INS was lost (a time jump) and is reset to the fixes: a suspicion held is dropped
        (True if one was), and the tests wait ``arm_s``."""
        held = self.suspect or self._end_pending_us is not None
        self.suspect = self.vel_only = False
        self._end_pending_us = None
        self.disarm()
        return held

    def doubt(self, why: str) -> None:
        """The INS, not the GNSS, is suspect (``why``, counted in ``doubts``): disarmed, unless a
        suspicion is already held (an attack's refusal is not lifted by the INS's own doubt)."""
        self.doubts[why] = self.doubts.get(why, 0) + 1
        if not self.suspect:
            self.disarm()


    def fix(self, t_us: int, north_m: float, east_m: float, vel_ne, h_acc_m: float, satellites: int | None,
            nu: list, hph: list, r_pos: float, r_vel: float | None, vel_rows: int,
            shocks: bool = True, scale_floor: tuple[float, float] = (1.0, 1.0)) -> SpoofVerdict:
        """Judge one fix: its local position (m, any fixed origin), velocity (or None), its
        horizontal 1-sigma, and its innovations ``nu`` against the INS (position N, E, D then
        velocity) with ``H P H^T`` (nested rows), the nominal R of the position and velocity
        groups, and the velocity rows (2 or 3; 0 without a velocity). ``shocks``: a vehicle that
        may land or crash (not a car or a walker, whose gait moves the vertical velocity at every
        step): a vertical disagreement beyond its gate blames the INS. ``scale_floor``: the
        least consistency scale the CUSUM divides by (position, velocity; GnssControl._floor)."""
        cfg = self.cfg
        self._floor = {CUSUM_POS: scale_floor[0], CUSUM_VEL: scale_floor[1]}
        if self._from_last(t_us, north_m, east_m, vel_ne) > cfg.max_gap_s:
            self.disarm()  # the INS was alone: judged once the fixes have brought it back (an outage is no attack)
        if self._armed_us is None:
            self._armed_us = t_us + int(cfg.arm_s * 1e6)
        jam, jam_new = self._degraded(t_us, h_acc_m, satellites)
        if shocks and vel_rows == 3 and not self.suspect and nu[5] * nu[5] > self._shock * (hph[5][5] + r_vel):
            # a vertical shock the IMU missed (a touchdown, a crash: an IMU logged at 25 Hz misses
            # the impact): the INS, not the GPS, is suspect, and the filter resets it to GPS
            self.disarm()
            self.shocks += 1
            return SpoofVerdict(False, jamming=jam, jam_started=jam_new)
        nis_pos = quad_inv(nu[0:2], [r[0:2] for r in hph[0:2]], r_pos)
        nis_vel = quad_inv(nu[3:3 + vel_rows], [r[3:3 + vel_rows] for r in hph[3:3 + vel_rows]], r_vel) \
            if vel_rows else 0.0
        recent = self._recent
        recent.append((t_us, nu[0], nu[1], *((nu[3], nu[4]) if vel_rows else (0.0, 0.0))))
        while t_us - recent[0][0] > RECENT_US:
            recent.popleft()
        pos_in = nis_pos <= self._recover_pos
        vel_in = not vel_rows or nis_vel <= chi2_quantile(cfg.recover_prob, vel_rows)
        if self.suspect:
            v = self._suspect_fix(t_us, north_m, east_m, vel_ne, nu, hph, r_pos, r_vel, pos_in, vel_in, nis_pos,
                                  nis_vel, vel_rows)
            if v.started or v.refuse or v.ended or v.narrowed:
                return SpoofVerdict(v.refuse, started=v.started, ended=v.ended, why=self.why, jamming=jam,
                                    jam_started=jam_new, onset_us=v.onset_us, refuse_vel=v.refuse_vel,
                                    narrowed=v.narrowed, quiet=v.quiet, ins_fault=v.ins_fault)
            return SpoofVerdict(False, refuse_vel=v.refuse_vel, why=self.why, jamming=jam, jam_started=jam_new)
        pending = self._end_pending_us
        if pending is not None and self._jumped and not pos_in and not self._nearer_none(nu):
            # a jump taken back on one fix, and a fix beyond the INS's reach at the same offset
            # again: the same attack (a spoofer interleaving its fixes with the real ones)
            self.suspect, self._since_us, self._end_pending_us = True, None, None
            self._track.clear()
            return SpoofVerdict(True, started=True, why=self.why, jamming=jam, jam_started=jam_new, onset_us=t_us,
                                quiet=True)
        rate = self._pos_vs_vel(t_us * 1e-6, north_m, east_m, vel_ne)
        found = self._judge(t_us, nis_pos, nis_vel, vel_rows, rate)
        if found is None:
            if pending is not None and t_us - pending >= cfg.recover_s * 1e6:
                # taken back recover_s ago and not suspected again since: the end is told now
                self._end_pending_us = None
                return SpoofVerdict(False, ended=True, why=self.why, jamming=jam, jam_started=jam_new)
            return SpoofVerdict(False, jamming=jam, jam_started=jam_new) if jam else _FINE
        why, onset = found
        onset = self._suspect_from(why, onset, t_us, nu, hph, r_pos, r_vel)
        return SpoofVerdict(True, started=True, why=why, jamming=jam, jam_started=jam_new, onset_us=onset,
                            quiet=pending is not None)

    def _judge(self, t_us: int, nis_pos: float, nis_vel: float, vel_rows: int, rate: float,
               position_only: bool = False) -> tuple[str, int] | None:
        """The tests' step on one fix not refused: (the test that alarms, when it began to
        climb), or None. ``position_only``: the velocity is already refused (its CUSUM and the
        position-against-velocity test, which a wrong velocity opens, are not run)."""
        cfg = self.cfg
        found = None
        armed = t_us >= self._armed_us
        a = 1.0 / (self._scale_n + 1) if self._scale_n < 20 else min(1.0, self._period_s(t_us) / cfg.scale_window_s)
        self._scale_n += 1
        for name, nis, dof in ((CUSUM_POS, nis_pos, 2), (CUSUM_VEL, nis_vel, 0 if position_only else vel_rows)):
            if not dof:
                continue
            z = min(nis / dof, cfg.cusum_cap)
            if armed:
                if self._onset[name] < self._armed_us:  # the first armed fix: nothing before it is judged
                    self._onset[name] = t_us
                g = self.g[name] = max(0.0, self.g[name] + min(z / max(self.scale[name], self._floor[name]), cfg.cusum_cap)
                                       - cfg.cusum_k)
                self.peak[name] = max(self.peak[name], g / cfg.cusum_h)
                if g == 0.0:
                    self._onset[name] = t_us
                if g > cfg.cusum_h and found is None:
                    found = name, self._onset[name]
            self.scale[name] += a * (z - self.scale[name])
        if position_only:
            return found
        self.peak[POS_VS_VEL] = max(self.peak[POS_VS_VEL], rate)
        if rate >= 1.0 and found is None:
            found = POS_VS_VEL, self._rate_low_us
        if rate < 0.5:
            self._rate_low_us = t_us
        return found

    def _suspect_from(self, why: str, onset: int, t_us: int, nu: list, hph: list, r_pos: float,
                      r_vel: float | None) -> int:
        """Enter the suspicion ``why`` raised at ``t_us``: the disagreement it saw (the mean
        position and velocity innovations since ``onset``, at most ``undo_max_s`` back) is what
        must go before the GNSS is taken back. Returns the onset used."""
        cfg = self.cfg
        self.suspect, self.vel_only, self.why, self._since_us = True, False, why, None
        self._end_pending_us = None
        onset = max(onset, t_us - int(cfg.undo_max_s * 1e6))
        rows = [r for r in self._recent if r[0] > onset] or [self._recent[-1]]  # (the onset fix was not suspect)
        mean = [sum(r[i] for r in rows) / len(rows) for i in range(1, 5)]
        self._pos_offset, self._offset = (mean[0], mean[1]), (mean[2], mean[3])
        # an offset within the noise of its mean is none to wait for the end of
        sig = 3.0 * math.sqrt(r_vel / len(rows)) if r_vel else math.inf
        self._offset_seen = math.hypot(*self._offset) >= max(VEL_OFFSET_MIN, sig)
        self._alone_us = onset
        # a jump: the positions the detection saw were beyond the INS's reach (a step, not a drift)
        self._jumped = quad_inv(list(self._pos_offset), [r[0:2] for r in hph[0:2]], r_pos) > self._recover_pos
        self._held_nu, self._back, self._fixes_moved = (nu[0], nu[1]), False, False
        self._fault_since_us = None
        self._track.clear()
        self._nis_least, self._diverging = math.inf, 0
        self.detections += 1
        return onset

    def _suspect_fix(self, t_us: int, north_m: float, east_m: float, vel_ne, nu: list, hph: list, r_pos: float,
                     r_vel: float | None, pos_in: bool, vel_in: bool, nis_pos: float, nis_vel: float, vel_rows: int) -> SpoofVerdict:
        """One fix while suspect: refused until the fixes agree again; narrowed to the velocity
        where the receiver's positions agree with the INS and only its velocity is wrong."""
        cfg = self.cfg
        if self.vel_only:
            # the positions are fused (and judged: the position CUSUM goes on), the velocity not
            found = self._judge(t_us, nis_pos, nis_vel, vel_rows, 0.0, position_only=True)
            if found is not None:
                onset = self._suspect_from(found[0], found[1], t_us, nu, hph, r_pos, r_vel)
                return SpoofVerdict(True, started=True, onset_us=onset)
            if not vel_in:
                self._since_us = None
                return SpoofVerdict(False, refuse_vel=True)
            if self._since_us is None:
                self._since_us = t_us
            if t_us - self._since_us < cfg.recover_s * 1e6 or not self._offset_gone(hph, r_vel):
                return SpoofVerdict(False, refuse_vel=True)
            return self._end()
        if self.why != POS_VS_VEL and self._ins_diverges(t_us, nu, hph, r_pos, r_vel, vel_rows):
            self.diverged += 1
            return dataclasses.replace(self._end(), ins_fault=True)
        # nearer to no attack than to the attack the detection saw (a held step stays refused
        # however far the INS's own reach grows, until the INS's own sigma passes the step
        # itself: it can no longer tell the step from its own drift then; the step's end takes
        # it away)
        reach_pos, reach_vel = self._within_reach(nu, hph, r_pos, r_vel, vel_rows)
        self._fixes_moved = self._fixes_moved or not reach_vel
        back = self._jump_ended(nu, hph, r_pos)
        nearer = not self._jumped or back or self._untold(self._pos_offset, hph, 0)
        self._narrow_to_velocity(t_us, pos_in, r_pos, vel_rows)
        if self.vel_only:
            return SpoofVerdict(False, narrowed=True, refuse_vel=True)
        pos_in, vel_in = reach_pos, reach_vel
        if not (pos_in and vel_in and nearer):
            self._since_us = None
            self._track.clear()  # the fixes' agreement with themselves is judged from the next one
            return SpoofVerdict(True)
        rate = self._pos_vs_vel(t_us * 1e-6, north_m, east_m, vel_ne, partial=True)
        if rate >= 1.0:
            self._since_us = None
            self._track.clear()
            return SpoofVerdict(True)
        if self._since_us is None:
            self._since_us = t_us
        if back and self._jumped and self._offset_gone(hph, r_vel):
            return self._end(t_us)  # a jump that jumped back: the glitch has ended (told once it stays so)
        # fixes that jumped back to the INS are the attack's end: their agreement for recover_s is enough
        if t_us - self._since_us < cfg.recover_s * 1e6 or not (back or self._offset_gone(hph, r_vel)):
            return SpoofVerdict(True)
        return self._end()

    def _ins_diverges(self, t_us: int, nu: list, hph: list, r_pos: float, r_vel: float | None,
                      vel_rows: int) -> bool:
        """Whether the INS, alone while the GNSS is refused, diverges from the fixes faster than
        an INS alone can drift: their NIS (velocity where the fixes have one, else position)
        against its P widened by what the outage's unmodelled acceleration can have done since
        it was left alone (:func:`navsvc.kalman.unaided_reach`), ``DIVERGE_FACTOR`` times the
        least since the detection and the gate, on ``DIVERGE_FIXES`` in a row. An attack does
        not do that: a drag or a step held is a disagreement that the INS's growing reach makes
        smaller, a ramp up to that acceleration one the widening grows with; an INS that took an
        error it does not know of (a gyro fault, an impact the IMU missed) drifts quadratically
        and passes it within seconds. The suspicion then ends, told as such, and the glitch
        policy resets the INS to the fixes. Judged only for a suspicion the innovation tests
        raised: one the receiver's position against its own velocity raised is the receiver's
        doing, whatever the INS does (a meacon's velocity offset turns with the vehicle)."""
        pos_var, vel_var = unaided_reach(self._reach_accel, max(0, t_us - self._alone_us) * 1e-6)
        if vel_rows:
            nis = quad_inv(nu[3:3 + vel_rows], [r[3:3 + vel_rows] for r in hph[3:3 + vel_rows]], r_vel + vel_var)
        else:
            nis = quad_inv(nu[0:2], [r[0:2] for r in hph[0:2]], r_pos + pos_var)
        dof = vel_rows or 2
        least = self._nis_least = min(self._nis_least, nis)
        if nis > DIVERGE_FACTOR * max(least, chi2_quantile(DIVERGE_PROB, dof)):
            self._diverging += 1
        else:
            self._diverging = 0
        return self._diverging >= DIVERGE_FIXES

    def _nearer_none(self, nu: list) -> bool:
        """Whether the position innovation is nearer to no attack than to the offset detected."""
        off = self._pos_offset
        return nu[0] * off[0] + nu[1] * off[1] < 0.5 * (off[0] ** 2 + off[1] ** 2)

    def _narrow_to_velocity(self, t_us: int, pos_in: bool, r_pos: float, vel_rows: int) -> None:
        """A suspicion the velocity raised narrows to it when, for ``recover_s``, each position
        agrees with the INS and the position innovations stay where they were while the velocity
        innovations would have moved them (a drag moves both alike: the receiver's position
        follows its velocity; a receiver velocity fault moves the velocity alone)."""
        if self.why == CUSUM_POS or not vel_rows or not pos_in:
            self._fault_since_us = None
            return
        if self._fault_since_us is None:
            self._fault_since_us = t_us
        if t_us - self._fault_since_us < self.cfg.recover_s * 1e6:
            return
        rows = [r for r in self._recent if r[0] >= self._fault_since_us]
        moved = math.hypot(rows[-1][1] - rows[0][1], rows[-1][2] - rows[0][2])
        dn = de = 0.0
        for p, q in zip(rows, rows[1:]):
            dt = (q[0] - p[0]) * 1e-6
            dn += 0.5 * (p[3] + q[3]) * dt
            de += 0.5 * (p[4] + q[4]) * dt
        would = math.hypot(dn, de)
        if would >= max(VEL_FAULT_MIN_M, 4.0 * math.sqrt(r_pos)) and moved <= 0.5 * would:
            self.vel_only, self._since_us = True, None
            self.g[CUSUM_POS] = 0.0
            self._onset[CUSUM_POS] = t_us

    def _end(self, pending_us: int | None = None) -> SpoofVerdict:
        """The GNSS taken back. ``pending_us``: at once, on one fix's agreement (a glitch that
        jumped back): the end is told only once no suspicion has come back for ``recover_s``
        (a spoofer that interleaves its fixes with the real ones would otherwise start and end
        a suspicion on every pair of fixes); one that comes back meanwhile is not told again."""
        self.suspect = self.vel_only = False
        self._end_pending_us = pending_us
        # the INS converges on the fixes again: judged once it has (arm_s)
        self.disarm()
        return SpoofVerdict(False, ended=True, quiet=pending_us is not None)

    def _mean_vel_nu(self, since_us: int) -> tuple[float, float]:
        """The mean velocity innovation (N, E) of the recent fixes after ``since_us``."""
        rows = [r for r in self._recent if r[0] >= since_us] or [self._recent[-1]]
        return sum(r[3] for r in rows) / len(rows), sum(r[4] for r in rows) / len(rows)

    def _offset_gone(self, hph: list, r_vel: float | None) -> bool:
        """Whether the velocity disagreement the detection saw has gone from the fixes agreeing
        again: their mean velocity innovation within half of it; or the INS can no longer tell
        (the offset within ``UNTOLD_SIGMAS`` of its own velocity sigma, :meth:`_untold`). An INS
        whose velocity error grows past an attack's cannot tell it from the attack by the gate
        alone (a drag of 0.5 m/s passes a 3-sigma gate once the INS's own velocity sigma passes
        0.2 m/s); the attack's end takes that offset with it, and until the INS's sigma passes
        the offset itself its mean is what tells. A disagreement that has left both the offset
        and nothing is not taken for an INS to distrust: it is what an attack whose offset moves
        (a ramp, a meacon) shows, and the fixes' own reach test (:meth:`_within_reach`) judges it."""
        if not self._offset_seen or self._untold(self._offset, hph, 3):
            return True
        return math.hypot(*self._mean_vel_nu(self._since_us)) <= 0.5 * math.hypot(*self._offset)

    @staticmethod
    def _untold(offset, hph: list, row: int) -> bool:
        """Whether the horizontal ``offset`` (of rows ``row``, ``row + 1`` of ``hph``) is within
        ``UNTOLD_SIGMAS`` of the INS's own sigma (``H P H^T``, no R, no widening): the INS can no
        longer tell it from its own error."""
        return quad_inv(list(offset), [r[row:row + 2] for r in hph[row:row + 2]]) <= UNTOLD_SIGMAS ** 2

    def _within_reach(self, nu: list, hph: list, r_pos: float, r_vel: float | None,
                      vel_rows: int) -> tuple[bool, bool]:
        """(position, velocity) of a refused fix where the INS carried through the attack can be:
        chi-square ``recover_prob`` against its own P, grown while alone, its sigma scaled by
        ``REACH_SIGMAS`` (a realistic IMU alone drifts faster than its P says, and a wrong
        detection's fixes would otherwise never be within it), plus the fix's R. Not widened by
        an unmodelled acceleration as an outage's end is: an attack that moves its offset within
        that widening (a ramp of the same acceleration, a meacon turning with the vehicle) would
        be taken back while it lasts."""
        c2 = REACH_SIGMAS * REACH_SIGMAS
        pos_in = quad_inv(nu[0:2], [r[0:2] for r in hph[0:2]], r_pos / c2) <= c2 * self._recover_pos
        vel_in = not vel_rows or quad_inv(nu[3:3 + vel_rows], [r[3:3 + vel_rows] for r in hph[3:3 + vel_rows]],
                                          r_vel / c2) <= c2 * chi2_quantile(self.cfg.recover_prob, vel_rows)
        return pos_in, vel_in

    def _from_last(self, t_us: int, north: float, east: float, vel_ne) -> float:
        """The seconds since the last fix (0 after :meth:`reset`), and the fix's own step from it
        (``_step``: its displacement less the integral of the two fixes' velocity, trapezoid; 0
        without velocities: a jump of the fixes themselves, as an attack's end shows)."""
        gap = 0.0 if self._last_us is None else (t_us - self._last_us) * 1e-6
        self._last_us = t_us
        t_s = t_us * 1e-6
        last, self._last_fix = self._last_fix, (t_s, north, east, vel_ne)
        if last is None or last[3] is None or vel_ne is None:
            self._step = (0.0, 0.0)
        else:
            dt = t_s - last[0]
            self._step = (north - last[1] - 0.5 * (last[3][0] + vel_ne[0]) * dt,
                          east - last[2] - 0.5 * (last[3][1] + vel_ne[1]) * dt)
        return gap

    def _jump_ended(self, nu: list, hph: list, r_pos: float) -> bool:
        """Whether the attack's offset has gone from the fixes: since the last fix that jumped (its
        step from the one before beyond the one-step position-against-velocity limit) they are
        where that jump took them, nearer the INS than the refused fix before it (any attack's
        end); or, for a jump, they are nearer no jump than to the one seen, the INS's own reach
        covering the way between and every refused fix's velocity within it (the INS drifted
        to the fixes; they did not move). An offset that slides back with a velocity the INS
        cannot have (a meacon's as the vehicle slows or turns) is the attack going on, its
        fixes moving with the vehicle: no end."""
        held, self._held_nu = self._held_nu, (nu[0], nu[1])  # (the next fix's, if this one is refused)
        if math.hypot(*self._step) >= self._limit(self._jump_past):
            self._back = nu[0] * held[0] + nu[1] * held[1] < 0.5 * (held[0] ** 2 + held[1] ** 2)
        if self._back or not self._jumped or self._fixes_moved or not self._nearer_none(nu):
            return self._back
        way = [nu[0] - self._pos_offset[0], nu[1] - self._pos_offset[1]]
        return self._within_reach(way + [0.0] * 3, hph, r_pos, None, 0)[0]

    def _period_s(self, t_us: int) -> float:
        last, self._prev_us = self._prev_us, t_us
        return 0.0 if last is None else (t_us - last) * 1e-6

    def _pos_vs_vel(self, t_s: float, north: float, east: float, vel_ne, partial: bool = False) -> float:
        """The receiver's displacement over the window minus the integral of its velocity, over
        its threshold (>= 1 flags); 0 until the window is full (``partial``: over the fixes it
        holds) or without velocities."""
        tr = self._track
        if vel_ne is None:
            tr.clear()
            return 0.0
        tr.append((t_s, north, east, vel_ne[0], vel_ne[1], 0.0, 0.0))
        if len(tr) > 1:
            a, b = tr[-2], tr[-1]
            dt = b[0] - a[0]
            # the integral of the velocity from the window's first fix (trapezoids)
            tr[-1] = (*b[:5], a[5] + 0.5 * (a[3] + b[3]) * dt, a[6] + 0.5 * (a[4] + b[4]) * dt)
        while len(tr) > 2 and tr[-1][0] - tr[1][0] >= self.cfg.rate_window_s:
            tr.popleft()
        # the last step between two fixes (a jump), and the whole window (a drift)
        jump = self._over_limit(t_s, tr[-2] if len(tr) > 1 else tr[-1], tr[-1], self._jump_past, partial)
        first, last = tr[0], tr[-1]
        if last[0] - first[0] < self.cfg.rate_window_s and not partial:
            return jump
        return max(jump, self._over_limit(t_s, first, last, self._rate_past, partial))

    def _limit(self, past: collections.deque) -> float:
        """The position-against-velocity test's limit (m): ``rate_floor_m`` plus
        ``rate_median_factor`` times the median of its residual in ``past``."""
        return self.cfg.rate_floor_m + self.cfg.rate_median_factor * (
            sorted(p[1] for p in past)[len(past) // 2] if past else 0.0)

    def _over_limit(self, t_s: float, first: tuple, last: tuple, past: collections.deque, partial: bool) -> float:
        """The displacement from fix ``first`` to ``last`` minus the integral of the velocity,
        over its limit: ``rate_floor_m`` plus ``rate_median_factor`` times the median of the
        same residual over ``scale_window_s`` (``past``, learnt first: 0 until it is)."""
        cfg = self.cfg
        r = math.hypot((last[1] - first[1]) - (last[5] - first[5]), (last[2] - first[2]) - (last[6] - first[6]))
        if len(past) < RATE_LEARN and not partial:  # the residual's own scale first, before the test judges any
            past.append((t_s, r))
            return 0.0
        limit = self._limit(past)
        if not self.suspect:  # (clipped: an attack may not teach the test to expect it)
            past.append((t_s, min(r, limit)))
            while len(past) > RATE_LEARN and t_s - past[0][0] > cfg.scale_window_s:
                past.popleft()
        return r / limit

    def _degraded(self, t_us: int, h_acc: float, satellites: int | None) -> tuple[bool, bool]:
        """(degraded now, newly): the accuracy grown and satellites lost against the last minute."""
        acc = self._acc
        acc.append((t_us, h_acc, satellites))
        while acc and t_us - acc[0][0] > 60_000_000:
            acc.popleft()
        if len(acc) < 20 or satellites is None:
            self.jamming = False
            return False, False
        hs = sorted(a[1] for a in acc)
        ss = sorted(a[2] for a in acc if a[2] is not None)
        now = h_acc > self.cfg.jam_acc_factor * hs[len(hs) // 2] and bool(ss) and \
            satellites <= ss[len(ss) // 2] - self.cfg.jam_sat_drop
        new = now and not self.jamming
        self.jamming = now
        return now, new
