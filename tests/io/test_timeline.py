"""The clock rules, GIVEN / WHEN / THEN."""

import random

from navsvc.io.codec import Decoder
from navsvc.io.timeline import Timeline, TimelineConfig

from mavref import gps_raw_int, mav, raw_imu

SRC = (1, 1)
UNIX = 1_700_000_000_000_000


def feed(tl, times, stream="RAW_IMU:0", rx=None):
    return [tl.map(SRC, stream, t, None if rx is None else rx[k]) for k, t in enumerate(times)]


def test_steady_stream_keeps_its_own_time():
    # GIVEN a fresh timeline WHEN a boot-time stream arrives THEN times pass unchanged
    tl = Timeline()
    assert feed(tl, [1000, 3500, 6000]) == [1000, 3500, 6000]
    assert tl.latest_us == 6000 and not tl.counts


def test_duplicate_and_reordered_samples_are_dropped_and_counted():
    # GIVEN a stream at 1000, 2000 WHEN 2000 repeats and 1500 arrives late THEN both are dropped
    tl = Timeline()
    out = feed(tl, [1000, 2000, 2000, 1500, 3000])
    assert out == [1000, 2000, None, None, 3000]
    assert tl.counts == {"duplicate": 1, "stale": 1}


def test_reboot_continues_the_timeline():
    # GIVEN a source at 100 s boot time stepping 2.5 ms
    tl = Timeline(TimelineConfig(confirm_samples=3))
    before = feed(tl, [100_000_000, 100_002_500])
    # WHEN it reboots and starts again at 0.5 s
    after = feed(tl, [500_000, 502_500, 505_000, 507_500])
    # THEN (no receive times) the samples are held until a run of 3 confirms the reboot,
    # and service time continues as if the first had been one step on, at the source's pace
    assert after == [None, None, before[-1] + 7500, before[-1] + 10_000]
    assert tl.counts["clock_reboot"] == 1 and tl.counts["stale"] == 2


def test_two_stale_frames_do_not_move_the_clock():
    # GIVEN a steady stream WHEN two frames from 3 s ago arrive together, twice THEN both are
    # dropped as stale and the stream goes on at its own times
    tl = Timeline()
    out = feed(tl, [10_000_000, 10_002_500, 7_000_000, 7_002_500, 10_005_000, 7_005_000, 7_007_500,
                    10_007_500])
    assert out == [10_000_000, 10_002_500, None, None, 10_005_000, None, None, 10_007_500]
    assert tl.counts == {"stale": 4}


def test_a_late_copy_of_the_stream_never_confirms_a_reboot():
    # GIVEN a 200 Hz stream also delivered 3 s late by a second path, both with receive times
    tl = Timeline()
    out = []
    for k in range(4000):
        raw = 100_000_000 + k * 5000
        out.append(tl.map(SRC, "RAW_IMU:0", raw, raw))
        if k >= 600:  # the copy of the frame sent 3 s ago, arriving now
            assert tl.map(SRC, "RAW_IMU:0", raw - 3_000_000, raw) is None
    # THEN every live sample keeps its time, every late one is stale, and the clock never moved
    assert out == [100_000_000 + k * 5000 for k in range(4000)]
    assert tl.counts == {"stale": 3400}


def test_one_corrupt_stamp_in_the_past_without_receive_times_is_dropped():
    tl = Timeline()
    out = feed(tl, [100_000_000, 100_002_500, 500_000, 100_005_000, 100_007_500])
    assert out == [100_000_000, 100_002_500, None, 100_005_000, 100_007_500]
    assert "clock_reboot" not in tl.counts


def test_reboot_with_receive_times_measures_the_gap():
    # GIVEN receive times WHEN the source reboots after a 3 s silence THEN the gap is 3 s
    tl = Timeline(TimelineConfig(confirm_samples=2, confirm_s=0.0))
    rx = [10_000_000, 10_002_500, 13_002_500, 13_005_000]
    out = feed(tl, [100_000_000, 100_002_500, 400_000, 402_500], rx=rx)
    assert out[2] is None and out[3] == out[1] + 3_002_500
    assert tl.counts["clock_reboot"] == 1


def test_small_backstep_is_not_a_reboot():
    # GIVEN IMU at 10 s WHEN a GPS fix stamped 200 ms earlier arrives THEN it keeps its time
    tl = Timeline()
    feed(tl, [10_000_000])
    assert tl.map(SRC, "GPS_RAW_INT:0", 9_800_000) == 9_800_000
    assert "clock_reboot" not in tl.counts


def test_forward_jump_without_receive_times_trusts_the_source_once_confirmed():
    # GIVEN no receive times WHEN the clock leaps 60 s THEN the first sample is held, the next confirms
    tl = Timeline(TimelineConfig(jump_forward_s=5.0, confirm_samples=2))
    out = feed(tl, [1_000_000, 61_000_000, 61_002_500, 61_005_000])
    assert out == [1_000_000, None, 61_002_500, 61_005_000]
    assert tl.counts["clock_jump_held"] == 1 and tl.counts["clock_jump"] == 1


def test_one_far_future_timestamp_without_receive_times_is_dropped():
    tl = Timeline()
    out = feed(tl, [1_000_000, 1_002_500, 10**14, 1_007_500])
    assert out == [1_000_000, 1_002_500, None, 1_007_500]
    assert tl.counts["clock_jump_held"] == 1 and "clock_reboot" not in tl.counts


def test_forward_jump_with_receive_times_is_reanchored():
    # GIVEN receive times 2.5 ms apart WHEN the source clock leaps 60 s THEN the leap is held
    # until a run confirms it, and service time then moves with the receive times
    tl = Timeline(TimelineConfig(confirm_samples=2, confirm_s=0.0))
    out = feed(tl, [1_000_000, 61_000_000, 61_002_500, 61_005_000], rx=[0, 2500, 5000, 7500])
    assert out == [1_000_000, None, 1_005_000, 1_007_500] and tl.counts["clock_jump"] == 1


def test_a_gap_the_wall_clock_saw_is_taken_at_once():
    # GIVEN receive times WHEN the source falls silent for 10 s THEN the next sample keeps its time
    tl = Timeline()
    out = feed(tl, [1_000_000, 1_002_500, 11_002_500], rx=[0, 2500, 10_002_600])
    assert out == [1_000_000, 1_002_500, 11_002_500] and tl.counts == {"clock_gap": 1}


def test_a_source_clock_cannot_run_ahead_of_the_wall_clock():
    # GIVEN receive times WHEN one sample claims 1 s more than the wall clock saw (a corrupt stamp
    # inside the jump limit) THEN it is held, and does not block the samples after it
    tl = Timeline()
    out = feed(tl, [1_000_000, 1_002_500, 2_005_000, 1_005_000], rx=[0, 2500, 5000, 5000])
    assert out == [1_000_000, 1_002_500, None, 1_005_000] and tl.counts == {"clock_jump_held": 1}


def test_fresher_samples_after_delayed_ones_take_over():
    # GIVEN a stream heard first through a path 3 s late WHEN the live path starts too
    tl = Timeline(TimelineConfig(confirm_samples=5))
    out_late, out_live = [], []
    for k in range(100):
        rx = 50_000_000 + k * 5000
        out_late.append(tl.map(SRC, "RAW_IMU:0", rx - 3_000_000, rx))
        if k >= 20:
            out_live.append(tl.map(SRC, "RAW_IMU:0", rx, rx))
    # THEN the live run is held for 5 samples, taken at its own times, and the late path is stale
    assert out_live[:4] == [None] * 4 and out_live[4] == 50_000_000 + 24 * 5000
    assert all(t is not None for t in out_live[4:]) and all(t is None for t in out_late[25:])


def test_unix_clock_is_anchored_at_now():
    # GIVEN an IMU on boot time WHEN GNSS arrives stamped in UNIX time THEN it lands at the latest time
    tl = Timeline()
    feed(tl, [5_000_000])
    assert tl.map(SRC, "GPS_RAW_INT:0", UNIX) == 5_000_000
    assert tl.map(SRC, "GPS_RAW_INT:0", UNIX + 200_000) == 5_200_000


def test_untimed_messages_take_the_latest_time_and_stay_monotonic():
    tl = Timeline()
    feed(tl, [7_000_000])
    assert tl.stream(SRC, "SIM_STATE", untimed=True).map(None) == 7_000_000
    assert tl.stream(SRC, "SIM_STATE", untimed=True).map(0) == 7_000_001


def test_each_stream_is_strictly_monotonic_under_random_abuse():
    # GIVEN a seeded stream with duplicates, reordering, reboots and jumps
    rng = random.Random(40)
    tl = Timeline()
    t = 50_000_000
    last = {}
    for _ in range(3000):
        r = rng.random()
        if r < 0.01:
            t = rng.randint(1, 1_000_000)  # reboot
        elif r < 0.02:
            t += rng.randint(6_000_000, 100_000_000)  # jump
        elif r < 0.1:
            t -= rng.randint(0, 10_000)  # repeat or reorder
        else:
            t += 2500
        stream = rng.choice(["RAW_IMU:0", "GPS_RAW_INT:0"])
        out = tl.map(SRC, stream, t)
        # THEN no stream ever goes backwards
        if out is not None:
            assert out > last.get(stream, -1)
            last[stream] = out
    assert tl.counts["clock_reboot"] > 0 and tl.counts["duplicate"] + tl.counts["stale"] > 0


def test_decoder_stamps_samples_through_the_timeline():
    # GIVEN a vehicle that reboots WHEN its frames are decoded THEN the samples' times continue
    rng = random.Random(41)
    m = mav()
    dec = Decoder()
    times = [90_000_000, 90_002_500] + [1_000_000 + 2500 * k for k in range(11)]
    out = []
    for t in times:
        msg = raw_imu(rng, t)
        msg.id = 0
        out += dec.feed(msg.pack(m))
    stamps = [d.sample.time_us for d in out if d.sample is not None]
    # the first 9 after the reboot are held; the 10th confirms it
    assert stamps == [90_000_000, 90_002_500, 90_027_500, 90_030_000]
    assert dec.counts["clock_reboot"] == 1 and dec.counts["stale"] == 9
    g = gps_raw_int(rng, 1_100_000)
    g.lat = g.lon = g.alt = 0
    assert dec.feed(g.pack(m))[0].sample.time_us == 90_105_000


def test_system_time_ties_the_unix_clock_to_boot_time():
    # GIVEN IMU on boot time and SYSTEM_TIME saying boot 10.000 s is UNIX T
    tl = Timeline()
    feed(tl, [10_000_000, 10_050_000])
    tl.relate(SRC, UNIX, 10_000_000)
    # WHEN a GNSS fix stamped T + 30 ms arrives THEN it lands at boot 10.030 s, not at "now"
    assert tl.map(SRC, "GPS_RAW_INT:0", UNIX + 30_000) == 10_030_000
    # WHEN a later SYSTEM_TIME disagrees by 5 ms THEN the UNIX clock is re-tied
    tl.relate(SRC, UNIX + 1_000_000, 11_005_000)
    assert tl.counts["clock_sync"] == 1
    assert tl.map(SRC, "GPS_RAW_INT:0", UNIX + 1_200_000) == 11_205_000


def test_decoder_uses_the_vehicles_system_time_only():
    rng = random.Random(42)
    veh, gcs = mav(1, 1), mav(255, 190)
    dec = Decoder()
    imu = raw_imu(rng, 20_000_000)
    imu.id = 0
    dec.feed(imu.pack(veh))
    dec.feed(gcs.system_time_encode(UNIX + 777_000, 3).pack(gcs))  # a GCS's clock: ignored
    dec.feed(veh.system_time_encode(UNIX, 20_000).pack(veh))
    g = gps_raw_int(rng, UNIX + 100_000)
    g.lat = g.lon = g.alt = 0
    assert dec.feed(g.pack(veh))[0].sample.time_us == 20_100_000


def test_untimed_messages_before_any_timestamp_do_not_start_the_timeline():
    # GIVEN SIM_STATE before any IMU WHEN the IMU arrives THEN the IMU still keeps its own numbers
    tl = Timeline()
    assert tl.stream(SRC, "SIM_STATE", untimed=True).map(None) == 0
    assert tl.stream(SRC, "SIM_STATE", untimed=True).map(None) == 1
    assert feed(tl, [5_000_000]) == [5_000_000]
    assert tl.stream(SRC, "SIM_STATE", untimed=True).map(None) == 5_000_000


def test_one_far_future_timestamp_with_receive_times_does_not_tear_the_timeline():
    # GIVEN a steady stream with receive times WHEN one sample claims a time 3 years ahead
    tl = Timeline()
    raw = [1_000_000, 1_002_500, 10**14, 1_007_500, 1_010_000]
    out = feed(tl, raw, rx=[0, 2500, 5000, 7500, 10_000])
    # THEN it is held and dropped, and the clock goes on untouched
    assert out == [1_000_000, 1_002_500, None, 1_007_500, 1_010_000]
    assert tl.counts == {"clock_jump_held": 1}


def test_impossible_timestamps_are_dropped_even_two_in_a_row():
    # GIVEN a boot-time IMU stream tied to UNIX time by SYSTEM_TIME
    tl = Timeline()
    feed(tl, [10_000_000, 10_002_500])
    tl.relate(SRC, UNIX, 10_000_000)
    # WHEN stamps no clock can have arrive (uint64's largest, twice: as if to confirm a jump;
    # then the year 2300), and a SYSTEM_TIME claiming one
    u64_max = (1 << 64) - 1
    out = feed(tl, [u64_max, u64_max - 1, u64_max, 10_525_000_000_000_000])
    tl.relate(SRC, u64_max, 10_005_000)
    # THEN each is dropped and counted, and the stream goes on where it was
    assert out == [None] * 4 and tl.counts["bad_timestamp"] == 4
    assert feed(tl, [10_005_000]) == [10_005_000]
    assert tl.map(SRC, "GPS_RAW_INT:0", UNIX + 30_000) == 10_030_000  # the tie is unchanged


def _steady(n, t0=100_000_000, rx0=10_000_000, dt=2500):
    return [(t0 + k * dt, rx0 + k * dt) for k in range(n)]


def test_a_reboot_with_receive_times_moves_the_clock_only_after_confirm_s_in_step_with_the_wall_clock():
    # GIVEN a source at 100 s boot time WHEN it reboots after a 3 s silence and sends at 400 Hz
    tl = Timeline(TimelineConfig(confirm_s=0.5))
    feed(tl, *zip(*_steady(10)))
    after = [(400_000 + k * 2500, 13_000_000 + k * 2500) for k in range(300)]
    out = [tl.map(SRC, "RAW_IMU:0", raw, rx) for raw, rx in after]
    # THEN its samples are held for 0.5 s of receive time, then the clock moves on, once
    first = next(k for k, t in enumerate(out) if t is not None)
    assert after[first][1] - after[0][1] == 500_000
    assert tl.counts["clock_reboot"] == 1 and all(t is not None for t in out[first:])


def test_a_burst_of_boot_time_frames_moves_no_clock_however_many():
    # GIVEN a steady 400 Hz stream WHEN 400 frames of its first second arrive at once, twice
    tl = Timeline()
    live = _steady(8000)
    boot = [(100_000_000 + k * 2500, None) for k in range(400)]
    out = []
    for k, (raw, rx) in enumerate(live):
        out.append(tl.map(SRC, "RAW_IMU:0", raw, rx))
        if k in (4000, 6000):
            assert all(tl.map(SRC, "RAW_IMU:0", b, rx) is None for b, _ in boot)
    # THEN every one is stale, and every genuine sample is taken at its own time
    assert out == [raw for raw, _ in live]
    assert tl.counts == {"stale": 800}


def test_a_flood_of_old_frames_faster_than_the_wall_clock_moves_no_clock():
    # GIVEN a steady 400 Hz stream from 100 s boot time WHEN copies of its first 15 s arrive
    # 20 between each two of its samples (with nothing of it between, every 50 ms)
    tl = Timeline()
    old = [100_000_000 + k * 2500 for k in range(6000)]
    live = _steady(20000, t0=100_000_000 + 6000 * 2500, rx0=10_000_000 + 6000 * 2500)
    out, i = [], 0
    for k, (raw, rx) in enumerate(live):
        out.append(tl.map(SRC, "RAW_IMU:0", raw, rx))
        for _ in range(400 if k % 20 == 0 else 20):
            tl.map(SRC, "RAW_IMU:0", old[i % len(old)], rx)
            i += 1
    # THEN no reboot, no jump, and every genuine sample taken at its own time
    assert out == [raw for raw, _ in live]
    assert "clock_reboot" not in tl.counts and "clock_jump" not in tl.counts


def test_one_early_stamp_costs_no_genuine_sample():
    # GIVEN a steady 400 Hz stream with receive times WHEN one frame is stamped 0.03-0.5 s ahead
    for ahead_us in (30_000, 100_000, 240_000, 300_000, 500_000):
        tl = Timeline()
        live = _steady(400)
        out = []
        for k, (raw, rx) in enumerate(live):
            out.append(tl.map(SRC, "RAW_IMU:0", raw, rx))
            if k == 200:
                assert tl.map(SRC, "RAW_IMU:0", raw + ahead_us, rx) is None
        # THEN it alone is dropped (held, then dropped as the clock goes on without it)
        assert out == [raw for raw, _ in live], ahead_us
        assert tl.counts == {"clock_jump_held": 1}
