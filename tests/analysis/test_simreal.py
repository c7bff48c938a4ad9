"""bench simreal's simulation of a real dataset: on its clock, its trajectory, its sensors' kind."""

import pytest

from navsvc.bench.real import data_folder, registry

DATA = data_folder()
needs_data = pytest.mark.skipif(not (DATA / "comma2k19" / "segment").exists(), reason=f"shared data not at {DATA}")


@needs_data
def test_the_car_minute_simulated_on_its_own_clock_and_trajectory(tmp_path):
    from navsvc.analysis.calibrate import load_with_truth
    from navsvc.bench.simreal import PROFILE_OF, simulate

    e = {x.name: x for x in registry()}["comma2k19"]
    ds, truth = load_with_truth(e, DATA / e.path)
    sim = simulate(ds, truth, PROFILE_OF["comma2k19"], 1, tmp_path)
    # on the real data's clock, scored on the real reference's epochs
    assert abs(sim.imu[0].time_us - ds.reference.time_us[0]) < 20_000
    assert set(sim.reference.time_us) <= set(ds.reference.time_us) and len(sim.reference) > 0.95 * len(ds.reference)
    # the car's sensors: no magnetometer, no accuracy reported, wheel speeds where the CAN had them
    assert all(s.mag_b is None for s in sim.imu[:100]) and all(f.h_acc_m is None for f in sim.gnss)
    assert len(sim.speed) > 0.95 * len(ds.speed)
    assert sim.settings == ds.settings
    # the emitter's truth is the reference's track, to within the spline's smoothing
    err = sim.reference.pos - ds.reference.pos[[i for i, t in enumerate(ds.reference.time_us)
                                                if t in set(sim.reference.time_us)]]
    assert abs(err[:, 0]).max() * 6.37e6 < 1.0 and abs(err[:, 2]).max() < 1.0


def test_the_simulation_has_the_magnetometer_of_a_log_whose_compass_starts_late():
    # GIVEN a log (as ArduPilot 00000002 and 00000021) whose first IMU rows come before its compass's first,
    # level and facing 30 degrees east of north, in a field 12 degrees east of true north
    import math

    import numpy as np

    from navsvc.analysis.compare import Track
    from navsvc.bench.real import Dataset
    from navsvc.bench.simreal import _mag_field_n
    from navsvc.rotation import euler_to_quat, quat_to_dcm
    from navsvc.types import ImuSample, TruthSample

    q = euler_to_quat(0.0, 0.0, math.radians(30.0))
    field_n = np.array([0.22 * math.cos(math.radians(12.0)), 0.22 * math.sin(math.radians(12.0)), -0.54])
    mag_b = tuple(quat_to_dcm(q).T @ field_n)
    imu = [ImuSample(1000 * k, (0.0, 0.0, 0.0), (0.0, 0.0, -9.8), mag_b if k >= 50 else None) for k in range(500)]
    truth = [TruthSample(1000 * k, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), tuple(q)) for k in range(0, 500, 10)]
    ds = Dataset("log", "copter", imu, [], Track(np.array([0]), np.zeros((1, 3))), "SIM truth")
    # THEN the simulation gets the field, in NED, as the log's compass shows it
    got = _mag_field_n(ds, truth)
    assert got is not None and np.allclose(got, field_n, atol=1e-9)
