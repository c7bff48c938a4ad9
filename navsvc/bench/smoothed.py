"""bench real's smoothed columns: the smoother's solution scored against a dataset's reference.

Given what ``navsvc bench real`` has for one pass of a dataset (its :class:`~navsvc.bench.real.Dataset`,
its :class:`~navsvc.bench.real.Run`, the outage windows) and the smoothed run of the same pass
(:class:`navsvc.smoothing.Smoothing` on the pass's pipeline, :meth:`~navsvc.smoothing.Smoothing.run`
after it), :func:`scores` gives the keys:

- ``outage_rms_m``: the real-time solution's horizontal RMS at the reference epochs inside the
  outage windows;
- ``smoothed_outage_rms_m``: the smoothed solution's, at the same epochs;
- ``smoothed_h_rms_aided_m``: the smoothed solution's horizontal RMS at the epochs bench real
  scores its ``h_rms_aided_m`` on (after alignment and its settling time, outside the windows, the
  real-time solution aided; and where the dataset has a peer, the reference epochs the peer has
  too), so that the two compare;
- ``smoothed_in_3sigma_frac``: the fraction of the reference epochs after the settling time, aided
  or not, where the smoothed north and east errors are inside 3 times their own 1-sigma;
- ``smoothed_lag_ms``, ``smoothed_lag_sigma_ms``: the fixes' latency fitted to the pass against
  the INS (:mod:`navsvc.fix_model`) and its 1-sigma, used by the smoother or not
  (``gps.refit_latency``; the summary's ``smoother`` entry says which).

Errors are the solution interpolated to the reference's epochs (the pairing bench real uses: a
reference is scored only where it was measured), horizontal, in metres; a key with nothing to
score is None.
"""

from __future__ import annotations

import numpy as np

from ..analysis.compare import Track, error_series
from ..smoother import SmoothedRun, in_sigma_fraction
from ..smoothing import positioned, track


def _at_reference(tr: Track, reference: Track) -> tuple[np.ndarray, np.ndarray]:
    """(t, err NED) of ``tr`` minus the reference at the reference's epochs inside the track."""
    t, e = error_series(reference, tr)
    return t, -e


def _rms_h(e: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))) if len(e) else None


def _in_windows(t: np.ndarray, windows_us: list[tuple[int, int]]) -> np.ndarray:
    out = np.zeros(len(t), bool)
    for a, b in windows_us:
        out |= (t >= a) & (t < b)
    return out


def scores(ds, run, windows_us: list[tuple[int, int]], smoothed: SmoothedRun | None, settle_s: float) -> dict:
    """bench real's smoothed columns for one pass (see the module docstring), the first
    ``settle_s`` after the alignment not scored (bench real's rule); without a smoothed
    run (``None``: bench real without ``--smooth``) only ``outage_rms_m``, at every reference
    epoch inside the windows the real-time solution covers."""
    out = {"outage_rms_m": None, "smoothed_outage_rms_m": None, "smoothed_h_rms_aided_m": None,
           "smoothed_in_3sigma_frac": None, "smoothed_lag_ms": None, "smoothed_lag_sigma_ms": None}
    if run.aligned_us is None or not len(run.time_us):
        return out
    ref = ds.reference
    t_rt, e_rt = _at_reference(Track(run.time_us, run.lla), ref)
    if smoothed is None or not positioned(smoothed).any():
        outage = _in_windows(t_rt, windows_us)
        out["outage_rms_m"] = _rms_h(e_rt[outage])
        return out
    if smoothed.lag is not None:
        out["smoothed_lag_ms"] = round(smoothed.lag.lag_s * 1e3, 2)
        out["smoothed_lag_sigma_ms"] = round(smoothed.lag.sigma_s * 1e3, 2)
    t_sm, e_sm = _at_reference(track(smoothed), ref)
    common = np.intersect1d(t_rt, t_sm)
    e_rt = e_rt[np.isin(t_rt, common)]
    e_sm = e_sm[np.isin(t_sm, common)]
    t = common
    settled = t >= run.aligned_us + int(settle_s * 1e6)
    outage = _in_windows(t, windows_us)
    out["outage_rms_m"] = _rms_h(e_rt[outage])
    out["smoothed_outage_rms_m"] = _rms_h(e_sm[outage])
    # bench real's aided epochs: the real-time output then (the last at or before) had GPS
    last = np.clip(np.searchsorted(run.time_us, t, side="right") - 1, 0, len(run.time_us) - 1)
    aided = settled & ~outage & run.aided[last]
    if ds.peer is not None:
        t_peer, _ = _at_reference(ds.peer, ref)
        aided &= np.isin(t, t_peer)
    out["smoothed_h_rms_aided_m"] = _rms_h(e_sm[aided])
    keep = positioned(smoothed)
    ts, sig = smoothed.time_us[keep], smoothed.pos_sigma[keep]
    sigma_ne = np.stack([np.interp(t, ts, sig[:, k]) for k in (0, 1)], axis=1)
    if settled.any():
        out["smoothed_in_3sigma_frac"] = in_sigma_fraction(e_sm[settled, :2], sigma_ne[settled])
    return out
