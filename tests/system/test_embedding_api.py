"""The embedding API: the public names, a cheap import, and the example that uses them."""

import re
import subprocess
import sys
from pathlib import Path

import navsvc

ROOT = Path(__file__).resolve().parents[2]


def test_every_public_name_resolves_and_nothing_else_does():
    for name in navsvc.__all__:
        assert getattr(navsvc, name) is not None, name
    assert navsvc.Navigator.__module__ == "navsvc.navigator" and navsvc.GnssFix.__module__ == "navsvc.types"
    try:
        navsvc.NoSuchThing
    except AttributeError as exc:
        assert "NoSuchThing" in str(exc)
    else:
        raise AssertionError("an unknown name resolved")


def test_import_navsvc_loads_neither_numpy_nor_numba():
    code = "import sys, navsvc; print('numba' in sys.modules, 'numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_the_csv_example_writes_navigates_and_prints(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "navigate_csv.py"), "--seconds", "20"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "flight.csv").stat().st_size > 100_000
    assert len(re.findall(r"^\s+\d+\.\d+ AIDED ", p.stdout, re.M)) >= 3, p.stdout
    rms = float(re.search(r"RMS (\d+\.\d+) m", p.stdout).group(1))
    assert rms < 3.0, p.stdout  # the survey's receiver is good to ~1-2 m
    # the example reads a CSV it did not write as well
    again = subprocess.run([sys.executable, str(ROOT / "examples" / "navigate_csv.py"), "flight.csv"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and again.stdout.splitlines()[-1] == p.stdout.splitlines()[-1]
