"""Compiled Hessian-vector products of H with respect to q_A: d^2 H / dq_A^2 times m directions, B fixed.

The controller needs the curvature of H along a few joint-space directions each tick: the columns
of the haptic channel's map G (the rendered stiffness of the cue, hsc.control.stiffness) and the far
phase's descent direction. Each product is the directional derivative D_g (grad_qA H) of the
gradient :func:`hsc._cost_kernels.constraint_cost` computes, term by term, from the same snapshot and
from the arm's spatial Jacobian, with no further kinematics:

- Spatial (world-origin) Jacobian columns S_j = (v_j, w_j) of a serial chain change with the joints
  before them only: dS_j/dq_l = ad(S_l) S_j for l < j (0 otherwise), ad the spatial cross product
  ad((a_v, a_w)) (b_v, b_w) = (a_w x b_v + a_v x b_w, a_w x b_w). Along a direction g,
  D_g S_j = ad(V_j) S_j with V_j = sum_{l<j} g_l S_l.
- A point c riding on the chain (a sphere centre, the tool point) has Jacobian columns
  J_j = v_j + w_j x c (up to its last moving joint), so D_g J_j = D_g v_j + D_g w_j x c + w_j x (J g).
- A sphere term f(d(c)) has gradient J^T f' grad_c d, and D_g of it is
  (D_g J)^T f' grad_c d + J^T (f'' grad_c d grad_c d^T + f' Hess_c d) J g
  (pairs: Hess_c |c - b| = (I - n n^T) / |c - b|; planes: 0; a box: the curvature of its distance
  outside an edge or a corner, 0 along a face and inside).
- Joint limits are separable: s_i^2 (f''(up_i) + f''(lo_i)) g_i.
- The singularity term f(w(J_tool)): f''(w) (grad w . g) grad w + f'(w) D_g grad w, with
  grad w_k = <dJ_k, M>, M = dw/dJ_tool, so D_g grad w_k = <D_g dJ_k, M> + <dJ_k, D_g M>: D_g dJ_k, the
  tool Jacobian's second derivative along g, follows from the same bracket rule applied twice, and
  D_g M from w = sqrt(det(A A^T)) (A = diag(gamma) J_tool, rows <= columns) or sqrt(det(A^T A)).

The barrier's second derivative is f'' = f ((alpha + beta / x)^2 + beta / x^2) above its floor and 0
on the tangent line below it. tests/test_hessian_kernels.py checks every term against central
differences of the gradient.

Skipped terms. With ``skip`` > 0 (the controller passes 1e-12 H), an A-B sphere pair whose barrier
value f(d) is below ``skip`` is left out without evaluating its exponential: beyond the distance
:func:`skip_distance` where f falls below it (f decreases with d above its floor). So is the singularity
term when f(w) is below it. A skipped pair's part of the product along g is at most
f (a |D_g J_s| + (a^2 + beta / d^2 + a / |c - b|) |J_s| |J_s g|), a = alpha + beta / d, f < skip: with
the paper's alpha = 60 and the arms' Jacobians (|J_s| < 2 m/rad) below 1e4 skip |g| per pair, under
1e-8 H |g| for the whole 49 x 34 pairs (tests/test_hessian_kernels.py measures it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hsc._cost_kernels import (
    KIND_COLLISION,
    KIND_ENVIRONMENT,
    KIND_JOINT_LIMITS,
    KIND_SINGULARITY,
    barrier_scalar,
    manipulability,
)
from hsc._manipulability_curvature_kernels import (
    _manipulability_direction,
    _manipulability_factors,
    _mm,
    _point_velocity,
    _tool_second_derivatives,
)

_jit = njit(cache=True, nogil=True)


@_jit
def barrier_curvature(x, rho, alpha, beta, floor):
    """(f, f', f'') of rho e^{-alpha x} x^{-beta} with its tangent line below ``floor`` (f'' = 0 there)."""
    f, df = barrier_scalar(x, rho, alpha, beta, floor)
    if x < floor:
        return f, df, 0.0
    inv = 1.0 / x
    a = alpha + beta * inv
    return f, df, f * (a * a + beta * inv * inv)


@_jit
def _chain_derivatives(S, V, cols):
    """D_g S_j (m, 6, n) for the directions g = V[:, k] (n, m), over the first ``cols`` columns."""
    n, m = V.shape
    DS = np.zeros((m, 6, n))
    for k in range(m):
        av0 = av1 = av2 = aw0 = aw1 = aw2 = 0.0  # V_j = sum_{l<j} g_l S_l, built up along the chain
        for j in range(cols):
            bv0, bv1, bv2 = S[0, j], S[1, j], S[2, j]
            bw0, bw1, bw2 = S[3, j], S[4, j], S[5, j]
            # ad(V_j) S_j = (a_w x b_v + a_v x b_w, a_w x b_w)
            DS[k, 0, j] = aw1 * bv2 - aw2 * bv1 + av1 * bw2 - av2 * bw1
            DS[k, 1, j] = aw2 * bv0 - aw0 * bv2 + av2 * bw0 - av0 * bw2
            DS[k, 2, j] = aw0 * bv1 - aw1 * bv0 + av0 * bw1 - av1 * bw0
            DS[k, 3, j] = aw1 * bw2 - aw2 * bw1
            DS[k, 4, j] = aw2 * bw0 - aw0 * bw2
            DS[k, 5, j] = aw0 * bw1 - aw1 * bw0
            g = V[j, k]
            av0 += g * bv0
            av1 += g * bv1
            av2 += g * bv2
            aw0 += g * bw0
            aw1 += g * bw1
            aw2 += g * bw2
    return DS


@_jit
def _sphere_derivatives(S, DS, C, SJ, cols, V):
    """Per direction k and sphere s: the centre's velocity (m, S, 3) and D_g of its Jacobian (m, S, 3, n)."""
    n, m = V.shape
    Sn = C.shape[0]
    vel = np.zeros((m, Sn, 3))
    DJ = np.zeros((m, Sn, 3, n))
    for k in range(m):
        for s in range(Sn):
            c0, c1, c2 = C[s, 0], C[s, 1], C[s, 2]
            d0, d1, d2 = _point_velocity(SJ[s], V, k, cols[s])
            vel[k, s, 0], vel[k, s, 1], vel[k, s, 2] = d0, d1, d2
            for j in range(cols[s]):
                w0, w1, w2 = S[3, j], S[4, j], S[5, j]
                e0, e1, e2 = DS[k, 3, j], DS[k, 4, j], DS[k, 5, j]
                # D v_j + D w_j x c + w_j x dc
                DJ[k, s, 0, j] = DS[k, 0, j] + e1 * c2 - e2 * c1 + w1 * d2 - w2 * d1
                DJ[k, s, 1, j] = DS[k, 1, j] + e2 * c0 - e0 * c2 + w2 * d0 - w0 * d2
                DJ[k, s, 2, j] = DS[k, 2, j] + e0 * c1 - e1 * c0 + w0 * d1 - w1 * d0
    return vel, DJ


@_jit
def _pair_curvature(F, dF, s, k_dirs, vel, x, y, z, df, d2f):
    """Adds a pair term's force on sphere s (F) and its directional derivatives (dF) for the relative
    position (x, y, z) = c_s - b; vel[k] the relative velocity along direction k."""
    dist = np.sqrt(x * x + y * y + z * z)
    if dist <= 1e-12:  # coincident centres: no direction (as the gradient)
        return
    n0, n1, n2 = x / dist, y / dist, z / dist
    F[s, 0] += df * n0
    F[s, 1] += df * n1
    F[s, 2] += df * n2
    tangent = df / dist
    for k in range(k_dirs):
        u0, u1, u2 = vel[k, 0], vel[k, 1], vel[k, 2]
        un = u0 * n0 + u1 * n1 + u2 * n2
        dF[k, s, 0] += d2f * un * n0 + tangent * (u0 - un * n0)
        dF[k, s, 1] += d2f * un * n1 + tangent * (u1 - un * n1)
        dF[k, s, 2] += d2f * un * n2 + tangent * (u2 - un * n2)


@_jit
def _box_curvature(px, py, pz, centre, half, R):
    """Signed distance, its world gradient (3,) and Hessian (3, 3) of a box at a point: outside an edge
    or a corner, (P - g g^T) / d in box axes (P selects the axes the point lies beyond); 0 along a
    face's normal direction and inside."""
    cx, cy, cz = px - centre[0], py - centre[1], pz - centre[2]
    loc = np.empty(3)
    for a in range(3):
        loc[a] = cx * R[0, a] + cy * R[1, a] + cz * R[2, a]
    e = np.empty(3)
    sg = np.empty(3)
    out2 = 0.0
    for a in range(3):
        sg[a] = 1.0 if loc[a] >= 0.0 else -1.0
        e[a] = abs(loc[a]) - half[a]
        if e[a] > 0.0:
            out2 += e[a] * e[a]
    gl = np.zeros(3)
    Hl = np.zeros((3, 3))
    if out2 > 0.0:
        d = np.sqrt(out2)
        for a in range(3):
            if e[a] > 0.0:
                gl[a] = sg[a] * e[a] / d
        for a in range(3):
            for b in range(3):
                if e[a] > 0.0 and e[b] > 0.0:
                    Hl[a, b] = ((1.0 if a == b else 0.0) - gl[a] * gl[b]) / d
    else:
        best, d = 0, e[0]
        if e[1] > d:
            best, d = 1, e[1]
        if e[2] > d:
            best, d = 2, e[2]
        gl[best] = sg[best]
    g = np.zeros(3)
    for a in range(3):
        for b in range(3):
            g[a] += R[a, b] * gl[b]
    H = _mm(_mm(R.copy(), Hl), R.T.copy())
    return d, g, H


@_jit
def skip_distance(skip, rho, alpha, beta, floor):
    """The distance beyond which the barrier rho e^{-alpha d} d^{-beta} is below ``skip`` (it decreases
    with d above its floor): the root of log f(d) = log skip by Newton steps from the floor, inf when
    ``skip`` is 0 (nothing skipped) and the floor when the barrier is below ``skip`` there already."""
    if not skip > 0.0:
        return np.inf
    target = np.log(skip)
    d = floor
    g = np.log(rho) - alpha * d - beta * np.log(d)
    if g <= target:
        return floor
    for _ in range(60):  # log f is convex and decreasing: Newton from the left converges monotonically
        slope = -alpha - beta / d
        step = (target - g) / slope
        d += step
        g = np.log(rho) - alpha * d - beta * np.log(d)
        if abs(step) <= 1e-12 * d:
            break
    return d


@_jit
def hessian_a_times(snap_a, snap_b, spatial_a, data_a, data_b, obstacles, plan, shapes, V, skip=0.0):
    """d^2 H / dq_A^2 V (n_a, m), arm B fixed, for the built-in terms of ``plan`` (the arguments of
    :func:`hsc._cost_kernels.constraint_cost`; ``spatial_a`` = (J_spatial (6, n), tool point (3,),
    tool columns, sphere columns (S,)) of arm A's snapshot). Terms on B's side do not depend on q_A.

    ``skip`` [J]: sphere pairs of h_C whose barrier value is below it, and an h_S below it, are left
    out (module docstring, "Skipped terms"); 0 keeps everything."""
    q, J_tool, dJ, C, SJ = snap_a
    S, p, tool_cols, sphere_cols = spatial_a
    n, m = V.shape
    out = np.zeros((n, m))
    DS = _chain_derivatives(S, V, S.shape[1])
    vel, DSJ = _sphere_derivatives(S, DS, C, SJ, sphere_cols, V)
    Sn = C.shape[0]
    F = np.zeros((Sn, 3))  # the sphere terms' gradient with respect to each centre of A
    K = np.zeros((Sn, 3, 3))  # and its Hessian (terms of one centre; the self pairs' cross terms go into dF)
    dF = np.zeros((m, Sn, 3))  # directional derivatives of F beyond K_s (J_s g)
    planes, normals, box_c, box_h, box_r = obstacles
    r_a = data_a[0]
    for t in range(plan.shape[0]):
        kind, side = plan[t, 0], plan[t, 1]
        if side != 0:
            continue
        rho, alpha, beta, floor = shapes[t, 0], shapes[t, 1], shapes[t, 2], shapes[t, 3]
        if kind == KIND_JOINT_LIMITS:
            lim = data_a[1]
            for i in range(n):
                if lim[1, i] - lim[0, i] == np.inf:
                    continue
                sc = lim[2, i]
                _, _, cu = barrier_curvature((lim[1, i] - q[i]) * sc, rho, alpha, beta, floor)
                _, _, cl = barrier_curvature((q[i] - lim[0, i]) * sc, rho, alpha, beta, floor)
                h = (cu + cl) * sc * sc
                for k in range(m):
                    out[i, k] += h * V[i, k]
        elif kind == KIND_SINGULARITY:
            gamma = data_a[2]
            w, gradw = manipulability(J_tool, dJ, gamma)
            f, df, d2f = barrier_curvature(w, rho, alpha, beta, floor)
            if f < skip:  # a negligible term (module docstring, "Skipped terms")
                continue
            A, w, MA, G, GA, regular = _manipulability_factors(J_tool, gamma)
            for k in range(m):
                along = 0.0
                for i in range(n):
                    along += gradw[i] * V[i, k]
                D2J = _tool_second_derivatives(S, DS, p, J_tool, dJ, tool_cols, V, k)
                DJg = np.zeros((6, n))
                for l in range(n):
                    g = V[l, k]
                    for a in range(6):
                        for b in range(n):
                            DJg[a, b] += dJ[l, a, b] * g
                dgradw = _manipulability_direction(dJ, gamma, D2J, DJg, A, w, MA, G, GA, regular)
                for i in range(n):
                    out[i, k] += d2f * along * gradw[i] + df * dgradw[i]
        elif kind == KIND_COLLISION:
            # per sphere of A: the pair sum's gradient F_s and Hessian K_s with respect to its centre,
            # K_s = sum_j (f''_j - f'_j / r_j) n_j n_j^T + (f'_j / r_j) I (r_j = |c_s - b_j|)
            B, r_b = snap_b[3], data_b[0]
            cut = skip_distance(skip, rho, alpha, beta, floor)
            Sb = B.shape[0]
            DX, DY, DZ, dist, dd = np.empty(Sb), np.empty(Sb), np.empty(Sb), np.empty(Sb), np.empty(Sb)
            for s in range(Sn):
                ax, ay, az, ras = C[s, 0], C[s, 1], C[s, 2], r_a[s]
                for j in range(Sb):  # branch-free: vectorised
                    x, y, z = ax - B[j, 0], ay - B[j, 1], az - B[j, 2]
                    DX[j], DY[j], DZ[j] = x, y, z
                    dist[j] = np.sqrt(x * x + y * y + z * z)
                    dd[j] = dist[j] - ras - r_b[j]
                fx = fy = fz = 0.0
                k00 = k01 = k02 = k11 = k12 = k22 = iso = 0.0
                for j in range(Sb):
                    if dd[j] > cut or dist[j] <= 1e-12:  # negligible, or coincident centres (no direction)
                        continue
                    _, df, d2f = barrier_curvature(dd[j], rho, alpha, beta, floor)
                    inv = 1.0 / dist[j]
                    t = df * inv
                    c = (d2f - t) * inv * inv
                    x, y, z = DX[j], DY[j], DZ[j]
                    fx += t * x
                    fy += t * y
                    fz += t * z
                    k00 += c * x * x
                    k01 += c * x * y
                    k02 += c * x * z
                    k11 += c * y * y
                    k12 += c * y * z
                    k22 += c * z * z
                    iso += t
                F[s, 0] += fx
                F[s, 1] += fy
                F[s, 2] += fz
                K[s, 0, 0] += k00 + iso
                K[s, 1, 1] += k11 + iso
                K[s, 2, 2] += k22 + iso
                K[s, 0, 1] += k01
                K[s, 1, 0] += k01
                K[s, 0, 2] += k02
                K[s, 2, 0] += k02
                K[s, 1, 2] += k12
                K[s, 2, 1] += k12
        elif kind == KIND_ENVIRONMENT:
            use = data_a[3]
            for s in range(Sn):
                if not use[s]:
                    continue
                px, py, pz = C[s, 0], C[s, 1], C[s, 2]
                for o in range(planes.shape[0]):
                    n0, n1, n2 = normals[o, 0], normals[o, 1], normals[o, 2]
                    sd = (px - planes[o, 0]) * n0 + (py - planes[o, 1]) * n1 + (pz - planes[o, 2]) * n2
                    _, df, d2f = barrier_curvature(sd - r_a[s], rho, alpha, beta, floor)
                    nn = (n0, n1, n2)
                    for a in range(3):
                        F[s, a] += df * nn[a]
                        for b in range(3):
                            K[s, a, b] += d2f * nn[a] * nn[b]
                for o in range(box_c.shape[0]):
                    sd, g, Hb = _box_curvature(px, py, pz, box_c[o], box_h[o], box_r[o])
                    _, df, d2f = barrier_curvature(sd - r_a[s], rho, alpha, beta, floor)
                    for a in range(3):
                        F[s, a] += df * g[a]
                        for b in range(3):
                            K[s, a, b] += d2f * g[a] * g[b] + df * Hb[a, b]
        else:  # KIND_SELF_COLLISION: both spheres of a pair move
            pairs = data_a[4]
            rel = np.empty((m, 3))
            for pp in range(pairs.shape[1]):
                i, j = pairs[0, pp], pairs[1, pp]
                x, y, z = C[i, 0] - C[j, 0], C[i, 1] - C[j, 1], C[i, 2] - C[j, 2]
                d = np.sqrt(x * x + y * y + z * z) - r_a[i] - r_a[j]
                _, df, d2f = barrier_curvature(d, rho, alpha, beta, floor)
                for k in range(m):
                    for a in range(3):
                        rel[k, a] = vel[k, i, a] - vel[k, j, a]
                Fi = np.zeros((1, 3))
                dFi = np.zeros((m, 1, 3))
                _pair_curvature(Fi, dFi, 0, m, rel, x, y, z, df, d2f)
                for a in range(3):
                    F[i, a] += Fi[0, a]
                    F[j, a] -= Fi[0, a]
                    for k in range(m):
                        dF[k, i, a] += dFi[k, 0, a]
                        dF[k, j, a] -= dFi[k, 0, a]
    # sum_s (D_g J_s)^T F_s + J_s^T D_g F_s, D_g F_s = K_s (J_s g) + dF_s
    for k in range(m):
        for s in range(Sn):
            f0, f1, f2 = F[s, 0], F[s, 1], F[s, 2]
            u0, u1, u2 = vel[k, s, 0], vel[k, s, 1], vel[k, s, 2]
            g0 = dF[k, s, 0] + K[s, 0, 0] * u0 + K[s, 0, 1] * u1 + K[s, 0, 2] * u2
            g1 = dF[k, s, 1] + K[s, 1, 0] * u0 + K[s, 1, 1] * u1 + K[s, 1, 2] * u2
            g2 = dF[k, s, 2] + K[s, 2, 0] * u0 + K[s, 2, 1] * u1 + K[s, 2, 2] * u2
            if f0 == 0.0 and f1 == 0.0 and f2 == 0.0 and g0 == 0.0 and g1 == 0.0 and g2 == 0.0:
                continue
            for i in range(sphere_cols[s]):
                out[i, k] += (DSJ[k, s, 0, i] * f0 + DSJ[k, s, 1, i] * f1 + DSJ[k, s, 2, i] * f2
                              + SJ[s, 0, i] * g0 + SJ[s, 1, i] * g1 + SJ[s, 2, i] * g2)
    return out
