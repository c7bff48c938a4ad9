"""navsvc's build backend: setuptools', and an editable install compiles the filter's kernels.

numba compiles a kernel at its first call and caches it beside its source. A wheel cannot carry
that cache (it is specific to the CPU and to the installed files, and a wheel has no step that
runs at install), but an editable install (``pip install -e .``, the README's install line and
CI's) runs from the source tree itself: there the kernels compiled at build time are the ones a
first ``navsvc run`` loads. So :func:`build_editable` runs ``navsvc warm-up`` on the tree, with
the run-time dependencies asked for by :func:`get_requires_for_build_editable` (pip installs them
into its build environment from the package index, as it does the project's own).

A compile that fails does not fail the install: the first run then navigates on the kernels'
plain Python while they compile (navsvc.warmup), and says so. A wheel (``pip install .``, an
index's ``pip install navsvc``) is setuptools' unchanged: ``navsvc warm-up`` after it compiles
ahead (deploy/Containerfile and deploy/navsvc.service do).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403 - every other hook is setuptools'

ROOT = Path(__file__).resolve().parents[1]


def _dependencies() -> list[str]:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return list(tomllib.load(f)["project"]["dependencies"])


def get_requires_for_build_editable(config_settings=None) -> list[str]:
    return _setuptools.get_requires_for_build_editable(config_settings) + _dependencies()


def compile_kernels() -> bool:
    """``navsvc warm-up`` on this source tree, in the build's Python; True if it compiled. Its
    lines go to stderr (pip shows them with ``-v``)."""
    # pip's build environment is on PYTHONPATH already (its site folder): the tree goes first
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    print("navsvc: compiling the filter's kernels for this install (navsvc warm-up)", file=sys.stderr)
    try:
        done = subprocess.run([sys.executable, "-m", "navsvc", "warm-up"], cwd=ROOT, env=env, timeout=3600)
    except (OSError, subprocess.TimeoutExpired) as exc:
        print(f"navsvc: the kernels were not compiled at install ({exc}); the first run compiles them",
              file=sys.stderr)
        return False
    if done.returncode != 0:
        print(f"navsvc: the kernels were not compiled at install (warm-up exit {done.returncode}); the first "
              f"run compiles them", file=sys.stderr)
    return done.returncode == 0


def build_editable(wheel_directory, config_settings=None, metadata_directory=None) -> str:
    name = _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
    compile_kernels()
    return name
