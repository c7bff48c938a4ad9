"""Frames with good CRCs and bad contents: counted, never raised, and the same both ways.

GIVEN a 60 s survey whose frames (IMU, GPS, SYSTEM_TIME, truth ...) have one field in 20
replaced, seeded, by an extreme (NaN, infinity, the type's limits, zero, a wild
multiple) with the CRC made good again, WHEN it is fed frame by frame and through the
replay's hot path, THEN neither raises, the two give the same summary and the same log
bytes, and the bad fields are counted. With one frame in 100 spoilt, the filter also
navigates on as if nothing had happened (IMU spikes dropped, bad fixes gated).
"""

from __future__ import annotations

import math
import random
import re
import struct

import pytest

from navsvc.io.codec import SPECS
from navsvc.io.mcapread import LogReader
from sitl.emitter import Emitter
from sitl.scenario import load_scenario

from test_replay_runs import _pack, _run  # the replay runner and frame packer of the hot-path tests


def _codes(spec) -> list[str]:
    """One struct code per unpacked field (counts expanded; arrays are one code each)."""
    return [c for n, c in re.findall(r"(\d*)([a-zA-Z?])", spec.unpacker.format.lstrip("<"))
            for _ in range(1 if c == "s" else int(n or 1))]


def _extreme(rng: random.Random, code: str, old):
    if code in "fd":
        return rng.choice([math.nan, math.inf, -math.inf, 0.0, 1e30, -1e30, 1e-30, old * rng.uniform(-10, 10)])
    bits = 8 * struct.calcsize("<" + code)
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if code.islower() else (0, (1 << bits) - 1)
    return rng.choice([lo, hi, 0, rng.randint(lo, hi), min(hi, max(lo, old + rng.randint(-1000, 1000)))])


def _spoil(frame: bytes, rng: random.Random) -> bytes:
    """``frame`` with one field replaced by an extreme and its CRC made good (MAVLink 2 only)."""
    if frame[0] != 0xFD:
        return frame
    spec = SPECS.get(frame[7] | frame[8] << 8 | frame[9] << 16)
    if spec is None:
        return frame
    fields = list(spec.unpacker.unpack(frame[10:10 + frame[1]] + bytes(spec.size - frame[1])))
    codes = _codes(spec)
    k = rng.randrange(len(fields))
    if len(codes) != len(fields) or codes[k] in "sc?":
        return frame
    fields[k] = _extreme(rng, codes[k], fields[k])
    return _pack(spec, bytearray(frame), fields)


def _spoilt(imu_msg: str, seed: int, rate: float) -> list[bytes]:
    em = Emitter(load_scenario("survey", {"duration_s": 60.0}), seed=seed, imu_msg=imu_msg)
    rng = random.Random(seed)
    return [_spoil(f, rng) if rng.random() < rate else f for _, f in em.frames()]


@pytest.mark.parametrize("imu_msg,seed", [("raw", 2), ("highres", 2), ("scaled", 3)])
def test_extreme_fields_are_counted_and_both_paths_agree(tmp_path, imu_msg, seed):
    frames = _spoilt(imu_msg, seed, 0.05)
    one, _, _ = _run(frames, tmp_path / "one.mcap", None)
    run, _, _ = _run(frames, tmp_path / "run.mcap", 1024)
    assert run == one
    assert list(LogReader(tmp_path / "one.mcap").records()) == list(LogReader(tmp_path / "run.mcap").records())
    rejected = one["rejected"]
    assert sum(v for k, v in rejected.items() if k.startswith("out_of_range:")) > 50, rejected
    assert sum(one["mode_time_s"].values()) > 59  # the whole flight was flown


@pytest.mark.parametrize("imu_msg,seed", [("raw", 2), ("highres", 2), ("scaled", 3)])
def test_one_frame_in_100_spoilt_does_not_spoil_the_navigation(tmp_path, imu_msg, seed):
    s, _, _ = _run(_spoilt(imu_msg, seed, 0.01), tmp_path / "run.mcap", 1024)
    # (unspoilt: 1.44 m RMS, the receiver's slow error; before IMU spikes were dropped, RAW_IMU
    # gave 7.5 m and SCALED_IMU 5.5 m, with 22 and 24 good fixes rejected)
    assert s["mode_time_s"].get("AIDED", 0) > 59
    assert s["fixes"].get("rejected", 0) <= 2
    assert s["vs_truth"]["horiz_rms_m"] < 2.0
