"""Rotation identities."""

import math

import numpy as np
import pytest

from navsvc import rotation as rot


@pytest.mark.parametrize("rpy", [(0.1, -0.2, 0.3), (3.0, 1.2, -2.9), (-1.0, -1.5, 0.0)])
def test_euler_quat_dcm_round_trip(rpy):
    q = rot.euler_to_quat(*rpy)
    assert rot.quat_to_euler(q) == pytest.approx(rpy, abs=1e-12)
    assert rot.dcm_to_quat(rot.quat_to_dcm(q)) == pytest.approx(q, abs=1e-12)


def test_yaw_90_takes_body_forward_to_east():
    m = rot.euler_to_dcm(0.0, 0.0, math.pi / 2)
    assert m @ np.array([1.0, 0, 0]) == pytest.approx([0, 1.0, 0], abs=1e-12)


def test_rotvec_and_product():
    a = rot.rotvec_to_quat([0.0, 0.0, 0.3])
    b = rot.rotvec_to_quat([0.0, 0.0, 0.4])
    assert rot.quat_to_rotvec(rot.quat_mul(a, b)) == pytest.approx([0, 0, 0.7])
    assert rot.rotvec_to_quat([1e-8, 0, 0]) == pytest.approx([1, 5e-9, 0, 0], abs=1e-15)


def test_skew_is_cross_product():
    a, b = np.array([1.0, 2, 3]), np.array([-0.5, 4, 1])
    assert rot.skew(a) @ b == pytest.approx(np.cross(a, b))


def test_quat_product_of_arrays_is_the_product_of_each_row():
    a = np.array([rot.euler_to_quat(0.1, -0.2, 0.3), rot.euler_to_quat(1.0, 0.5, -2.0)])
    b = np.array([rot.rotvec_to_quat([0.0, 0.0, 0.7]), rot.rotvec_to_quat([0.2, -0.1, 0.05])])
    got = np.column_stack(rot.quat_product(a.T, b.T))
    np.testing.assert_allclose(got, [rot.quat_mul(p, q) for p, q in zip(a, b)], atol=1e-15)
