"""Compiled inner loops of the kinematics post-processing, of the cost terms and of the control laws.

Pure functions on arrays, compiled with Numba (cached on disk after the first run). They exist
because a tick's cost evaluation is a few thousand tiny operations, where interpreter overhead,
not arithmetic, would dominate; the public classes and functions in hsc.arm, hsc.costs,
hsc.control and hsc.vision call them and document the maths (with the paper's equation numbers).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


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
def _jacobi_svd_tall(A):
    """Thin SVD of A (m, n), m >= n, by one-sided (Hestenes) Jacobi rotations: U (m, n),
    s (n,) descending, Vt (n, n).

    Rotations orthogonalise the columns of A until every pair is orthogonal to relative
    precision, so even tiny singular values and their vectors come out accurate (no
    bidiagonal shift strategy); a column that is exactly zero gets a left vector completing
    the orthonormal basis. For the 6x6 and 6x2 matrices of a tick this costs a fraction of
    the general LAPACK route (workspace query, copies, divide and conquer).
    """
    m, n = A.shape
    B = np.empty((n, m))  # B[i] = column i of A, rotated in place
    for i in range(n):
        for k in range(m):
            B[i, k] = A[k, i]
    W = np.zeros((n, n))  # W[i] = column i of V
    for i in range(n):
        W[i, i] = 1.0
    tol = 1e-15
    for _sweep in range(80):
        rotated = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                a = 0.0
                b = 0.0
                g = 0.0
                for k in range(m):
                    a += B[i, k] * B[i, k]
                    b += B[j, k] * B[j, k]
                    g += B[i, k] * B[j, k]
                if g == 0.0 or abs(g) <= tol * np.sqrt(a) * np.sqrt(b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = 1.0 / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                if zeta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = c * t
                for k in range(m):
                    bi, bj = B[i, k], B[j, k]
                    B[i, k] = c * bi - s * bj
                    B[j, k] = s * bi + c * bj
                for k in range(n):
                    wi, wj = W[i, k], W[j, k]
                    W[i, k] = c * wi - s * wj
                    W[j, k] = s * wi + c * wj
        if not rotated:
            break
    norms = np.empty(n)
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += B[i, k] * B[i, k]
        norms[i] = np.sqrt(acc)
    order = np.argsort(-norms, kind="mergesort")
    U = np.zeros((m, n))
    s = np.empty(n)
    Vt = np.empty((n, n))
    for r in range(n):
        i = order[r]
        s[r] = norms[i]
        for k in range(n):
            Vt[r, k] = W[i, k]
        if norms[i] > 0.0:
            for k in range(m):
                U[k, r] = B[i, k] / norms[i]
    for r in range(n):  # exactly zero columns: complete the orthonormal set (Gram-Schmidt, twice)
        if s[r] > 0.0:
            continue
        best = 0.0
        for e in range(m):
            v = np.zeros(m)
            v[e] = 1.0
            for _rep in range(2):
                for c2 in range(n):
                    if c2 == r or (s[c2] == 0.0 and c2 > r):
                        continue
                    dot = 0.0
                    for k in range(m):
                        dot += U[k, c2] * v[k]
                    for k in range(m):
                        v[k] -= dot * U[k, c2]
            nv = np.sqrt(np.sum(v * v))
            if nv > best:
                best = nv
                for k in range(m):
                    U[k, r] = v[k] / nv
    return U, s, Vt


@_jit
def svd(A):
    """Thin SVD (U, s, Vt) of a small matrix, as np.linalg.svd(A, full_matrices=False) (singular
    vectors up to sign), by one-sided Jacobi (see _jacobi_svd_tall)."""
    m, n = A.shape
    if m >= n:
        return _jacobi_svd_tall(A)
    U, s, Vt = _jacobi_svd_tall(A.T.copy())  # A^T = U S V^T  =>  A = V S U^T
    return Vt.T.copy(), s, U.T.copy()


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
def sphere_pairs(A, ra, JA, B, rb, JB, rho, alpha, beta, floor):
    """Eq 5 over all pairs (A_i, B_j): value, dH/dq_A, dH/dq_B, smallest d_ij.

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
    dist, d, slope = np.empty(Sb), np.empty(Sb), np.empty(Sb)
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
            gx, gy, gz = g * DX[j], g * DY[j], g * DZ[j]
            fx += gx
            fy += gy
            fz += gz
            FBx[j] -= gx
            FBy[j] -= gy
            FBz[j] -= gz
        FA[i, 0], FA[i, 1], FA[i, 2] = fx, fy, fz
    FB = np.empty((Sb, 3))
    for j in range(Sb):
        FB[j, 0], FB[j, 1], FB[j, 2] = FBx[j], FBy[j], FBz[j]
    grad_a = np.zeros(JA.shape[2])
    grad_b = np.zeros(JB.shape[2])
    _accumulate_jt(FA, JA, grad_a)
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
def _box_sd(px, py, pz, centre, half, R):
    """Signed distance of point (px, py, pz) to a box and its world gradient, as scalars
    (no temporary arrays: h_E calls this once per sphere and box)."""
    cx, cy, cz = px - centre[0], py - centre[1], pz - centre[2]
    l0 = cx * R[0, 0] + cy * R[1, 0] + cz * R[2, 0]
    l1 = cx * R[0, 1] + cy * R[1, 1] + cz * R[2, 1]
    l2 = cx * R[0, 2] + cy * R[1, 2] + cz * R[2, 2]
    s0 = 1.0 if l0 >= 0.0 else -1.0
    s1 = 1.0 if l1 >= 0.0 else -1.0
    s2 = 1.0 if l2 >= 0.0 else -1.0
    e0, e1, e2 = abs(l0) - half[0], abs(l1) - half[1], abs(l2) - half[2]
    out2 = 0.0
    if e0 > 0.0:
        out2 += e0 * e0
    if e1 > 0.0:
        out2 += e1 * e1
    if e2 > 0.0:
        out2 += e2 * e2
    g0 = g1 = g2 = 0.0
    if out2 > 0.0:
        d = np.sqrt(out2)
        if e0 > 0.0:
            g0 = s0 * e0 / d
        if e1 > 0.0:
            g1 = s1 * e1 / d
        if e2 > 0.0:
            g2 = s2 * e2 / d
    else:  # inside: nearest face (ties broken by axis order)
        best, d = 0, e0
        if e1 > d:
            best, d = 1, e1
        if e2 > d:
            best, d = 2, e2
        if best == 0:
            g0 = s0
        elif best == 1:
            g1 = s1
        else:
            g2 = s2
    gx = R[0, 0] * g0 + R[0, 1] * g1 + R[0, 2] * g2
    gy = R[1, 0] * g0 + R[1, 1] * g1 + R[1, 2] * g2
    gz = R[2, 0] * g0 + R[2, 1] * g1 + R[2, 2] * g2
    return d, gx, gy, gz


@_jit
def box_signed_distance(p, centre, half, R):
    """Signed distance of point p to a box and its gradient (world frame)."""
    d, gx, gy, gz = _box_sd(p[0], p[1], p[2], centre, half, R)
    g = np.empty(3)
    g[0], g[1], g[2] = gx, gy, gz
    return d, g


@_jit
def box_distances(points, centre, half, R):
    """Signed distances (S,) of points (S, 3) to a box, and gradients (S, 3)."""
    S = points.shape[0]
    d = np.empty(S)
    g = np.empty((S, 3))
    for s in range(S):
        d[s], g[s] = box_signed_distance(points[s], centre, half, R)
    return d, g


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
            sd, gx, gy, gz = _box_sd(px, py, pz, box_centres[o], box_halves[o], box_rotations[o])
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
def tool_and_spheres(J_spatial, hessian_raw, p, tool_cols, joint_poses, sphere_joint, sphere_local,
                     sphere_cols):
    """From Pinocchio's WORLD-convention Jacobian (6, n) and the tool joint's raw kinematic
    Hessian buffer, build the tool-point Jacobian J_tool (6, n), its derivative (n, 6, n), the
    sphere centres (S, 3) and their Jacobians (S, 3, n), all in world axes.

    Spatial columns xi_j = (v_j, w_j) give point velocities v_j + w_j x c. Hessian buffer order
    is (k, column, row) (see hsc.arm). Columns at and beyond ``tool_cols`` / ``sphere_cols[s]``
    do not move the point and are zero.
    """
    n = J_spatial.shape[1]
    H = hessian_raw.reshape((n, n, 6))  # [k, col, row] = d J_spatial[row, col] / dq_k
    J_tool = np.zeros((6, n))
    for j in range(tool_cols):
        wx, wy, wz = J_spatial[3, j], J_spatial[4, j], J_spatial[5, j]
        J_tool[0, j] = J_spatial[0, j] + wy * p[2] - wz * p[1]
        J_tool[1, j] = J_spatial[1, j] + wz * p[0] - wx * p[2]
        J_tool[2, j] = J_spatial[2, j] + wx * p[1] - wy * p[0]
        J_tool[3, j], J_tool[4, j], J_tool[5, j] = wx, wy, wz
    dJ = np.zeros((n, 6, n))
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
    S = sphere_local.shape[0]
    centres = np.empty((S, 3))
    SJ = np.zeros((S, 3, n))
    for s in range(S):
        T = joint_poses[sphere_joint[s]]
        lx, ly, lz = sphere_local[s, 0], sphere_local[s, 1], sphere_local[s, 2]
        cx = T[0, 0] * lx + T[0, 1] * ly + T[0, 2] * lz + T[0, 3]
        cy = T[1, 0] * lx + T[1, 1] * ly + T[1, 2] * lz + T[1, 3]
        cz = T[2, 0] * lx + T[2, 1] * ly + T[2, 2] * lz + T[2, 3]
        centres[s, 0], centres[s, 1], centres[s, 2] = cx, cy, cz
        for j in range(sphere_cols[s]):
            wx, wy, wz = J_spatial[3, j], J_spatial[4, j], J_spatial[5, j]
            SJ[s, 0, j] = J_spatial[0, j] + wy * cz - wz * cy
            SJ[s, 1, j] = J_spatial[1, j] + wz * cx - wx * cz
            SJ[s, 2, j] = J_spatial[2, j] + wx * cy - wy * cx
    return J_tool, dJ, centres, SJ


@_jit
def damped_pinv(M, threshold, lambda_max):
    """Damped pseudo-inverse (n, r) of M (r, n) and its smallest singular value.

    M^+ = V diag(s_i / (s_i^2 + l^2)) U^T with l^2 = lambda_max^2 (1 - (s_min / threshold)^2)
    when s_min < threshold, else l = 0 (the exact pseudo-inverse away from rank loss).
    """
    U, s, Vt = svd(M)
    r, n = M.shape
    s_min = s[s.size - 1]
    lam2 = 0.0
    if s_min < threshold:
        ratio = s_min / threshold
        lam2 = lambda_max * lambda_max * (1.0 - ratio * ratio)
    out = np.zeros((n, r))
    for i in range(s.size):
        den = s[i] * s[i] + lam2
        if den <= 0.0:
            continue
        f = s[i] / den
        for a in range(n):
            va = Vt[i, a] * f
            for b in range(r):
                out[a, b] += va * U[b, i]
    return out, s_min, lam2


@_jit
def _add(out, g):
    for k in range(out.size):
        out[k] += g[k]


@_jit
def constraint_cost(snap_a, snap_b, data_a, data_b, obstacles, plan, shapes):
    """H (eq 6, extended by h_E and optional self-collision) in one call: the built-in terms listed
    in ``plan``, each by its own kernel, in the plan's order and summed in that order (so the result
    equals summing the terms' ``evaluate`` one by one, to the last bit).

    ``snap_*``: (q, J_tool, dJ_tool_dq, sphere_centres, sphere_jacobians) of one arm's snapshot;
    ``data_*``: (sphere radii (S,), limits (3, n) = q_min, q_max, joint scale, gamma (6,),
    environment mask (S,), self-collision pairs (2, P)) of one arm; ``obstacles``: (plane points,
    plane normals, box centres, box half extents, box rotations); ``plan`` (T, 2): term kind
    (hsc.costs.FUSED_KINDS: 0 h_J, 1 h_S, 2 h_C, 3 h_E, 4 self-collision) and side (0 A, 1 B);
    ``shapes`` (T, 4): each planned term's barrier (rho, alpha, beta, floor).
    Returns H, dH/dq_a, dH/dq_b and per-term values, margins and violation flags (plan order).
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
        sh = shapes[t]
        q, J, dJ, C, SJ = snap_a if side == 0 else snap_b
        r, lim, gamma, use, pairs = data_a if side == 0 else data_b
        grad = grad_a if side == 0 else grad_b
        if kind == 0:
            v, g, m = joint_limits(q, lim[0], lim[1], lim[2], sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad, g)
        elif kind == 1:
            w, dw = manipulability(J, dJ, gamma)
            f, df = barrier_scalar(w, sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = f, w, w <= sh[3]
            _add(grad, df * dw)
        elif kind == 2:
            v, ga, gb, m = sphere_pairs(snap_a[3], data_a[0], snap_a[4], snap_b[3], data_b[0], snap_b[4],
                                        sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad_a, ga)
            _add(grad_b, gb)
        elif kind == 3:
            v, g, m = environment(C, r, use, SJ, planes, normals, box_c, box_h, box_r, sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad, g)
        else:
            v, g, m = listed_pairs(C, r, SJ, pairs[0], pairs[1], sh[0], sh[1], sh[2], sh[3])
            values[t], margins[t], violated[t] = v, m, m <= 0.0
            _add(grad, g)
    total = 0.0
    for k in range(n_terms):
        total += values[k]
    return total, grad_a, grad_b, values, margins, violated


# --- control laws (hsc.control) and the point feature (hsc.vision) --------------------------
# A control tick evaluates eqs 7-14 on 2x6 and 6x6 matrices; as NumPy calls each product costs
# about a microsecond of dispatch, so the laws run here in one call each. hsc.control and
# hsc.vision hold the documented public functions that call these.


@_jit
def to_frame(T, p):
    """R^T (p - t) (3,): a world point expressed in the frame T = [R t; 0 1]."""
    x, y, z = p[0] - T[0, 3], p[1] - T[1, 3], p[2] - T[2, 3]
    out = np.empty(3)
    for a in range(3):
        out[a] = T[0, a] * x + T[1, a] * y + T[2, a] * z
    return out


@_jit
def scale_to_limits(qdot, qdot_max):
    """qdot scaled by one factor so every |qdot_i| <= qdot_max_i, and whether it was scaled.

    A NaN or infinite entry gives zeros (scaled): a non-finite command never passes."""
    ratio = abs(qdot[0]) / qdot_max[0]
    for i in range(1, qdot.size):
        r = abs(qdot[i]) / qdot_max[i]
        if r > ratio or r != r:  # a NaN propagates, as in np.max
            ratio = r
    if ratio <= 1.0:
        return qdot, False
    if not ratio < np.inf:  # NaN or inf
        return np.zeros(qdot.size), True
    return qdot / ratio, True


@_jit
def point_interaction(x, y, Z):
    """L_s (2, 6) of a point feature (x, y) at depth Z, translation first (used in eq 7)."""
    inv_Z = 1.0 / Z
    L = np.empty((2, 6))
    L[0, 0], L[0, 1], L[0, 2], L[0, 3], L[0, 4], L[0, 5] = -inv_Z, 0.0, x * inv_Z, x * y, -(1.0 + x * x), y
    L[1, 0], L[1, 1], L[1, 2], L[1, 3], L[1, 4], L[1, 5] = 0.0, -inv_Z, y * inv_Z, 1.0 + y * y, -x * y, -x
    return L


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
def _rotate_twist(R, v):
    """blockdiag(R, R) v (6,)."""
    out = np.empty(6)
    for half in range(0, 6, 3):
        for a in range(3):
            out[half + a] = R[a, 0] * v[half] + R[a, 1] * v[half + 1] + R[a, 2] * v[half + 2]
    return out


@_jit
def operator_arm(mode, J, T_world_gripper, u_m, p_world_object, grad, qdot_max, R_world_master, k_A, k_A1, k_A2,
                 orbit_distance, threshold, lambda_max, p_desired, min_distance):
    """Arm A's law: eq 8 (mode 0), eq 13 (mode 1) or eq 11 (mode 2), in world axes at the TCP.

    Returns qdot (scaled), u, the damped inverse A of J, N in world axes (zeros unless eq 11
    ran), p, d and the flags damped, too close, scaled.
    """
    A, _s_min, lam2 = damped_pinv(J, threshold, lambda_max)
    n = J.shape[1]
    p, d = bearing(T_world_gripper, p_world_object, p_desired, min_distance)
    u_view = _rotate_twist(R_world_master, u_m)  # master twist in world axes
    u = np.zeros(6)
    N_world = np.zeros((6, 4))
    too_close = False
    if mode == 0:  # eq 8
        for a in range(6):
            u[a] = k_A * u_view[a]
    elif mode == 1:  # eq 13: operator translates (S), orientation descends H (Z J_A^-T grad H)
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
        s0, s1, s2, s3 = u_m[2], u_m[5], u_m[0], u_m[1]  # Lambda u_m
        u_g = np.empty(6)
        for a in range(6):
            u_g[a] = k_A1 * align[a] + k_A2 * (N[a, 0] * s0 + N[a, 1] * s1 + N[a, 2] * s2 + N[a, 3] * s3)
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


@_jit
def clamp(values, caps):
    """Per-entry clamp to [-caps, caps], and whether any entry changed (a NaN counts, and becomes 0)."""
    out = np.empty(values.size)
    changed = False
    for i in range(values.size):
        v = values[i]
        c = caps[i]
        out[i] = -c if v < -c else (c if v > c else (v if v == v else 0.0))
        if out[i] != v:
            changed = True
    return out, changed
