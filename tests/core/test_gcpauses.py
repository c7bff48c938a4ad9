"""GcPauses times each collection while installed (a fake clock: 5 ms, then 2 ms), keeps the
longest with its generation, and stops counting once closed."""

import gc

from navsvc.gcpauses import GcPauses


def test_each_collection_is_timed_and_the_longest_kept_until_closed():
    ticks = iter([0.0, 0.005, 1.0, 1.002])
    was_enabled = gc.isenabled()
    gc.disable()  # no collection but the two below
    try:
        pauses = GcPauses(clock=lambda: next(ticks))
        gc.collect(2)
        gc.collect(0)
        pauses.close()
        gc.collect(0)  # closed: not counted (and no clock read: next(ticks) would raise)
    finally:
        if was_enabled:
            gc.enable()
    assert pauses.summary() == {"collections": 2, "total_ms": 7.0, "max_ms": 5.0, "max_generation": 2}
