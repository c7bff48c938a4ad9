"""Optional packages: the service runs without them, and what needs one says how to get it."""

import builtins

import pytest

from navsvc.bench import speed
from navsvc.errors import NavsvcError


def test_bench_speed_without_filterpy_says_how_to_install_it(monkeypatch):
    real = builtins.__import__

    def no_filterpy(name, *a, **k):
        if name == "filterpy" or name.startswith("filterpy."):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_filterpy)
    with pytest.raises(NavsvcError, match=r"pip install 'navsvc\[bench\]'"):
        speed.run(None)


def test_report_without_matplotlib_says_how_to_install_it(monkeypatch, tmp_path):
    from navsvc.analysis.report import report

    real = builtins.__import__

    def no_matplotlib(name, *a, **k):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    with pytest.raises(NavsvcError, match=r"pip install 'navsvc\[report\]'"):
        report(tmp_path / "any.mcap", tmp_path / "rep")


def test_filterpy_is_no_runtime_dependency():
    import tomllib
    from pathlib import Path

    meta = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    assert not any(d.startswith("filterpy") for d in meta["dependencies"])
    assert any(d.startswith("filterpy") for d in meta["optional-dependencies"]["bench"])
