"""The flood guard: per-sender budgets judged on the header bytes, before any decode."""

import random

import numpy as np

from navsvc.io.codec import Decoder
from navsvc.io.floodguard import FloodGuard

from mavref import mav, raw_imu


def imu(t_us, sysid=1, seed=1):
    m = raw_imu(random.Random(seed), t_us)
    m.id = 0
    return m.pack(mav(sysid))


def heartbeat(sysid=1):
    m = mav(sysid)
    return m.heartbeat_encode(2, 3, 0, 0, 0).pack(m)


def guarded(rate_hz=1000.0, burst_s=0.1):
    dec = Decoder()
    said = []
    return dec, FloodGuard(dec, rate_hz, burst_s, lambda kind, text: said.append((kind, text))), said


def test_a_sender_within_its_budget_is_not_looked_at():
    dec, guard, said = guarded()
    frames = [imu(1_000_000 + 5000 * k, sysid=7) for k in range(100)]
    kept, _ = guard.chunks(frames, [10 * k for k in range(100)])
    assert kept == frames and "flood" not in dec.counts and not said


def test_beyond_its_budget_a_senders_frames_are_dropped_unread_and_said_once_per_5_s():
    # GIVEN a budget of 1,000 frames a second, 100 at once; another system sends 1,000 in 0.1 s
    dec, guard, said = guarded()
    frames = [imu(1_000_000 + 5000 * k, sysid=7) for k in range(1000)]
    rx = [100 * k for k in range(1000)]
    kept = []
    for i in range(0, 1000, 50):
        kept += guard.chunks(frames[i:i + 50], rx[i:i + 50])[0]
    # THEN about its budget passes (100 at once and 1,000 a second), the rest counted, told once
    assert 150 <= len(kept) <= 220
    assert dec.counts["flood"] == 1000 - len(kept)
    assert len(said) == 1 and said[0][0] == "flood 7" and "sysid 7" in said[0][1]
    # AND 5 s later, still flooding, it is told again
    guard.chunks([imu(9_000_000, sysid=7)] * 400, [5_200_000] * 400)
    assert len(said) == 2


def test_a_flooding_vehicle_keeps_its_fresh_sensor_frames_and_loses_its_old_copies():
    # GIVEN the vehicle's IMU taken up to 2 s of its clock, then a flood of its own old frames
    # with the genuine ones among them
    dec, guard, _ = guarded()
    for k in range(200):
        dec.feed(imu(1_000_000 + 5000 * k))
    assert dec.vehicle[0] == 1 and dec.last_taken_raw_us(27, 1, 1) == 1_995_000
    old = [imu(1_000_000 + 5000 * (k % 200)) for k in range(2000)]
    genuine = [imu(2_000_000 + 5000 * k, seed=2) for k in range(10)]
    batch = old[:]
    for k, g in enumerate(genuine):
        batch.insert(200 * k + 100, g)
    kept, _ = guard.chunks(batch, [1000] * len(batch))  # all at once: far beyond 100 at once
    # THEN every genuine frame passes; of the old ones, only the budget's 100
    assert [f for f in kept if f in genuine] == genuine
    assert len(kept) == len(genuine) + 100
    assert dec.counts["flood"] == len(batch) - len(kept)


def test_frames_it_cannot_judge_go_to_the_decoder():
    # a datagram of two frames, one cut short, and noise: not one whole frame each
    dec, guard, _ = guarded(rate_hz=10.0, burst_s=0.1)
    two = imu(1_000_000) + heartbeat()
    batch = [two] * 50 + [imu(1_000_000)[:-3]] * 50 + [b"\x00noise"] * 50
    kept, _ = guard.chunks(batch, [0] * len(batch))
    assert kept == batch and "flood" not in dec.counts


def test_admit_reads_a_batch_in_place():
    # the link's call: fixed slots, lengths and receive times as arrays
    dec, guard, _ = guarded(rate_hz=10.0, burst_s=0.1)
    frames = [heartbeat(9)] * 20
    data = np.zeros((32, 64), np.uint8)
    for k, f in enumerate(frames):
        data[k, :len(f)] = np.frombuffer(f, np.uint8)
    keep = guard.admit(data, np.array([len(f) for f in frames] + [0] * 12), np.zeros(32, np.int64), 20)
    assert keep.sum() == 1 and keep[0] and dec.counts["flood"] == 19


def test_the_vehicle_has_its_own_budget_and_every_other_system_a_smaller_one():
    dec = Decoder()
    guard = FloodGuard(dec, 1000.0, 0.1, other_rate_hz=100.0)
    dec.feed(imu(1_000_000))  # sysid 1 is the vehicle
    mine = [imu(1_000_000, seed=k) for k in range(60)]  # old copies: judged by the budget alone
    theirs = [imu(1_000_000 + k, sysid=7) for k in range(60)]
    kept, _ = guard.chunks(mine + theirs, [0] * 120)
    assert sum(f in mine for f in kept) == 60  # within its 100 at once
    assert sum(f in theirs for f in kept) == 10  # 10 at once for sysid 7
