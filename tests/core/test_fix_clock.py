"""The fix clock (analytic): the GPS timeout, outages and their ends, a new timeline."""

from navsvc.fix_clock import LATENCY_QUIET_US, FixClock

S = 1_000_000


def test_the_timeout_counts_from_the_last_fix_fused():
    c = FixClock(timeout_s=2.0)
    assert c.since_fused(5 * S) is None
    c.heard(10 * S)
    c.fused(10 * S)
    assert c.since_fused(11 * S) == S
    assert not c.lost(12 * S) and c.lost(12 * S + 1)
    assert c.lost_at_us() == 12 * S + 1
    c.heard(11 * S)  # heard, not fused: the timeout still counts from 10 s
    assert c.lost(12 * S + 1)


def test_an_outage_ends_with_the_first_fix_after_the_timeout_without_one():
    c = FixClock(timeout_s=2.0)
    c.heard(1 * S)
    assert c.back_us == 1 * S and c.outage_end_us == -LATENCY_QUIET_US  # the first of all is no outage's end
    c.fused(1 * S)
    for t in (2 * S, 3 * S, 4 * S):  # fixes keep coming: no outage, rejected or not
        c.heard(t)
    assert c.back_us == 1 * S and not c.back_after_outage(4 * S, 3 * S)  # 3 s unfused, but fixes came
    c.heard(10 * S)  # 6 s without a fix
    assert c.back_us == c.outage_end_us == 10 * S
    assert c.back_after_outage(11 * S, 10 * S) and not c.back_after_outage(12 * S + 1, 11 * S)
    assert not c.back_after_outage(11 * S, 2 * S)  # fused lately: not an outage's end
    assert not c.settled(10 * S + LATENCY_QUIET_US - 1) and c.settled(10 * S + LATENCY_QUIET_US)


def test_a_new_timeline_forgets_the_fixes_and_passes_the_timeout():
    c = FixClock(timeout_s=2.0)
    c.restart(5 * S)  # before any fix: nothing to forget
    assert c.fused_us is None and c.heard_us is None
    c.heard(100 * S)
    c.fused(100 * S)
    c.restart(7 * S)  # the IMU's clock went back to 7 s
    assert c.heard_us is None and c.lost(7 * S) and c.lost_at_us() == 7 * S
    c.heard(8 * S)  # the next fix comes back as the first of all did (no outage's end to settle after)
    assert c.back_us == 8 * S and c.outage_end_us == -LATENCY_QUIET_US
