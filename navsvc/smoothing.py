"""``navsvc replay --smooth``: the run smoothed after the fact, beside the real-time solution.

Every lane's navigator is recorded (:func:`navsvc.smoother.record`) into checkpoints on disk
(:class:`navsvc.io.checkpoints.DiskCheckpoints`), so memory does not grow with the log; after
the forward pass the lead lane's run (the real-time solution's, at the end) is smoothed, its
solution and its own 1-sigma written to the output log (``/navsvc/smoothed``: see
:mod:`navsvc.io.mcaplog`) and compared with the log's references and truth (the comparison's
``smoothed-*`` rows).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import earth, smoother
from .analysis.compare import Track, side_by_side, track_of
from .io.checkpoints import DiskCheckpoints
from .types import NavMode, NavSolution

NAME = "smoothed"  # the comparison's rows: smoothed-truth, smoothed-<reference>


class Smoothing:
    """Records a pipeline's navigators (the lanes made later too) for a smoother.

    Parameters
    ----------
    pipe : navsvc.service.Pipeline
        Before its first sample.
    dir : path, optional
        Where the checkpoints go (default: the system's temporary directory).
    chunk_epochs : int
        Covariance epochs per checkpoint file.
    """

    def __init__(self, pipe, dir: str | Path | None = None, chunk_epochs: int = 2048):
        self._pipe = pipe
        self._dir = dir
        self._chunk_epochs = chunk_epochs
        self._stores: list[tuple[object, DiskCheckpoints]] = []
        self.checkpoint_bytes = 0
        self._attach(pipe.nav)
        if pipe.shadow is not None:  # the other GNSS error model's navigator may lead at the end
            self._attach(pipe.shadow)
        pipe.navigator_made = self._attach

    def _attach(self, nav) -> None:
        store = DiskCheckpoints(self._dir)
        self._stores.append((nav, store))
        smoother.record(nav, store, self._chunk_epochs)

    def run(self) -> smoother.SmoothedRun:
        """The lead lane's run smoothed; every lane's checkpoints are removed."""
        lead = self._pipe.nav
        self._pipe.navigator_made = None
        smoothed = None
        try:
            for nav, store in self._stores:
                if nav is lead:
                    smoothed = smoother.smooth(nav)
                    self.checkpoint_bytes = store.bytes_written
                nav.recorder = None
        finally:
            for _nav, store in self._stores:
                store.close()
        if smoothed is None:  # a navigator made some way the pipeline did not tell
            raise ValueError("the lead navigator was not recorded: nothing to smooth")
        return smoothed

    def finish(self, logger, summary: dict, refs: dict, truth: list) -> smoother.SmoothedRun:
        """Smooth, log the smoothed solution, and add its rows to ``summary["comparison"]`` and
        ``summary["smoother"]``."""
        run = self.run()
        origin = self._pipe.nav.origin
        if logger is not None and origin is not None:
            for sol in solutions(run, origin):
                logger.smoothed(sol)
        rows = compare_rows(run, refs, truth)
        if rows:
            summary.setdefault("comparison", {}).update(rows)
        lanes = self._pipe.lanes
        summary["smoother"] = {"epochs": len(run), "segments": run.segments,
                               "checkpoint_mb": round(self.checkpoint_bytes / 1e6, 1),
                               "lane": self._pipe.lead_imu if len(lanes) > 1 else None,
                               "imu_switches": self._pipe.counts["imu_switches"],
                               # the fixes' latency fitted to the whole log, and the fixes' world
                               "lag_s": None if run.lag is None else run.lag.lag_s,
                               "lag_sigma_s": None if run.lag is None else run.lag.sigma_s,
                               "lag_used": run.lag is not None and run.lag.used,
                               "world_radius_m": None if run.world is None else run.world.radius_m}
        return run


def positioned(run: smoother.SmoothedRun) -> np.ndarray:
    """The epochs of ``run`` whose real-time solution was positioned (aided or predicting)."""
    return np.isin(run.mode, (int(NavMode.AIDED), int(NavMode.PREDICTION)))


def track(run: smoother.SmoothedRun) -> Track:
    """The smoothed positions as a comparison :class:`Track` (positioned epochs; of repeated
    times, after a clock that stepped back, the first)."""
    keep = positioned(run)
    t, first = np.unique(run.time_us[keep], return_index=True)
    return Track(t, run.lla[keep][first])


def compare_rows(run: smoother.SmoothedRun, refs: dict, truth: list) -> dict:
    """The ``smoothed-truth`` and ``smoothed-<reference>`` rows of replay's comparison."""
    rows = side_by_side(track(run), {k: track_of(v) for k, v in refs.items()},
                        track_of(truth) if truth else None, name=NAME)
    return {k: v for k, v in rows.items() if k.startswith(NAME + "-")}


def solutions(run: smoother.SmoothedRun, origin: tuple[float, float, float]):
    """The smoothed run as NavSolutions (positioned epochs), local positions about ``origin``."""
    frame = earth.LocalFrame(origin)
    keep = positioned(run)
    for k in np.flatnonzero(keep).tolist():
        lat, lon, alt = run.lla[k].tolist()
        yield NavSolution(int(run.time_us[k]), NavMode(int(run.mode[k])), lat, lon, alt, frame.ned(lat, lon, alt),
                          tuple(run.vel_n[k].tolist()), tuple(run.quat_nb[k].tolist()),
                          tuple(run.pos_sigma[k].tolist()), tuple(run.vel_sigma[k].tolist()),
                          tuple(run.att_sigma[k].tolist()), tuple(run.gyro_bias_b[k].tolist()),
                          tuple(run.accel_bias_b[k].tolist()), None)
