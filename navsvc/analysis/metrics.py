"""Accuracy metrics of error series: RMS, CEP, NEES, outage-end errors, recovery time.

Pure numpy on arrays, shared by the benchmarks, replay summaries and reports. The errors
themselves (estimate minus truth in NED metres at the truth point) come from
:func:`navsvc.truth.minus_truth`.
"""

from __future__ import annotations

import numpy as np

from .. import truth


def rms(x, axis=0) -> np.ndarray:
    """Root mean square along ``axis``."""
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.mean(x * x, axis=axis))


horizontal = truth.horizontal


def cep(horiz, prob: float = 0.5) -> float:
    """Circular error probable: the ``prob`` quantile of the horizontal error (CEP50, CEP95)."""
    h = np.asarray(horiz, dtype=float)
    return float(np.quantile(h, prob)) if h.size else float("nan")


def nees(err, cov) -> np.ndarray:
    """(N,) normalised estimation error squared ``e^T P^-1 e`` for (N, k) errors and (N, k, k) covariances."""
    e = np.asarray(err, dtype=float)
    p = np.asarray(cov, dtype=float)
    return np.einsum("ni,ni->n", e, np.linalg.solve(p, e[..., None])[..., 0])


def at_times(t_us, values, times_us) -> np.ndarray:
    """Values at the last sample at or before each of ``times_us`` (NaN before the first sample)."""
    t = np.asarray(t_us)
    v = np.asarray(values, dtype=float)
    i = np.searchsorted(t, np.asarray(times_us), side="right") - 1
    out = v[np.clip(i, 0, len(v) - 1)].astype(float)
    out[i < 0] = np.nan
    return out


def outage_end_errors(t_us, horiz, windows) -> np.ndarray:
    """Horizontal error at the end of each outage window ``(start_us, end_us)``: the last output
    before the first fix can have been fused."""
    ends = [end - 1 for _, end in windows]
    return at_times(t_us, horiz, ends) if ends else np.zeros(0)


def recovery_time_s(t_us, horiz, after_us: int, threshold_m: float) -> float:
    """Seconds after ``after_us`` until the horizontal error is at or below ``threshold_m`` for good
    (NaN if it never settles)."""
    t = np.asarray(t_us)
    h = np.asarray(horiz, dtype=float)
    m = t >= after_us
    if not m.any():
        return float("nan")
    tt, hh = t[m], h[m]
    above = np.nonzero(hh > threshold_m)[0]
    if above.size == 0:
        return 0.0
    last = above[-1]
    if last == len(hh) - 1:
        return float("nan")
    return (tt[last + 1] - after_us) * 1e-6
