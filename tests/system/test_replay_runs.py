"""The replay's hot path (runs of RAW_IMU, HIGHRES_IMU or SCALED_IMU frames decoded and integrated a run at a time) gives
what the frame-by-frame path gives: every message of every topic, and the summary.

GIVEN an emitter log with GPS outages and glitches, spoiled with the frames that must leave the
hot path (a bad CRC, a saturated axis, a repeated and a far-future timestamp, a truncated frame,
a frame of another vehicle), WHEN it is fed frame by frame and in blocks of several sizes,
THEN the two logs hold the same bytes on every topic and the summaries are equal.
"""

from __future__ import annotations

import struct

import pytest
from fastcrc.crc16 import mcrf4xx

from navsvc.io.codec import SPECS, CodecConfig, Encoder
from navsvc.io.mcaplog import McapLogger
from navsvc.io.mcapread import LogReader
from navsvc.service import Pipeline, load_config
from sitl.emitter import Emitter
from sitl.scenario import load_scenario


REPLAY = ["output.log_raw=false", "output.log_decoded=false"]


_MESSAGES = {"raw": "RAW_IMU", "highres": "HIGHRES_IMU", "scaled": "SCALED_IMU"}


def _spoiled_frames(imu_msg: str) -> list[bytes]:
    em = Emitter(load_scenario("survey-outage", {"duration_s": 150.0}), seed=5, imu_msg=imu_msg)
    frames = [f for _, f in em.frames()]
    spec = SPECS[next(m for m, s in SPECS.items() if s.name == _MESSAGES[imu_msg])]
    other = Encoder(CodecConfig(own_sysid=7, own_compid=1))
    imu = [i for i, f in enumerate(frames) if f[7] == spec.msgid and f[8] == 0 and f[9] == 0]
    # an axis the decoder must reject: an int16 one saturated at its limit, HIGHRES_IMU's NaN
    bad_axis = float("nan") if imu_msg == "highres" else 32767
    for k, i in enumerate(imu[4000::3000]):
        f = bytearray(frames[i])
        fields = list(spec.unpacker.unpack(bytes(f[10:10 + f[1]]) + bytes(spec.size - f[1])))
        kind = k % 6
        if kind == 0:  # bad CRC
            f[-1] ^= 0xFF
            frames[i] = bytes(f)
        elif kind == 1:
            fields[1] = bad_axis
            frames[i] = _pack(spec, f, fields)
        elif kind == 2:  # the previous sample's timestamp again
            frames[i] = frames[imu[imu.index(i) - 1]]
        elif kind == 3:  # one far-future timestamp
            fields[0] += 3600_000_000
            frames[i] = _pack(spec, f, fields)
        elif kind == 4:  # cut short
            frames[i] = bytes(f[:-3])
        else:  # the same sample from another system
            frames[i] = other.pack(spec.name, tuple(fields), 0)
    return frames


def _pack(spec, f: bytearray, fields: list) -> bytes:
    """``f`` with the payload ``fields`` (untrimmed), its CRC made good again."""
    body = bytes(f[:1]) + bytes([spec.size]) + bytes(f[2:10]) + spec.unpacker.pack(*fields)
    crc = mcrf4xx(spec.crc_extra, mcrf4xx(body[1:]))
    return body + struct.pack("<H", crc)


@pytest.fixture(scope="module", params=["raw", "highres", "scaled"])
def frames(request):
    return request.param, _spoiled_frames(request.param)


def _run(frames, path, block: int | None) -> dict:
    cfg = load_config(overrides=REPLAY)
    with McapLogger.from_config(path, cfg.log, {}) as log:
        pipe = Pipeline(cfg, log)
        pipe.track = []
        taken = [0]
        imu_run = pipe.decoder.imu_run

        def counting(buf, starts, lens, start, *rest):
            j = imu_run(buf, starts, lens, start, *rest)
            taken[0] += j - start
            return j

        pipe.decoder.imu_run = counting
        if block is None:
            for f in frames:
                pipe.feed(f)
        else:
            for i in range(0, len(frames), block):
                pipe.feed_frames(frames[i:i + block])
        summary = pipe.summary()
    summary.pop("log")
    return summary, pipe.track, taken[0]


def _records(path):
    return [(topic, t, data) for topic, t, data in LogReader(path).records()]


@pytest.fixture(scope="module")
def one_by_one(frames, tmp_path_factory):
    """The frame-by-frame replay of ``frames``, once for both block sizes: summary, track, records."""
    path = tmp_path_factory.mktemp("one") / "one.mcap"
    s_one, track_one, _ = _run(frames[1], path, None)
    return s_one, track_one, _records(path)


@pytest.mark.parametrize("block", [7, 1024])
def test_runs_give_the_frame_by_frame_output(frames, one_by_one, tmp_path, block):
    imu_msg, frames = frames
    name = _MESSAGES[imu_msg]
    s_one, track_one, a = one_by_one
    s_run, track_run, taken = _run(frames, tmp_path / "run.mcap", block)
    # most IMU frames went the hot way
    assert taken > 0.8 * s_one["received"][name], (taken, s_one["received"])
    # the spoilt frames were seen and dealt with (so the hot path did hand them on)
    rej = s_one["rejected"]
    assert rej.get("bad_crc", 0) >= 1 and rej.get(f"out_of_range:{name}", 0) >= 1, rej
    assert rej.get("duplicate", 0) >= 1 and rej.get("other_vehicle", 0) >= 1, rej
    assert s_one["mode_time_s"].get("PREDICTION", 0) > 10  # the outages were flown through
    assert s_run == s_one
    assert track_run == track_one and len(track_one) > 1000
    b = _records(tmp_path / "run.mcap")
    assert len(a) > 10_000
    assert [r[:2] for r in a] == [r[:2] for r in b]
    assert a == b
