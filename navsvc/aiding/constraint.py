"""The base of the vehicle constraints as aid sources: their gates (no down-weighting, no
adaptive R: a constraint's sigma is configured, not learnt) and how a refusal is counted."""

from __future__ import annotations

import collections

from ..kalman import Gate
from ..measurements import Group
from .source import AidSource


class ConstraintSource(AidSource):
    """A constraint with the groups ``dofs`` (name -> degrees of freedom), gated at
    ``gate_prob``, fused only for the vehicle kinds ``vehicles`` (None: any)."""

    def __init__(self, name: str, dofs: dict[str, int], gate_prob: float, vehicles: tuple | None,
                 fused: collections.Counter, rejected: collections.Counter):
        super().__init__(name, {g: Gate(d, gate_prob, gate_prob, 1.0, 1.0) for g, d in dofs.items()}, fused,
                         rejected)
        self.vehicles = vehicles

    def failed(self, g: Group) -> str:
        return f"constraint: {g.name} failed the gate"
