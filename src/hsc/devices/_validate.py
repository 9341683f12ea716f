"""Device-side input checks shared by the backends (the general ones are in :mod:`hsc.validation`)."""

from __future__ import annotations

import numpy as np

from hsc.errors import InvalidConfiguration


def axis_mask(value: object, what: str = "axis lock mask") -> np.ndarray:
    """A (6,) boolean mask of twist components [vx vy vz wx wy wz]."""
    mask = np.array(value, dtype=bool)
    if mask.shape != (6,):
        raise InvalidConfiguration(f"{what} must be 6 booleans (vx vy vz wx wy wz), got {value!r}")
    return mask
