"""What every log importer keeps while it reads a log's tables (DataFlash formats, ULog topics),
and the rules they share: which instance of a sensor is used, and how dropped rows are counted.

An instance is a sensor's number in the log (IMU 0, 1, ...; a ULog topic's multi id). Rows are
dropped only with a reason, counted in :attr:`TableImporter.dropped` for the import report.
"""

from __future__ import annotations

import numpy as np

# a record's time more than this from the log's middle is damage (a bit flipped in its timestamp)
PLAUSIBLE_SPAN_US = 86_400_000_000


def plausible_times(t, center_us: float) -> np.ndarray:
    """Which of the timestamps ``t`` (a log's unsigned microseconds) are 0 (a topic PX4 published
    without setting it) or within :data:`PLAUSIBLE_SPAN_US` of the log's ``center_us``: the
    others are damage, and would not even fit an MCAP's time."""
    t = np.asarray(t).astype(np.float64)
    return (t == 0) | (np.abs(t - center_us) <= PLAUSIBLE_SPAN_US)


class TableImporter:
    """Rows used and dropped (by reason), instances present and chosen, and notes."""

    def __init__(self):
        self.used: dict[str, int] = {}
        self.dropped: dict[str, int] = {}
        self.instances: dict[str, tuple] = {}
        self.chosen: dict[str, int] = {}
        self.notes: list[str] = []

    def choose(self, name: str, present: tuple[int, ...], wanted: int) -> int | None:
        """The instance of ``name`` to read among ``present`` (ascending): ``wanted``, or with -1
        the lowest; None, with a note, when the one wanted is not in the log."""
        self.instances[name] = present
        if not present:
            self.notes.append(f"{name}: no whole records: not used")
            return None
        inst = present[0] if wanted < 0 else wanted
        if inst not in present:
            self.notes.append(f"{name}: instance {inst} not in the log (has {list(present)}): not used")
            return None
        self.chosen[name] = inst
        return inst

    def drop(self, reason: str, n: int) -> None:
        """Count ``n`` rows dropped for ``reason``."""
        if n:
            self.dropped[reason] = self.dropped.get(reason, 0) + n

    def keep(self, name: str, cols: dict, good, why: str) -> dict:
        """The rows of ``cols`` (a dict of equal-length columns) where ``good``; the others are
        counted as ``"<name> <why>"``."""
        good = np.asarray(good, bool)
        self.drop(f"{name} {why}", int((~good).sum()))
        return {k: v[good] for k, v in cols.items()}

    def one_per_time(self, name: str, cols: dict, key: str = "time_us") -> dict:
        """The rows of ``cols`` (in time order) whose ``key`` is later than the row before's; the
        others are counted as ``"<name> repeating a time"``. No rows: none."""
        t = np.asarray(cols[key])
        if not len(t):
            return cols
        return self.keep(name, cols, np.concatenate(([True], np.diff(t) > 0)), "repeating a time")
