"""`pip install -e .` compiles the filter's kernels: the first run of a fresh clone loads them.

GIVEN a fresh copy of the sources (no numba cache in it), WHEN the build backend's editable step
runs there (build_backend/navsvc_backend.py: setuptools' editable wheel, then this), THEN it
compiled the kernels into the tree, and a first `navsvc run` of that tree finds every kernel in
the cache (it says nothing of compiling) and navigates. The backend asks pip for the run-time
dependencies in its build environment; here they are this environment's, on PYTHONPATH as pip puts
them (the hook must keep them there for navsvc warm-up). (setuptools' own wheel
is left out: this environment's setuptools is older than the one pip puts in a build
environment. A real `pip install -e .` on a clean clone was run by hand: docs/30.md.)
"""

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _fresh_copy(dest: Path) -> Path:
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for folder in ("navsvc", "sitl", "build_backend"):
        shutil.copytree(ROOT / folder, dest / folder, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, dest / name)
    return dest


def _build_python() -> tuple[str, str]:
    """An interpreter and the PYTHONPATH that give it the dependencies as pip's build environment
    does (the base Python, this environment's site folder on PYTHONPATH); in no virtual
    environment, this Python."""
    base = Path(sys.base_prefix) / "bin" / "python3"
    if sys.prefix == sys.base_prefix or not base.exists():
        return sys.executable, ""
    return str(base), sysconfig.get_paths()["purelib"]


def test_an_editable_install_compiles_the_kernels_that_the_first_run_loads(tmp_path):
    tree = _fresh_copy(tmp_path / "clone")
    python, site = _build_python()
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    hook = ("import sys; sys.path.insert(0, 'build_backend'); import navsvc_backend as b; "
            "print(b.get_requires_for_build_editable()); print(b.compile_kernels())")
    built = subprocess.run([python, "-c", hook], cwd=tree, env={**env, "PYTHONPATH": site}, capture_output=True,
                           text=True, timeout=1800)
    assert built.returncode == 0, built.stderr[-2000:]
    requires, compiled = built.stdout.splitlines()[-2:]
    assert "numba" in requires and compiled == "True"
    assert "navsvc: kernels ready in " in built.stderr
    assert any(tree.glob("navsvc/__pycache__/*.nbi"))  # in the tree, where the run looks
    run = subprocess.run([sys.executable, "-m", "navsvc", "run", "--duration", "3", "--fast", "--no-log"],
                         cwd=tree, env={**env, "PYTHONPATH": str(tree)}, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "compil" not in run.stderr  # every kernel loaded from the cache
    assert "time in mode: aided" in run.stdout
