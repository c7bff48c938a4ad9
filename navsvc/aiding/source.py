"""The aid-source protocol: what every measurement source of the navigator says and fills.

A source is one kind of measurement (GNSS position and velocity, a magnetometer heading, a
vehicle constraint, an odometer). The navigator asks each in turn, in one loop
(:meth:`navsvc.navigator.Navigator._aid`):

1. :meth:`AidSource.due` -- is there something to fuse now? (its own timers and vehicle rules,
   set at construction; the vehicle's kind itself is the epoch's, as a HEARTBEAT may tell it late);
2. :meth:`AidSource.form` -- the innovation ``nu = y - H x``, ``H P H^T`` and ``P H^T`` with
   its groups and their R (:class:`navsvc.measurements.Formed`), or None when the sample is
   refused before any test (the reason counted);
3. :meth:`AidSource.gate` -- a chi-square test per group (:class:`navsvc.kalman.Gate`);
4. :meth:`AidSource.decide` -- which groups are fused, with which R;
5. the navigator fuses those rows (Joseph form, :meth:`navsvc.kalman.ErrorStateKalman.update_rows`)
   and :meth:`AidSource.record` fills the source's :class:`AidStatus`.

The maths of a source (its ``y``, ``H``, ``R``) is a function of the INS state and P only;
every change to P besides the update goes through the filter's primitives
(:class:`navsvc.kalman.ErrorStateKalman`). ``y`` is INS minus measurement, in SI units; times
are integer microseconds.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from ..kalman import Gate, GroupTest
from ..measurements import Formed, Group


def full_rows(to_full: np.ndarray, rows) -> list[int]:
    """The error-state index of each of the full model's ``rows`` (0-2 position, 3-5 velocity)."""
    return [int(np.argmax(to_full[i])) for i in rows]


@dataclass(slots=True)
class AidStatus:
    """One source's last attempt, the same record for every source (PX4's
    ``estimator_aid_source``): what it observed and with what variance, the innovation and its
    variance, the test ratio (above 1: rejected), fused or why not, and its counts. Written by
    its source's :meth:`AidSource.record` and :meth:`AidSource.refuse` alone."""

    name: str
    time_us: int = 0
    observation: tuple = ()  # y, INS minus measurement, per row
    observation_variance: tuple = ()  # R's diagonal as fused (or as it would have been)
    innovation: tuple = ()  # nu = y - H x
    innovation_variance: tuple = ()  # diagonal of H P H^T + R
    test_ratio: float = 0.0  # the largest of its groups' (NIS / gate threshold)
    ratios: dict = field(default_factory=dict)  # by group
    nis: dict = field(default_factory=dict)  # normalised innovation squared per degree of freedom, by group
    fused: bool = False
    reason: str = ""  # why not fused ("" when fused)
    last_fused_us: int | None = None
    fused_count: int = 0
    refused_count: int = 0

    def as_dict(self) -> dict:
        """For the log and the summary: plain numbers and strings."""
        return {"time_us": self.time_us, "observation": list(self.observation),
                "observation_variance": list(self.observation_variance), "innovation": list(self.innovation),
                "innovation_variance": list(self.innovation_variance), "test_ratio": self.test_ratio,
                "fused": self.fused, "reason": self.reason, "last_fused_us": self.last_fused_us,
                "fused_count": self.fused_count, "refused_count": self.refused_count}


@dataclass(slots=True)
class Epoch:
    """What the sources due at one covariance epoch are formed from (read, never changed)."""

    t: int  # the INS time, µs
    ins: object  # navsvc.strapdown.Strapdown
    to_full: np.ndarray  # the error state to the full model's 15 (error_models.FullModel order)
    vehicle: str | None  # its kind (filter.VEHICLES), None: not known
    fix_speed: tuple  # (time µs, ground speed m/s, course rad) of the last fix with a velocity
    motion: tuple | None  # the INS's since the last epoch (Strapdown.motion), None: not taken


class AidSource:
    """The base of every source: the status record, the counters it reports into, its gates.

    ``fused`` and ``rejected`` are the navigator's counters (fused groups by name; refusals by
    reason), handed in so that every source counts the same way. A source whose gates have no
    down-weighting zone (``downweights`` False) fuses each group at its nominal R.
    """

    downweights = False
    counts_refusals = True  # a group that fails its gate is counted in ``rejected`` (by :meth:`failed`)

    def __init__(self, name: str, gates: dict[str, Gate], fused: collections.Counter,
                 rejected: collections.Counter):
        self.status = AidStatus(name)
        self.gates = gates
        self._fused = fused
        self._rejected = rejected
        self._status_dict: dict | None = None  # status.as_dict(), until record or refuse change it

    def status_dict(self) -> dict:
        """The status record as :meth:`AidStatus.as_dict` gives it, made again only after
        :meth:`record` or :meth:`refuse` (the record's only writers) changed it: the log asks
        for every source's at 10 Hz, most of which change far less often or never. Read only."""
        d = self._status_dict
        if d is None:
            d = self._status_dict = self.status.as_dict()
        return d

    def due(self, ep: Epoch) -> bool:
        raise NotImplementedError

    def form(self, ep: Epoch, kf) -> Formed | None:
        raise NotImplementedError

    @staticmethod
    def formed(model: tuple, kf) -> Formed:
        """A measurement model's ``(y, H, groups)`` formed against the error state."""
        y, H, groups = model
        return Formed.against(y, H, groups, kf.x, kf.P)

    def gate(self, fm: Formed) -> dict[str, GroupTest]:
        """Each group's verdict, on plain floats."""
        nu_l, hph_l = fm.nu.tolist(), fm.hph.tolist()
        return {g.name: self.gates[g.name].test(nu_l[g.lo:g.hi], [r[g.lo:g.hi] for r in hph_l[g.lo:g.hi]], g.r_var)
                for g in fm.groups}

    def decide(self, fm: Formed, tests: dict[str, GroupTest]) -> list[Group]:
        """The groups to fuse: those that passed."""
        return [g for g in fm.groups if tests[g.name].passed]

    def r_of(self, g: Group, test: GroupTest) -> float:
        """The R a group is fused with: its nominal one, scaled where the gate down-weights."""
        return g.r_var * test.r_scale if self.downweights else g.r_var

    def rows(self, take: list[Group], tests: dict[str, GroupTest]) -> tuple[np.ndarray, np.ndarray]:
        """The rows of ``take`` and R's diagonal for them, for the update."""
        rows, r_diag = [], []
        for g in take:
            rows += range(g.lo, g.hi)
            r_diag += [self.r_of(g, tests[g.name])] * (g.hi - g.lo)
        return np.array(rows), np.array(r_diag)

    def failed(self, g: Group) -> str:
        """The refusal reason counted for a group that failed its gate."""
        return f"{self.status.name}: {g.name} failed the gate"

    def record(self, t: int, fm: Formed, tests: dict[str, GroupTest], take: list[Group]) -> None:
        """Fill the status record and count the fused groups and the refused ones."""
        st = self.status
        self._status_dict = None
        hph = fm.hph.diagonal().tolist()
        r = [0.0] * len(hph)
        for g in fm.groups:
            r[g.lo:g.hi] = [self.r_of(g, tests[g.name])] * (g.hi - g.lo)
        st.time_us = t
        st.observation = tuple(fm.y)
        st.observation_variance = tuple(r)
        st.innovation = tuple(fm.nu.tolist())
        st.innovation_variance = tuple(h + v for h, v in zip(hph, r))
        st.ratios = {n: res.test_ratio for n, res in tests.items()}
        st.nis = {n: res.nis / res.dof for n, res in tests.items()}
        st.test_ratio = max(st.ratios.values(), default=0.0)
        names = {g.name for g in take}
        for g in fm.groups:
            if g.name in names:
                self._fused[g.name] += 1
            elif self.counts_refusals:
                self._rejected[self.failed(g)] += 1
        st.fused = bool(take)
        st.reason = "" if len(take) == len(fm.groups) else "failed the gate: " + ", ".join(
            g.name for g in fm.groups if g.name not in names)
        if take:
            st.last_fused_us = t
            st.fused_count += 1
        else:
            st.refused_count += 1

    def inside(self) -> dict:
        """What the log shows of the source besides its status record (none by default)."""
        return {}

    def refuse(self, t: int, reason: str, counted: bool = True) -> None:
        """Not formed at ``t``: ``reason`` in the status (and counted, unless ``counted`` is
        False: a sample held back by design, not a bad one)."""
        st = self.status
        self._status_dict = None
        st.time_us, st.fused, st.reason = t, False, reason
        if counted:
            st.refused_count += 1
            self._rejected[reason] += 1
