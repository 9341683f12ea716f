"""Per-axis saturation of a master wrench at a device's limits (:class:`~hsc.devices.profiles.DeviceProfile`).

A wrench is ``[force (3,) [N], torque (3,) [N m]]`` in the device's workspace frame M; each force
axis is clamped to ``+-max_force`` and each torque axis to ``+-max_torque`` (a device without
torque, ``max_torque = 0``, renders none). Clamping per axis (not by norm) is what the devices'
own servo loops do. The controller clamps its cue at :func:`wrench_caps`; every backend clamps what
it is asked to render with :func:`saturate_wrench` or, on its per-tick write path,
:func:`clipped_wrench`.

A per-axis cap lets the force's norm reach sqrt(3) x max_force (20.8 N for a 12 N device). A
device rated for ``max_force`` in any direction (the Force Dimension devices) also has
:func:`rated_wrench`: the per-axis clamp, then the force scaled down (direction kept) to a norm of
at most ``max_force`` and the torque to at most ``max_torque``. The Force Dimension backend applies
it to what it is asked to render, i.e. after the energy tank, and its native servo applies the
same total caps again before every send.
"""

from __future__ import annotations

import numpy as np

from hsc.devices.profiles import DeviceProfile
from hsc.errors import InvalidConfiguration
from hsc.validation import finite_vector

__all__ = ["clipped_wrench", "rated_wrench", "saturate_wrench", "wrench_caps"]


def wrench_caps(profile: DeviceProfile) -> np.ndarray:
    """The per-axis limits (6,) of a device: max_force x3 [N], max_torque x3 [N m]."""
    return np.array([profile.max_force] * 3 + [profile.max_torque] * 3)


def saturate_wrench(f: np.ndarray, profile: DeviceProfile) -> np.ndarray:
    """Per-axis clamp of a wrench (6,): force to +-max_force [N], torque to +-max_torque [N m].

    Infinite entries clamp to the cap; NaN raises InvalidConfiguration.
    """
    try:
        f = np.array(f, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidConfiguration(f"wrench must be 6 numbers: {exc}") from exc
    if f.shape != (6,) or np.any(np.isnan(f)):
        raise InvalidConfiguration(f"wrench must be 6 numbers without NaN, got {f!r}")
    upper = wrench_caps(profile)
    return np.clip(f, -upper, upper)


def clipped_wrench(wrench: object, max_force: float, max_torque: float, what: str = "master wrench") -> np.ndarray:
    """A finite (6,) wrench [N, N m] clamped per axis at +-max_force and +-max_torque, as
    :func:`saturate_wrench` but refusing infinite entries too (a command to render, not a bound);
    InvalidConfiguration for NaN, inf or a wrong shape. Plain floats: this runs on every write."""
    f = finite_vector(wrench, 6, what).tolist()
    return np.array([min(max(x, -max_force), max_force) for x in f[:3]]
                    + [min(max(x, -max_torque), max_torque) for x in f[3:]])


def rated_wrench(wrench: object, profile: DeviceProfile, what: str = "master wrench") -> np.ndarray:
    """A finite (6,) wrench [N, N m] within a device's rating: clamped per axis (:func:`clipped_wrench`),
    then the force scaled (direction kept) to a norm of at most ``max_force`` and the torque to at
    most ``max_torque`` (a device without torque renders none). InvalidConfiguration for NaN, inf or a
    wrong shape."""
    w = clipped_wrench(wrench, profile.max_force, profile.max_torque, what)
    for part, cap in ((w[:3], profile.max_force), (w[3:], profile.max_torque)):
        norm = float(np.sqrt(part @ part))
        if norm > cap:
            part *= cap / norm  # a view: scales w in place
    return w
