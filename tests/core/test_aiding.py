"""The aid-source protocol (navsvc.aiding): the status record every source fills, the counts,
the timers, and a navigator at rest whose zero-velocity source fuses through the one loop."""

import collections
import math

import numpy as np

from navsvc.aiding import AidSource, Epoch, ZeroVelocity, AtRest
from navsvc.aiding.timer import Every
from navsvc.filter import FilterConfig
from navsvc.kalman import ErrorStateKalman, Gate
from navsvc.measurements import Formed, Group
from navsvc.navigator import Navigator
from navsvc.types import ImuSample


def _source():
    fused, rejected = collections.Counter(), collections.Counter()
    gates = {"a": Gate(1, 0.999, 0.999, 1.0, 1.0), "b": Gate(2, 0.999, 0.999, 1.0, 1.0)}
    return AidSource("test", gates, fused, rejected), fused, rejected


def test_the_status_record_of_a_measurement_half_fused():
    # GIVEN a source with two groups, the second far off its prediction
    src, fused, rejected = _source()
    kf = ErrorStateKalman(np.zeros(3), np.eye(3))
    groups = [Group("a", 0, 1, 0.25), Group("b", 1, 3, 1.0)]
    fm = Formed.against([0.5, 40.0, -30.0], np.eye(3), groups, kf.x, kf.P)
    # WHEN it is gated and decided on
    tests = src.gate(fm)
    take = src.decide(fm, tests)
    src.record(7, fm, tests, take)
    # THEN the first group is taken, the second counted as refused, and the record says all of it
    assert [g.name for g in take] == ["a"]
    assert fused == {"a": 1} and rejected == {"test: b failed the gate": 1}
    st = src.status
    assert st.time_us == 7 and st.fused and st.reason == "failed the gate: b" and st.last_fused_us == 7
    assert st.observation == (0.5, 40.0, -30.0) and st.observation_variance == (0.25, 1.0, 1.0)
    assert st.innovation_variance == (1.25, 2.0, 2.0)  # H P H^T + R
    assert math.isclose(st.nis["a"], 0.5 ** 2 / 1.25) and math.isclose(st.nis["b"], (40 ** 2 + 30 ** 2) / 2 / 2)
    assert st.ratios["b"] > 1.0 >= st.ratios["a"] and st.test_ratio == st.ratios["b"]
    rows, r = src.rows(take, tests)
    assert rows.tolist() == [0] and r.tolist() == [0.25]


def test_a_refusal_is_counted_unless_held_back():
    src, _, rejected = _source()
    src.refuse(3, "test: non-finite value")
    src.refuse(4, "test: held", counted=False)
    assert rejected == {"test: non-finite value": 1} and src.status.refused_count == 1
    assert src.status.reason == "test: held" and not src.status.fused


def test_a_timer_is_due_once_a_period():
    every = Every(5.0)
    assert [every.due(t) for t in (0, 100_000, 199_999, 200_000, 300_000, 450_000)] == \
        [True, False, False, True, False, True]


def test_zero_velocity_needs_its_vehicle_and_rest():
    cfg = FilterConfig().constraints
    src = ZeroVelocity(cfg, 0.9999, AtRest(cfg), collections.Counter(), collections.Counter())

    class Ins:
        gravity, vel_n = 9.81, (0.0, 0.0, 0.0)

    def epoch(t, vehicle):
        return Epoch(t, Ins, np.eye(15), vehicle, (-1, 0.0, 0.0), (0.05, (0.0, 0.0, 0.0), (0.0, 0.0, -9.81),
                                                                       0.0, 9.81 ** 2))
    due = [src.due(epoch(k * 50_000, "car")) for k in range(12)]
    assert not due[0] and due[-1]  # a full window at rest first
    assert not src.due(epoch(12 * 50_000, "multirotor"))


def test_a_car_at_rest_fuses_zero_velocity_through_the_loop():
    # GIVEN a car's navigator started at rest, fed a resting IMU for 3 s
    nav = Navigator(FilterConfig.from_mapping({"vehicle": "car"}))
    nav.initialize(0, math.radians(45.0), 0.0, 100.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    for k in range(1, 301):
        nav.add_imu(ImuSample(k * 10_000, (0.0, 0.0, 0.0), (0.0, 0.0, -9.806)))
    # THEN the zero-velocity and zero-rate sources fused, and their records say so
    inside = nav.inside()
    zupt = inside["aid"]["zupt"]
    assert zupt["fused_count"] > 20 and inside["aid_fused"]["zupt"] == zupt["fused_count"]
    assert len(zupt["innovation"]) == 3 and all(v > 0 for v in zupt["innovation_variance"])
    assert inside["aid"]["zaru"]["fused_count"] > 20 and "zupt" in inside["nis_per_dof"]
    assert nav.aid_summary()["zupt"]["fused"] == zupt["fused_count"]
