"""The navigation core imports no I/O: no pymavlink, mcap, sockets or clocks."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "navsvc"
CORE = ["__init__", "errors", "types", "config", "earth", "rotation", "geomag", "strapdown", "alignment",
        "measurements", "gnss_control", "constraints", "magnetometer", "lanes", "latency",
        "error_models", "kalman", "filter"]
FORBIDDEN = {"pymavlink", "mcap", "socket", "time", "datetime", "asyncio", "select", "selectors",
             "navsvc.io", "sitl", "threading"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:  # relative: resolve against navsvc
                mod = "navsvc." + mod if mod else "navsvc"
                names.update(f"{mod}.{a.name}" for a in node.names)
            names.add(mod)
    return names


@pytest.mark.parametrize("name", CORE)
def test_core_module_imports_no_io(name):
    path = PKG / f"{name}.py"
    if not path.exists():
        pytest.skip(f"{name}.py not written yet")
    bad = {imp for imp in _imports(path)
           if any(imp == f or imp.startswith(f + ".") for f in FORBIDDEN)}
    assert not bad, f"navsvc/{name}.py imports {sorted(bad)}"


def test_the_check_sees_a_forbidden_import(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("import time\nfrom ..io import codec\nfrom pymavlink import mavutil\n")
    found = _imports(p)
    assert "time" in found and "navsvc.io" in found and "pymavlink" in found
