"""Virtual master handle -> master twist u_m: the rate-controlled joystick of ``hsc teleop``.

Pure computation (no browser, no thread). The page's 6-DoF gizmo is the operator's *hand*; the
simulated master device of eq 2 (:class:`hsc.devices.master_dynamics.MasterDevice`) is the *stick* it holds:

1. **Hand set-point.** The gizmo's displacement from its rest pose (scene metres and a rotation,
   world axes) is divided by :attr:`HandleMapping.station_scale` (the device workspace is drawn
   larger than it is) and clipped to the device's workspace sphere and rotation cone: that is
   the pose ``(p_set, r_set)`` in the device frame W where the hand wants the handle.
2. **Hand impedance.** The hand pulls the handle toward the set-point,
   ``f_h = K (p_set - p) - B v`` and ``tau_h = K_r log(R_set R^T) - B_r omega`` (world axes), and
   the device integrates eq 2, ``M_m u_dot + B_m u = f_m + f_h``, at its 1 kHz rate. With the
   page's "spring" option the cue ``f_m`` (eqs 15-17) acts on the handle too, so the handle
   settles about ``f_m / K`` away from the hand, as a real haptic handle held by a compliant hand.
3. **Rate map.** The handle's deflection from the workspace centre, as a fraction of the
   workspace radius (rotation: of the rotation limit), passes a radial dead zone and scales the
   largest speeds: ``u_m = [v_max * shape(p / r_ws), w_max * shape(r / r_max)]``. Components
   locked by the controller (``Command.locked_axes``) are zeroed, in the set-point and in u_m.

So holding the gizmo still at a displacement commands a constant master twist (a joystick),
and letting go (or a watchdog stop) returns the stick to the centre and u_m to zero. The
controller then maps u_m to the gripper exactly as a real master's twist (eq 8, 11 or 13).

Frames and units: W = world axes (``SharedController`` uses ``R_world_master = I``), metres,
radians, seconds, newtons. Rotations are 3-vectors (axis * angle) or unit quaternions
``(w, x, y, z)`` as the page sends them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DeviceProfile
from hsc.errors import InvalidConfiguration
from hsc.geometry import so3_exp, so3_log
from hsc.validation import finite_vector, require_positive, require_range

__all__ = ["HandleMapping", "HandlePose", "quaternion_to_matrix", "displacement_from_pose"]


class HandlePose(NamedTuple):
    """A pose in the device frame W: position (3,) [m] and rotation vector (3,) [rad]."""

    position: np.ndarray
    rotation: np.ndarray

    @staticmethod
    def zero() -> HandlePose:
        return HandlePose(np.zeros(3), np.zeros(3))


def quaternion_to_matrix(wxyz: object) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion ``(w, x, y, z)``; it is normalised first.

    Raises:
        InvalidConfiguration: not 4 finite numbers, or a norm below 1e-6 (no rotation).
    """
    q = finite_vector(wxyz, 4, "quaternion (w, x, y, z)")
    norm = float(np.linalg.norm(q))
    if norm < 1e-6:
        raise InvalidConfiguration(f"quaternion has norm {norm:.3g}; it describes no rotation")
    w, x, y, z = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` (w >= 0) of a rotation matrix (3, 3)."""
    r = so3_log(np.asarray(R, dtype=float))
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = r / angle
    return np.concatenate([[math.cos(0.5 * angle)], math.sin(0.5 * angle) * axis])


def displacement_from_pose(position: object, wxyz: object, rest_position: np.ndarray,
                           rest_rotation: np.ndarray) -> HandlePose:
    """Displacement of the gizmo from its rest pose, in world axes: position (3,) [scene m] and
    the rotation vector (3,) [rad] of ``R R_rest^T``.

    Raises:
        InvalidConfiguration: a position that is not 3 finite numbers or a bad quaternion (the
            caller treats the sample as lost input, see :mod:`hsc.teleop.session`).
    """
    p = finite_vector(position, 3, "handle position")
    R = quaternion_to_matrix(wxyz)
    return HandlePose(p - rest_position, so3_log(R @ rest_rotation.T))


def _radial_clip(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


def _dead_zone(fraction: np.ndarray, dead_zone: float) -> np.ndarray:
    """Radial dead zone: 0 below ``dead_zone``, then linear up to 1 at a fraction of 1 (capped)."""
    n = float(np.linalg.norm(fraction))
    if n <= dead_zone:
        return np.zeros(3)
    return fraction / n * (min(1.0, (n - dead_zone) / (1.0 - dead_zone)))


@dataclass(frozen=True)
class HandleMapping:
    """Constants of the virtual handle (module docstring). Units in the comments."""

    station_scale: float = 3.0  # [scene m / device m] the device workspace is drawn this much larger
    max_speed: float = 0.10  # [m/s] |u_m| translational at full deflection
    max_angular_speed: float = 0.6  # [rad/s] |u_m| rotational at full deflection
    dead_zone: float = 0.08  # [-] fraction of full deflection below which u_m is zero
    hand_stiffness: float = 300.0  # [N/m] K: the cue deflects the handle by f / K
    hand_damping: float = 15.0  # [N s/m] B (with the 0.3 kg handle: damping ratio ~0.8)
    hand_rotational_stiffness: float = 2.0  # [N m/rad] K_r
    hand_rotational_damping: float = 0.06  # [N m s/rad] B_r

    def __post_init__(self) -> None:
        owner = "HandleMapping"
        for name in ("station_scale", "max_speed", "max_angular_speed", "hand_stiffness", "hand_damping",
                     "hand_rotational_stiffness", "hand_rotational_damping"):
            require_positive(owner, name, getattr(self, name))
        require_range(owner, "dead_zone", self.dead_zone, 0.0, 0.5)

    def hand_setpoint(self, displacement: HandlePose, profile: DeviceProfile,
                      locked: np.ndarray | None = None) -> HandlePose:
        """Where the hand wants the handle (device frame W): the gizmo displacement scaled by
        ``1 / station_scale``, clipped to the workspace sphere and rotation cone, locked components
        zeroed. Raises InvalidConfiguration on non-finite input."""
        p = finite_vector(displacement.position, 3, "handle displacement") / self.station_scale
        r = finite_vector(displacement.rotation, 3, "handle rotation")
        p = _radial_clip(p, profile.workspace_radius)
        r = _radial_clip(r, profile.rotation_limit)
        if locked is not None:
            mask = _lock_mask(locked)
            p = np.where(mask[:3], 0.0, p)
            r = np.where(mask[3:], 0.0, r)
        return HandlePose(p, r)

    def hand_wrench(self, device: MasterDevice, setpoint: HandlePose) -> np.ndarray:
        """The hand's wrench f_h (6,) [N, N m] on the device handle (world axes)."""
        twist = device.twist
        f = self.hand_stiffness * (setpoint.position - device.position) - self.hand_damping * twist[:3]
        error = so3_log(so3_exp(setpoint.rotation) @ device.rotation.T)
        tau = self.hand_rotational_stiffness * error - self.hand_rotational_damping * twist[3:]
        return np.concatenate([f, tau])

    def rate_twist(self, handle: HandlePose, profile: DeviceProfile, locked: np.ndarray | None = None) -> np.ndarray:
        """u_m (6,) [m/s, rad/s] of a handle deflection (the rate map of the module docstring).

        Raises:
            InvalidConfiguration: non-finite deflection (never returns a non-finite twist).
        """
        p = finite_vector(handle.position, 3, "handle deflection")
        r = finite_vector(handle.rotation, 3, "handle rotation")
        v = self.max_speed * _dead_zone(p / profile.workspace_radius, self.dead_zone)
        w = self.max_angular_speed * _dead_zone(r / profile.rotation_limit, self.dead_zone)
        u = np.concatenate([v, w])
        if locked is not None:
            u[_lock_mask(locked)] = 0.0
        return u

    def rest_compliance(self) -> float:
        """Handle deflection per newton of cue [m/N] at rest (1 / K)."""
        return 1.0 / self.hand_stiffness


def _lock_mask(locked: object) -> np.ndarray:
    mask = np.asarray(locked)
    if mask.shape != (6,) or mask.dtype != bool:
        raise InvalidConfiguration(f"locked axes must be a (6,) bool array, got {locked!r}")
    return mask
