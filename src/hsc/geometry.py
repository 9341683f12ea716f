"""Rotation helpers (SO(3)) of hsc, in one place: exp/log, skew, roll-pitch-yaw both ways.

Conventions: a rotation vector ``r`` (3,) [rad] is axis times angle, ``exp(skew(r))`` its matrix;
roll-pitch-yaw is the URDF convention ``R = Rz(yaw) Ry(pitch) Rx(roll)`` [rad]; matrices are
(3, 3) and map vectors of the rotated frame into the reference frame (``R_ref_frame``).

Pinocchio does the work (``pin.exp3``, ``pin.log3``, ``pin.skew``, ``pin.rpy.matrixToRpy``)
where its last bits do not reach a trial. :func:`rpy_to_matrix` keeps the explicit product: it
places the arms' bases and the layout's boxes, and Pinocchio's differs from it in the last bit
(<= 1e-15), which changes every trial's time series (measured). :func:`matrix_to_rpy` hands over
to Pinocchio only near gimbal lock, for the same reason (it writes the shipped robot URDFs).
The compiled kernels keep their own inline SO(3) maths (Numba cannot call Pinocchio); the
simulated device's is :func:`hsc.devices.master_dynamics.kernel_so3_exp` / ``kernel_so3_log``.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

__all__ = ["matrix_to_rpy", "pose_matrix", "rpy_to_matrix", "skew", "so3_exp", "so3_log"]

_NEAR_GIMBAL_LOCK = 0.999  # |sin pitch| beyond which matrix_to_rpy hands over to Pinocchio


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x (3, 3): ``skew(v) @ w = v x w``."""
    return np.array(pin.skew(np.asarray(v, dtype=float)))


def so3_exp(r: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a rotation vector (3,) [rad] (Rodrigues)."""
    return np.array(pin.exp3(np.asarray(r, dtype=float)))


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad], angle in [0, pi], of a rotation matrix (3, 3)."""
    return np.array(pin.log3(np.asarray(R, dtype=float)))


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """R (3, 3) = Rz(yaw) Ry(pitch) Rx(roll) of ``rpy = (roll, pitch, yaw)`` [rad] (URDF convention).

    The product written out, not ``pin.rpy.rpyToMatrix``: the two agree to 1e-15 but not bit for
    bit, and this one has placed the arms of every recorded trial (see the module doc)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)``; pitch in [-pi/2, pi/2].

    Within about 2.6 degrees of pitch +-pi/2 (``|R[2, 0]| > 0.999``) Pinocchio's conversion, exact
    to rounding up to gimbal lock, where only yaw -+ roll is defined: the closed form
    ``pitch = asin(-R[2, 0])`` loses digits as ``eps / cos(pitch)`` there (measured: the matrix
    off by 1e-9 within 1e-7 rad of the lock, and a roll/yaw split off by 0.6 rad at the lock when
    the matrix is one rounding step from exact). Elsewhere that closed form, which is
    accurate to ~1e-15 there and whose digits the shipped robot URDFs carry: Pinocchio's result
    differs from it in the last bit, and the URDFs written with it would change every trial's
    time series (hsc.robots.viper must reproduce them byte for byte)."""
    R = np.asarray(R, dtype=float)
    if abs(R[2, 0]) > _NEAR_GIMBAL_LOCK:
        roll, pitch, yaw = pin.rpy.matrixToRpy(R)
        return float(roll), float(pitch), float(yaw)
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    return float(np.arctan2(R[2, 1], R[2, 2])), pitch, float(np.arctan2(R[1, 0], R[0, 0]))


def pose_matrix(xyz: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous transform of a translation ``xyz`` (3,) [m] and roll-pitch-yaw [rad]."""
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(rpy)
    T[:3, 3] = xyz
    return T
