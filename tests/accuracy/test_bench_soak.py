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


def test_live_soak_samples_the_running_service_and_its_log():
    # GIVEN navsvc run with its log on the emitter over UDP for 24 s, sampled every 6 s
    from navsvc.bench.soak import live_soak
    r = live_soak(24 / 3600, window_s=6.0)
    # THEN each sample has the service's memory, CPU and its growing log, and its summary came
    # back from the log once it was stopped
    w = r["windows"]
    assert len(w) == 4 and all(x["rss_mb"] > 10 and 0 < x["cpu_pct"] < 200 for x in w)
    assert all(b["log_mb"] > a["log_mb"] > 0 for a, b in zip(w, w[1:]))
    assert r["exit"] == 0 and r["resets"] == 0 and math.isfinite(r["horiz_rms_m"]) and r["inside_3sigma"] > 0.5
    assert math.isfinite(r["rss_slope_mb_per_h"])
    # and what would explain a reset was read back too: none here, nor a reset to explain
    assert r["reset_events"] == [] and r["resets_unexplained"] == 0
    assert r["imu_time_jumps"] == 0 and r["socket_drops"] >= 0 and all(x["load"] >= 0 for x in w)
