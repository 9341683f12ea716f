"""Compiled signed distances to the static obstacles of hsc.environment (the box's; a plane's is
one dot product, inlined where it is used). hsc.environment documents and validates; h_E
(hsc._cost_kernels.environment) calls the scalar form once per sphere and box.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


@_jit
def box_signed_distance_xyz(px, py, pz, centre, half, R):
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
    d, gx, gy, gz = box_signed_distance_xyz(p[0], p[1], p[2], centre, half, R)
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
