"""The live loop's naps between outputs (:mod:`navsvc.io.coalesce`): analytic cases."""

from __future__ import annotations

import pytest

from navsvc.io.coalesce import Coalescer


def paced(c: Coalescer, speed: float = 1.0, late_s: float = 0.0) -> tuple[float, int]:
    """A source at ``speed`` times real time for a second of wall time, each frame read
    ``late_s`` after it came (sample time 0 at wall time 10 s): (wall, sample time) now."""
    for k in range(11):
        wall = 10.0 + 0.1 * k
        c.nap_s(wall + late_s, int(0.1 * k * speed * 1e6), -1)
    return 11.0 + late_s, int(speed * 1e6)


def test_no_nap_before_the_pace_is_known():
    c = Coalescer(0.003)
    assert c.nap_s(10.0, 0, 20_000) == 0.0
    assert c.nap_s(10.5, 500_000, 520_000) == 0.0
    assert c.naps == 0


def test_at_real_time_it_wakes_the_margin_before_the_next_output():
    c = Coalescer(0.003)
    wall, t = paced(c)
    assert c.nap_s(wall, t, t + 20_000) == pytest.approx(0.017)
    assert c.naps == 1 and c.napped_s == pytest.approx(0.017)


def test_a_frame_read_late_does_not_make_the_nap_overshoot():
    # the frames came at their sample times but this one was read 8 ms late (a loaded machine):
    # the next output's frame comes 20 ms after this one came, 12 ms from now
    c = Coalescer(0.003)
    wall, t = paced(c)
    assert c.nap_s(wall + 0.008, t, t + 20_000) == pytest.approx(0.009)


def test_an_output_due_at_once_or_within_the_margin_means_no_nap():
    c = Coalescer(0.003)
    wall, t = paced(c)
    assert c.nap_s(wall, t, -1) == 0.0
    assert c.nap_s(wall, t, t + 4_000) == 0.0  # 1 ms would be left: below MIN_NAP_S
    assert c.naps == 0


def test_naps_are_capped_so_that_requests_are_still_answered():
    c = Coalescer(0.003, max_s=0.05)
    wall, t = paced(c)
    assert c.nap_s(wall, t, t + 1_000_000) == pytest.approx(0.05)


@pytest.mark.parametrize("speed", [4.0, 0.25])
def test_a_source_off_real_time_is_read_frame_by_frame(speed):
    # played faster (sim --speed 4) or paused: when its next frame comes is not known
    c = Coalescer(0.003)
    wall, t = paced(c, speed=speed)
    assert c.nap_s(wall, t, t + 80_000) == 0.0


def test_margin_zero_never_naps():
    c = Coalescer(0.0)
    wall, t = paced(c)
    assert c.nap_s(wall, t, t + 20_000) == 0.0


def test_late_wake_ups_end_the_naps_earlier_and_are_forgotten_slowly():
    # GIVEN naps that ended 4 ms late (a loaded machine's wake-up)
    c = Coalescer(0.003)
    wall, t = paced(c)
    c.woke(0.004)
    # THEN the next nap ends the margin plus that lateness before the output's frame
    assert c.nap_s(wall, t, t + 20_000) == pytest.approx(0.013)
    # AND after 100 on-time naps half of it is still allowed for
    for _ in range(100):
        c.woke(0.0)
    assert c.nap_s(wall, t, t + 20_000) == pytest.approx(0.015)
