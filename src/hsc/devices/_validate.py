"""Device-side input checks shared by the backends (the general ones are in :mod:`hsc.validation`)."""

from __future__ import annotations

import numpy as np

from hsc.errors import InvalidConfiguration
from hsc.validation import finite_vector


def clipped_wrench(wrench: object, max_force: float, max_torque: float, what: str = "master wrench") -> np.ndarray:
    """A finite (6,) wrench [N, N m] clamped per axis at +-max_force and +-max_torque (the device's
    profile, as :func:`hsc.master.saturate_wrench`); InvalidConfiguration for NaN, inf or a wrong shape."""
    f = finite_vector(wrench, 6, what).tolist()
    out = [min(max(x, -max_force), max_force) for x in f[:3]] + [min(max(x, -max_torque), max_torque) for x in f[3:]]
    return np.array(out)


def axis_mask(value: object, what: str = "axis lock mask") -> np.ndarray:
    """A (6,) boolean mask of twist components [vx vy vz wx wy wz]."""
    mask = np.array(value, dtype=bool)
    if mask.shape != (6,):
        raise InvalidConfiguration(f"{what} must be 6 booleans (vx vy vz wx wy wz), got {value!r}")
    return mask
