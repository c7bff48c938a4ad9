"""The live loop's naps between outputs (:mod:`navsvc.io.coalesce`): analytic cases."""

from __future__ import annotations

import pytest

from navsvc.io.coalesce import Coalescer


def paced(c: Coalescer, speed: float = 1.0, seconds: float = 1.0) -> tuple[float, int]:
    """A source at ``speed`` times real time for ``seconds`` of wall time: (wall, sample time)."""
    c.nap_s(0.0, 0, -1)
    wall, sample = seconds, int(seconds * speed * 1e6)
    c.nap_s(wall, sample, -1)
    return wall, sample


def test_no_nap_before_the_pace_is_known():
    c = Coalescer(0.003)
    assert c.nap_s(0.0, 0, 20_000) == 0.0
    assert c.nap_s(0.5, 500_000, 520_000) == 0.0
    assert c.naps == 0


def test_at_real_time_it_wakes_the_margin_before_the_next_output():
    c = Coalescer(0.003)
    wall, t = paced(c)
    assert c.nap_s(wall, t, t + 20_000) == pytest.approx(0.017)
    assert c.naps == 1 and c.napped_s == pytest.approx(0.017)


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


def test_a_source_faster_than_real_time_shortens_the_nap():
    c = Coalescer(0.003)
    wall, t = paced(c, speed=4.0)
    assert c.nap_s(wall, t, t + 80_000) == pytest.approx(0.020 - 0.003)


def test_a_source_slower_than_real_time_is_taken_as_real_time():
    # a gap in the samples makes the pace look slow: a nap at that pace would overshoot the output
    c = Coalescer(0.003)
    wall, t = paced(c, speed=0.25)
    assert c.nap_s(wall, t, t + 20_000) == pytest.approx(0.017)


def test_margin_zero_never_naps():
    c = Coalescer(0.0)
    wall, t = paced(c)
    assert c.nap_s(wall, t, t + 20_000) == 0.0
