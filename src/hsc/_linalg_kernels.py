"""The compiled thin SVD of small matrices, shared by the singularity term (hsc.costs) and the
damped inverses of the control laws (hsc.control.kinematic_utils).

One-sided Jacobi: for the 6x6 and 6x2 matrices of a tick it costs a fraction of the general
LAPACK route and keeps tiny singular values accurate (see _jacobi_svd_tall).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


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
