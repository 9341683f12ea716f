"""Standard Denavit-Hartenberg tables and their translation into URDF joint origins.

Standard DH (not modified): the transform from frame i-1 to frame i is
``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = q_i + theta_offset_i``; joint i
rotates about z of frame i-1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DHRow:
    """One row of a standard DH table. Lengths in metres, angles in radians."""

    a: float
    d: float
    alpha: float
    theta_offset: float = 0.0


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def dh_transform(row: DHRow, q: float) -> np.ndarray:
    """4x4 transform T_{i-1,i}(q) of one standard DH row."""
    rz = homogeneous(rot_z(q + row.theta_offset), np.zeros(3))
    return rz @ dh_fixed_part(row)


def dh_fixed_part(row: DHRow) -> np.ndarray:
    """The q-independent part ``Tz(d) Tx(a) Rx(alpha)`` of a DH row."""
    return homogeneous(rot_x(row.alpha), np.array([row.a, 0.0, row.d]))


def dh_chain(rows: list[DHRow], q: np.ndarray, T_last_flange: np.ndarray | None = None) -> np.ndarray:
    """Product of the DH transforms of a chain (base to last frame, times an optional flange)."""
    T = np.eye(4)
    for row, qi in zip(rows, q, strict=True):
        T = T @ dh_transform(row, float(qi))
    if T_last_flange is not None:
        T = T @ T_last_flange
    return T


def joint_origins_from_dh(rows: list[DHRow]) -> list[np.ndarray]:
    """URDF joint origins (4x4, parent link -> joint frame) for a DH chain.

    The URDF link i frame is DH frame i-1 rotated by theta_i, so joint i's origin is the fixed
    part of row i-1 followed by ``Rz(theta_offset_i)``; every joint then turns about its z axis.
    """
    origins = []
    previous = np.eye(4)
    for row in rows:
        offset = homogeneous(rot_z(row.theta_offset), np.zeros(3))
        origins.append(previous @ offset)
        previous = dh_fixed_part(row)
    return origins


def last_fixed_part(rows: list[DHRow]) -> np.ndarray:
    """Fixed part of the last DH row: the transform from the last URDF link to DH frame n."""
    return dh_fixed_part(rows[-1])
