"""Scoring a solution against truth as it runs (the emitter's SIM_STATE, a log's SIM).

At a fixed rate of solution time, the positioned solution and the two truth samples around it
are kept; the errors come from :func:`navsvc.truth.minus_truth` over what was kept, so the
run summary pairs truth with the solution as the report and the comparison do.
"""

from __future__ import annotations

from array import array

import numpy as np

from . import metrics
from ..schedule import Every
from ..truth import minus_truth
from ..types import NavMode, NavSolution, TruthSample

_AIDED, _PRED = int(NavMode.AIDED), int(NavMode.PREDICTION)
# epochs kept at most (about 1.8 h at 20 Hz, 17 MB with their truth): a longer run keeps every
# other one and halves its rate, and again (a week-long simulation grew 9 MB an hour, for good)
MAX_EPOCHS = 1 << 17


class TruthScore:
    """Accumulates position errors (NED, m) against truth, with the filter's own sigma."""

    def __init__(self, rate_hz: float = 20.0, rate: Every | None = None, max_epochs: int = MAX_EPOCHS):
        # kept at a fixed rate (the outputs' grid; ``rate``: a run's, from its output plan) in flat
        # float arrays: an hour-long replay stays small
        self._rate = rate if rate is not None else Every(rate_hz)
        self._sol = array("d")  # time_us, lat, lon, alt, sigma n, e, d, mode
        self._truth = array("d")  # time_us, lat, lon, alt
        self._last: TruthSample | None = None  # the truth sample before the one being handled
        self._kept_us = -1  # the newest truth time kept
        self._max = max_epochs

    def truth(self, t: TruthSample, sol: NavSolution | None) -> None:
        prev, self._last = self._last, t
        if sol is None or sol.time_us < self._rate.next_us or sol.mode not in (NavMode.AIDED, NavMode.PREDICTION):
            return
        if not (sol.time_us == t.time_us or (prev is not None and prev.time_us <= sol.time_us <= t.time_us)):
            return  # not between two truth samples (yet): a later truth may bracket it
        self._rate.due(sol.time_us)
        self._sol.extend((sol.time_us, sol.lat_rad, sol.lon_rad, sol.alt_m, *sol.pos_sigma_m, int(sol.mode)))
        for s in (prev, t):
            if s is not None and s.time_us > self._kept_us:
                self._truth.extend((s.time_us, s.lat_rad, s.lon_rad, s.alt_m))
                self._kept_us = s.time_us
        if len(self._sol) >= 8 * self._max:
            self._thin()

    def _thin(self) -> None:
        """Every other epoch kept, with the truth samples either side of each (what pairs them),
        and the rate halved on the same grid: the memory stays bounded, the statistics those of
        epochs spread evenly over the run."""
        sol = np.frombuffer(self._sol, dtype=float).reshape(-1, 8)[::2]
        tr = np.frombuffer(self._truth, dtype=float).reshape(-1, 4)
        before = np.searchsorted(tr[:, 0], sol[:, 0], side="right") - 1
        after = np.searchsorted(tr[:, 0], sol[:, 0], side="left")
        keep = np.unique(np.clip(np.concatenate([before, after]), 0, len(tr) - 1))
        self._sol = array("d", sol.ravel().tolist())
        self._truth = array("d", tr[keep].ravel().tolist())
        self._rate.period_us *= 2

    def arrays(self) -> np.ndarray:
        """Rows (time_us, err_n, err_e, err_d, sigma_n, sigma_e, sigma_d, mode) of the epochs
        that :func:`navsvc.truth.minus_truth` could pair."""
        sol = np.frombuffer(self._sol, dtype=float).reshape(-1, 8)
        tr = np.frombuffer(self._truth, dtype=float).reshape(-1, 4)
        e = minus_truth(sol[:, 0].astype(np.int64), sol[:, 1:4], tr[:, 0].astype(np.int64), tr[:, 1:4])
        return np.column_stack([e.time_us.astype(float), e.pos_ned, sol[e.index, 4:8]])

    def summary(self, min_outage_s: float = 2.0) -> dict | None:
        """RMS, CEP50/95, max, share inside 3-sigma, and the error at the end of each outage.

        An outage is a run of prediction-mode epochs at least ``min_outage_s`` long
        (shorter runs are the gaps between fixes); its end error is that of its last epoch.
        """
        a = self.arrays()
        if len(a) == 0:
            return None
        h = metrics.horizontal(a[:, 1:3])
        sig_h = np.hypot(a[:, 4], a[:, 5])
        inside = np.abs(a[:, 1:4]) <= 3.0 * a[:, 4:7]
        ends = []
        pred = a[:, 7] == _PRED
        i, n = 0, len(a)
        while i < n:
            if pred[i]:
                j = i
                while j + 1 < n and pred[j + 1]:
                    j += 1
                if (a[j, 0] - a[i, 0]) / 1e6 >= min_outage_s:
                    ends.append({"t_s": float(a[j, 0] / 1e6), "length_s": float((a[j, 0] - a[i, 0]) / 1e6),
                                 "horiz_err_m": float(h[j]), "horiz_sigma_m": float(sig_h[j]),
                                 "inside_3sigma": bool(inside[j, 0] and inside[j, 1])})
                i = j + 1
            else:
                i += 1
        return {
            "n": int(n),
            "horiz_rms_m": float(metrics.rms(h)),
            "vert_rms_m": float(metrics.rms(a[:, 3])),
            "cep50_m": metrics.cep(h, 0.50),
            "cep95_m": metrics.cep(h, 0.95),
            "horiz_max_m": float(h.max()),
            "inside_3sigma": float(np.mean(np.all(inside, axis=1))),
            "outage_ends": ends,
        }
