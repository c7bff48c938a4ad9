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
    """The reference: the lead's sample through the navigator's add_imu, its shadow's too."""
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
