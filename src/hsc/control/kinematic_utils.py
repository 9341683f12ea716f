"""Small linear-algebra helpers shared by the control laws."""

from __future__ import annotations

import numpy as np

from hsc.control import _kinematic_kernels


def twist_rotation(R: np.ndarray) -> np.ndarray:
    """blockdiag(R, R) (6, 6): re-expresses a twist or wrench [linear; angular] in another frame."""
    T = np.zeros((6, 6))
    T[:3, :3] = R
    T[3:, 3:] = R
    return T


def damped_inverse(M: np.ndarray, threshold: float, lambda_max: float) -> tuple[np.ndarray, bool]:
    """Damped pseudo-inverse of M and whether damping was active (see _kinematic_kernels.damped_pinv)."""
    inv, _s_min, lam2 = _kinematic_kernels.damped_pinv(np.ascontiguousarray(M, dtype=float), threshold, lambda_max)
    return inv, lam2 > 0.0


def scale_to_limits(qdot: np.ndarray, qdot_max: np.ndarray) -> tuple[np.ndarray, bool]:
    """Uniform scaling of a joint-velocity command so every |qdot_i| <= qdot_max_i.

    The whole vector is scaled by one factor, so the direction of motion is kept.
    """
    return _kinematic_kernels.scale_to_limits(np.ascontiguousarray(qdot, dtype=float),
                                    np.ascontiguousarray(qdot_max, dtype=float))
