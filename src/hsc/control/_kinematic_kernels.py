"""Compiled helpers of the control laws: the damped inverse, velocity-limit scaling, a point in a
frame and a twist rotated (hsc.control.kinematic_utils and the laws wrap and document them).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hsc._linalg_kernels import svd

_jit = njit(cache=True, nogil=True)

# A control tick evaluates eqs 7-14 on 2x6 and 6x6 matrices; as NumPy calls each product costs
# about a microsecond of dispatch, so each law runs here in one call.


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
def rotate_twist(R, v):
    """blockdiag(R, R) v (6,)."""
    out = np.empty(6)
    for half in range(0, 6, 3):
        for a in range(3):
            out[half + a] = R[a, 0] * v[half] + R[a, 1] * v[half + 1] + R[a, 2] * v[half + 2]
    return out
