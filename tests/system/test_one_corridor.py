"""One corridor for the IMU: a lead sample that comes alone (a live datagram, a frame logged on its
own, an imported log's sample) is a block of one through the path a log's runs of frames take.

Reference: the navigator's per-sample rules (``add_imu`` and its output), as the pipeline took
every sample that came alone before. GIVEN an ArduPilot log (the magnetometer and constraints
fused at the covariance steps, so that a step corrects the INS) WHEN it is replayed through the
corridor and through the reference THEN every logged record and the summary are the same, byte
for byte.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from navsvc.io.mcapread import LogReader
from navsvc.replay import replay
from navsvc.service import Pipeline

LOG = Path(os.environ.get("NAVSVC_DATA", Path(__file__).resolve().parents[3] / "shared" / "data")) \
    / "ardupilot-sitl" / "00000004.BIN"


def _per_sample(self, s) -> None:
    """The reference: the lead's sample through the navigator's add_imu, its shadow's too, its
    time to the lane chooser (which the block path tells a run's times)."""
    self.chooser.imu(s.sensor_id, s.time_us)
    self._after_imu(self.nav.add_imu(s))
    if self.shadow is not None:
        self.shadow.add_imu(s)
        self.shadow.drain_events()


def _records(path: Path) -> tuple[list, dict]:
    r = LogReader(path)
    summary = json.loads(next(iter(r.records(["/navsvc/summary"])))[2])
    summary.pop("log", None)
    return [x for x in r.records() if x[0] != "/navsvc/summary"], summary


def test_a_sample_alone_is_a_block_of_one_with_the_per_sample_outputs(tmp_path, monkeypatch):
    if not LOG.exists():
        pytest.skip(f"shared logs not at {LOG.parent}")
    replay(LOG, output=tmp_path / "corridor.mcap", quiet=True)
    monkeypatch.setattr(Pipeline, "_block_of_one", _per_sample)
    replay(LOG, output=tmp_path / "reference.mcap", quiet=True)
    got, s_got = _records(tmp_path / "corridor.mcap")
    want, s_want = _records(tmp_path / "reference.mcap")
    assert s_got == s_want
    assert any(b'"aid_fused":{"mag"' in m for t, _, m in got if t == "/navsvc/filter")  # steps corrected the INS
    assert len(got) == len(want) > 10_000
    assert got == want


def _fed_live(path: Path, frames: list, per: int | str) -> dict:
    """The frames fed as a live link gives them, with receive times and the raw and decoded log:
    ``per`` frames to a datagram, or (``"serial"``) 100-byte chunks; the run's summary."""
    from navsvc.io.mcaplog import McapLogger
    from navsvc.settings import load_config
    with McapLogger(path, {"navsvc": {}}) as log:
        pipe = Pipeline(load_config(), log)
        if per == "serial":
            data = b"".join(f for _, f in frames)
            for a in range(0, len(data), 100):
                pipe.feed(data[a:a + 100], "serial", a)
        else:
            for i in range(0, len(frames), per):
                pipe.feed(b"".join(f for _, f in frames[i:i + per]), "udp", frames[i][0] + 500)
        s = pipe.summary()
    s.pop("log", None)
    return s


@pytest.mark.parametrize("per", [1, 3, "serial"])
def test_a_live_link_s_frames_are_decoded_as_a_block(tmp_path, monkeypatch, per):
    """GIVEN 20 s of the emitter's survey as a live link gives it (receive times, the raw and
    decoded log) WHEN its IMU frames go through the run decoder (a datagram, a serial chunk: a
    block) and, as the reference, through the decoder one frame at a time THEN the logs' records
    in time order and the summaries are the same, and the run decoder took nearly every IMU frame."""
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    from navsvc.io.codec import Decoder
    frames = list(Emitter(load_scenario("survey", {"duration_s": 20.0}), seed=1).frames())
    taken = []
    run = Decoder.imu_run

    def counted(self, *a):
        j = run(self, *a)
        taken.append(j - a[3])
        return j

    monkeypatch.setattr(Decoder, "imu_run", counted)
    s_got = _fed_live(tmp_path / "block.mcap", frames, per)
    monkeypatch.setattr(Decoder, "imu_run", lambda self, buf, starts, lens, start, *a: start)
    s_want = _fed_live(tmp_path / "one.mcap", frames, per)
    got, want = LogReader(tmp_path / "block.mcap"), LogReader(tmp_path / "one.mcap")
    assert s_got == s_want
    # (several frames of a block are logged before the outputs of the first: the same records,
    # the same times)
    assert sorted(got.records(), key=lambda r: r[1]) == sorted(want.records(), key=lambda r: r[1])
    assert sum(taken) >= s_got["received"]["RAW_IMU"] - 10
