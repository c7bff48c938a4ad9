"""Regenerate the golden replay's input (only if missing) and its expected solution."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from test_golden_replay import EXPECTED, INPUT, expected_text, solution_lines  # noqa: E402

from navsvc.io.mcaplog import McapLogger  # noqa: E402
from navsvc.replay import replay  # noqa: E402


def make_input() -> None:
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    em = Emitter(load_scenario("survey", {"duration_s": 30.0, "truth": {"rate_hz": 10.0}}), seed=7)
    with McapLogger(INPUT, {"navsvc": {"golden": "survey 30 s, seed 7, truth 10 Hz"}}) as log:
        for t, frame in em.frames():
            log.raw(t, frame, "in")


if __name__ == "__main__":
    if not INPUT.exists():
        make_input()
    out = HERE / "regen-out.mcap"
    replay(INPUT, output=out, quiet=True)
    EXPECTED.write_text(expected_text(solution_lines(out)))
    out.unlink()
    print(f"wrote {EXPECTED}")
