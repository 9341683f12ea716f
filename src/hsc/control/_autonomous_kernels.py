"""Compiled law of arm B, eq 7 (hsc.control.autonomous documents it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hsc._vision_kernels import point_interaction
from hsc.control._kinematic_kernels import damped_pinv, scale_to_limits

_jit = njit(cache=True, nogil=True)


@_jit
def visual_task_jacobian(x, y, Z, T_world_cam, J):
    """L_s blockdiag(R_cw, R_cw) J (2, n): J in world axes, L_s on the camera-frame twist."""
    n = J.shape[1]
    L = point_interaction(x, y, Z)
    JC = np.empty((6, n))  # J with both halves rotated into the camera frame (R_cw = R_wc^T)
    for half in range(0, 6, 3):
        for a in range(3):
            for j in range(n):
                JC[half + a, j] = (T_world_cam[0, a] * J[half, j] + T_world_cam[1, a] * J[half + 1, j]
                                   + T_world_cam[2, a] * J[half + 2, j])
    M = np.zeros((2, n))
    for r in range(2):
        for j in range(n):
            acc = 0.0
            for k in range(6):
                acc += L[r, k] * JC[k, j]
            M[r, j] = acc
    return M


@_jit
def visual_servo(x, y, Z, T_world_cam, J, grad, qdot_max, s_desired, k_B1, k_B2, threshold, lambda_max):
    """Eq 7 with a visible target: qdot (scaled), L_s J_B, its null projector, damped?, scaled?"""
    n = J.shape[1]
    M = visual_task_jacobian(x, y, Z, T_world_cam, J)
    M_pinv, _s_min, lam2 = damped_pinv(M, threshold, lambda_max)
    e0, e1 = s_desired[0] - x, s_desired[1] - y
    P = np.empty((n, n))  # I - M^+ M
    for a in range(n):
        for b in range(n):
            P[a, b] = (1.0 if a == b else 0.0) - (M_pinv[a, 0] * M[0, b] + M_pinv[a, 1] * M[1, b])
    qdot = np.empty(n)
    for a in range(n):
        acc = 0.0
        for b in range(n):
            acc += P[a, b] * grad[b]
        qdot[a] = k_B1 * (M_pinv[a, 0] * e0 + M_pinv[a, 1] * e1) - k_B2 * acc
    qdot, scaled = scale_to_limits(qdot, qdot_max)
    return qdot, M, P, lam2 > 0.0, scaled
