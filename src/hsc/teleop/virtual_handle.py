"""The browser's virtual handle as a :class:`~hsc.devices.base.HapticDevice` (``hsc teleop``).

A person drags a gizmo; the hand model of :class:`~hsc.teleop.mapping.HandleMapping` pulls the
eq-2 handle (:class:`hsc.devices.master_dynamics.MasterDevice`) toward the gizmo's set-point, and the handle's
deflection is read as a rate command (the rate map of :mod:`hsc.teleop.mapping`): ``read`` gives
u_m = rate map of the deflection, with the axes the controller locked at the previous tick zeroed.
The cue acts on the handle only with the "spring" option (then faded in after each grab).

Liveness is the session's watchdog: while nobody live holds the handle the sample is reported
as infinitely old, so the closed loop (:mod:`hsc.loop`) treats the master as lost at once
(zero u_m, zero cue, arm A stopped).
"""

from __future__ import annotations

import math

import numpy as np

from hsc.devices._validate import axis_mask
from hsc.devices.base import DeviceSample
from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DeviceProfile
from hsc.devices.saturation import clipped_wrench
from hsc.teleop.mapping import HandleMapping, HandlePose

__all__ = ["VirtualHandle"]


class VirtualHandle:
    """``VirtualHandle(device, mapping)``; the session sets ``live``, ``gripper`` and the
    ``setpoint`` before each tick and calls :meth:`advance` after it."""

    renders_force = True

    def __init__(self, device: MasterDevice, mapping: HandleMapping) -> None:
        self.device = device
        self.mapping = mapping
        self.profile: DeviceProfile = device.profile
        self.live = False
        self.gripper = False
        self._now = 0.0
        self._wrench = np.zeros(6)
        self._locks = np.zeros(6, dtype=bool)

    def open(self) -> None:
        pass

    def close(self) -> None:
        self._wrench = np.zeros(6)

    def __enter__(self) -> VirtualHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def at(self, now: float, live: bool, gripper: bool) -> None:
        """The session's view of the holder at this tick."""
        self._now, self.live, self.gripper = float(now), bool(live), bool(gripper)

    def read(self) -> DeviceSample:
        device = self.device
        pose = HandlePose(device.position, device.rotation_vector)
        u_m = self.mapping.rate_twist(pose, self.profile, self._locks) if self.live else np.zeros(6)
        return DeviceSample(self._now, u_m, device.position, device.rotation, gripper=self.gripper)

    def write_wrench(self, wrench: np.ndarray) -> None:
        self._wrench = clipped_wrench(wrench, self.profile.max_force, self.profile.max_torque)

    def set_axis_locks(self, mask: np.ndarray) -> None:
        self._locks = axis_mask(mask)

    def sample_age(self, now: float) -> float:
        return 0.0 if self.live else math.inf

    @property
    def locked_axes(self) -> np.ndarray:
        return self._locks

    def advance(self, setpoint: HandlePose, ticks: int, dt: float, cue_scale: float) -> np.ndarray:
        """One control period: ``ticks`` device steps of ``dt`` [s], the hand pulling toward
        ``setpoint``, the written cue times ``cue_scale`` (0 without the spring, the fade-in with
        it) on the handle. The rate device is never locked mechanically. Returns the mean wrench
        rendered [N, N m]."""
        device = self.device
        f_m = np.ascontiguousarray(cue_scale * self._wrench, dtype=float)
        if np.any(device.locked_axes):
            device.unlock()
        for _ in range(ticks):
            device.step(f_m, self.mapping.hand_wrench(device, setpoint), dt)
        return f_m
