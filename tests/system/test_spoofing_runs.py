"""GNSS spoofing through the whole service: attacked fixes, detection, refusal, what goes out.

GIVEN the emitter's survey (its receiver attacked through ``[[gnss.attacks]]``) or a recorded
log (``navsvc replay --gps-spoof``), WHEN the service runs with ``filter.spoof.enabled``, THEN
a drag is detected within seconds, its fixes are refused, the error at the attack's end is the
plain outage's, the vehicle hears a STATUSTEXT, ESTIMATOR_STATUS's GPS_GLITCH and the
MAV_CMD_USER_1 signal at the start and the end; a clean run says nothing; and the attack is
labelled in the log.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.bench import spoof as bench
from navsvc.cli import main
from navsvc.gnss_attacks import Attack
from navsvc.io.links import MemoryLink
from navsvc.io.mcapread import LogReader
from navsvc.replay import replay
from navsvc.types import EventKind

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "survey-30s.mcap"
ON = ["filter.spoof.enabled=true"]


@pytest.fixture(scope="module")
def survey():
    return bench.emitter_source("survey", 150.0)


def test_a_drag_on_the_emitter_is_caught_and_navigated_through_as_an_outage(survey):
    a, b = 80.0, 110.0
    att = bench.fly(survey, attacks=[Attack("drag", a, b, 0.5)])
    out = bench.fly(survey, outages=[(a, b)])
    t, h = bench.horizontal_error(att, survey.reference, survey.start_us)
    to, ho = bench.horizontal_error(out, survey.reference, survey.start_us)
    # (the fixes snapping back at the attack's end may be flagged again: a jump of the GPS)
    assert att.detections and all(d[0] >= a for d in att.detections)
    when, why = att.detections[0]
    assert a <= when < a + 10.0 and why == "velocity innovations"
    assert bench._at(t, h, when) < 10.0
    assert bench._at(t, h, b) <= 1.2 * bench._at(to, ho, b)


@pytest.fixture(scope="module")
def survey_outage(survey):
    """The survey's error with a plain outage of the attacks' window (80-110 s)."""
    return bench.horizontal_error(bench.fly(survey, outages=[(80.0, 110.0)]), survey.reference, survey.start_us)


# The slow attacks, seeded (the survey's seed 1), 80-110 s: (kind, size, seconds to detect at
# most or None where it is not detected while it lasts, worst error while attacked at most, m).
# Measured: the 0.1 m/s drag is never detected and followed (2.1 m: a drag no faster than the
# receiver's own slow error); 2 m/s in 0.2 s (4.95 m, the outage's); the 0.1 m/s^2 ramp only at
# its end, by its snap back (44 m: the filter follows it fix by fix, its innovations white
# against the nominal R; not met); 0.1 s late in 20.8 s (1.6 m); a 2 m step at once (0.7 m).
SLOW = [("drag", 0.1, None, 2.5), ("drag", 2.0, 1.0, 5.5), ("accel", 0.1, None, 46.0), ("time", 0.1, 25.0, 2.0),
        ("step", 2.0, 1.0, 1.0)]


@pytest.mark.parametrize("kind, size, detect_s, worst_m", SLOW)
def test_slow_attacks_latency_and_worst_error(survey, survey_outage, kind, size, detect_s, worst_m):
    a, b = 80.0, 110.0
    att = bench.fly(survey, attacks=[Attack(kind, a, b, size)])
    t, h = bench.horizontal_error(att, survey.reference, survey.start_us)
    to, ho = survey_outage
    assert all(d[0] >= a for d in att.detections)  # nothing before the attack
    if detect_s is not None:
        assert att.detections and att.detections[0][0] - a <= detect_s
    assert h[(t >= a) & (t <= b)].max() <= worst_m
    if detect_s is not None and kind == "drag":  # refused: the outage's error, not the drag's
        assert bench._at(t, h, b) <= 1.2 * bench._at(to, ho, b)


def test_a_meacon_whose_offset_turns_with_the_vehicle_stays_refused(survey, survey_outage):
    """The real signal replayed 2 s late (39 m behind the survey plane): caught at once by the
    fixes' jump, refused while it lasts though its velocity disagreement swings as the plane
    turns (not taken for an INS diverging, nor for its end). Measured: the outage's 4.95 m at
    the end (the last wave's recovery took the turn for a diverging INS and followed the
    meacon: 39.3 m)."""
    a, b = 80.0, 110.0
    att = bench.fly(survey, attacks=[Attack("meacon", a, b, 2.0)])
    t, h = bench.horizontal_error(att, survey.reference, survey.start_us)
    to, ho = survey_outage
    assert att.detections and att.detections[0][0] - a < 1.0
    assert h[(t >= a) & (t <= b)].max() <= 1.2 * bench._at(to, ho, b)


def test_a_clean_emitter_run_raises_no_alarm(survey):
    assert bench.fly(survey).detections == []


def test_the_same_attack_in_the_emitter_and_in_replay_moves_the_fixes_alike(survey):
    """One home for the attack maths: the emitter's receiver and replay's override give the
    same fixes (the emitter's own noise aside, which both keep)."""
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario
    from navsvc.gnss_attacks import FixAttacker
    from navsvc.types import GnssFix

    attack = {"kind": "drag", "start_s": 20.0, "end_s": 40.0, "size": 1.0, "direction_deg": 30.0}
    sc = load_scenario("survey", {"trajectory.duration_s": 50.0})
    clean = [s for s in Emitter(sc, seed=3).samples() if isinstance(s, GnssFix)]
    sc_att = load_scenario("survey", {"trajectory.duration_s": 50.0, "gnss.attacks": [attack]})
    emitted = [s for s in Emitter(sc_att, seed=3).samples() if isinstance(s, GnssFix)]
    attacker = FixAttacker([Attack(**attack)])
    start = min(clean[0].time_us, 0)
    # the emitter's attack times are of validity (its run starts at 0; these fixes are not late)
    replayed = [attacker.apply(f, (f.time_us - start) * 1e-6) for f in clean]
    d_pos = [(e.lat_rad - r.lat_rad, e.lon_rad - r.lon_rad) for e, r in zip(emitted, replayed)]
    d_vel = [np.subtract(e.vel_ne, r.vel_ne) for e, r in zip(emitted, replayed)]
    # within the wire's rounding: 1e-7 deg, 1 cm/s and 0.01 deg of course
    assert len(emitted) == len(clean) and np.abs(d_pos).max() < 3e-9 and np.abs(d_vel).max() < 0.02
    moved = [abs(e.lat_rad - c.lat_rad) for e, c in zip(emitted, clean)]
    assert max(moved) > 1e-6 and moved[0] == 0.0


def test_replay_of_a_log_with_an_attack_tells_the_vehicle(tmp_path):
    link = MemoryLink()
    out = tmp_path / "spoofed.mcap"
    summary = replay(GOLDEN, output=out, quiet=True, out_links=[link],
                     overrides=[*ON, "filter.spoof.arm_s=5"], gps_spoofs=["drag:12:22:2:90"])
    frames = mavlink2.MAVLink(None)
    msgs = [m for raw in link.sent for m in [frames.parse_char(raw)] if m is not None]
    cmds = [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == mavlink2.MAV_CMD_USER_1]
    assert [c.param1 for c in cmds][:1] == [1.0] and cmds[0].param2 == 0.0
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any("spoofing suspected" in t for t in texts)
    glitch = [m for m in msgs if m.get_type() == "ESTIMATOR_STATUS" and m.flags & 1024]
    assert glitch
    reader = LogReader(out)
    assert "drag" in reader.metadata["navsvc"]["gps_attacks"]
    kinds = [rec["kind"] for _, _, rec in reader.messages(["/navsvc/event"])]
    assert EventKind.SPOOFING.value in kinds or "SPOOFING" in kinds
    assert summary["messages_out"] > 0


def test_detection_off_by_default_leaves_the_replay_as_it_was(tmp_path):
    a = replay(GOLDEN, output=tmp_path / "a.mcap", quiet=True)
    b = replay(GOLDEN, output=tmp_path / "b.mcap", quiet=True, gps_spoofs=[])
    sol = lambda p: [m for _, _, m in LogReader(p).messages(["/navsvc/solution"])]
    assert sol(tmp_path / "a.mcap") == sol(tmp_path / "b.mcap") and a["samples"] == b["samples"]


@pytest.mark.parametrize("spec, message", [("drag:1:2", "expected KIND:START:END:SIZE"),
                                           ("nope:1:2:3", "kind 'nope'")])
def test_a_bad_attack_on_the_command_line_is_one_line_exit_2(spec, message, capsys, tmp_path):
    code = main(["replay", str(GOLDEN), "-o", str(tmp_path / "x.mcap"), "--quiet", "--gps-spoof", spec])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0]


def test_bench_spoof_quick_json_format(tmp_path, capsys):
    """`navsvc bench spoof --quick`: the table prints and the JSON holds the issue's columns."""
    import json

    out = tmp_path / "spoof.json"
    assert main(["bench", "spoof", "--quick", "--json", str(out)]) == 0
    assert "false alarms" in capsys.readouterr().out
    result = json.loads(out.read_text())
    keys = {"source", "attack", "size", "detected", "detect_s", "err_at_detect_m", "err_at_end_m", "outage_end_m"}
    assert result["rows"] and all(keys <= set(r) for r in result["rows"])
    assert all(c["false_alarms"] == 0 for c in result["false_alarms"])
    drag = next(r for r in result["rows"] if r["source"] == "emitter-survey" and r["attack"] == "drag")
    assert drag["detected"] and drag["detect_s"] < 10.0 and drag["err_at_end_m"] <= 1.2 * drag["outage_end_m"]


def test_the_car_drag_off_of_issue_31_is_flagged_and_its_error_bounded():
    """Issue 31's measurement: a car's fixes dragged north at 1 m/s for 60 s, position and
    velocity moved consistently (there: navsvc followed, 61.8 m off, never flagged). GIVEN the
    emitter's realistic car (the sensors calibrated on comma2k19: fixes that state no accuracy,
    so a 1 m/s drag is 2 sigma of the guessed 0.5 m/s but ten of the fixes' own scatter) WHEN
    its fixes are dragged from 80 s to 140 s THEN the drag is flagged within a second (the
    vehicle hears STATUSTEXT, ESTIMATOR_STATUS GPS_GLITCH and MAV_CMD_USER_1 at the start and
    the end), its fixes are refused, and the error while attacked is the same outage's."""
    src = bench.emitter_source("realistic-car", 170.0, overrides={"gnss.outages": []})
    a, b = 80.0, 140.0
    frames = []
    att = bench.fly(src, attacks=[Attack("drag", a, b, 1.0)], send=frames.append)
    out = bench.fly(src, outages=[(a, b)])
    t, h = bench.horizontal_error(att, src.reference, src.start_us)
    to, ho = bench.horizontal_error(out, src.reference, src.start_us)
    assert att.detections and a <= att.detections[0][0] < a + 1.0
    assert att.detections[0][1] == "velocity innovations"
    # the error while attacked is the plain outage's (followed, the drag would have put it 60 m
    # off; what the fused fixes before the detection fed in is taken back to first order):
    # measured 7.1 m at the attack's end against the outage's 6.3 m, with the car's IMU white
    # noise as calibrate keeps it for a dataset never at rest (1.52 against 0.84 m without)
    inside, inside_out = (t >= a) & (t <= b), (to >= a) & (to <= b)
    assert h[inside].max() <= 1.25 * ho[inside_out].max()
    assert bench._at(t, h, b + 10.0) < 1.0  # taken back after its end
    parse = mavlink2.MAVLink(None)
    msgs = [m for raw in frames for m in [parse.parse_char(raw)] if m is not None]
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any("spoofing suspected (velocity innovations)" in x for x in texts)
    assert any("spoofing ended" in x for x in texts)
    assert any(m.get_type() == "ESTIMATOR_STATUS" and m.flags & mavlink2.ESTIMATOR_GPS_GLITCH for m in msgs)
    cmds = [m.param1 for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == mavlink2.MAV_CMD_USER_1]
    assert cmds[:2] == [1.0, 0.0]
