"""The layers import downwards only.

- The navigation core imports no I/O (pymavlink, mcap, sockets, clocks), nor ``navsvc.io``,
  the service or anything above it.
- ``navsvc.io`` imports nothing above it: not the service, analysis, replay, batch, bench or cli.
- No import cycles among the modules of ``navsvc`` and ``sitl``, counting the imports inside
  functions: a late import hides a cycle from the interpreter, not from the layering.
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "navsvc"
CORE = ["__init__", "errors", "types", "config", "earth", "rotation", "geomag", "strapdown", "alignment",
        "measurements", "gnss_control", "constraints", "magnetometer", "lanes", "latency", "truth",
        "error_models", "state_layout", "kalman", "filter", "navigator", "imu_intake", "fix_update", "fix_clock",
        "ins_start", "imugap", "reset", "nav_output", "smoother", "fix_model", "fix_earth", "spoofing", "gnss_attacks",
        "gnss_scatter", "lever_arm",
        "model_trial"] + sorted(f"aiding/{p.stem}" for p in (PKG / "aiding").glob("*.py"))
ABOVE_IO = {"navsvc.service", "navsvc.analysis", "navsvc.replay", "navsvc.batch", "navsvc.bench", "navsvc.cli", "sitl"}
FORBIDDEN = {"pymavlink", "mcap", "socket", "time", "datetime", "asyncio", "select", "selectors",
             "navsvc.io", "navsvc.settings", "navsvc.warmup", "navsvc.jitswap", "threading"} | ABOVE_IO
IO_MODULES = sorted(p.stem for p in (PKG / "io").glob("*.py"))


def _import_statements(path: Path, package: str):
    """``(module, names)`` of every import in ``path``, functions' included: ``import m`` is
    ``(m, None)``; ``from m import a, b`` is ``(m, [a, b])``, a relative ``m`` resolved against
    ``package`` (the file's own)."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, None
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([mod] if mod else []))
            yield mod, [a.name for a in node.names]


def _imports(path: Path, package: str = "navsvc") -> set[str]:
    """Every module ``path`` imports (relative ones resolved against ``package``, the file's own),
    and for ``from m import x`` also ``m.x`` (x may be a module)."""
    names = set()
    for mod, froms in _import_statements(path, package):
        names.add(mod)
        names.update(f"{mod}.{a}" for a in froms or ())
    return names


def _bad(imports: set[str], forbidden: set[str]) -> set[str]:
    return {imp for imp in imports if any(imp == f or imp.startswith(f + ".") for f in forbidden)}


@pytest.mark.parametrize("name", CORE)
def test_core_module_imports_no_io(name):
    path = PKG / f"{name}.py"
    if not path.exists():
        pytest.skip(f"{name}.py not written yet")
    package = ".".join(["navsvc", *name.split("/")[:-1]])  # a sub-package's relative imports resolve there
    bad = _bad(_imports(path, package), FORBIDDEN)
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


def _modules(root: Path = PKG.parent, packages: tuple[str, ...] = ("navsvc", "sitl")) -> dict[str, tuple[Path, str]]:
    """Every module of ``packages`` under ``root``: dotted name -> (file, the package its relative
    imports resolve against)."""
    mods = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
                mods[".".join(parts)] = (path, ".".join(parts))
            else:
                mods[".".join(parts)] = (path, ".".join(parts[:-1]))
    return mods


def import_graph(mods: dict[str, tuple[Path, str]]) -> dict[str, set[str]]:
    """Module -> the modules of ``mods`` it imports anywhere in its file. ``from m import x``
    counts as ``m.x`` where that is a module, else as ``m``; a name not in ``mods`` counts as its
    nearest enclosing module that is."""
    graph = {}
    for name, (path, package) in mods.items():
        names = set()
        for mod, froms in _import_statements(path, package):
            if froms is None:
                names.add(mod)
            else:
                names.update(f"{mod}.{a}" if f"{mod}.{a}" in mods else mod for a in froms)
        deps = set()
        for imp in names:
            while imp and imp not in mods:
                imp = imp.rpartition(".")[0]
            if imp and imp != name:
                deps.add(imp)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index, low, on, stack, found = {}, {}, set(), [], []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_no_import_cycles():
    graph = import_graph(_modules())
    found = cycles(graph)
    assert not found, "import cycles:\n" + "\n".join(
        "  " + ", ".join(f"{m} -> {sorted(graph[m] & set(c))}" for m in c) for c in found)


def test_the_cycle_check_sees_a_late_import(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "__init__.py").write_text("")
    (tmp_path / "pkg" / "a.py").write_text("from .b import f\n")
    (tmp_path / "pkg" / "b.py").write_text("def f():\n    from . import c\n")
    (tmp_path / "pkg" / "c.py").write_text("def g():\n    from pkg.a import f\n")
    (tmp_path / "pkg" / "d.py").write_text("from . import a\n")
    graph = import_graph(_modules(tmp_path, ("pkg",)))
    assert graph["pkg.d"] == {"pkg.a"}
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.c"]]
