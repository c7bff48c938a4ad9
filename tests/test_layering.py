"""The layers import downwards only.

- The navigation core imports no I/O (pymavlink, mcap, sockets, clocks), nor ``navsvc.io``,
  the service or anything above it.
- ``navsvc.io`` imports nothing above it: not the analysis, replay, batch, bench or cli. (The
  service is not held out yet: the vehicle client, io/vehicle.py, drives a Pipeline and loads
  its configuration through ``navsvc.service.load_config``.)
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "navsvc"
CORE = ["__init__", "errors", "types", "config", "earth", "rotation", "geomag", "strapdown", "alignment",
        "measurements", "gnss_control", "constraints", "magnetometer", "lanes", "latency", "truth",
        "error_models", "kalman", "filter", "smoother", "spoofing", "gnss_attacks", "gnss_scatter", "model_trial"]
ABOVE_IO = {"navsvc.analysis", "navsvc.replay", "navsvc.batch", "navsvc.bench", "navsvc.cli", "sitl"}
FORBIDDEN = {"pymavlink", "mcap", "socket", "time", "datetime", "asyncio", "select", "selectors",
             "navsvc.io", "navsvc.service", "navsvc.warmup", "threading"} | ABOVE_IO
IO_MODULES = sorted(p.stem for p in (PKG / "io").glob("*.py"))


def _imports(path: Path, package: str = "navsvc") -> set[str]:
    """Every module ``path`` imports (relative ones resolved against ``package``, the file's own),
    and for ``from m import x`` also ``m.x`` (x may be a module)."""
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([mod] if mod else []))
            names.update(f"{mod}.{a.name}" for a in node.names)
            names.add(mod)
    return names


def _bad(imports: set[str], forbidden: set[str]) -> set[str]:
    return {imp for imp in imports if any(imp == f or imp.startswith(f + ".") for f in forbidden)}


@pytest.mark.parametrize("name", CORE)
def test_core_module_imports_no_io(name):
    path = PKG / f"{name}.py"
    if not path.exists():
        pytest.skip(f"{name}.py not written yet")
    bad = _bad(_imports(path), FORBIDDEN)
    assert not bad, f"navsvc/{name}.py imports {sorted(bad)}"


@pytest.mark.parametrize("name", IO_MODULES)
def test_io_module_imports_nothing_above_it(name):
    bad = _bad(_imports(PKG / "io" / f"{name}.py", "navsvc.io"), ABOVE_IO)
    assert not bad, f"navsvc/io/{name}.py imports {sorted(bad)}"


def test_the_check_sees_a_forbidden_import(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("import time\nfrom .io import codec\nfrom pymavlink import mavutil\n")
    found = _imports(p)
    assert "time" in found and "navsvc.io" in found and "pymavlink" in found


def test_relative_imports_resolve_against_the_files_own_package(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("from . import codec\nfrom ..analysis.compare import Track\nfrom .. import bench\n")
    found = _imports(p, "navsvc.io")
    assert "navsvc.io.codec" in found and "navsvc.analysis.compare" in found and "navsvc.bench" in found
    assert _bad(found, ABOVE_IO) == {"navsvc.analysis.compare", "navsvc.analysis.compare.Track", "navsvc.bench"}
