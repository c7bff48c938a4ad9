"""Compile (first run) or load (later runs) the filter's numba kernels before a live run opens
its links.

numba compiles a kernel at its first call: on a fresh install that was about 8 s at
the moment of alignment, a silence no live peer should see. ``navsvc warm-up``
(:func:`warm_up_command`) does it ahead of time: after ``pip install``, in a container
image's build, in a systemd unit's ``ExecStartPre``. :func:`warm_up` flies a
throw-away :class:`~navsvc.navigator.Navigator` with the run's own configuration (so the
same kernels, for the same model) through levelling, alignment and GPS updates on a
few seconds of a still, synthetic vehicle; the cache beside the package then holds
them for every later start.

A first run without it does not wait: :func:`load_cached` loads what the cache holds and
stops at the first kernel it would have to compile; then :func:`compile_in_background`
compiles in a child process (at a lower priority than the run) while the run navigates on
the same kernels as plain Python (:mod:`navsvc.jitswap`), and puts the compiled ones in
place as soon as the child has cached them.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time

import numpy as np

from . import earth, latency, measurements, truth
from .filter import FilterConfig
from .navigator import Navigator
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
    # the GPS latency estimator's block, which a few seconds at rest do not fill
    latency.block_cost(np.zeros((2, 1, 3)), np.zeros((2, 3)))
    history = np.zeros((2, 7))
    measurements.free_at(np.zeros(2), history[:, 0], history[:, 4:])
    # beside the filter: the emitter's array geodesy (a sim source), the live error plot's
    # pairing and the run summary's
    earth.radii_array(np.zeros(1))
    earth.gravity_array(np.zeros(1), np.zeros(1))
    truth.error_at(t, (lat, lon, 100.0), [t], [(lat, lon, 100.0)], [(0.0, 0.0, 0.0)])
    truth.minus_truth([t], [(lat, lon, 100.0)], [t], [(lat, lon, 100.0)])
    return nav.mode


class _WouldCompile(BaseException):
    """A kernel not in the cache (a BaseException: no handler of the filter's may take it)."""


def load_cached(config: FilterConfig) -> bool:
    """:func:`warm_up`, loading kernels from numba's cache only: True if every one was there;
    False at the first that would have to be compiled (those loaded so far stay loaded)."""
    from numba.core import event

    class Refuse(event.Listener):
        def on_start(self, ev):
            raise _WouldCompile

        def on_end(self, ev):
            pass

    try:
        with event.install_listener("numba:compile", Refuse()):
            warm_up(config)
    except _WouldCompile:
        return False
    return True


def _compile_child(config: FilterConfig, conn) -> None:
    """The child process of :func:`compile_in_background`: compile (into the cache) and say
    which signatures each kernel now has."""
    from . import jitswap
    os.nice(10)  # the run beside it comes first
    warm_up(config)
    conn.send({name: list(d.signatures) for name, d in jitswap.dispatchers().items()})
    conn.close()


class BackgroundCompile:
    """The kernels compiling in a child process while the run uses their plain Python; the
    compiled ones are put in place (each loaded from the cache first, off the run's thread) as
    soon as the child is done. ``done_s``: seconds from the start to the switch (None before);
    ``failed``: why the child gave no kernels (the run stays on plain Python)."""

    def __init__(self, config: FilterConfig, say=None):
        import multiprocessing
        from . import jitswap
        self.say = say or (lambda line: None)
        self.done_s: float | None = None
        self.failed: str | None = None
        self._t0 = time.monotonic()
        self._closing = False
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_compile_child, args=(config, child), daemon=True,
                                 name="navsvc-compile")
        self._proc.start()
        child.close()
        self._swap = jitswap.use_python()
        self._thread = threading.Thread(target=self._wait, name="navsvc-compile-wait", daemon=True)
        self._thread.start()

    def _wait(self) -> None:
        try:
            signatures = self._conn.recv()
        except (EOFError, OSError):
            self._proc.join()
            if self._closing:
                return
            self.failed = f"the compiling process ended with exit code {self._proc.exitcode}"
            self.say(f"navsvc: the kernels did not compile ({self.failed}); the run goes on as plain "
                     f"Python, slower (`navsvc warm-up` shows why)")
            return
        self._proc.join()
        kernels = self._swap.kernels
        unloaded = 0
        for name, sigs in signatures.items():  # loaded here, not at their next call on the run's thread
            for sig in sigs:
                try:
                    kernels[name].compile(sig)
                except Exception:  # noqa: BLE001 - not in the cache after all: compiled at its next call
                    unloaded += 1
        self._swap.restore()
        self.done_s = time.monotonic() - self._t0
        self.say(f"navsvc: kernels compiled in the background in {self.done_s:.0f} s: in use from now on"
                 + (f" ({unloaded} not loaded from the cache: compiled at their next call)" if unloaded else ""))

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the compiled kernels are in place (or the compile failed); True if done."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def close(self) -> None:
        """End the child if it is still compiling (what it compiled is cached already) and put
        the kernels back (compiled, or compiling at their next call)."""
        self._closing = True
        if self._proc.is_alive():
            self._proc.terminate()
        self._thread.join(10)
        self._swap.restore()


def compile_in_background(config: FilterConfig, say=None) -> BackgroundCompile:
    """Start compiling the kernels of ``config`` in a child process; until they are cached,
    every kernel runs as plain Python. ``say(line)`` is told when they are in place."""
    return BackgroundCompile(config, say)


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
