"""The catalogue of haptic devices: the limits of each (:class:`DeviceProfile`), by name.

A profile is what the controller needs to know of a device (it saturates the cue at the
profile's ``max_force``/``max_torque``) and what every backend of :mod:`hsc.devices` declares; it
says nothing about how a device moves (the simulated handle of eq 2 is
:mod:`hsc.devices.master_dynamics`). Units: N, N m, m, rad, Hz.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass

from hsc.errors import InvalidParameter
from hsc.validation import require_nonnegative, require_positive, require_range

__all__ = ["DEFAULT_DEVICE", "DEVICE_PROFILES", "DeviceProfile", "device_profile"]


@dataclass(frozen=True)
class DeviceProfile:
    """Limits of one haptic device. The defaults are the Haption Virtuose 6D Desktop.

    No public datasheet of the Virtuose 6D Desktop was found: the 10 N / 1 N m caps are those
    an open ROS 2 stack applies to it. The 0.06 m workspace radius, the wall stiffness/damping
    and the rotation limit are this project's assumptions (a desktop-sized device), not
    measurements. The rotation limit and rotational walls of the other profiles are the same
    assumptions; CHAI3D declares none.
    """

    name: str = "virtuose6d-desktop"
    max_force: float = 10.0  # [N] per translational axis
    max_torque: float = 1.0  # [N m] per rotational axis; 0 = the device renders no torque
    workspace_radius: float = 0.06  # [m] translational workspace sphere around the centre
    rotation_limit: float = 0.6  # [rad] largest handle rotation from its centred orientation
    wall_stiffness: float = 2000.0  # [N/m]
    wall_damping: float = 10.0  # [N s/m]
    rotation_wall_stiffness: float = 5.0  # [N m/rad]
    rotation_wall_damping: float = 0.05  # [N m s/rad]
    rate_hz: float = 1000.0  # [Hz] device servo loop
    # the rotation vector [rad] of the wrist frame the device reports with its handle at rest (in the
    # device's own frame): the default R_wrist_zero of a backend that reads a wrist
    wrist_rest: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        owner = "DeviceProfile"
        if not (isinstance(self.name, str) and self.name.strip()):
            raise InvalidParameter(f"{owner}.name must be a non-empty string, got {self.name!r}")
        require_positive(owner, "max_force", self.max_force)
        require_nonnegative(owner, "max_torque", self.max_torque)
        require_positive(owner, "workspace_radius", self.workspace_radius)
        require_positive(owner, "rotation_limit", self.rotation_limit)
        # headroom below pi, where the rotation vector wraps and the wall normal would flip
        require_range(owner, "rotation_limit", self.rotation_limit, 0.0, 2.5)
        require_positive(owner, "wall_stiffness", self.wall_stiffness)
        require_nonnegative(owner, "wall_damping", self.wall_damping)
        require_positive(owner, "rotation_wall_stiffness", self.rotation_wall_stiffness)
        require_nonnegative(owner, "rotation_wall_damping", self.rotation_wall_damping)
        require_positive(owner, "rate_hz", self.rate_hz)
        rest = tuple(self.wrist_rest)
        if len(rest) != 3 or not all(isinstance(x, int | float) and math.isfinite(x) for x in rest) \
                or math.hypot(*rest) >= math.pi:
            raise InvalidParameter(f"{owner}.wrist_rest must be a rotation vector of 3 finite numbers [rad] with a "
                                   f"norm below pi, got {self.wrist_rest!r}")

    @property
    def renders_torque(self) -> bool:
        return self.max_torque > 0.0

    @property
    def dt(self) -> float:
        """Servo period [s]."""
        return 1.0 / self.rate_hz


# Force Dimension / 3D Systems rows: the rendering limits declared in CHAI3D's device classes
# (max force, max torque, stiffness, damping, workspace radius), not manufacturer datasheets.
# The omega.6 reports its wrist in an internal frame turned pi/4 about the device's y axis (the
# forcedimension-core bindings' documentation of the orientation getters); the sign of that turn
# was not checked on a device (docs/devices.md).
DEVICE_PROFILES: types.MappingProxyType[str, DeviceProfile] = types.MappingProxyType({
    "virtuose6d-desktop": DeviceProfile(),
    "omega.6": DeviceProfile("omega.6", 12.0, 0.0, 0.075, wall_stiffness=5000.0,
                             wall_damping=30.0, wrist_rest=(0.0, math.pi / 4, 0.0)),
    "sigma.7": DeviceProfile("sigma.7", 12.0, 0.2, 0.075, wall_stiffness=4000.0,
                             wall_damping=30.0),
    "lambda.7": DeviceProfile("lambda.7", 12.0, 0.2, 0.1125, wall_stiffness=8000.0,
                              wall_damping=30.0),
    "touch": DeviceProfile("touch", 3.3, 0.0, 0.075, wall_stiffness=400.0, wall_damping=4.0),
    "phantom-desktop": DeviceProfile("phantom-desktop", 7.9, 0.0, 0.10, wall_stiffness=1000.0,
                                     wall_damping=5.0),
})
DEFAULT_DEVICE = "virtuose6d-desktop"


def device_profile(name: str) -> DeviceProfile:
    """The registered profile ``name`` (case-insensitive); InvalidParameter lists valid names."""
    key = name.strip().lower() if isinstance(name, str) else name
    if key not in DEVICE_PROFILES:
        raise InvalidParameter(f"unknown haptic device {name!r}; valid: "
                               f"{', '.join(DEVICE_PROFILES)}")
    return DEVICE_PROFILES[key]
