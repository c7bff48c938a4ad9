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
