"""Golden replay: a fixed short log in the repo, replayed, must give the committed solution.

A change in the filter's numbers is never silent: when this fails, look at the first differing
epoch it prints; if the change is intended, regenerate with

    python tests/golden/regen.py

and commit the new expected output with a message saying why the numbers moved.
"""

import hashlib
import json
from pathlib import Path

from navsvc.io.mcapread import LogReader
from navsvc.replay import replay

HERE = Path(__file__).resolve().parent
INPUT = HERE / "survey-30s.mcap"
EXPECTED = HERE / "expected-solution.jsonl"


KEEP_EVERY = 25  # the expected file keeps every 25th solution in full (2 Hz) and a digest of all


def solution_lines(out: Path) -> list[str]:
    return [json.dumps(m, sort_keys=True) for _, _, m in LogReader(out).messages(["/navsvc/solution"])]


def expected_text(lines: list[str]) -> str:
    digest = hashlib.sha256("\n".join(lines).encode()).hexdigest()
    return "\n".join([json.dumps({"solutions": len(lines), "sha256": digest}), *lines[::KEEP_EVERY]]) + "\n"


def test_replayed_solution_matches_the_committed_one(tmp_path):
    out = tmp_path / "golden.mcap"
    replay(INPUT, output=out, quiet=True)
    got = solution_lines(out)
    assert len(got) > 1000
    want_head, *want = EXPECTED.read_text().splitlines()
    for i, (g, w) in enumerate(zip(got[::KEEP_EVERY], want)):
        assert g == w, f"solution {i * KEEP_EVERY} differs:\n got  {g}\n want {w}"
    assert expected_text(got).splitlines()[0] == want_head, "solutions between the kept ones differ"
