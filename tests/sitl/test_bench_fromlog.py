"""``navsvc bench fromlog``'s scoring: a live track can be put back on the log's clock (what
``sim --from`` took off it), and both runs' solutions are read alike. (Its live/replay ratio is the bench's to judge: it runs in real time.)"""

import pytest

from navsvc.bench.fromlog import references, solution_track
from navsvc.bench.real import data_folder
from navsvc.io.ulog import open_ulog
from navsvc.replay import replay
from sitl.fromlog import load_flight

DATA = data_folder()
ULOG = DATA / "px4-sitl" / "sample_px4_events.ulg"
BIN = DATA / "ardupilot-sitl" / "00000003.BIN"
needs = pytest.mark.skipif(not (ULOG.exists() and BIN.exists()), reason=f"shared logs not at {DATA}")


@needs
def test_a_ulog_on_unix_time_goes_back_by_the_boot_offset_sim_from_sent():
    # GIVEN the PX4 SITL ULog (UNIX times) played as sim --from plays it (boot time)
    flight = load_flight(ULOG)
    # THEN the shift is the log's first sample less the one second sim --from says it booted before
    first = next(open_ulog(ULOG).samples()).time_us
    assert flight.time_shift_us == first - 1_000_000
    assert flight.frames[0][0] + flight.time_shift_us == first
    # and a log on boot time already is left as it is
    assert load_flight(BIN).time_shift_us == 0


@needs
def test_a_replays_solution_read_back_scores_as_the_replay_itself_does(tmp_path):
    # GIVEN the ArduPilot log replayed, its solution read back from the MCAP as the bench reads it
    summary = replay(BIN, output=tmp_path / "r.mcap", quiet=True)
    track = solution_track(tmp_path / "r.mcap")
    refs, truth = references(BIN)
    from navsvc.analysis.compare import compare
    # THEN it is scored against the same truth, near what replay's own comparison says
    assert truth is not None and "XKF1" in refs and len(track.time_us) > 100
    ours = compare(track, truth)["h_rms_m"]
    assert ours == pytest.approx(summary["comparison"]["navsvc-truth"]["h_rms_m"], rel=0.1)


@needs
def test_a_short_log_flown_live_is_scored_beside_its_replay(tmp_path):
    # GIVEN the 11 s ArduPilot log played by sim --from (4x) into navsvc run, each its own process
    from navsvc.bench.fromlog import run_log
    row = run_log(BIN, "ardupilot", tmp_path, speed=4.0)
    # THEN both runs navigated and are scored against the log's truth, the live one on the log's clock
    assert row["reference"] == "truth" and row["n_live"] > 20 and row["n_replay"] > 20
    assert row["replay_h_rms_m"] is not None and row["live_h_rms_m"] is not None
    assert row["live_vs_replay_h_rms_m"] is not None and row["live_summary"]
