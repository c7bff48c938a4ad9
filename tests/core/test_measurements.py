"""The GNSS measurement's groups: which sigmas are the receiver's and which are guesses."""

import dataclasses

import numpy as np
import pytest

from navsvc.error_models import FullModel, Noise
from navsvc.filter import GpsConfig
from navsvc.measurements import GnssPosVel
from navsvc.types import GnssFix

NOISE = Noise(2e-3, 2e-4, 5e-3, 300.0, 2e-4, 300.0)
FIX = GnssFix(1_000_000, 3, 0.7, 0.2, 100.0, (1.0, 0.0), None, 1.5, 3.0, 0.2, 12)


def _stated(fix: GnssFix, **gps) -> dict[str, bool]:
    meas = GnssPosVel(FullModel(NOISE), dataclasses.replace(GpsConfig(), **gps))
    return {g.name: g.stated for g in meas.groups(fix, *meas.sigmas(fix))}


@pytest.mark.parametrize("fix, gps, want", [
    (FIX, {}, {"pos": True, "hgt": True, "vel2": True}),
    # a u-blox that gives no accuracy: the defaults are guesses
    (dataclasses.replace(FIX, h_acc_m=None, v_acc_m=None, vel_acc_m_s=None), {},
     {"pos": False, "hgt": False, "vel2": False}),
    # accuracies made from HDOP/VDOP are guesses too; the speed accuracy was stated
    (dataclasses.replace(FIX, acc_from_dop=True), {}, {"pos": False, "hgt": False, "vel2": True}),
    # sigmas set on purpose (a simulator's GPS, receiver_accuracy off) are no guess
    (dataclasses.replace(FIX, h_acc_m=None), {"receiver_accuracy": False}, {"pos": True, "hgt": True, "vel2": True}),
])
def test_a_group_says_whether_its_sigma_is_the_receivers(fix, gps, want):
    assert _stated(fix, **gps) == want


def test_a_fix_times_uncertainty_is_r_along_the_track():
    # GIVEN the INS at the fix's time at 10 m/s north, 1 m/s down, having gained 2 m/s east in
    # the 0.1 s before, and a fix time known to 5 ms (and a latency being learnt, to 12 ms)
    st = (1_000_000, 0.7, 0.2, 100.0, 10.0, 0.0, 1.0)
    before = (900_000, 0.7, 0.2, 100.1, 10.0, -0.2, 1.0)
    meas = GnssPosVel(FullModel(NOISE), dataclasses.replace(GpsConfig(), time_sigma_s=0.005))
    R = meas.timing(st, before, latency_sigma=0.012)
    # THEN R is one error along the track for all six rows: (v, a) (v, a)^T sigma^2, the two
    # sigmas added in quadrature (13 ms)
    g = [10.0, 0.0, 1.0, 0.0, 2.0, 0.0]
    assert R.shape == (6, 6)
    for i in range(6):
        for j in range(6):
            assert R[i, j] == pytest.approx(g[i] * g[j] * 0.013 ** 2, abs=1e-12)
    assert R[0, 0] == pytest.approx(0.13 ** 2)  # 13 cm along a 10 m/s track, nothing across it
    # AND at 0 the times are exact: no such part
    assert GnssPosVel(FullModel(NOISE), GpsConfig(time_sigma_s=0.0)).timing(st, before, 0.012) is None


def test_a_late_fix_sees_the_error_state_as_it_was_when_the_fix_was_taken():
    # GIVEN the INS now, 200 ms after the fix's measurement time, and the INS then
    from navsvc.strapdown import Strapdown
    meas = GnssPosVel(FullModel(NOISE), GpsConfig())
    ins = Strapdown(1_200_000, 0.7, 0.2, 100.0, (10.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    then = (1_000_000, 0.7, 0.2, 100.0, 10.0, 0.0, 0.0)
    # WHEN the fix's rows are formed against the error state, which is the INS's now
    _, H = meas.rows(ins, then, FIX, (0.0, 0.0, 0.0))
    _, H_now = meas.rows(ins, (1_200_000, *then[1:]), FIX, (0.0, 0.0, 0.0))
    # THEN the position rows see the position error then: dp(now) - 0.2 s dv(now) (without it a
    # velocity the fix corrects left the position off by the correction times the lag), and a
    # fix of this instant sees it as it is
    assert H[0:3, 3:6] == pytest.approx(-0.2 * np.eye(3))
    assert H[0:3, 0:3] == pytest.approx(np.eye(3)) and H[3:6, 3:6] == pytest.approx(np.eye(3))
    assert H_now[0:3, 3:6] == pytest.approx(np.zeros((3, 3)))


def test_a_late_fix_carries_the_velocity_error_back_through_the_tilt_and_the_accelerometer():
    # GIVEN the INS now, 200 ms after the fix's time, having sped up north at 2 m/s^2 since, and
    # an error then of a tilt, an accelerometer bias and a velocity, grown to now by the model's
    # own transition
    from navsvc.error_models import NavPoint
    from navsvc.strapdown import Strapdown
    model = FullModel(NOISE)
    meas = GnssPosVel(model, GpsConfig())
    ins = Strapdown(1_200_000, 0.7, 0.2, 100.0, (10.4, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    then = (1_000_000, 0.7, 0.2, 100.0, 10.0, 0.0, 0.0)
    force_n = np.array([2.0, 0.0, -ins.gravity])
    point = NavPoint(0.7, 100.0, np.array([10.2, 0.0, 0.0]), np.eye(3), force_n, ins.gravity, force_n, np.zeros(3))
    phi, _ = model.transition(point, 0.2)
    x_then = np.zeros(model.n)
    x_then[3:12] = (0.05, -0.03, 0.0, 0.01, -0.02, 0.0, 0.05, 0.02, 0.0)
    x_now = phi @ x_then
    # WHEN the fix's rows are formed against the error state now
    _, H = meas.rows(ins, then, FIX, (0.0, 0.0, 0.0))
    _, H0 = meas.rows(ins, (1_200_000, *then[1:]), FIX, (0.0, 0.0, 0.0))
    # THEN they see the error as it was at the fix's time: the velocity 0.2 s x (g tilt + bias)
    # less than now (2.4 cm/s north and 2 cm/s east here), to a few tenths of a mm/s
    seen, was = H @ x_now, H0 @ x_then
    assert np.abs(H0 @ x_now - was)[3:5].max() > 0.015
    assert seen == pytest.approx(was, abs=5e-4)
