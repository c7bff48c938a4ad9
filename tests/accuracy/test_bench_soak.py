"""`navsvc bench soak` on a short survey: it samples memory and NEES per window (the targets are the bench's)."""

import math

import pytest

pytest.importorskip("sitl.emitter")
from navsvc.bench.soak import soak  # noqa: E402


def test_soak_samples_memory_and_nees_per_window():
    # GIVEN a 45 s survey in 10 s windows
    r = soak(45 / 3600, window_us=10_000_000)
    # THEN every window has a resident memory and, once the filter has settled, a NEES and an error
    assert [round(w["t_h"] * 3600) for w in r["windows"]] == [10, 20, 30, 40, 45]
    assert all(w["rss_mb"] > 10 for w in r["windows"])
    assert all(math.isfinite(w["nees6_mean"]) for w in r["windows"][3:])
    assert r["rss_growth_pct"] < 50 and r["resets"] == 0
