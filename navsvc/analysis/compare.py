"""Comparison of a navigation solution with a reference track (truth, an autopilot's EKF).

The reference is paired with the solution's epochs by :func:`navsvc.truth.minus_truth`
(interpolated linearly in time, inside its span and not inside one of its gaps, never
extrapolated); errors are ``solution - reference`` in NED metres at the reference point.
Pure numpy: no I/O.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .. import truth
from . import metrics

FRAMES = ("lla", "ned")


@dataclass(frozen=True, slots=True)
class Track:
    """Positions over time.

    ``pos`` is ``(n, 3)``: latitude rad, longitude rad, height m when ``frame``
    is ``"lla"``; north, east, down m about a shared origin when ``"ned"``.
    ``time_us`` is ``(n,)`` int64, strictly increasing.
    """

    time_us: np.ndarray
    pos: np.ndarray
    frame: str = "lla"

    def __post_init__(self):
        t = np.asarray(self.time_us, dtype=np.int64).reshape(-1)
        p = np.asarray(self.pos, dtype=float).reshape(-1, 3) if np.size(self.pos) else np.zeros((0, 3))
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {self.frame!r}")
        if len(t) != len(p):
            raise ValueError(f"time_us has {len(t)} epochs but pos has {len(p)}")
        if len(t) > 1 and np.any(np.diff(t) <= 0):
            raise ValueError("time_us must be strictly increasing")
        object.__setattr__(self, "time_us", t)
        object.__setattr__(self, "pos", p)

    def __len__(self) -> int:
        return len(self.time_us)


def track_of(samples: Iterable, frame: str = "lla") -> Track:
    """A track from samples with ``time_us`` and ``lat_rad, lon_rad, alt_m`` (``frame="lla"``)
    or ``pos_n`` (``frame="ned"``): NavSolution, TruthSample, ReferenceSample, GnssFix.

    Samples with repeated times keep the first of each time.
    """
    rows = [(s.time_us, *(s.pos_n if frame == "ned" else (s.lat_rad, s.lon_rad, s.alt_m)))
            for s in samples]
    if not rows:
        return Track(np.zeros(0, np.int64), np.zeros((0, 3)), frame)
    a = np.array(rows, dtype=float)
    t = np.array([r[0] for r in rows], dtype=np.int64)
    order = np.argsort(t, kind="stable")
    t, a = t[order], a[order]
    keep = np.concatenate(([True], np.diff(t) > 0))
    return Track(t[keep], a[keep, 1:], frame)


def error_series(solution: Track, reference: Track, *, time_offset_us: int = 0,
                 max_gap_us: int = 1_000_000) -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch error ``solution - reference`` in NED metres.

    Parameters
    ----------
    solution, reference : Track
        In the same frame.
    time_offset_us : int
        Added to the reference's times before interpolating: a reference that
        lags the solution by 70 ms is aligned by ``-70_000``.
    max_gap_us : int
        Solution epochs between two reference epochs further apart than this
        are not compared.

    Returns
    -------
    time_us : (m,) int64, the solution epochs compared
    err_ned : (m, 3) float, north, east, down error in metres (down may be NaN
        where the reference has no height)
    """
    if solution.frame != reference.frame:
        raise ValueError(f"frames differ: solution is {solution.frame}, reference {reference.frame}")
    e = truth.minus_truth(solution.time_us, solution.pos, reference.time_us + int(time_offset_us), reference.pos,
                          frame=reference.frame, max_gap_us=max_gap_us)
    return e.time_us, e.pos_ned


def summarise(err_ned: np.ndarray) -> dict:
    """Horizontal and vertical figures of an error series ``(n, 3)``.

    ``h_cep95_m`` is the radius holding 95 % of the horizontal errors. Vertical
    figures use the epochs with a finite down error (``n_v`` of them).
    """
    err = np.asarray(err_ned, dtype=float).reshape(-1, 3)
    h = np.hypot(err[:, 0], err[:, 1])
    v = np.abs(err[:, 2][np.isfinite(err[:, 2])])
    nan = float("nan")
    return {
        "n": int(len(h)),
        "h_rms_m": float(metrics.rms(h)) if len(h) else nan,
        "h_cep95_m": metrics.cep(h, 0.95),
        "h_max_m": float(h.max()) if len(h) else nan,
        "n_v": int(len(v)),
        "v_rms_m": float(metrics.rms(v)) if len(v) else nan,
        "v_max_m": float(v.max()) if len(v) else nan,
    }


def compare(solution: Track, reference: Track, *, time_offset_us: int = 0,
            max_gap_us: int = 1_000_000) -> dict:
    """Horizontal and vertical RMS, CEP95 and maximum of ``solution - reference``.

    See :func:`error_series` for the parameters and :func:`summarise` for the
    keys (``n``, ``h_rms_m``, ``h_cep95_m``, ``h_max_m``, ``n_v``, ``v_rms_m``,
    ``v_max_m``).
    """
    _, err = error_series(solution, reference, time_offset_us=time_offset_us, max_gap_us=max_gap_us)
    return summarise(err)


def side_by_side(solution: Track, references: dict[str, Track], truth: Track | None = None,
                 name: str = "navsvc", **kwargs) -> dict[str, dict]:
    """The comparisons a log replay reports: the solution and each reference against the
    truth, and the solution against each reference.

    Returns ``{"navsvc-truth": {...}, "XKF1-truth": {...}, "navsvc-XKF1": {...}, ...}``,
    each value as :func:`compare` gives it; pairs without data are left out.
    ``kwargs`` go to :func:`compare`.
    """
    out = {}
    have_truth = truth is not None and len(truth) > 1
    if have_truth and len(solution):
        out[f"{name}-truth"] = compare(solution, truth, **kwargs)
    for ref_name, ref in references.items():
        if have_truth and len(ref):
            out[f"{ref_name}-truth"] = compare(ref, truth, **kwargs)
        if len(ref) > 1 and len(solution):
            out[f"{name}-{ref_name}"] = compare(solution, ref, **kwargs)
    return out


def attitude_error(time_us, quat_nb, ref_time_us, ref_quat_nb, *, max_gap_us: int = 1_000_000) -> dict:
    """Rotation angle between a solution's attitude and a reference's, at the solution's epochs.

    The reference is paired with the solution by :func:`navsvc.truth.attitude_minus_truth`
    (interpolated, not across gaps over ``max_gap_us``). Quaternions are ``(n, 4)``
    ``(w, x, y, z)`` body -> NED.

    Returns ``{"n", "att_rms_rad", "att_max_rad"}``.
    """
    ang = truth.attitude_minus_truth(time_us, quat_nb, ref_time_us, ref_quat_nb, max_gap_us=max_gap_us).angle
    if len(ang) == 0:
        return {"n": 0, "att_rms_rad": float("nan"), "att_max_rad": float("nan")}
    return {"n": int(len(ang)), "att_rms_rad": float(np.sqrt(np.mean(ang**2))), "att_max_rad": float(ang.max())}
