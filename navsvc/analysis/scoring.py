"""Scoring a solution against truth as it runs (the emitter's SIM_STATE, a log's SIM).

Each truth sample is compared with the solution of the same epoch (the
emitter sends truth right after the IMU sample it belongs to); truth with no
solution within ``max_dt_us`` is left out, not interpolated.
"""

from __future__ import annotations

from array import array

import numpy as np

from . import metrics
from ..earth import LocalFrame
from ..types import NavMode, NavSolution, TruthSample

_AIDED, _PRED = int(NavMode.AIDED), int(NavMode.PREDICTION)


class TruthScore:
    """Accumulates position errors (NED, m) against truth, with the filter's own sigma."""

    def __init__(self, rate_hz: float = 20.0, max_dt_us: int = 2_500):
        # scored at a fixed rate into a flat float array: an hour-long replay stays small
        self.period_us = int(1e6 / rate_hz)
        self.max_dt_us = max_dt_us
        self._next_us = 0
        self._rows = array("d")
        self._frame: LocalFrame | None = None

    def truth(self, t: TruthSample, sol: NavSolution | None, origin) -> None:
        if t.time_us < self._next_us or sol is None or origin is None:
            return
        if abs(sol.time_us - t.time_us) > self.max_dt_us or sol.mode not in (NavMode.AIDED, NavMode.PREDICTION):
            return
        self._next_us = (t.time_us // self.period_us + 1) * self.period_us
        if self._frame is None or self._frame.origin != origin:
            self._frame = LocalFrame(origin)
        true_n = self._frame.ned(t.lat_rad, t.lon_rad, t.alt_m)
        p = sol.pos_n
        self._rows.extend((t.time_us, p[0] - true_n[0], p[1] - true_n[1], p[2] - true_n[2],
                           *sol.pos_sigma_m, int(sol.mode)))

    def arrays(self) -> np.ndarray:
        """Rows (time_us, err_n, err_e, err_d, sigma_n, sigma_e, sigma_d, mode)."""
        return np.frombuffer(self._rows, dtype=float).reshape(-1, 8)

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
