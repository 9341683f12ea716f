"""SO(3) helpers (hsc.geometry) against Pinocchio, and the round trips, also near gimbal lock."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsc.devices.master_dynamics import kernel_so3_exp, kernel_so3_log
from hsc.geometry import matrix_to_rpy, pose_matrix, rpy_to_matrix, skew, so3_exp, so3_log

ANGLE = st.floats(-math.pi, math.pi)
UNIT = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)).filter(
    lambda v: math.hypot(*v) > 1e-3)


def _rotation_vector(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    n = np.array(axis)
    return angle * n / np.linalg.norm(n)


def _rx(a: float) -> np.ndarray:
    return np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])


def _ry(a: float) -> np.ndarray:
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


def _rz(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def test_skew_is_the_cross_product() -> None:
    v, w = np.array([0.3, -1.2, 2.0]), np.array([-0.7, 0.4, 0.9])
    np.testing.assert_allclose(skew(v) @ w, np.cross(v, w), atol=1e-15)
    np.testing.assert_array_equal(skew(v), -skew(v).T)


@settings(max_examples=200, deadline=None)
@given(UNIT, st.floats(0.0, math.pi - 1e-6))
def test_exp_log_round_trip(axis: tuple[float, float, float], angle: float) -> None:
    r = _rotation_vector(axis, angle)
    R = so3_exp(r)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(so3_log(R), r, atol=1e-9)
    np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-14)


def test_exp_is_the_rotation_about_the_axis() -> None:
    np.testing.assert_allclose(so3_exp(np.array([0.0, 0.0, 0.4])), _rz(0.4), atol=1e-15)
    np.testing.assert_allclose(so3_exp(np.array([-0.9, 0.0, 0.0])), _rx(-0.9), atol=1e-15)
    np.testing.assert_allclose(so3_log(_ry(2.0)), [0.0, 2.0, 0.0], atol=1e-14)
    angle = float(np.linalg.norm(so3_log(_rx(math.pi))))  # at pi: the angle is pi, either sign of the axis
    assert angle == pytest.approx(math.pi, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(UNIT, st.floats(0.0, math.pi - 1e-3))
def test_device_kernel_so3_agrees_with_pinocchio(axis: tuple[float, float, float], angle: float) -> None:
    """The compiled device loop's own exp/log (kept for bit-identical trials) is the same map."""
    r = _rotation_vector(axis, angle)
    np.testing.assert_allclose(kernel_so3_exp(r), so3_exp(r), atol=1e-14)
    np.testing.assert_allclose(kernel_so3_log(so3_exp(r)), so3_log(so3_exp(r)), atol=1e-10)


@settings(max_examples=300, deadline=None)
@given(ANGLE, st.floats(-math.pi / 2, math.pi / 2), ANGLE)
def test_rpy_matches_pinocchio_and_the_urdf_product(roll: float, pitch: float, yaw: float) -> None:
    R = rpy_to_matrix(np.array([roll, pitch, yaw]))
    np.testing.assert_allclose(R, _rz(yaw) @ _ry(pitch) @ _rx(roll), atol=1e-15)
    np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(roll, pitch, yaw), atol=1e-15)
    back = matrix_to_rpy(R)
    np.testing.assert_allclose(rpy_to_matrix(np.array(back)), R, atol=1e-15)
    if abs(abs(pitch) - math.pi / 2) > 1e-3:  # away from gimbal lock the angles themselves come back
        np.testing.assert_allclose(back, [roll, pitch, yaw], atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("offset", [0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3, 0.05])
def test_rpy_round_trip_near_gimbal_lock(sign: float, offset: float) -> None:
    """At and near pitch = +-pi/2 roll and yaw mix (only yaw -+ roll is defined), but the matrix
    comes back to rounding (the former conversion lost up to 1e-8 here, and 0.6 rad at exactly
    +-pi/2 with a matrix off by one rounding step)."""
    pitch = sign * (math.pi / 2 - offset)
    for R in (rpy_to_matrix(np.array([0.4, pitch, -0.7])), pin.rpy.rpyToMatrix(0.4, pitch, -0.7)):
        roll_b, pitch_b, yaw_b = matrix_to_rpy(R)
        assert abs(pitch_b) <= math.pi / 2
        np.testing.assert_allclose(rpy_to_matrix(np.array([roll_b, pitch_b, yaw_b])), R, atol=1e-12)
        np.testing.assert_allclose(pin.rpy.rpyToMatrix(roll_b, pitch_b, yaw_b), R, atol=1e-12)
        np.testing.assert_allclose(matrix_to_rpy(R), pin.rpy.matrixToRpy(R), atol=1e-12)
        if offset >= 1e-3:  # off the lock the angles themselves come back
            np.testing.assert_allclose([roll_b, pitch_b, yaw_b], [0.4, pitch, -0.7], atol=1e-12)


def test_pose_matrix() -> None:
    T = pose_matrix(np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.0, math.pi / 2]))
    np.testing.assert_allclose(T[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(T[:3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
