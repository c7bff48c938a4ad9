"""The live loop under floods, bursts, early stamps and long runs of other senders (issue 27).

GIVEN a 45 s survey through the live loop on a fake wall clock (receive times, one frame per
datagram) WHEN an attacker or a faulty router adds -- a flood of another system's IMU with no
HEARTBEAT in runs of 1,000 frames, a flood of the vehicle's own frames of its first 15 s, bursts
of its boot-time frames, one frame stamped early, a second autopilot sending throughout -- THEN
the targets of the issue hold: the data time within 1.05x of the stream's, no reset, no clock
reboot or jump, no vehicle switch, positions never stopped for more than 1 s, and here (the
fake clock delivers every genuine frame) the positions are the clean run's, exactly.
"""

from __future__ import annotations

import pytest

from navsvc.bench.hostile import restamped

from linkfaults import emitter_frames, live_run, positions
from test_live_fuzz import _resign

DURATION_S = 45.0


@pytest.fixture(scope="module")
def survey():
    frames = emitter_frames(DURATION_S)
    clean, rec, _ = live_run([(t / 1e6, f) for t, f in frames])
    return frames, clean, positions(rec)


def _check(survey, extra, *, switches=0):
    frames, clean, clean_pos = survey
    script = sorted([(t / 1e6, f) for t, f in frames] + extra, key=lambda x: x[0])
    s, rec, _ = live_run(script)
    pos = positions(rec)
    assert s["duration_s"] <= 1.05 * clean["duration_s"], s["duration_s"]
    assert "reset" not in s["fixes"] and s["fixes"].get("rejected", 0) == clean["fixes"].get("rejected", 0)
    assert "clock_reboot" not in s["received"] and "clock_jump" not in s["received"]
    assert s["received"].get("vehicle_switch", 0) == switches
    assert max(b[0] - a[0] for a, b in zip(pos, pos[1:])) < 1.0
    assert [p[1:] for p in pos] == [p[1:] for p in clean_pos]
    return s


def test_a_flood_of_another_systems_imu_without_heartbeat_moves_nothing(survey):
    # 40,000 RAW_IMU of sysid 7 from 10 s, in runs of 1,000 (more than switch_frames in a row)
    frames = survey[0]
    imu = [f for _, f in frames if f[7] == 27]
    flood = [(10.0 + (i // 1000) * 0.25, _resign(imu[i % len(imu)], 7)) for i in range(40_000)]
    s = _check(survey, flood)
    # (4,000 a second: beyond another system's budget, codec.flood_other_rate_hz, most unread)
    assert s["rejected"]["other_vehicle"] + s["rejected"]["flood"] == 40_000 and s["rejected"]["flood"] > 30_000


def test_a_flood_of_the_vehicles_own_old_frames_moves_no_clock(survey):
    # 100,000 copies of its first 15 s from 20 s to 30 s (about 250 between two genuine frames)
    frames = survey[0]
    old = [f for t, f in frames if t < 15_000_000]
    flood = [(20.0 + i * 1e-4, old[i % len(old)]) for i in range(100_000)]
    s = _check(survey, flood)
    # 10,000 a second: beyond the sender's budget (codec.flood_rate_hz), so most are dropped unread
    # on their header and stamp (floodguard), the rest found stale by the clock
    r = s["rejected"]
    assert r["flood"] > 20_000 and r["flood"] + r["stale"] + r.get("duplicate", 0) > 50_000


def test_a_flood_of_another_system_beyond_its_budget_is_dropped_unread(survey):
    # 60,000 RAW_IMU of sysid 7 from 10 s, 4,000 at once every 0.25 s (16,000 a second)
    frames = survey[0]
    imu = [f for _, f in frames if f[7] == 27]
    flood = [(10.0 + (i // 4000) * 0.25, _resign(imu[i % len(imu)], 7)) for i in range(60_000)]
    s = _check(survey, flood)
    r = s["rejected"]
    assert r["flood"] > 30_000 and r["flood"] + r["other_vehicle"] == 60_000


def test_bursts_of_boot_time_frames_move_no_clock(survey):
    # the first 0.3 s re-sent at once at 20 s and at 30 s
    frames = survey[0]
    boot = [f for t, f in frames if t < 300_000]
    _check(survey, [(20.0, f) for f in boot] + [(30.0, f) for f in boot])


@pytest.mark.parametrize("ahead_s", [0.05, 0.1, 0.3, 0.5])
def test_one_frame_stamped_early_costs_no_genuine_sample(survey, ahead_s):
    # (from timeline.early_s plus the receive times' resolution on: here the loop's naps between
    # outputs, up to 20 ms; tests/io/test_timeline.py holds 30 ms with exact receive times)
    frames = survey[0]
    t, f = next((t, f) for t, f in frames if f[7] == 27 and t >= 20_000_000)
    s = _check(survey, [(t / 1e6 + 1e-6, restamped(f, int(ahead_s * 1e6)))])
    assert s["rejected"]["clock_jump_held"] == 1 and "stale" not in s["rejected"]


def test_a_second_autopilot_sending_throughout_never_takes_over(survey):
    # sysid 2, an autopilot by its HEARTBEAT, sends the same frames all along, 5 ms behind
    frames = survey[0]
    other = [(t / 1e6 + 0.005, _resign(f, 2)) for t, f in frames if f[7] in (0, 27, 24)]
    s = _check(survey, other)
    assert s["rejected"]["other_vehicle"] >= 200 * DURATION_S  # its 200 Hz IMU


def test_the_vehicle_is_replaced_only_after_switch_silent_s_of_receive_time_and_only_by_an_autopilot(survey):
    # GIVEN the vehicle (sysid 1) sending 10 s, then silent; sysid 2 (HEARTBEAT: an autopilot)
    # and sysid 7 (no HEARTBEAT) sending its IMU throughout
    frames = survey[0]
    script = [(t / 1e6, f) for t, f in frames if t < 10_000_000]
    script += [(t / 1e6 + 0.001, _resign(f, 2)) for t, f in frames if f[7] in (0, 27, 24)]
    script += [(t / 1e6 + 0.002, _resign(f, 7)) for t, f in frames if f[7] == 27]
    s, rec, _ = live_run(sorted(script, key=lambda x: x[0]))
    # THEN sysid 2 takes over 2 s (codec.switch_silent_s) after the vehicle's last frame, once
    texts = [(t, m.text) for t, m in rec.messages() if m.get_type() == "STATUSTEXT"]
    switch = [(t, x) for t, x in texts if "switched to" in x]
    assert [x for _, x in switch] == ["vehicle: sysid 1 silent, switched to 2"], texts
    assert 11.99 <= switch[0][0] <= 12.05
    assert s["received"]["vehicle_switch"] == 1


def test_a_silence_is_told_in_the_log_once_per_5_s(survey, tmp_path):
    # GIVEN the survey WHEN the vehicle falls silent for 20 s from 20 s (its clock running on)
    from navsvc.io.mcapread import LogReader
    frames = survey[0]
    s, rec, _ = live_run([(t / 1e6, f) for t, f in frames if not 20_000_000 <= t < 40_000_000],
                         log=str(tmp_path / "live.mcap"))
    # THEN the log says "no data" as often as the ground station is told: once per 5 s
    lines = [m["message"] for _, _, m in LogReader(tmp_path / "live.mcap").messages(["/log"])
             if "no data from the vehicle" in m["message"]]
    texts = [m.text for _, m in rec.messages() if m.get_type() == "STATUSTEXT" and "no data" in m.text]
    assert len(lines) == len(texts) and 3 <= len(lines) <= 5, lines


def test_after_a_60_s_silence_no_position_is_more_than_3_sigma_off(tmp_path):
    # GIVEN a survey whose vehicle falls silent for 60 s from 20 s (its clock running on: longer
    # than the INS bridges, filter.imu.max_coast_s)
    import math
    from navsvc.io.mcapread import LogReader
    frames = emitter_frames(100.0)
    lo, hi = 20_000_000, 80_000_000
    s, rec, _ = live_run([(t / 1e6, f) for t, f in frames if not lo <= t < hi], log=str(tmp_path / "live.mcap"))
    # THEN nothing is sent from the pre-gap state (held until a fix is fused), and in the 10 s
    # after, no position is more than 3 sigma off the truth
    assert s["held_after_jump"] >= 1 and s["fixes"]["reset"] == 1
    after = [m for _, _, m in LogReader(tmp_path / "live.mcap").messages(["/navsvc/error"])
             if hi <= m["time_us"] < hi + 10_000_000]
    assert len(after) > 90
    ratios = [m["horiz_err_m"] / (math.hypot(*m["pos_3sigma_m"][:2]) / 3) for m in after]
    assert max(ratios) < 3.0, max(ratios)


def test_the_data_time_counts_from_the_first_sample_held_for_the_vehicles_parameters(survey):
    # GIVEN the live loop waiting for the vehicle's parameters (nobody answers): every sample is
    # held, then given to the filter on its own time
    frames = survey[0]
    s, _, _ = live_run([(t / 1e6, f) for t, f in frames], overrides=["codec.read_params=true"])
    # THEN the data time is the stream's (it was 0, or counted from the first reset, before)
    assert s["samples"] > 0 and abs(s["duration_s"] - survey[1]["duration_s"]) < 0.01
