"""Compiled second derivatives of the singularity term for hsc._hessian_kernels: the tool Jacobian's
second derivative along a direction (the bracket rule applied twice) and the curvature of
w = sqrt(det(A A^T)) (hsc._hessian_kernels documents the maths), with the small helpers they share."""

from __future__ import annotations

import numpy as np
from numba import njit

from hsc._linalg_kernels import svd

_jit = njit(cache=True, nogil=True)


@_jit
def _point_velocity(J, V, k, cols):
    """J[:3, :cols] V[:cols, k]: a point's velocity along direction k."""
    x = y = z = 0.0
    for j in range(cols):
        g = V[j, k]
        x += J[0, j] * g
        y += J[1, j] * g
        z += J[2, j] * g
    return x, y, z


@_jit
def _tool_second_derivatives(S, DS, p, J_tool, dJ, cols, V, k):
    """D_g dJ_tool/dq_l (n, 6, n) for direction k: the bracket rule applied to the tool Jacobian's
    first derivatives (module docstring)."""
    n = S.shape[1]
    out = np.zeros((n, 6, n))
    dp0, dp1, dp2 = _point_velocity(J_tool, V, k, cols)  # D_g p
    for l in range(cols):
        # d p / dq_l = J_tool_v[:, l] and its D_g: D v_l + D w_l x p + w_l x D p
        wl0, wl1, wl2 = S[3, l], S[4, l], S[5, l]
        el0, el1, el2 = DS[k, 3, l], DS[k, 4, l], DS[k, 5, l]
        q0 = DS[k, 0, l] + el1 * p[2] - el2 * p[1] + wl1 * dp2 - wl2 * dp1
        q1 = DS[k, 1, l] + el2 * p[0] - el0 * p[2] + wl2 * dp0 - wl0 * dp2
        q2 = DS[k, 2, l] + el0 * p[1] - el1 * p[0] + wl0 * dp1 - wl1 * dp0
        pl0, pl1, pl2 = J_tool[0, l], J_tool[1, l], J_tool[2, l]
        for j in range(cols):
            wj0, wj1, wj2 = S[3, j], S[4, j], S[5, j]
            ej0, ej1, ej2 = DS[k, 3, j], DS[k, 4, j], DS[k, 5, j]
            # dS_j/dq_l = ad(S_l) S_j (l < j) and its D_g = ad(D S_l) S_j + ad(S_l) D S_j
            xw0 = xw1 = xw2 = 0.0  # the angular part of dS_j/dq_l (its linear part is not needed)
            yv0 = yv1 = yv2 = yw0 = yw1 = yw2 = 0.0  # D_g dS_j/dq_l
            if l < j:
                av0, av1, av2 = S[0, l], S[1, l], S[2, l]
                bv0, bv1, bv2 = S[0, j], S[1, j], S[2, j]
                xw0 = wl1 * wj2 - wl2 * wj1
                xw1 = wl2 * wj0 - wl0 * wj2
                xw2 = wl0 * wj1 - wl1 * wj0
                dv0, dv1, dv2 = DS[k, 0, l], DS[k, 1, l], DS[k, 2, l]
                fv0, fv1, fv2 = DS[k, 0, j], DS[k, 1, j], DS[k, 2, j]
                # ad(D S_l) S_j
                yv0 = el1 * bv2 - el2 * bv1 + dv1 * wj2 - dv2 * wj1
                yv1 = el2 * bv0 - el0 * bv2 + dv2 * wj0 - dv0 * wj2
                yv2 = el0 * bv1 - el1 * bv0 + dv0 * wj1 - dv1 * wj0
                yw0 = el1 * wj2 - el2 * wj1
                yw1 = el2 * wj0 - el0 * wj2
                yw2 = el0 * wj1 - el1 * wj0
                # + ad(S_l) D S_j
                yv0 += wl1 * fv2 - wl2 * fv1 + av1 * ej2 - av2 * ej1
                yv1 += wl2 * fv0 - wl0 * fv2 + av2 * ej0 - av0 * ej2
                yv2 += wl0 * fv1 - wl1 * fv0 + av0 * ej1 - av1 * ej0
                yw0 += wl1 * ej2 - wl2 * ej1
                yw1 += wl2 * ej0 - wl0 * ej2
                yw2 += wl0 * ej1 - wl1 * ej0
            # dJ_tool_j/dq_l = (x_v + x_w x p + w_j x dp_l, x_w); its D_g term by term
            out[l, 0, j] = (yv0 + yw1 * p[2] - yw2 * p[1] + xw1 * dp2 - xw2 * dp1
                            + ej1 * pl2 - ej2 * pl1 + wj1 * q2 - wj2 * q1)
            out[l, 1, j] = (yv1 + yw2 * p[0] - yw0 * p[2] + xw2 * dp0 - xw0 * dp2
                            + ej2 * pl0 - ej0 * pl2 + wj2 * q0 - wj0 * q2)
            out[l, 2, j] = (yv2 + yw0 * p[1] - yw1 * p[0] + xw0 * dp1 - xw1 * dp0
                            + ej0 * pl1 - ej1 * pl0 + wj0 * q1 - wj1 * q0)
            out[l, 3, j], out[l, 4, j], out[l, 5, j] = yw0, yw1, yw2
    return out


@_jit
def _mm(A, B):
    """A B of small matrices (no BLAS: the kernels here stay self-contained, like hsc._linalg_kernels)."""
    r, k = A.shape
    c = B.shape[1]
    out = np.zeros((r, c))
    for i in range(r):
        for t in range(k):
            a = A[i, t]
            if a == 0.0:
                continue
            for j in range(c):
                out[i, j] += a * B[t, j]
    return out


@_jit
def _manipulability_factors(J, gamma):
    """The direction-independent parts of :func:`_manipulability_direction`: A = diag(gamma) J, w,
    M_A = dw/dA (U diag(c) V^T, c_i the product of the other singular values, as
    hsc._cost_kernels.manipulability), and the inverse Gram matrix of A (P = (A A^T)^-1 when rows <= n,
    else Q = (A^T A)^-1) with ``regular`` False where A is rank-deficient (smallest singular value below
    1e-12 of the largest: w is not twice differentiable there)."""
    rows, n = J.shape
    A = np.empty((rows, n))
    for a in range(rows):
        for b in range(n):
            A[a, b] = gamma[a] * J[a, b]
    U, s, Vt = svd(A)
    r = s.size
    w = 1.0
    for i in range(r):
        w *= s[i]
    MA = np.zeros((rows, n))
    for i in range(r):
        c = 1.0
        for j in range(r):
            if j != i:
                c *= s[j]
        for a in range(rows):
            for b in range(n):
                MA[a, b] += U[a, i] * c * Vt[i, b]
    regular = s[r - 1] > 1e-12 * s[0]
    size = rows if rows <= n else n
    G = np.zeros((size, size))
    if regular:
        for i in range(r):
            inv2 = 1.0 / (s[i] * s[i])
            for a in range(size):
                for b in range(size):
                    if rows <= n:
                        G[a, b] += U[a, i] * inv2 * U[b, i]
                    else:
                        G[a, b] += Vt[i, a] * inv2 * Vt[i, b]
    GA = _mm(G, A) if rows <= n else _mm(A, G)
    return A, w, MA, G, GA, regular


@_jit
def _manipulability_direction(dJ, gamma, D2J, DJg, A, w, MA, G, GA, regular):
    """D_g grad w (n,) given D_g dJ_l (``D2J``, (n, 6, n)) and D_g J_tool (``DJg``, (6, n)), w the product
    of the singular values of A = diag(gamma) J: grad w_l = <dJ_l, M>, M = dw/dJ = diag(gamma) M_A, so
    D_g grad w_l = <D_g dJ_l, M> + <dJ_l, diag(gamma) D M_A[diag(gamma) D_g J]>. With rows <= n,
    M_A = w P A (P = (A A^T)^-1) and D M_A[E] = <M_A, E> P A + w (P E - P (E A^T + A E^T) P A); with
    rows > n, M_A = w A Q (Q = (A^T A)^-1) and D M_A[E] = <M_A, E> A Q + w (E Q - A Q (E^T A + A^T E) Q).
    Where A is rank-deficient the second part is left out (:func:`_manipulability_factors`)."""
    rows, n = A.shape
    DMA = np.zeros((rows, n))
    if regular:
        E = np.empty((rows, n))
        dw = 0.0
        for a in range(rows):
            for b in range(n):
                E[a, b] = gamma[a] * DJg[a, b]
                dw += MA[a, b] * E[a, b]
        if rows <= n:
            EAt = _mm(E, A.T.copy())
            DMA = dw * GA + w * (_mm(G, E) - _mm(_mm(G, EAt + EAt.T), GA))
        else:
            EtA = _mm(E.T.copy(), A)
            DMA = dw * GA + w * (_mm(E, G) - _mm(_mm(GA, EtA + EtA.T), G))
    out = np.zeros(n)
    for l in range(n):
        acc = 0.0
        for a in range(rows):
            for b in range(n):
                acc += gamma[a] * (D2J[l, a, b] * MA[a, b] + dJ[l, a, b] * DMA[a, b])
        out[l] = acc
    return out
