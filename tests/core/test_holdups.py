"""Holdups times each collection while installed (a fake clock: 5 ms, then 2 ms) and keeps the
longest with its generation, stops counting once closed, and keeps the slowest loop turns with
their CPU, slowest first."""

import gc

from navsvc import holdups
from navsvc.holdups import Holdups


def test_each_collection_is_timed_and_the_longest_kept_until_closed():
    ticks = iter([0.0, 0.005, 1.0, 1.002])
    was_enabled = gc.isenabled()
    gc.disable()  # no collection but the two below
    try:
        h = Holdups(clock=lambda: next(ticks))
        gc.collect(2)
        gc.collect(0)
        h.close()
        gc.collect(0)  # closed: not counted (and no clock read: next(ticks) would raise)
    finally:
        if was_enabled:
            gc.enable()
    assert h.summary()["gc"] == {"collections": 2, "total_ms": 7.0, "max_ms": 5.0, "max_generation": 2}


def test_the_slowest_turns_are_kept_with_their_cpu_slowest_first():
    now = {"wall": 0.0, "cpu": 0.0}
    h = Holdups(clock=lambda: now["wall"], cpu_clock=lambda: now["cpu"])
    h.close()
    walls_ms = [1, 9, 2, 30, 4, 5, 3, 12]  # the turn of 30 ms had 1 ms of CPU: the machine's
    for k, w in enumerate(walls_ms):
        started = h.turn_start()
        now["wall"] += w / 1e3
        now["cpu"] += (1 if w == 30 else w) / 1e3
        h.turn_end(started, k * 1_000_000)
    turns = h.summary()["worst_turns"]
    assert len(turns) == holdups.WORST_TURNS
    assert [round(t["wall_ms"]) for t in turns] == [30, 12, 9, 5, 4]
    assert round(turns[0]["cpu_ms"]) == 1 and turns[0]["t_us"] == 3_000_000
    assert round(turns[1]["cpu_ms"]) == 12
