"""Compiled post-processing of one arm's Pinocchio kinematics into the per-tick snapshot
(hsc.arm.Arm.kinematics documents it, and the Hessian buffer order, docs/architecture.md).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


@_jit
def tool_and_spheres(J_spatial, hessian_raw, tool_placement, tool_cols, joint_placements, sphere_joint,
                     sphere_local, sphere_cols):
    """From Pinocchio's WORLD-convention Jacobian (6, n), the tool joint's raw kinematic Hessian
    buffer and the world placements of the tool frame (12,) and of every joint (njoints, 12),
    build T_world_tool (4, 4), the tool-point Jacobian J_tool (6, n), its derivative (n, 6, n),
    the sphere centres (S, 3) and their Jacobians (S, 3, n), all in world axes.

    A placement row is Pinocchio's SE3 as it lies in memory: the rotation column by column
    (row[3 c + r] = R[r, c]), then the translation (row[9:12]); see hsc.arm.
    """
    n, S = J_spatial.shape[1], sphere_local.shape[0]
    T_tool = np.zeros((4, 4))
    for r in range(3):
        for c in range(3):
            T_tool[r, c] = tool_placement[3 * c + r]
        T_tool[r, 3] = tool_placement[9 + r]
    T_tool[3, 3] = 1.0
    J_tool, dJ, centres, SJ = np.zeros((6, n)), np.zeros((n, 6, n)), np.empty((S, 3)), np.zeros((S, 3, n))
    tool_and_spheres_into(J_spatial, hessian_raw, tool_placement, tool_cols, joint_placements, sphere_joint,
                          sphere_local, sphere_cols, J_tool, dJ, centres, SJ)
    return T_tool, J_tool, dJ, centres, SJ


@_jit
def tool_and_spheres_into(J_spatial, hessian_raw, tool_placement, tool_cols, joint_placements, sphere_joint,
                          sphere_local, sphere_cols, J_tool, dJ, centres, SJ):
    """:func:`tool_and_spheres` without T_world_tool, into given outputs (a row of kinematics_many's
    stacked arrays): J_tool (6, n), dJ (n, 6, n) and SJ (S, 3, n) zero on entry, centres (S, 3).

    Spatial columns xi_j = (v_j, w_j) give point velocities v_j + w_j x c. Hessian buffer order
    is (k, column, row) (see hsc.arm). Columns at and beyond ``tool_cols`` / ``sphere_cols[s]``
    do not move the point and are left zero.
    """
    n = J_spatial.shape[1]
    p = tool_placement[9:12]  # the tool point, world
    H = hessian_raw.reshape((n, n, 6))  # [k, col, row] = d J_spatial[row, col] / dq_k
    for j in range(tool_cols):
        wx, wy, wz = J_spatial[3, j], J_spatial[4, j], J_spatial[5, j]
        J_tool[0, j] = J_spatial[0, j] + wy * p[2] - wz * p[1]
        J_tool[1, j] = J_spatial[1, j] + wz * p[0] - wx * p[2]
        J_tool[2, j] = J_spatial[2, j] + wx * p[1] - wy * p[0]
        J_tool[3, j], J_tool[4, j], J_tool[5, j] = wx, wy, wz
    for k in range(n):
        # dp/dq_k = J_tool_v[:, k]
        px, py, pz = J_tool[0, k], J_tool[1, k], J_tool[2, k]
        for j in range(tool_cols):
            dvx, dvy, dvz = H[k, j, 0], H[k, j, 1], H[k, j, 2]
            dwx, dwy, dwz = H[k, j, 3], H[k, j, 4], H[k, j, 5]
            wx, wy, wz = J_spatial[3, j], J_spatial[4, j], J_spatial[5, j]
            # d(v + w x p) = dv + dw x p + w x dp
            dJ[k, 0, j] = dvx + dwy * p[2] - dwz * p[1] + wy * pz - wz * py
            dJ[k, 1, j] = dvy + dwz * p[0] - dwx * p[2] + wz * px - wx * pz
            dJ[k, 2, j] = dvz + dwx * p[1] - dwy * p[0] + wx * py - wy * px
            dJ[k, 3, j], dJ[k, 4, j], dJ[k, 5, j] = dwx, dwy, dwz
    for s in range(sphere_local.shape[0]):
        M = joint_placements[sphere_joint[s]]  # R[r, c] = M[3 c + r], translation M[9:12]
        lx, ly, lz = sphere_local[s, 0], sphere_local[s, 1], sphere_local[s, 2]
        cx = M[0] * lx + M[3] * ly + M[6] * lz + M[9]
        cy = M[1] * lx + M[4] * ly + M[7] * lz + M[10]
        cz = M[2] * lx + M[5] * ly + M[8] * lz + M[11]
        centres[s, 0], centres[s, 1], centres[s, 2] = cx, cy, cz
        for j in range(sphere_cols[s]):
            wx, wy, wz = J_spatial[3, j], J_spatial[4, j], J_spatial[5, j]
            SJ[s, 0, j] = J_spatial[0, j] + wy * cz - wz * cy
            SJ[s, 1, j] = J_spatial[1, j] + wz * cx - wx * cz
            SJ[s, 2, j] = J_spatial[2, j] + wx * cy - wy * cx
