"""Damaged logs: replay and report read everything that is readable, say what was skipped, and
never raise anything but a navsvc error.

GIVEN the golden input log (30 s of the survey, 31 chunks) damaged in the ways a disk, a copy or
a crash damages files (bytes overwritten at random, a run of zeros, a block copied over
another, a cut), WHEN it is replayed or reported, THEN nothing raises, every readable frame
reaches the filter, and any frame lost is said in the summary.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from navsvc.errors import NavsvcError
from navsvc.io.mcapread import LogReader
from navsvc.replay import replay
from navsvc.analysis.report import report
from navsvc.service import mcap_frames

GOLDEN_INPUT = Path(__file__).resolve().parents[1] / "golden" / "survey-30s.mcap"


def _frames(path: Path) -> int:
    return sum(1 for _ in mcap_frames(LogReader(path)))


def _received(summary: dict) -> int:
    """Frames that reached the pipeline: those passed on, and those the decoder dropped and
    counted (the first sample after each clock jump, which the gap of a skipped chunk is; the
    truth sample that lands on the wrong side of it, implausible). ``garbage`` counts bytes,
    and the filter's counts are of samples passed on."""
    dropped = sum(v for k, v in summary["rejected"].items() if k != "garbage" and not k.startswith("filter:"))
    return summary["messages_in"] + dropped


def _damage(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    b = bytearray(data)
    kind = rng.choice(["flip", "cut", "copy", "zeros"])
    if kind == "flip":
        for _ in range(rng.randint(1, 30)):
            b[rng.randrange(len(b))] = rng.randrange(256)
    elif kind == "cut":
        del b[rng.randrange(len(b)):]
    elif kind == "copy":
        a, c = rng.randrange(len(b)), rng.randrange(len(b))
        b[a:a + 300] = b[c:c + 300]
    else:
        a = rng.randrange(len(b))
        n = min(rng.randint(1, 20_000), len(b) - a)
        b[a:a + n] = bytes(n)
    return kind, bytes(b)


def test_a_damaged_chunk_is_skipped_and_said(tmp_path):
    # GIVEN the golden input with 16 bytes of one middle chunk's data zeroed
    data = bytearray(GOLDEN_INPUT.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 16] = bytes(16)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    full = _frames(GOLDEN_INPUT)
    # WHEN it is replayed
    s = replay(bad, output=tmp_path / "out.mcap", quiet=True)
    # THEN the frames of every other chunk are replayed (one chunk is about 1 s of 31) ...
    assert _received(s) == _frames(bad)
    assert 0.9 * full < s["messages_in"] < full
    # ... and the summary says which part was skipped, and why
    (note,) = s["import"]
    assert "1 damaged part(s) skipped: chunk at byte" in note
    assert "fails its CRC" in note or "does not decompress" in note
    assert s["vs_truth"]["n"] > 250 and s["vs_truth"]["horiz_rms_m"] < 3.0  # truth still scores it
    out = LogReader(tmp_path / "out.mcap")
    (summary,) = [m for _, _, m in out.messages(["/navsvc/summary"])]
    assert summary["import"] == s["import"]


def test_a_log_with_nothing_to_replay_says_so(tmp_path):
    # GIVEN a replay's own output log (it holds the filter's topics, no received frames)
    first = tmp_path / "first.mcap"
    replay(GOLDEN_INPUT, output=first, quiet=True)
    # WHEN it is replayed
    s = replay(first, output=tmp_path / "again.mcap", quiet=True)
    # THEN the summary says there was nothing to replay, and which log to replay instead
    assert s["messages_in"] == 0
    assert any("no MAVLink frames received in it to replay" in n for n in s["import"])


@pytest.mark.parametrize("seed", range(12))
def test_randomly_damaged_logs_replay_without_raising_or_silent_loss(tmp_path, seed):
    # GIVEN the golden input damaged at random (two damages per seed)
    rng = random.Random(seed)
    data = GOLDEN_INPUT.read_bytes()
    full = _frames(GOLDEN_INPUT)
    for k in range(2):
        kind, damaged = _damage(data, rng)
        bad = tmp_path / f"bad{k}.mcap"
        bad.write_bytes(damaged)
        # WHEN it is replayed
        try:
            s = replay(bad, output=tmp_path / f"out{k}.mcap", quiet=True)
        except NavsvcError:  # a clear error (e.g. the magic itself overwritten) is allowed
            continue
        # THEN every readable frame reached the filter, and any loss is said
        assert _received(s) == _frames(bad), kind
        if s["messages_in"] < full:
            assert s.get("import"), kind


@pytest.mark.parametrize("seed", range(3))
def test_randomly_damaged_output_logs_still_report(tmp_path, seed):
    # GIVEN a replay's output log damaged at random
    out = tmp_path / "out.mcap"
    replay(GOLDEN_INPUT, output=out, quiet=True)
    kind, damaged = _damage(out.read_bytes(), random.Random(100 + seed))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(damaged)
    # WHEN it is reported
    try:
        s = report(bad, tmp_path / "rep")
    except NavsvcError:
        return
    # THEN the report is written, and says what was read
    assert json.loads((tmp_path / "rep" / "summary.json").read_text())["recovered"] == s["recovered"]
    assert s["recovered"]
    if s["damaged"]:
        assert "damaged parts skipped" in (tmp_path / "rep" / "summary.md").read_text()


def test_the_report_of_a_damaged_log_says_so(tmp_path):
    # GIVEN a replay's output log with one middle chunk's data zeroed (64 bytes in its middle)
    from mcap.reader import make_reader
    out = tmp_path / "out.mcap"
    replay(GOLDEN_INPUT, output=out, quiet=True)
    with open(out, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    middle = chunks[len(chunks) // 2]
    at = middle.chunk_start_offset + middle.chunk_length // 2
    data = bytearray(out.read_bytes())
    data[at:at + 64] = bytes(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    # WHEN it is reported
    s = report(bad, tmp_path / "rep")
    # THEN the summary and the page both say a damaged part was skipped
    assert s["complete"] and s["damaged"] and "1 damaged part(s) skipped" in s["recovered"]
    assert "complete, **damaged parts skipped**" in (tmp_path / "rep" / "summary.md").read_text()
    assert s["vs_truth"] is not None  # what was readable is still scored
