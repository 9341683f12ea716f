"""Compiled per-axis clamp of the force cue (hsc.control.guidance.saturated documents it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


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
