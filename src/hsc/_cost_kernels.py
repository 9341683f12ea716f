"""Compiled cost terms of H (hsc.costs documents the maths, eqs 3-6, and validates the inputs).

One evaluation of H is a few thousand tiny operations (sphere pairs, an SVD per arm, the
per-sphere Jacobian products), where interpreter overhead, not arithmetic, would dominate;
each term has its kernel here, and :func:`constraint_cost` runs a planned list of them in one
call. The term kinds of a plan (the ``KIND_*`` codes) are declared here once; hsc.costs maps
its term classes onto them (hsc.costs.FUSED_KINDS).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hsc._environment_kernels import box_signed_distance_xyz
from hsc._linalg_kernels import svd

_jit = njit(cache=True, nogil=True)

# the term kinds of a plan row (constraint_cost's ``plan[:, 0]``)
KIND_JOINT_LIMITS = 0  # h_J, eq 3
KIND_SINGULARITY = 1  # h_S, eq 4
KIND_COLLISION = 2  # h_C, eq 5 (A-B pairs)
KIND_ENVIRONMENT = 3  # h_E
KIND_SELF_COLLISION = 4  # eq 5's form within one arm


@_jit
def barrier_scalar(x, rho, alpha, beta, floor):
    """Value and slope of rho e^{-alpha x} x^{-beta}, tangent line below ``floor``."""
    xe = x if x > floor else floor
    inv = 1.0 / xe
    if beta == 1.0:  # the common case; a pow costs more than the rest together
        f = rho * np.exp(-alpha * xe) * inv
    else:
        f = rho * np.exp(-alpha * xe - beta * np.log(xe))
    df = -f * (alpha + beta * inv)
    if x < floor:
        f += df * (x - floor)
    return f, df


@_jit
def barrier_array(x, rho, alpha, beta, floor):
    f = np.empty_like(x)
    df = np.empty_like(x)
    for i in range(x.size):
        f[i], df[i] = barrier_scalar(x[i], rho, alpha, beta, floor)
    return f, df


@_jit
def joint_limits(q, q_min, q_max, scale, rho, alpha, beta, floor):
    """Eq 3 summed over joints; margins scaled by ``scale`` (1/range when normalised). A joint
    without position limits (q_min = -inf, q_max = +inf: a continuous joint) has no term."""
    n = q.size
    grad = np.zeros(n)
    value = 0.0
    margin = np.inf
    for i in range(n):
        if q_max[i] - q_min[i] == np.inf:
            continue
        up = (q_max[i] - q[i]) * scale[i]
        lo = (q[i] - q_min[i]) * scale[i]
        fu, dfu = barrier_scalar(up, rho, alpha, beta, floor)
        fl, dfl = barrier_scalar(lo, rho, alpha, beta, floor)
        value += fu + fl
        grad[i] = (dfl - dfu) * scale[i]
        margin = min(margin, up, lo)
    return value, grad, margin


@_jit
def manipulability(J, dJ, gamma):
    """w = prod(singular values of diag(gamma) J) and dw/dq from dJ[k] = dJ/dq_k."""
    rows, n = J.shape
    A = np.empty((rows, n))
    for a in range(rows):
        for b in range(n):
            A[a, b] = gamma[a] * J[a, b]
    U, s, Vt = svd(A)
    m = s.size
    w = 1.0
    for i in range(m):
        w *= s[i]
    # M = diag(gamma) U diag(c) V^T with c_i the product of the other singular values
    M = np.zeros((rows, n))
    for i in range(m):
        c = 1.0
        for j in range(m):
            if j != i:
                c *= s[j]
        for a in range(rows):
            ua = U[a, i] * c * gamma[a]
            for b in range(n):
                M[a, b] += ua * Vt[i, b]
    grad = np.zeros(n)
    for k in range(n):
        acc = 0.0
        for a in range(rows):
            for b in range(n):
                acc += dJ[k, a, b] * M[a, b]
        grad[k] = acc
    return w, grad


@_jit
def _accumulate_jt(F, Js, out):
    """out += sum_s Js[s]^T F[s] for Js (S, 3, n), F (S, 3)."""
    S, _, n = Js.shape
    for s in range(S):
        f0, f1, f2 = F[s, 0], F[s, 1], F[s, 2]
        if f0 == 0.0 and f1 == 0.0 and f2 == 0.0:
            continue
        for k in range(n):
            out[k] += Js[s, 0, k] * f0 + Js[s, 1, k] * f1 + Js[s, 2, k] * f2


@_jit
def sphere_pairs(A, ra, JA, B, rb, JB, rho, alpha, beta, floor, with_b=True):
    """Eq 5 over all pairs (A_i, B_j): value, dH/dq_A, dH/dq_B, smallest d_ij.

    ``with_b`` False skips B's forces (dH/dq_B is then zeros): what the difference steps of
    grad_qA H with B fixed need; dH/dq_A is the same to the last bit.

    Per sphere A_i, three passes over B: differences and distances (branch-free, so the
    compiler vectorises the square roots), the barrier (a scalar exp each), then the forces.
    B and its forces are held per coordinate (structure of arrays) for the vector loads. The
    arithmetic and the summation order are those of one fused loop over (i, j).
    """
    Sa, Sb = A.shape[0], B.shape[0]
    Bx, By, Bz = np.empty(Sb), np.empty(Sb), np.empty(Sb)
    for j in range(Sb):
        Bx[j], By[j], Bz[j] = B[j, 0], B[j, 1], B[j, 2]
    FA = np.empty((Sa, 3))
    FBx, FBy, FBz = np.zeros(Sb), np.zeros(Sb), np.zeros(Sb)
    DX, DY, DZ = np.empty(Sb), np.empty(Sb), np.empty(Sb)
    dist, d, slope, scale = np.empty(Sb), np.empty(Sb), np.empty(Sb), np.empty(Sb)
    value = 0.0
    margin = np.inf
    for i in range(Sa):
        ax, ay, az, rai = A[i, 0], A[i, 1], A[i, 2], ra[i]
        for j in range(Sb):
            dx, dy, dz = ax - Bx[j], ay - By[j], az - Bz[j]
            DX[j], DY[j], DZ[j] = dx, dy, dz
            dist[j] = np.sqrt(dx * dx + dy * dy + dz * dz)
            d[j] = dist[j] - rai - rb[j]
        for j in range(Sb):
            f, slope[j] = barrier_scalar(d[j], rho, alpha, beta, floor)
            value += f
            margin = min(margin, d[j])
        fx = fy = fz = 0.0
        for j in range(Sb):
            g = slope[j] / dist[j] if dist[j] > 1e-12 else 0.0  # coincident centres: no direction
            scale[j] = g
            fx += g * DX[j]
            fy += g * DY[j]
            fz += g * DZ[j]
        FA[i, 0], FA[i, 1], FA[i, 2] = fx, fy, fz
        if with_b:  # a separate pass: a branch in the loop above would stop its vectorisation
            for j in range(Sb):
                g = scale[j]
                FBx[j] -= g * DX[j]
                FBy[j] -= g * DY[j]
                FBz[j] -= g * DZ[j]
    grad_a = np.zeros(JA.shape[2])
    grad_b = np.zeros(JB.shape[2])
    _accumulate_jt(FA, JA, grad_a)
    if with_b:
        FB = np.empty((Sb, 3))
        for j in range(Sb):
            FB[j, 0], FB[j, 1], FB[j, 2] = FBx[j], FBy[j], FBz[j]
        _accumulate_jt(FB, JB, grad_b)
    return value, grad_a, grad_b, margin


@_jit
def listed_pairs(C, r, J, first, second, rho, alpha, beta, floor):
    """Eq 5's form over listed pairs (first[p], second[p]) of one arm's spheres."""
    F = np.zeros((C.shape[0], 3))
    value = 0.0
    margin = np.inf
    for p in range(first.size):
        i, j = first[p], second[p]
        dx = C[i, 0] - C[j, 0]
        dy = C[i, 1] - C[j, 1]
        dz = C[i, 2] - C[j, 2]
        dist = np.sqrt(dx * dx + dy * dy + dz * dz)
        d = dist - r[i] - r[j]
        f, df = barrier_scalar(d, rho, alpha, beta, floor)
        value += f
        margin = min(margin, d)
        if dist > 1e-12:
            g = df / dist
            F[i, 0] += g * dx
            F[i, 1] += g * dy
            F[i, 2] += g * dz
            F[j, 0] -= g * dx
            F[j, 1] -= g * dy
            F[j, 2] -= g * dz
    grad = np.zeros(J.shape[2])
    _accumulate_jt(F, J, grad)
    return value, grad, margin


@_jit
def environment(C, r, use, J, plane_points, plane_normals, box_centres, box_halves, box_rotations,
                rho, alpha, beta, floor):
    """Eq 5's form between the used spheres and every plane and box."""
    S = C.shape[0]
    F = np.zeros((S, 3))
    value = 0.0
    margin = np.inf
    for s in range(S):
        if not use[s]:
            continue
        px, py, pz = C[s, 0], C[s, 1], C[s, 2]
        fx = fy = fz = 0.0
        for o in range(plane_points.shape[0]):
            n0, n1, n2 = plane_normals[o, 0], plane_normals[o, 1], plane_normals[o, 2]
            sd = (px - plane_points[o, 0]) * n0 + (py - plane_points[o, 1]) * n1 + (pz - plane_points[o, 2]) * n2
            d = sd - r[s]
            f, df = barrier_scalar(d, rho, alpha, beta, floor)
            value += f
            margin = min(margin, d)
            fx += df * n0
            fy += df * n1
            fz += df * n2
        for o in range(box_centres.shape[0]):
            sd, gx, gy, gz = box_signed_distance_xyz(px, py, pz, box_centres[o], box_halves[o], box_rotations[o])
            d = sd - r[s]
            f, df = barrier_scalar(d, rho, alpha, beta, floor)
            value += f
            margin = min(margin, d)
            fx += df * gx
            fy += df * gy
            fz += df * gz
        F[s, 0], F[s, 1], F[s, 2] = fx, fy, fz
    grad = np.zeros(J.shape[2])
    _accumulate_jt(F, J, grad)
    return value, grad, margin


@_jit
def _add(out, g):
    for k in range(out.size):
        out[k] += g[k]


@_jit
def constraint_cost(snap_a, snap_b, data_a, data_b, obstacles, plan, shapes, a_only=False):
    """H (eq 6, extended by h_E and optional self-collision) in one call: the built-in terms listed
    in ``plan``, each by its own kernel, in the plan's order and summed in that order (so the result
    equals summing the terms' ``evaluate`` one by one, to the last bit).

    ``snap_*``: (q, J_tool, dJ_tool_dq, sphere_centres, sphere_jacobians) of one arm's snapshot;
    ``data_*``: (sphere radii (S,), limits (3, n) = q_min, q_max, joint scale, gamma (6,),
    environment mask (S,), self-collision pairs (2, P)) of one arm; ``obstacles``: (plane points,
    plane normals, box centres, box half extents, box rotations); ``plan`` (T, 2): term kind
    (the ``KIND_*`` codes above) and side (0 A, 1 B);
    ``shapes`` (T, 4): each planned term's barrier (rho, alpha, beta, floor).
    Returns H, dH/dq_a, dH/dq_b and per-term values, margins and violation flags (plan order).

    ``a_only`` True computes dH/dq_a alone, equal to the full call's to the last bit (its sums
    run in the same order): B's own terms are skipped and h_C leaves out B's forces. H, dH/dq_b
    and the per-term results are then NaN (zeros for dH/dq_b), not to be used.
    """
    n_terms = plan.shape[0]
    values = np.empty(n_terms)
    margins = np.empty(n_terms)
    violated = np.empty(n_terms, dtype=np.bool_)
    grad_a = np.zeros(snap_a[0].size)
    grad_b = np.zeros(snap_b[0].size)
    planes, normals, box_c, box_h, box_r = obstacles
    for t in range(n_terms):
        kind, side = plan[t, 0], plan[t, 1]
        if a_only and side == 1:  # h_C sits on side 0: only B's own terms are skipped
            values[t], margins[t], violated[t] = np.nan, np.nan, False
            continue
        sh = shapes[t]
        q, J, dJ, C, SJ = snap_a if side == 0 else snap_b
        r, lim, gamma, use, pairs = data_a if side == 0 else data_b
        grad = grad_a if side == 0 else grad_b
        if kind == KIND_JOINT_LIMITS:
            v, g, m = joint_limits(q, lim[0], lim[1], lim[2], sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad, g)
        elif kind == KIND_SINGULARITY:
            w, dw = manipulability(J, dJ, gamma)
            f, df = barrier_scalar(w, sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = f, w, w <= sh[3]
            _add(grad, df * dw)
        elif kind == KIND_COLLISION:
            v, ga, gb, m = sphere_pairs(snap_a[3], data_a[0], snap_a[4], snap_b[3], data_b[0], snap_b[4],
                                        sh[0], sh[1], sh[2], sh[3], not a_only)
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad_a, ga)
            _add(grad_b, gb)
        elif kind == KIND_ENVIRONMENT:
            v, g, m = environment(C, r, use, SJ, planes, normals, box_c, box_h, box_r, sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad, g)
        else:  # KIND_SELF_COLLISION
            v, g, m = listed_pairs(C, r, SJ, pairs[0], pairs[1], sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad, g)
    total = 0.0
    for k in range(n_terms):
        total += values[k]
    if a_only:
        total = np.nan
    return total, grad_a, grad_b, values, margins, violated


@_jit
def grad_a(snap_a, snap_b, data_a, data_b, obstacles, plan, shapes):
    """dH/dq_a of :func:`constraint_cost` with ``a_only``, alone (one array to box, not six results)."""
    return constraint_cost(snap_a, snap_b, data_a, data_b, obstacles, plan, shapes, True)[1]


@_jit
def grad_a_many(snaps_a, snap_b, data_a, data_b, obstacles, plan, shapes):
    """dH/dq_a (m, n_a) of :func:`constraint_cost` with ``a_only`` at m snapshots of arm A, stacked
    (q, J_tool, dJ_tool_dq, sphere_centres, sphere_jacobians along a first axis), B's fixed."""
    Q, J, dJ, C, SJ = snaps_a
    m, n = Q.shape
    out = np.empty((m, n))
    for k in range(m):
        out[k] = grad_a((Q[k], J[k], dJ[k], C[k], SJ[k]), snap_b, data_a, data_b, obstacles, plan, shapes)
    return out
