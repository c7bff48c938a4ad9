"""Which IMU lane leads (navsvc.lanes): the scores, and when the lead changes or does not."""

from navsvc.lanes import LaneChooser, LaneConfig
from navsvc.types import FixOutcome, FixReport

S = 1_000_000


def _rep(ratio, outcome=FixOutcome.ACCEPTED):
    return FixReport(0, outcome, "", ratio, ratio, 1.0, (), ())


def _feed(ch, t, ratios):
    """A fix to each lane at ``t``, after IMU samples at 100 Hz since the last."""
    for lane, r in ratios.items():
        for k in range(20, 0, -1):
            ch.imu(lane, t - k * S // 100)
        ch.imu(lane, t)
        ch.fix(lane, _rep(r, FixOutcome.REJECTED if r > 1 else FixOutcome.ACCEPTED))


def test_a_lead_that_fails_its_gates_hands_over_to_a_lane_that_does_not():
    ch = LaneChooser(LaneConfig())
    # GIVEN two lanes that agree with the GPS for 10 s
    for k in range(50):
        _feed(ch, k * S // 5, {0: 0.1, 1: 0.1})
        assert ch.choose(k * S // 5, 0, {0, 1}) is None
    # WHEN lane 0's fixes start failing the gate and lane 1's do not
    picks = []
    for k in range(50, 60):
        _feed(ch, k * S // 5, {0: 5.0, 1: 0.1})
        picks.append(ch.choose(k * S // 5, 0, {0, 1}))
    # THEN lane 1 leads once lane 0's score passes 1 (at the second failing fix), and says why
    first = next(i for i, p in enumerate(picks) if p is not None)
    assert first == 1 and picks[first][0] == 1 and "IMU 0 disagrees" in picks[first][1]


def test_a_gps_fault_that_every_lane_sees_changes_nothing():
    ch = LaneChooser(LaneConfig())
    for k in range(100):
        r = 5.0 if k >= 50 else 0.1
        _feed(ch, k * S // 5, {0: r, 1: r * 0.9})
        assert ch.choose(k * S // 5, 0, {0, 1}) is None


def test_not_more_often_than_the_dwell_nor_to_a_lane_not_aided():
    ch = LaneChooser(LaneConfig(dwell_s=5.0))
    for k in range(20):
        _feed(ch, k * S // 5, {0: 5.0, 1: 0.1})
    assert ch.choose(4 * S, 0, {0}) is None  # lane 1 is not aided
    assert ch.choose(4 * S, 0, {0, 1})[0] == 1
    for k in range(20, 35):  # now lane 1 fails
        _feed(ch, k * S // 5, {0: 0.1, 1: 5.0})
    assert ch.choose(7 * S, 1, {0, 1}) is None  # 3 s after the change
    for k in range(35, 46):
        _feed(ch, k * S // 5, {0: 0.1, 1: 5.0})
    assert ch.choose(9 * S, 1, {0, 1})[0] == 0


def test_a_silent_lead_hands_over_at_once():
    ch = LaneChooser(LaneConfig(silent_s=0.5))
    for k in range(10):
        _feed(ch, k * S // 5, {0: 0.1, 1: 0.1})
    for k in range(1, 80):  # IMU 0 falls silent at 1.8 s, IMU 1 goes on
        ch.imu(1, 9 * S // 5 + k * S // 100)
    assert ch.choose(2 * S, 0, {0, 1}) is None
    pick = ch.choose(2 * S + S // 2, 0, {0, 1})
    assert pick is not None and pick[0] == 1 and "silent" in pick[1]


def test_a_sparse_or_new_lane_never_leads():
    ch = LaneChooser(LaneConfig())
    # GIVEN a lead at 100 Hz that fails, and a lane whose IMU comes at 5 Hz (a stray stream)
    for k in range(500):
        ch.imu(0, k * S // 100)
        if k % 20 == 0:
            ch.imu(7, k * S // 100)
            ch.fix(0, _rep(5.0, FixOutcome.REJECTED))
            ch.fix(7, _rep(0.1))
    # THEN it does not lead; nor a steady lane with fewer than a window of fixes
    assert ch.choose(5 * S, 0, {0, 7}) is None
    new = LaneChooser(LaneConfig())
    for k in range(9):
        _feed(new, k * S // 5, {0: 5.0, 1: 0.1})
    assert new.choose(2 * S, 0, {0, 1}) is None
