"""The kernels as plain Python while numba compiles them, and back.

Every kernel is one Python function that numba compiles; the dispatcher numba
makes keeps that function as ``py_func``, and the function reads the other kernels it calls
through its module's globals. :func:`use_python` puts each kernel's own function in place of
its dispatcher in every module that holds it (the kernel modules and those that imported a
kernel by name), so that a call anywhere runs the same source as plain Python, with numpy's
fixed-width scalars (``np.int64``) where the source asks for them; :meth:`PythonKernels.restore`
puts the dispatchers back. Nothing else is copied: the hot path and this reference path are
one rule each, and ``tests/core/test_jitswap.py`` holds them to the same results.

A swap is only made where nothing in this process compiles at the same time (numba would
read a swapped global while typing a kernel): ``navsvc run``'s first start compiles in a child
process (:func:`navsvc.warmup.compile_in_background`). Plain Python is slower (the golden
replay, 30 s of a 400 Hz survey, took 7 s of CPU here: four times real time on one core) but
starts at once.
"""

from __future__ import annotations

import importlib
import sys
import threading

from . import jitcache

_lock = threading.Lock()


def kernel_modules() -> list:
    """Every module of the package that defines a kernel (imported)."""
    return [importlib.import_module(f"{__package__}.{s[:-3].replace('/', '.')}") for s in jitcache.SOURCES]


def dispatchers() -> dict[str, object]:
    """``{module.name: dispatcher}`` of every kernel the kernel modules define."""
    from numba.core.dispatcher import Dispatcher
    out = {}
    for mod in kernel_modules():
        for name, value in vars(mod).items():
            if isinstance(value, Dispatcher) and value.py_func.__module__ == mod.__name__:
                out[f"{mod.__name__}.{name}"] = value
    return out


def _holders():
    """The package's modules (those that may hold a kernel by name)."""
    root = __package__
    return [m for n, m in list(sys.modules.items()) if m is not None and (n == root or n.startswith(root + "."))]


class PythonKernels:
    """The swap :func:`use_python` made; :meth:`restore` undoes it (once; later calls do nothing)."""

    def __init__(self, kernels: dict, swapped: list, by_name: dict):
        self.kernels = kernels  # {module.name: dispatcher}, as :func:`dispatchers` gave before the swap
        self._swapped = swapped  # (module, name, dispatcher) of every global swapped
        self._by_name = by_name  # (name, id(py_func)) -> dispatcher: a kernel's names, for modules imported since
        self.restored = False

    def restore(self) -> int:
        """Put every dispatcher back where the swap took it, and under its own names in modules
        imported since (a kernel's plain function of another name, ``earth.radii`` beside
        ``radii_jit``, stays); returns the names put back."""
        with _lock:
            if self.restored:
                return 0
            seen = {id(m) for m, _n, _d in self._swapped}
            n = 0
            for mod, name, disp in self._swapped:
                if vars(mod).get(name) is disp.py_func:
                    setattr(mod, name, disp)
                    n += 1
            for mod in _holders():
                if id(mod) in seen:
                    continue
                for name, value in list(vars(mod).items()):
                    disp = self._by_name.get((name, id(value)))
                    if disp is not None:
                        setattr(mod, name, disp)
                        n += 1
            self.restored = True
        return n


def use_python() -> PythonKernels:
    """Swap every kernel for its Python function, in every module of the package that holds it."""
    from numba.core.dispatcher import Dispatcher
    named = dispatchers()
    kernels = {id(d): d for d in named.values()}
    swapped = []
    with _lock:
        for mod in _holders():
            for name, value in list(vars(mod).items()):
                if isinstance(value, Dispatcher) and id(value) in kernels:
                    setattr(mod, name, value.py_func)
                    swapped.append((mod, name, value))
    return PythonKernels(named, swapped, {(name, id(d.py_func)): d for _m, name, d in swapped})
