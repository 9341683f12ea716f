"""Small-vector arithmetic of the operator package (per-tick Python, where NumPy's general routines
cost more than the arithmetic)."""

from __future__ import annotations

import math

import numpy as np


def norm(v: np.ndarray) -> float:
    """Euclidean norm of a small 1-D vector (np.linalg.norm costs more than the arithmetic here)."""
    return math.sqrt(float(v.dot(v)))  # ndarray.dot: the BLAS call of @ without the ufunc dispatch
