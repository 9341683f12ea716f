"""Compiled inner loop of :meth:`hsc.devices.master_dynamics.MasterDevice.step` (the maths is documented there).

One call integrates all substeps of a master step: lock spring-damper, per-axis actuator
saturation, workspace / rotation walls, the semi-implicit Euler update with implicit viscous
friction, the SO(3) exponential with one Newton re-orthonormalisation, and the port-work sums.
It reproduces the former NumPy loop operation by operation, so both agree to rounding.

Layouts (flat float arrays, so that a call unboxes few arguments), declared here once and used by
every module that reads them (the device, the hand kernel that couples to it):

- state ``x`` (STATE_SIZE,): position (3,), R_W_handle row-major (9,), twist (6,) at the ``X_*`` offsets;
- parameters ``prm`` (PRM_SIZE,): see the ``P_*`` offsets below; rebuilt by the device whenever
  its locks change;
- result (OUT_SIZE,): new state (18,), pose (6,), twist (6,), rendered, lock and wall wrenches
  (6,) each, human work, control work, status (``STATUS_*``), the cue's work (the rendered
  wrench beyond the saturated lock, ``h (rendered - sat(lock)) . u1``) and the energy the viscous
  friction dissipated (``h u1^T B_m u1``), summed over the substeps. The new state and the reported
  twist are separate copies, so a caller may hand the reported arrays out.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)

# state offsets
X_POSITION = 0  # (3,) [m]
X_ROTATION = 3  # (9,) R_W_handle row-major
X_TWIST = 12  # (6,) [m/s, rad/s]
STATE_SIZE = 18

# parameter offsets
P_MASS = 0  # (6,) diagonal of M_m
P_DAMPING = 6  # (6,) diagonal of B_m
P_CAP = 12  # (6,) per-axis saturation of f_m + lock
P_LOCK_MASK = 18  # (6,) 1.0 = locked
P_LOCK_K = 24  # (6,)
P_LOCK_D = 30  # (6,)
P_ANCHOR_P = 36  # (3,)
P_ANCHOR_R = 39  # (9,) row-major
P_ANY_LOCK = 48  # 1.0 when any axis is locked
P_RADIUS = 49
P_WALL_K = 50
P_WALL_D = 51
P_ROT_LIMIT = 52
P_COS_ROT_LIMIT = 53
P_ROT_WALL_K = 54
P_ROT_WALL_D = 55
P_MAX_STATE = 56
PRM_SIZE = 57

# result offsets
O_STATE = 0  # (STATE_SIZE,) the new state
O_POSE = 18
O_TWIST = 24
O_RENDERED = 30
O_LOCK = 36
O_WALL = 42
O_HUMAN_WORK = 48
O_CONTROL_WORK = 49
O_STATUS = 50
O_CUE_WORK = 51
O_DAMPING_WORK = 52
OUT_SIZE = 53



def pack_params(mass, damping, caps, lock_mask, lock_K, lock_D, anchor_p, anchor_R, profile, max_state):
    """The parameter vector (PRM_SIZE,) of a device: diagonals of M_m and B_m (6,), per-axis caps (6,),
    the locks (mask, K, D (6,) each, anchor position (3,) and rotation (3, 3)), the profile's walls
    (a DeviceProfile) and the divergence bound [m, m/s, rad/s]. Plain Python: run when locks change."""
    prm = np.zeros(PRM_SIZE)
    prm[P_MASS:P_MASS + 6] = mass
    prm[P_DAMPING:P_DAMPING + 6] = damping
    prm[P_CAP:P_CAP + 6] = caps
    prm[P_LOCK_MASK:P_LOCK_MASK + 6] = lock_mask
    prm[P_LOCK_K:P_LOCK_K + 6] = lock_K
    prm[P_LOCK_D:P_LOCK_D + 6] = lock_D
    prm[P_ANCHOR_P:P_ANCHOR_P + 3] = anchor_p
    prm[P_ANCHOR_R:P_ANCHOR_R + 9] = np.ravel(anchor_R)
    prm[P_ANY_LOCK] = float(np.any(lock_mask))
    prm[P_RADIUS] = profile.workspace_radius
    prm[P_WALL_K] = profile.wall_stiffness
    prm[P_WALL_D] = profile.wall_damping
    prm[P_ROT_LIMIT] = profile.rotation_limit
    prm[P_COS_ROT_LIMIT] = math.cos(profile.rotation_limit)
    prm[P_ROT_WALL_K] = profile.rotation_wall_stiffness
    prm[P_ROT_WALL_D] = profile.rotation_wall_damping
    prm[P_MAX_STATE] = max_state
    return prm


STATUS_OK = 0
STATUS_DIVERGED = 1  # |u| or |x| beyond MAX_STATE (or NaN)
STATUS_WORK_OVERFLOW = 2  # port work not finite
STATUS_BAD_INPUT = 3  # a non-finite entry in f_m or f_h


@_jit
def so3_log_flat(R, out, o):
    """Rotation vector of the row-major 3x3 ``R`` (9,) into ``out[o:o+3]`` (as master_dynamics.kernel_so3_log)."""
    cos_theta = 0.5 * (R[0] + R[4] + R[8] - 1.0)
    if cos_theta > 1.0:
        cos_theta = 1.0
    elif cos_theta < -1.0:
        cos_theta = -1.0
    w0 = 0.5 * (R[7] - R[5])
    w1 = 0.5 * (R[2] - R[6])
    w2 = 0.5 * (R[3] - R[1])
    sin_theta = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    theta = math.atan2(sin_theta, cos_theta)
    if theta < 1e-6:
        s = 1.0 + theta * theta / 6.0
        out[o], out[o + 1], out[o + 2] = s * w0, s * w1, s * w2
        return
    if theta < 2.5:
        s = theta / sin_theta
        out[o], out[o + 1], out[o + 2] = s * w0, s * w1, s * w2
        return
    # near pi: the axis from the symmetric part, (1 - cos t) n n^T
    d0 = R[0] - cos_theta
    d1 = R[4] - cos_theta
    d2 = R[8] - cos_theta
    j = 0
    if d1 > d0:
        j = 1
    if d2 > (d1 if j == 1 else d0):
        j = 2
    scale = math.sqrt((d0 if j == 0 else d1 if j == 1 else d2) * (1.0 - cos_theta))
    n0 = (0.5 * (R[0 * 3 + j] + R[j * 3 + 0]) - (cos_theta if j == 0 else 0.0)) / scale
    n1 = (0.5 * (R[1 * 3 + j] + R[j * 3 + 1]) - (cos_theta if j == 1 else 0.0)) / scale
    n2 = (0.5 * (R[2 * 3 + j] + R[j * 3 + 2]) - (cos_theta if j == 2 else 0.0)) / scale
    if n0 * w0 + n1 * w1 + n2 * w2 < 0.0:
        n0, n1, n2 = -n0, -n1, -n2
    out[o], out[o + 1], out[o + 2] = theta * n0, theta * n1, theta * n2


@_jit
def so3_exp_flat(r0, r1, r2, E):
    """Rodrigues' formula into the row-major ``E`` (9,) (as master_dynamics.kernel_so3_exp)."""
    theta = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if theta < 1e-8:
        a = 1.0
        c = 0.5
    else:
        a = math.sin(theta) / theta
        c = (1.0 - math.cos(theta)) / (theta * theta)
    # K = skew(r); (c K) @ K = c (r r^T - |r|^2 I), written out as the matrix product
    K = (0.0, -r2, r1, r2, 0.0, -r0, -r1, r0, 0.0)
    for i in range(3):
        for k in range(3):
            acc = 0.0
            for m in range(3):
                acc += (c * K[i * 3 + m]) * K[m * 3 + k]
            E[i * 3 + k] = ((1.0 if i == k else 0.0) + a * K[i * 3 + k]) + acc


@_jit
def mat3_product(A, B, out, transpose_b):
    """out = A @ B (or A @ B^T) for row-major 3x3 matrices stored as (9,) arrays."""
    for i in range(3):
        for k in range(3):
            acc = 0.0
            for m in range(3):
                acc += A[i * 3 + m] * (B[k * 3 + m] if transpose_b else B[m * 3 + k])
            out[i * 3 + k] = acc


@_jit
def _clip(x, cap):
    lo = -cap
    if x < lo:
        return lo
    if x > cap:
        return cap
    return x  # NaN passes through, as np.clip


@_jit
def _lock_error(p, R, prm, err, G):
    """err (6,) = [p - p0, log(R R0^T)], the displacement from the lock anchor; G is scratch (9,)."""
    for i in range(3):
        err[i] = p[i] - prm[P_ANCHOR_P + i]
    mat3_product(R, prm[P_ANCHOR_R:P_ANCHOR_R + 9], G, True)  # G = R @ R0^T
    so3_log_flat(G, err, 3)


@_jit
def master_step(x, f_m, f_h, h, n_sub, prm):
    """Integrate ``n_sub`` substeps of length ``h`` [s] from state ``x``; layouts in the module doc."""
    out = np.zeros(OUT_SIZE)
    for i in range(6):
        if not (math.isfinite(f_m[i]) and math.isfinite(f_h[i])):
            out[O_STATUS] = STATUS_BAD_INPUT
            return out
    p = np.empty(3)
    R = np.empty(9)
    u = np.empty(6)
    for i in range(3):
        p[i] = x[X_POSITION + i]
    for i in range(9):
        R[i] = x[X_ROTATION + i]
    for i in range(6):
        u[i] = x[X_TWIST + i]
    lock = np.zeros(6)
    rendered = np.zeros(6)
    wall = np.zeros(6)
    err = np.zeros(6)
    E = np.empty(9)
    Rn = np.empty(9)
    G = np.empty(9)
    tmp = np.empty(3)
    any_lock = prm[P_ANY_LOCK] != 0.0
    max_state = prm[P_MAX_STATE]
    radius = prm[P_RADIUS]
    human_work = 0.0
    control_work = 0.0
    cue_work = 0.0
    damping_work = 0.0
    for _ in range(n_sub):
        # lock wrench: -(K e + D u) * mask, e = [p - p0, log(R R0^T)]
        if any_lock:
            _lock_error(p, R, prm, err, G)
            for i in range(6):
                lock[i] = -(prm[P_LOCK_K + i] * err[i] + prm[P_LOCK_D + i] * u[i]) * prm[P_LOCK_MASK + i]
        for i in range(6):
            rendered[i] = _clip(f_m[i] + lock[i], prm[P_CAP + i])
        # walls
        for i in range(6):
            wall[i] = 0.0
        r = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        if r > radius:
            n0, n1, n2 = p[0] / r, p[1] / r, p[2] / r
            push = prm[P_WALL_K] * (r - radius)
            push += prm[P_WALL_D] * (n0 * u[0] + n1 * u[1] + n2 * u[2])
            push = push if push > 0.0 else 0.0
            wall[0], wall[1], wall[2] = -push * n0, -push * n1, -push * n2
        cos_angle = 0.5 * (R[0] + R[4] + R[8] - 1.0)
        if cos_angle < prm[P_COS_ROT_LIMIT]:
            so3_log_flat(R, tmp, 0)
            angle = math.sqrt(tmp[0] * tmp[0] + tmp[1] * tmp[1] + tmp[2] * tmp[2])
            n0, n1, n2 = tmp[0] / angle, tmp[1] / angle, tmp[2] / angle
            depth = angle - prm[P_ROT_LIMIT]
            push = prm[P_ROT_WALL_K] * (depth if depth > 0.0 else 0.0)
            push += prm[P_ROT_WALL_D] * (n0 * u[3] + n1 * u[4] + n2 * u[5])
            push = push if push > 0.0 else 0.0
            wall[3], wall[4], wall[5] = -push * n0, -push * n1, -push * n2
        # u1 = (M u0 + h f) / (M + h B), x1 = x0 (+) h u1
        for i in range(6):
            M = prm[P_MASS + i]
            u[i] = (M * u[i] + h * ((rendered[i] + wall[i]) + f_h[i])) / (M + h * prm[P_DAMPING + i])
        for i in range(3):
            p[i] = p[i] + h * u[i]
        for i in range(6):
            if not abs(u[i]) <= max_state:
                out[O_STATUS] = STATUS_DIVERGED
                return out
        for i in range(3):
            if not abs(p[i]) <= max_state:
                out[O_STATUS] = STATUS_DIVERGED
                return out
        so3_exp_flat(h * u[3], h * u[4], h * u[5], E)
        mat3_product(E, R, Rn, False)  # Rn = E @ R
        for i in range(3):  # G = 1.5 I - (0.5 Rn^T) @ Rn
            for k in range(3):
                acc = 0.0
                for m in range(3):
                    acc += (0.5 * Rn[m * 3 + i]) * Rn[m * 3 + k]
                G[i * 3 + k] = (1.5 if i == k else 0.0) - acc
        mat3_product(Rn, G, R, False)  # R = Rn @ G
        hw = 0.0
        cw = 0.0
        qw = 0.0
        dw = 0.0
        for i in range(6):
            hw += f_h[i] * u[i]
            cw += rendered[i] * u[i]
            # the cue's share: what the actuators render beyond the (saturated) lock; exactly zero
            # for a zero cue, so a scaled-to-zero cue does no work
            qw += (rendered[i] - _clip(lock[i], prm[P_CAP + i])) * u[i]
            dw += prm[P_DAMPING + i] * (u[i] * u[i])
        human_work += h * hw
        control_work += h * cw
        cue_work += h * qw
        damping_work += h * dw
    if not (math.isfinite(human_work) and math.isfinite(control_work)):
        out[O_STATUS] = STATUS_WORK_OVERFLOW
        return out
    for i in range(3):
        out[O_STATE + X_POSITION + i] = p[i]
        out[O_POSE + i] = p[i]
    for i in range(9):
        out[O_STATE + X_ROTATION + i] = R[i]
    so3_log_flat(R, out, O_POSE + 3)
    for i in range(6):
        out[O_STATE + X_TWIST + i] = u[i]
        out[O_TWIST + i] = u[i]
        out[O_RENDERED + i] = rendered[i]
        out[O_LOCK + i] = lock[i]
        out[O_WALL + i] = wall[i]
    out[O_HUMAN_WORK] = human_work
    out[O_CONTROL_WORK] = control_work
    out[O_CUE_WORK] = cue_work
    out[O_DAMPING_WORK] = damping_work
    out[O_STATUS] = STATUS_OK
    return out


@_jit
def potential_energy(x, prm):
    """Energy [J] of the walls and lock springs at state ``x`` (as MasterDevice.potential_energy)."""
    p0, p1, p2 = x[X_POSITION], x[X_POSITION + 1], x[X_POSITION + 2]
    R = x[X_ROTATION:X_ROTATION + 9]
    r = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    depth = r - prm[P_RADIUS]
    depth = depth if depth > 0.0 else 0.0
    rv = np.empty(3)
    so3_log_flat(R, rv, 0)
    angle_depth = math.sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]) - prm[P_ROT_LIMIT]
    angle_depth = angle_depth if angle_depth > 0.0 else 0.0
    err = np.empty(6)
    _lock_error(x[X_POSITION:X_POSITION + 3], R, prm, err, np.empty(9))
    lock = 0.0
    for i in range(6):
        e = err[i] * prm[P_LOCK_MASK + i]
        lock += prm[P_LOCK_K + i] * (e * e)
    return (0.5 * prm[P_WALL_K] * (depth * depth) + 0.5 * prm[P_ROT_WALL_K] * (angle_depth * angle_depth)
            + 0.5 * lock)
