"""bench smooth's pairs of replays in turn (ABBA) and their sums: the runs faked, the order and the
arithmetic exact."""

import argparse
import json

from navsvc.bench import smooth


def test_pairs_run_in_turn_and_are_summed(monkeypatch, tmp_path, capsys):
    # GIVEN replays that take 10 s each without the smoother, 13 s with it, on a machine whose load
    # adds 1 s to each run after the one before
    order = []
    monkeypatch.setattr(smooth, "make_flight", lambda path, seconds: 0.0)

    def fake(flight, out, smooth):
        order.append(smooth)
        load = len(order) - 1
        row = {"run": "replay --smooth" if smooth else "replay", "wall_s": (13.0 if smooth else 10.0) + load,
               "cpu_s": 6.5 if smooth else 5.0, "max_rss_mb": 300.0 + len(order) if smooth else 180.0}
        return {**row, "epochs": 10, "segments": 1, "checkpoint_mb": 1.0} if smooth else row

    monkeypatch.setattr(smooth, "time_replay", fake)
    args = argparse.Namespace(hours=0.01, quick=False, repeats=2, json=str(tmp_path / "s.json"))
    # WHEN run with two pairs
    assert smooth.run(args) == 0
    # THEN the second pair runs the other way round, so the growing load falls on both alike
    assert order == [False, True, True, False]
    got = json.loads((tmp_path / "s.json").read_text())
    assert got["ratio_wall"] == round((13 + 1 + 13 + 2) / (10 + 0 + 10 + 3), 3)
    assert got["ratio_cpu"] == 1.3 and got["time_met"] is True
    assert [r["max_rss_mb"] for r in got["runs"]] == [180.0, 180.0, 302.0, 303.0]
    assert "time <= 2x the replay: 1.30x CPU (1.26x wall): met" in capsys.readouterr().out
