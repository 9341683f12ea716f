"""Compiled law of arm A, eqs 8-13 (hsc.control.operator_arm documents it). The mode codes
(``MODE_*``) are declared here once; hsc.control.operator_arm maps its ``Mode`` onto them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hsc.control._kinematic_kernels import damped_pinv, rotate_twist, scale_to_limits, to_frame

_jit = njit(cache=True, nogil=True)

# operator_arm's ``mode`` argument
MODE_TELEOP = 0  # eq 8
MODE_FAR = 1  # eq 13
MODE_NEAR = 2  # eq 11

# Lambda of eq 11: the master twist component (index into u_m = [v, w]) that drives n1..n4 of eq 12
LAMBDA_COMPONENTS = (2, 5, 0, 1)  # v_z, w_z, v_x, v_y


@_jit
def bearing(T_world_gripper, p_world_object, p_desired, min_distance):
    """p = G_P_O / |G_P_O| (3,) and d = |G_P_O| (eq 9); p_desired when d < min_distance."""
    P = to_frame(T_world_gripper, p_world_object)
    d = np.sqrt(P[0] * P[0] + P[1] * P[1] + P[2] * P[2])
    if d < min_distance:
        return p_desired.copy(), d
    return P / d, d


@_jit
def alignment_twist(p, d, p_desired):
    """L_p^+ (p_d - p) (6,) of eq 11 via e = P_p (p_d - p): [-e / d; -p x e] / (1 + 1/d^2)."""
    e0, e1, e2 = p_desired[0] - p[0], p_desired[1] - p[1], p_desired[2] - p[2]
    pe = p[0] * e0 + p[1] * e1 + p[2] * e2
    e0, e1, e2 = e0 - p[0] * pe, e1 - p[1] * pe, e2 - p[2] * pe
    den = 1.0 + 1.0 / d**2
    out = np.empty(6)
    out[0], out[1], out[2] = (-e0 / d) / den, (-e1 / d) / den, (-e2 / d) / den
    out[3] = -(p[1] * e2 - p[2] * e1) / den
    out[4] = -(p[2] * e0 - p[0] * e2) / den
    out[5] = -(p[0] * e1 - p[1] * e0) / den
    return out


@_jit
def shared_null_space(p, d, orbit_distance):
    """N = [n1 n2 n3 n4] (6, 4) of eq 12 in the gripper frame (see hsc.control.operator_arm)."""
    px, py, pz = p[0], p[1], p[2]
    N = np.zeros((6, 4))
    for a in range(3):
        N[a, 0] = p[a]
        N[3 + a, 1] = p[a]
    N[0, 2], N[1, 2], N[2, 2] = pz, 0.0, -px
    N[3, 2], N[4, 2], N[5, 2] = px * py / d, -(1.0 - py * py) / d, pz * py / d
    N[0, 3], N[1, 3], N[2, 3] = 0.0, pz, -py
    N[3, 3], N[4, 3], N[5, 3] = (1.0 - px * px) / d, -py * px / d, -pz * px / d
    if orbit_distance > 0.0 and d < orbit_distance:
        scale = d / orbit_distance
        for a in range(6):
            N[a, 2] *= scale
            N[a, 3] *= scale
    return N


@_jit
def roll_error(p, R_world_gripper, R_world_object, symmetry):
    """e_r = sin(m theta) / m [rad] (hsc.control.autonomy): theta the angle about p (3,, gripper frame)
    from the gripper's x axis to the object's axis most across p, both projected across p; 0 when the
    gripper's x axis lies along p."""
    x0, x1, x2 = 1.0 - p[0] * p[0], -p[0] * p[1], -p[0] * p[2]  # e_x across p
    if x0 * x0 + x1 * x1 + x2 * x2 < 1e-12:
        return 0.0
    best, c0, c1, c2 = np.inf, 0.0, 0.0, 0.0
    for k in range(3):  # the object's axis k in G: column k of R_world_gripper^T R_world_object
        a0 = R_world_gripper[0, 0] * R_world_object[0, k] + R_world_gripper[1, 0] * R_world_object[1, k] \
            + R_world_gripper[2, 0] * R_world_object[2, k]
        a1 = R_world_gripper[0, 1] * R_world_object[0, k] + R_world_gripper[1, 1] * R_world_object[1, k] \
            + R_world_gripper[2, 1] * R_world_object[2, k]
        a2 = R_world_gripper[0, 2] * R_world_object[0, k] + R_world_gripper[1, 2] * R_world_object[1, k] \
            + R_world_gripper[2, 2] * R_world_object[2, k]
        along = a0 * p[0] + a1 * p[1] + a2 * p[2]
        if abs(along) < best:
            best = abs(along)
            c0, c1, c2 = a0 - along * p[0], a1 - along * p[1], a2 - along * p[2]
    # theta = atan2(p . (x x c), x . c)
    sine = p[0] * (x1 * c2 - x2 * c1) + p[1] * (x2 * c0 - x0 * c2) + p[2] * (x0 * c1 - x1 * c0)
    cosine = x0 * c0 + x1 * c1 + x2 * c2
    return np.sin(symmetry * np.arctan2(sine, cosine)) / symmetry


@_jit
def approach_rate(d, k, goal, speed):
    """c = clip(k (d - goal), -speed, speed) [m/s], the autonomous approach along n1 (d_dot = -c)."""
    c = k * (d - goal)
    return min(speed, max(-speed, c))


@_jit
def operator_arm(mode, J, T_world_gripper, u_m, p_world_object, grad, qdot_max, R_world_master, k_A, k_A1, k_A2,
                 orbit_distance, threshold, lambda_max, p_desired, min_distance, components, R_world_object,
                 roll_symmetry, approach_distance, approach_speed):
    """Arm A's law: eq 8 (MODE_TELEOP), eq 13 (MODE_FAR) or eq 11 (MODE_NEAR), in world axes at
    the TCP. Near the object ``components`` (4,) is the autonomy level's Lambda_l (per column of N
    the master component driving it, -1: the autonomous law drives it; hsc.control.autonomy), with
    ``R_world_object`` (3, 3) for the roll and ``approach_distance`` [m], ``approach_speed`` [m/s]
    for the approach.

    Returns qdot (scaled), u, the damped inverse A of J, N in world axes (zeros unless eq 11
    ran), p, d and the flags damped, too close, scaled.
    """
    A, _s_min, lam2 = damped_pinv(J, threshold, lambda_max)
    n = J.shape[1]
    p, d = bearing(T_world_gripper, p_world_object, p_desired, min_distance)
    u_view = rotate_twist(R_world_master, u_m)  # master twist in world axes
    u = np.zeros(6)
    N_world = np.zeros((6, 4))
    too_close = False
    if mode == MODE_TELEOP:  # eq 8
        for a in range(6):
            u[a] = k_A * u_view[a]
    elif mode == MODE_FAR:  # eq 13: operator translates (S), orientation descends H (Z J_A^-T grad H)
        for a in range(3):
            u[a] = k_A1 * u_view[a]
        for a in range(3, 6):
            w = 0.0
            for k in range(n):
                w += A[k, a] * grad[k]
            u[a] = -(k_A2 * w)
    elif d < min_distance:  # near, bearing undefined: translation only
        too_close = True
        for a in range(3):
            u[a] = k_A2 * u_view[a]
    else:  # eq 11 in G, then in world axes
        N = shared_null_space(p, d, orbit_distance)
        align = alignment_twist(p, d, p_desired)
        c0, c1, c2, c3 = components[0], components[1], components[2], components[3]
        # Lambda_l u_m; an autonomous column takes its law's rate instead: c n1 (approach), k_A1 e_r n2 (roll)
        s0 = u_m[c0] if c0 >= 0 else 0.0
        s1 = u_m[c1] if c1 >= 0 else 0.0
        s2 = u_m[c2] if c2 >= 0 else 0.0
        s3 = u_m[c3] if c3 >= 0 else 0.0
        u_g = np.empty(6)
        for a in range(6):
            u_g[a] = k_A1 * align[a] + k_A2 * (N[a, 0] * s0 + N[a, 1] * s1 + N[a, 2] * s2 + N[a, 3] * s3)
        if c0 < 0:
            rate = approach_rate(d, k_A1, approach_distance, approach_speed)
            for a in range(6):
                u_g[a] += rate * N[a, 0]
        if c1 < 0:
            rate = k_A1 * roll_error(p, T_world_gripper, R_world_object, roll_symmetry)
            for a in range(6):
                u_g[a] += rate * N[a, 1]
        R = T_world_gripper
        for half in range(0, 6, 3):
            for a in range(3):
                u[half + a] = R[a, 0] * u_g[half] + R[a, 1] * u_g[half + 1] + R[a, 2] * u_g[half + 2]
                for c in range(4):
                    N_world[half + a, c] = R[a, 0] * N[half, c] + R[a, 1] * N[half + 1, c] + R[a, 2] * N[half + 2, c]
    qdot = np.empty(n)
    for k in range(n):
        acc = 0.0
        for a in range(6):
            acc += A[k, a] * u[a]
        qdot[k] = acc
    qdot, scaled = scale_to_limits(qdot, qdot_max)
    return qdot, u, A, N_world, p, d, lam2 > 0.0, too_close, scaled
