"""The compiled interaction matrix of a point feature (hsc.vision.point_interaction_matrix
documents it; arm B's visual servo, hsc.control._autonomous_kernels, builds on it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


@_jit
def point_interaction(x, y, Z):
    """L_s (2, 6) of a point feature (x, y) at depth Z, translation first (used in eq 7)."""
    inv_Z = 1.0 / Z
    L = np.empty((2, 6))
    L[0, 0], L[0, 1], L[0, 2], L[0, 3], L[0, 4], L[0, 5] = -inv_Z, 0.0, x * inv_Z, x * y, -(1.0 + x * x), y
    L[1, 0], L[1, 1], L[1, 2], L[1, 3], L[1, 4], L[1, 5] = 0.0, -inv_Z, y * inv_Z, 1.0 + y * y, -x * y, -x
    return L
