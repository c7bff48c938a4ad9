"""Reference test: the full error model's F against finite differences of the mechanisation,
and the paper model against its published equations."""

import math

import numpy as np
import pytest

from navsvc import earth
from navsvc.error_models import FullModel, NavPoint, Noise, PaperModel
from navsvc.state_layout import BA, BG, P_BX, P_PHIY, P_VX, P_VY, P_WX
from navsvc.rotation import euler_to_quat, quat_conj, quat_mul, quat_to_rotvec, rotvec_to_quat
from navsvc.strapdown import CURV_F, CURV_W, Strapdown

NOISE = Noise(1e-3, 1e-4, 1e-2, 300.0, 1e-4, 300.0)
LAT, LON, ALT = math.radians(50.0), math.radians(10.0), 300.0
Q0 = euler_to_quat(0.05, -0.1, 0.8)
V0 = (25.0, -12.0, 0.5)
GYRO = (0.02, -0.01, 0.05)
ACCEL = (1.5, 0.8, -9.6)
DT_US, STEPS = 20_000, 500  # 10 s at 50 Hz


def run(dx):
    """Run the INS 10 s from the nominal state perturbed by the full error vector dx."""
    r_n, r_e = earth.radii(LAT)
    lat = LAT + dx[0] / (r_n + ALT)
    lon = LON + dx[1] / ((r_e + ALT) * math.cos(LAT))
    q = quat_mul(rotvec_to_quat(-dx[6:9]), Q0)  # C(ins) = (I - [phi x]) C(true)
    sd = Strapdown(0, lat, lon, ALT - dx[2], np.add(V0, dx[3:6]), q)
    sd.accel_bias_b = list(-dx[BA])  # dba = true bias (0) - applied correction
    sd.gyro_bias_b = list(-dx[BG])
    points = []
    for k in range(STEPS + 1):
        sd.step(k * DT_US, GYRO, ACCEL)
        if k:
            f_n, _ = sd.take_force()
            points.append(NavPoint(sd.lat, sd.alt, np.array(sd.vel_n), sd.mat_nb(), np.array(f_n), sd.gravity))
    return sd, points


def error_between(a, b):
    r_n, r_e = earth.radii(b.lat)
    rv = -quat_to_rotvec(quat_mul(a.quat_nb, quat_conj(b.quat_nb)))
    return np.concatenate([[(a.lat - b.lat) * (r_n + b.alt), (a.lon - b.lon) * (r_e + b.alt) * math.cos(b.lat),
                            -(a.alt - b.alt)], np.subtract(a.vel_n, b.vel_n), rv,
                           -np.array(a.accel_bias_b), -np.array(a.gyro_bias_b)])


@pytest.mark.parametrize("state,size", [(0, 20.0), (1, 20.0), (2, 5.0), (3, 0.5), (4, 0.5), (5, 0.2),
                                        (6, 2e-3), (7, 2e-3), (8, 2e-3), (9, 0.05), (10, 0.05), (11, 0.05),
                                        (12, 3e-4), (13, 3e-4), (14, 3e-4)])
def test_full_model_transition_matches_the_mechanisation(state, size):
    # GIVEN the nominal INS run and one with a single error state perturbed
    model = FullModel(NOISE)
    nominal, points = run(np.zeros(15))
    dx = np.zeros(15)
    dx[state] = size
    perturbed, _ = run(dx)
    # WHEN the model's transition is chained along the nominal trajectory
    phi = np.eye(15)
    for p in points:
        step, _ = model.transition(p, DT_US * 1e-6)
        phi = step @ phi
    predicted = phi @ dx
    actual = error_between(perturbed, nominal)
    # THEN the propagated error matches the mechanisation's, state by state
    # (navigation states only: the mechanisation holds a bias constant, the model lets it decay;
    # floors: what rounding and the second-order terms of these sizes reach)
    floor = np.array([1e-3] * 3 + [1e-4] * 3 + [1e-8] * 3)
    np.testing.assert_array_less(np.abs(actual - predicted)[:9], 0.03 * np.abs(predicted[:9]) + floor)


def test_paper_model_is_equations_1_to_5():
    # GIVEN the paper model at heading yaw = 30 deg (psi = -yaw), level, g = 9.8
    model = PaperModel(NOISE, drift_beta=0.01, drift_sigma=1e-3)
    yaw = math.radians(30)
    mat = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    f = model.jacobian(NavPoint(0.0, 0.0, np.zeros(3), mat, np.array([0, 0, -9.8]), 9.8))
    psi = -yaw
    # THEN the rows are the published ones
    assert f[P_VX, P_PHIY] == -9.8 and f[P_VY, 7] == 9.8
    assert f[P_VX, P_BX] == pytest.approx(math.cos(psi)) and f[P_VX, 9] == pytest.approx(math.sin(psi))
    assert f[P_PHIY, P_WX] == pytest.approx(-math.sin(psi)) and f[P_PHIY, 8] == pytest.approx(math.cos(psi))
    assert f[P_WX, P_WX] == -0.01 and not f[P_BX].any()
    # AND, mapped to the common layout, the accelerometer bias drives the nav-frame velocity as C_nb does
    t = model.to_full
    full_f = FullModel(NOISE).jacobian(NavPoint(0.0, 0.0, np.zeros(3), mat, np.array([0, 0, -9.8]), 9.8))
    np.testing.assert_allclose((t @ f)[3:5, [P_BX, 9]], (full_f @ t)[3:5, [P_BX, 9]], atol=1e-12)
    # tilt and gyro-drift couplings agree with the full model's, up to Earth-rate terms
    np.testing.assert_allclose((t @ f)[3:8][:, [P_PHIY, 7, P_WX, 8]], (full_f @ t)[3:8][:, [P_PHIY, 7, P_WX, 8]],
                               atol=1e-4)


@pytest.mark.parametrize("state,size", [(15, 3e-3), (16, 3e-3), (17, 3e-3), (18, 3e-3), (19, 3e-3), (20, 3e-3)])
def test_scale_factor_columns_match_the_mechanisation(state, size):
    # GIVEN the full model with accelerometer (15-17) and gyro (18-20) scale-factor states
    model = FullModel(NOISE, None, (3e-3, 5e-3))
    assert model.sa_idx == [15, 16, 17] and model.sg_idx == [18, 19, 20]

    def fly(dk):
        # dk = true scale error - corrected one; the truth has none, so the INS over-corrects by -dk
        sd = Strapdown(0, LAT, LON, ALT, V0, Q0)
        sd.accel_gain_b = [1.0 + v for v in dk[0:3]]
        sd.gyro_gain_b = [1.0 + v for v in dk[3:6]]
        points = []
        for k in range(STEPS + 1):
            sd.step(k * DT_US, GYRO, ACCEL)
            if k:
                f_n, t = sd.take_force()
                rate_b, force_b = sd.take_body_means(t)
                points.append(NavPoint(sd.lat, sd.alt, np.array(sd.vel_n), sd.mat_nb(), np.array(f_n), sd.gravity,
                                       np.array(force_b), np.array(rate_b)))
        return sd, points

    nominal, points = fly(np.zeros(6))
    dx = np.zeros(21)
    dx[state] = size
    perturbed, _ = fly(dx[15:21])
    # WHEN the transition is chained along the nominal trajectory
    phi = np.eye(21)
    for p in points:
        step, _ = model.transition(p, DT_US * 1e-6)
        phi = step @ phi
    predicted = (phi @ dx)[:9]
    actual = error_between(perturbed, nominal)[:9]
    # THEN the navigation errors the scale error causes are the model's
    floor = np.array([1e-3] * 3 + [1e-4] * 3 + [1e-8] * 3)
    np.testing.assert_array_less(np.abs(actual - predicted), 0.03 * np.abs(predicted) + floor)


@pytest.mark.parametrize("scale, gps", [((0.0, 0.0), None), ((1e-3, 2e-3), (1.0, 2.0, 60.0))])
def test_one_call_covariance_step_is_transition_then_predict(scale, gps):
    # GIVEN an INS that has integrated 10 samples, and a random x and P
    model = FullModel(NOISE, gps, scale)
    sd = Strapdown(0, LAT, LON, ALT, V0, Q0)
    for k in range(11):
        sd.step(k * 5000, GYRO, ACCEL)
    rng = np.random.default_rng(1)
    a = rng.normal(size=(model.n, model.n))
    P = a @ a.T
    x = rng.normal(size=model.n)
    # WHEN the step goes through the kernel and through transition() and a numpy predict
    phi, qd = _reference_step(model, sd)
    x_ref, p_ref = phi @ x, phi @ P @ phi.T + qd
    assert model.propagate(sd.s, x, P)
    # THEN they agree to rounding, and the kernel took the increment sums
    assert x == pytest.approx(x_ref, rel=1e-12, abs=1e-15)
    assert np.allclose(P, p_ref, rtol=1e-12, atol=1e-15 * np.abs(p_ref).max())
    assert np.array_equal(P, P.T)
    np.testing.assert_allclose(model.last_phi(), phi, rtol=1e-12, atol=1e-15)  # the smoother's transition
    assert not model.propagate(sd.s, x, P)  # no time since


def test_the_covariance_step_adds_what_the_samples_bent_by():
    # GIVEN an INS that integrated 10 samples of a rate and force that bend between samples
    model = FullModel(NOISE)
    sd = Strapdown(0, LAT, LON, ALT, V0, Q0)
    for k in range(11):
        wob = 0.3 * (-1) ** k  # an alternating swing: the largest second difference there is
        sd.step(k * 40_000, (GYRO[0] + wob, GYRO[1], GYRO[2] - wob), (ACCEL[0], ACCEL[1] + 5 * wob, ACCEL[2]))
    curv_w, curv_f = sd.s[CURV_W:CURV_W + 3].copy(), sd.s[CURV_F:CURV_F + 3].copy()
    assert curv_w[0] > 0.0 and curv_f[1] > 0.0 and curv_w[1] == 0.0
    phi, qd = _reference_step(model, sd)
    P = np.eye(model.n) * 1e-4
    x = np.zeros(model.n)
    p_ref = phi @ P @ phi.T + qd
    # WHEN the kernel takes the step
    assert model.propagate(sd.s, x, P)
    # THEN P got the transition's and, on velocity and attitude, the sums over 144 turned into
    # the nav frame by the attitude; and the sums restart
    m = sd.mat_nb()
    extra = P - p_ref
    np.testing.assert_allclose(extra[3:6, 3:6], (m * curv_f) @ m.T / 144.0, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(extra[6:9, 6:9], (m * curv_w) @ m.T / 144.0, rtol=1e-9, atol=1e-18)
    extra[3:6, 3:6] = extra[6:9, 6:9] = 0.0
    assert np.abs(extra).max() <= 1e-12 * np.abs(p_ref).max()
    assert not sd.s[CURV_W:CURV_W + 3].any() and not sd.s[CURV_F:CURV_F + 3].any()


def _reference_step(model, sd: Strapdown):
    """(Phi, Qd) of the covariance step the kernel would take now, by transition() on a copy."""
    ref = _copy(sd)
    force_n, dt = ref.take_force()
    rate_b, force_b = ref.take_body_means(dt)
    point = NavPoint(sd.lat, sd.alt, np.array(sd.vel_n), sd.mat_nb(), np.array(force_n), sd.gravity,
                     np.array(force_b), np.array(rate_b))
    return model.transition(point, dt)


def _copy(sd: Strapdown) -> Strapdown:
    c = Strapdown(sd.time_us, sd.lat, sd.lon, sd.alt, sd.vel_n, sd.quat_nb)
    c.s[:] = sd.s
    return c
