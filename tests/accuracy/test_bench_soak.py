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


def test_the_live_soak_reads_each_reset_and_silence_back_from_the_log(tmp_path):
    # GIVEN a service's log with a reset after a time jump, one after rejected fixes, an IMU
    # silence and the summary
    from navsvc.bench.soak import JUMP_RESET, _read_back
    from navsvc.io.mcaplog import McapLogger
    from navsvc.types import EventKind, NavEvent
    path = tmp_path / "soak.mcap"
    with McapLogger(path) as log:
        log.event(NavEvent(1_000_000, EventKind.RESET, "INS reset to GPS after a time jump of 4.3 s"))
        log.event(NavEvent(2_000_000, EventKind.GPS_LOST, "no GPS fix for 1.5 s"))
        log.text(2_500_000, "warning", "no IMU data for 2 s")
        log.event(NavEvent(3_000_000, EventKind.RESET, "velocity rejected for 4.2 s: INS reset to GPS"))
        log.json("/navsvc/summary", 4_000_000, {"fixes": {"reset": 2}}, "navsvc.Summary", {"type": "object"})
    # WHEN it is read back
    summary, resets, silences = _read_back(path)
    # THEN both resets come with their times and reasons, one of them told apart as the data's
    assert summary == {"fixes": {"reset": 2}} and silences == 1
    assert [(r["t_s"], JUMP_RESET in r["why"]) for r in resets] == [(1.0, True), (3.0, False)]


def test_the_fast_live_soak_runs_the_live_loop_and_its_log_on_the_datas_clock(tmp_path):
    # GIVEN 12 s of the survey through the live loop, memory sampled every 6 s of data
    from navsvc.bench.soak import fast_live_soak
    r = fast_live_soak(12 / 3600, every_h=6 / 3600, folder=str(tmp_path), trace=True)
    # THEN a sample per 6 s of data, with the memory and the log growing, and the run scored
    # from its summary (the vehicle client held the samples for its parameter wait, then gave them)
    w = r["windows"]
    assert [round(x["t_h"] * 3600) for x in w] == [6, 12]
    assert all(x["rss_mb"] > 10 for x in w) and all(b["log_mb"] > a["log_mb"] > 0 for a, b in zip(w, w[1:]))
    assert r["resets"] == 0 and math.isfinite(r["horiz_rms_m"]) and r["inside_3sigma"] > 0.5 and r["log_mb"] > 1
    # and, traced, the Python heap per sample and where it grew between the first and the last
    assert all(x["heap_mb"] > 0 for x in w) and len(r["grew"]) == 10 and ":" in r["grew"][0]["where"]
