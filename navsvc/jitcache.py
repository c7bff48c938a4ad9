"""Keep numba's cache of the kernels true to their sources.

numba checks a cached kernel against the file that defines it and nothing else: a kernel
that calls a helper in another module (the strapdown's ``earth.radii_jit``) keeps the helper
it was compiled with after that module changes, and a changed Earth model would then not
apply until its callers' files changed too (seen on 2026-12-22). So a stamp of every kernel
source is kept beside the cache; where it no longer matches, the cached kernels of the whole
package go and are compiled afresh. An installed package, whose files an upgrade rewrites
(numba then sees every file change), never needs it; a checkout that is edited or pulled
does.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
# every module that holds a kernel or a helper one calls
SOURCES = ("earth.py", "rotation.py", "strapdown.py", "error_models.py", "kalman.py", "truth.py", "smoother.py",
           "fix_model.py", "latency.py", "measurements.py", "state_layout.py", "io/framing.py", "io/imurun.py",
           "io/timeline.py")
STAMP = "__pycache__/kernel-sources.sha1"
_CACHE_SUFFIXES = (".nbi", ".nbc")


def stamp(package: Path = PACKAGE) -> str:
    """The SHA-1 of the kernel sources' contents."""
    h = hashlib.sha1()
    for name in SOURCES:
        path = package / name
        h.update(name.encode())
        h.update(path.read_bytes() if path.exists() else b"")
    return h.hexdigest()


def refresh(package: Path = PACKAGE) -> bool:
    """Drop the package's cached kernels where the sources changed since they were cached (or
    no stamp says when); True if it did. Never raises: a package that cannot be written to
    (installed for all users) is left to numba's own cache."""
    try:
        now = stamp(package)
        path = package / STAMP
        try:
            if path.read_text() == now:
                return False
        except OSError:
            pass
        for folder in {(package / s).parent / "__pycache__" for s in SOURCES}:
            if folder.is_dir():
                for f in folder.iterdir():
                    if f.suffix in _CACHE_SUFFIXES:
                        f.unlink(missing_ok=True)
        path.parent.mkdir(exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}")
        tmp.write_text(now)
        os.replace(tmp, path)  # whole, for a process starting beside this one
        return True
    except OSError:
        return False
