"""bench speed's --baseline: another checkout's replay timed in a child process of its own."""

import types

import pytest

from navsvc.bench import speed
from navsvc.errors import NavsvcError


def test_a_baseline_checkout_replays_in_a_child_of_its_own(tmp_path):
    # GIVEN a checkout whose replay says which package it is by writing its output
    tree = tmp_path / "old"
    (tree / "navsvc").mkdir(parents=True)
    (tree / "navsvc" / "__init__.py").write_text("")
    (tree / "navsvc" / "replay.py").write_text(
        "from pathlib import Path\n"
        "def replay(log, output, quiet):\n"
        "    Path(output).write_text(__file__)\n")
    out = tmp_path / "out.txt"
    # WHEN it is timed as the baseline THEN its own navsvc ran, not this one
    assert speed._baseline(types.SimpleNamespace(baseline=str(tree))) == tree
    assert speed.time_child(tree, tmp_path / "log.mcap", out) >= 0.0
    assert out.read_text() == str(tree / "navsvc" / "replay.py")


def test_no_checkout_is_one_line_before_anything_is_timed(tmp_path):
    assert speed._baseline(types.SimpleNamespace(baseline=None)) is None
    with pytest.raises(NavsvcError, match="no navsvc checkout"):
        speed._baseline(types.SimpleNamespace(baseline=str(tmp_path)))
    (tmp_path / "navsvc").mkdir()
    (tmp_path / "navsvc" / "replay.py").write_text("raise SystemExit('broken checkout')\n")
    with pytest.raises(NavsvcError, match="its replay failed: broken checkout"):
        speed.time_child(tmp_path, tmp_path / "log.mcap", tmp_path / "out")
