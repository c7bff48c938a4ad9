"""Compile (first run) or load (later runs) the filter's numba kernels before a live run opens
its links.

numba compiles a kernel at its first call: on a fresh install that was about 8 s at
the moment of alignment, a silence no live peer should see. ``navsvc warm-up``
(:func:`warm_up_command`) does it ahead of time: after ``pip install``, in a container
image's build, in a systemd unit's ``ExecStartPre``. :func:`warm_up` flies a
throw-away :class:`~navsvc.filter.Navigator` with the run's own configuration (so the
same kernels, for the same model) through levelling, alignment and GPS updates on a
few seconds of a still, synthetic vehicle; the cache beside the package then holds
them for every later start.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from . import earth, truth
from .filter import FilterConfig, Navigator
from .types import GnssFix, ImuSample, NavMode

_G = 9.80665
_IMU_HZ = 100
_SECONDS = 4


def warm_up(config: FilterConfig) -> NavMode:
    """Run every kernel of a live run once; returns the mode reached (AIDED when all ran)."""
    from .io.codec import warm_up as warm_up_decoder
    warm_up_decoder()
    nav = Navigator(config)
    lat, lon = math.radians(45.0), math.radians(15.0)
    step_us = 1_000_000 // _IMU_HZ
    for k in range(1, _SECONDS * _IMU_HZ + 1):
        t = k * step_us
        nav.add_imu(ImuSample(t, (0.0, 0.0, 0.0), (0.0, 0.0, -_G), (0.2, 0.0, 0.4)))
        if k % (_IMU_HZ // 5) == 0:
            nav.add_gnss(GnssFix(t, 3, lat, lon, 100.0, (0.0, 0.0), 0.0, 1.0, 2.0, 0.1, 10))
        nav.drain_events()
    # the block path the pipeline takes every lead sample through (a block of one, navsvc.service)
    t += step_us
    nav.add_imu_run(np.array([t], np.int64), np.zeros((1, 3)), np.array([[0.0, 0.0, -_G]]), 0, 1, np.full((1, 3), np.nan))
    # beside the filter: the emitter's array geodesy (a sim source), the live error plot's
    # pairing and the run summary's
    earth.radii_array(np.zeros(1))
    earth.gravity_array(np.zeros(1), np.zeros(1))
    truth.error_at(t, (lat, lon, 100.0), [t], [(lat, lon, 100.0)], [(0.0, 0.0, 0.0)])
    truth.minus_truth([t], [(lat, lon, 100.0)], [t], [(lat, lon, 100.0)])
    return nav.mode


def cache_dir() -> str:
    """Where numba keeps the compiled kernels: ``$NUMBA_CACHE_DIR``, else beside the sources."""
    return os.environ.get("NUMBA_CACHE_DIR") or os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")


def warm_up_command(args) -> int:
    """``navsvc warm-up``: compile (or load) every kernel a run uses now, for the configuration
    given (the model decides which), so that the next ``navsvc run`` starts at once."""
    from .io.mcaplog import warm_up as warm_up_log
    from .settings import load_config
    config = load_config(args.config, args.set)
    t0 = time.perf_counter()
    mode = warm_up(config.filter)
    warm_up_log()
    took = time.perf_counter() - t0
    print(f"navsvc: kernels ready in {took:.1f} s ({mode.name.lower()} reached; cache: {cache_dir()})",
          file=sys.stderr)
    return 0
