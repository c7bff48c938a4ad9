"""One output schedule: every rate due at the first sample at or after each multiple of its period.

GIVEN rates of the MAVLink outputs, the log and Foxglove, WHEN samples come at an odd rate and
phase, THEN each is due on its own grid of multiples, a rate off is never due, a rate changed
in place is seen by the schedule that holds it, and the Foxglove topics of a log fall on the
same grid as the solution log.
"""

from __future__ import annotations

from navsvc.io.mcaplog import McapLogger
from navsvc.io.mcapread import LogReader
from navsvc.schedule import NEVER, Every, Schedule
from navsvc.types import NavMode, NavSolution


def _due_times(rate: Every, times) -> list[int]:
    return [t for t in times if rate.due(t)]


def test_a_rate_is_due_at_the_first_sample_after_each_multiple_of_its_period():
    times = range(1_234, 1_000_000, 3_300)  # ~303 Hz, off the grid
    due = _due_times(Every(10.0), times)
    assert len(due) == 10
    for k, t in enumerate(due):
        # the first sample at or after k * 100 ms (the first sample of all for k = 0)
        assert t >= k * 100_000 and t - 3_300 < max(k * 100_000, 1_234)


def test_zero_hz_is_every_sample_and_none_is_never():
    times = list(range(0, 50_000, 1_000))
    assert _due_times(Every(0.0), times) == times
    off = Every(None)
    assert _due_times(off, times) == [] and off.next_us == NEVER
    off.set_rate(1000.0)  # on again: the next sample, then the grid
    assert _due_times(off, [5_500, 5_900, 6_000]) == [5_500, 6_000]


def test_the_schedule_answers_for_a_group_and_sees_rates_changed_in_place():
    sch = Schedule()
    a = sch.rate(50.0, "solution")
    b = sch.rate(10.0, "solution")
    c = sch.rate(1.0)  # in no group
    assert sch.next_us("solution") == -1 and sch.next_us("pipeline") == NEVER
    a.due(1_000)
    b.due(1_000)
    c.due(1_000)
    assert sch.next_us("solution") == 20_000
    d = sch.rate(100.0, "pipeline")
    assert sch.next_us("pipeline", "solution") == -1  # groups asked together
    d.due(1_000)
    assert sch.next_us("pipeline", "solution") == 10_000
    a.set_rate(None)
    assert sch.next_us("solution") == 100_000
    sch.remove(b, "solution")
    assert sch.next_us("solution") == NEVER


def _solution(t: int) -> NavSolution:
    return NavSolution(time_us=t, mode=NavMode.AIDED, lat_rad=0.78, lon_rad=0.26, alt_m=100.0,
                       pos_n=(0.0, 0.0, 0.0), vel_n=(0.0, 0.0, 0.0), quat_nb=(1.0, 0.0, 0.0, 0.0),
                       pos_sigma_m=(1.0, 1.0, 2.0), vel_sigma_m_s=(0.1, 0.1, 0.2), att_sigma_rad=(0.01, 0.01, 0.05),
                       gyro_bias_b=(0.0, 0.0, 0.0), accel_bias_b=(0.0, 0.0, 0.0), time_since_fix_us=None)


def test_foxglove_topics_fall_on_the_grid_of_the_solution_log(tmp_path):
    path = tmp_path / "grid.mcap"
    sol_rate = Every(50.0)
    times = list(range(7_000, 2_000_000, 5_000))  # 200 Hz, 7 ms off the grid
    with McapLogger(path, foxglove_rate_hz=10.0) as log:
        for t in times:
            if sol_rate.due(t):
                log.solution(_solution(t))
    fox = [m["timestamp"]["sec"] * 1_000_000 + m["timestamp"]["nsec"] // 1000
           for _, _, m in LogReader(path).messages(["/navsvc/solution/fix"])]
    # the first sample at or after each 100 ms, as a 10 Hz rate of its own picks (not 100 ms
    # after the last one taken: that drifts off the grid by the sample phase)
    assert fox == _due_times(Every(10.0), times)
    assert len(fox) == 20 and all(t % 100_000 == 2_000 for t in fox[1:]), fox[:5]


def test_one_output_plan_owns_every_rate_of_a_run(tmp_path):
    """Every rate the pipeline, its encoder, its logger and its truth score ask is an object of the
    run's OutputPlan, and a rate changed through a sink (a ground station's message interval) is
    the plan's, seen by its schedule."""
    from navsvc.schedule import OutputPlan
    from navsvc.service import Pipeline
    from navsvc.settings import load_config

    with McapLogger(tmp_path / "plan.mcap") as log:
        pipe = Pipeline(load_config(), log)
        owned = {id(v) for v in vars(pipe.plan).values() if isinstance(v, Every)}
        for sink in (pipe, pipe.encoder, log, pipe.score):
            asked = {k: v for k, v in vars(sink).items() if isinstance(v, Every)}
            assert asked and all(id(v) in owned for v in asked.values()), (type(sink).__name__, asked)
        assert isinstance(pipe.plan, OutputPlan)
        pipe.encoder.set_rate_hz("LOCAL_POSITION_NED", 2.0)
        assert pipe.plan.local_position.period_us == 500_000
        pipe.encoder.set_rate_hz("LOCAL_POSITION_NED", None)
        pipe.plan.attitude.set_rate(None)
        pipe.plan.gps_input.set_rate(None)
        pipe.schedule.remove(pipe.plan.track, "solution")
        assert pipe.schedule.next_us("solution") == NEVER
