"""The two hardware seams of hsc: a haptic master (:class:`HapticDevice`) and a robot arm
(:class:`Robot`), plus where the objects' positions come from (:class:`ObjectSource`).

Each backend is one file in this package and implements one of these small protocols; the one
closed loop (:mod:`hsc.loop`) talks to nothing else. Frames and units (docs/frames-and-units.md):

- master side: everything in the device's workspace frame M (the controller's "master frame"):
  twist ``u_m = [v (m/s), w (rad/s)]`` (6,), wrench ``[f (N), tau (N m)]`` (6,);
- robot side: joint vectors (n,) [rad, rad/s] in the order of the URDF chain of the arm model
  (``Arm.joint_names``), whatever order the hardware uses;
- objects: world frame W, metres.

Time stamps are seconds on the loop's clock (``time.monotonic()`` on hardware, simulated time in
a simulation): a backend stamps a sample when it *received* it, so the age the loop checks does not
depend on the clocks of other machines. A header stamp a message carried is kept beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from hsc.devices.profiles import DeviceProfile

__all__ = ["DeviceSample", "HapticDevice", "JointSample", "ObjectSample", "ObjectSource", "Robot"]


def _identity3() -> np.ndarray:
    return np.eye(3)


@dataclass(frozen=True)
class DeviceSample:
    """One reading of a haptic master, in its workspace frame M.

    ``twist`` is u_m: the handle's velocity for an impedance device (omega, Virtuose, the simulated
    master), the commanded rate for a rate device (SpaceMouse). ``position``/``rotation`` are the
    handle's pose relative to the workspace centre (zero/identity where the device has none).
    ``clutch``: the operator holds the clutch (u_m is then ignored). ``gripper``: close the gripper.
    """

    stamp: float  # [s] loop clock, when the sample arrived
    twist: np.ndarray  # (6,) [m/s, rad/s] in M
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) [m] in M
    rotation: np.ndarray = field(default_factory=_identity3)  # (3, 3) R_M_handle
    clutch: bool = False
    gripper: bool = False
    header_stamp: float | None = None  # [s] the sender's stamp, when the transport carries one


@runtime_checkable
class HapticDevice(Protocol):
    """A 6-DoF haptic master (or a rate device without force output).

    ``write_wrench`` saturates per axis at ``profile`` (``hsc.devices.saturation.saturate_wrench``) before it
    reaches the device; a device without torque (``profile.max_torque == 0``) or without any force
    output (``renders_force`` False) drops what it cannot render. ``set_axis_locks`` asks the device
    to hold the masked twist components (footnote 1 of the paper); a device that cannot lock ignores
    it and the controller's selection still applies. ``read`` returns the newest sample and never
    blocks for long; ``sample_age(now)`` is ``now - stamp`` of that sample (inf before the first).
    ``open`` raises :class:`hsc.errors.DeviceUnavailable` with what to install or plug in.
    """

    profile: DeviceProfile
    renders_force: bool

    def open(self) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> HapticDevice: ...

    def __exit__(self, *exc: object) -> None: ...

    def read(self) -> DeviceSample: ...

    def write_wrench(self, wrench: np.ndarray) -> None: ...

    def set_axis_locks(self, mask: np.ndarray) -> None: ...

    def sample_age(self, now: float) -> float: ...


@dataclass(frozen=True)
class JointSample:
    """One joint-state reading of an arm: (n,) arrays in the arm model's chain order."""

    stamp: float  # [s] loop clock, when the sample arrived
    position: np.ndarray  # (n,) [rad] (or [m] for prismatic joints)
    velocity: np.ndarray | None = None  # (n,) [rad/s]; None when the robot does not report it
    header_stamp: float | None = None


@runtime_checkable
class Robot(Protocol):
    """One velocity-controlled arm (ros2_control's forward velocity controller, the MuJoCo plant).

    ``joint_names`` are the arm model's chain joints; ``write_velocity`` takes (n,) [rad/s] in that
    order; ``stop`` sends zero velocity (a forward controller holds its last command, so stopping
    must be explicit). ``write_gripper(closed)`` drives the arm's gripper, if it has one (a robot
    without one ignores it).
    """

    name: str
    joint_names: tuple[str, ...]

    def open(self) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Robot: ...

    def __exit__(self, *exc: object) -> None: ...

    def read(self) -> JointSample: ...

    def write_velocity(self, qdot: np.ndarray) -> None: ...

    def write_gripper(self, closed: bool) -> None: ...

    def stop(self) -> None: ...

    def sample_age(self, now: float) -> float: ...


@dataclass(frozen=True)
class ObjectSample:
    """Where the objects are (world frame W, metres) and what the gripper senses.

    ``object_a``: the object arm A is to grasp; ``target_b``: the point arm B keeps in view (None
    when B uses a measured ``feature_b`` instead: an ``hsc.vision.Feature``); ``object_held``: the
    gripper's grasp sensor; ``object_a_rotation``: the object's orientation, where the source knows it
    (the autonomy levels with roll need it, hsc.control.autonomy).
    """

    stamp: float
    object_a: np.ndarray  # (3,) [m] in W
    target_b: np.ndarray | None = None  # (3,) [m] in W
    feature_b: object | None = None  # hsc.vision.Feature
    object_held: bool = False
    object_a_rotation: np.ndarray | None = None  # (3, 3) R_W_object [-]


@runtime_checkable
class ObjectSource(Protocol):
    """The object positions of a tick: a fixed cell (the layout), the simulator, or ROS 2 topics."""

    def read(self) -> ObjectSample: ...

    def sample_age(self, now: float) -> float: ...
