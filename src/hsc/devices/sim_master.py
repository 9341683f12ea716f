"""The simulated haptic master as a :class:`~hsc.devices.base.HapticDevice`: the eq-2 handle of
:class:`hsc.devices.master_dynamics.MasterDevice`, optionally held by the simulated participant
(:class:`hsc.operator.SimulatedOperator`, "ghost" mode in ``hsc teleop``).

The device itself does not advance with the wall clock: a simulation advances it one control
period at a time (:meth:`SimulatedMaster.advance`, called by :class:`hsc.sim.cell.SimulatedCell`),
rendering the wrench last written, with the axis locks last set, for ``ticks`` device steps.
With a participant, the hand's wrench acts on the handle at every device step and the
participant perceives, plans and clutches as in a trial (docs/human-model.md); without one the
handle is left alone (it rests, or is pushed by the cue).

Samples are stamped by the clock given at construction (simulated time in a trial, the monotonic
clock in a real-time run), when :meth:`advance` produced them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from hsc.devices._validate import axis_mask
from hsc.devices.base import DeviceSample
from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DeviceProfile
from hsc.devices.saturation import clipped_wrench

if TYPE_CHECKING:
    from hsc.control.controller import Command
    from hsc.operator.hand import HandDrive
    from hsc.operator.simulated_operator import SimulatedOperator

__all__ = ["SimulatedMaster"]

_NO_LOCKS = np.zeros(6, dtype=bool)


class SimulatedMaster:
    """``SimulatedMaster(device, clock, participant=None)``: eq 2 behind the HapticDevice seam.

    ``participant`` is a :class:`hsc.operator.SimulatedOperator` (its clutch and gripper become the
    sample's buttons) or None. ``last_drive`` is the participant's :class:`hsc.operator.HandDrive` of
    the last period (None without a participant).
    """

    renders_force = True

    def __init__(self, device: MasterDevice, clock: Callable[[], float],
                 participant: SimulatedOperator | None = None) -> None:
        self.device = device
        self.profile: DeviceProfile = device.profile
        self.participant = participant
        self._clock = clock
        self._wrench = np.zeros(6)
        self._locks = _NO_LOCKS.copy()
        self._stamp = float(clock())
        self._open = False
        self.last_drive: HandDrive | None = None

    # -- HapticDevice
    def open(self) -> None:
        self._open = True

    def close(self) -> None:
        self._wrench = np.zeros(6)
        self._open = False

    def __enter__(self) -> SimulatedMaster:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self) -> DeviceSample:
        device, op = self.device, self.participant
        return DeviceSample(self._stamp, device.twist, device.position, device.rotation,
                            clutch=op is not None and op.clutched, gripper=op is not None and op.gripper_closed)

    def write_wrench(self, wrench: np.ndarray) -> None:
        self._wrench = clipped_wrench(wrench, self.profile.max_force, self.profile.max_torque)

    def set_axis_locks(self, mask: np.ndarray) -> None:
        self._locks = axis_mask(mask)

    def sample_age(self, now: float) -> float:
        return float(now) - self._stamp

    @property
    def wrench(self) -> np.ndarray:
        """The wrench [N, N m] in M the device renders until the next write (saturated)."""
        return self._wrench

    # -- simulation
    def advance(self, command: Command, t: float, ticks: int, dt: float) -> np.ndarray:
        """One control period of ``ticks`` device steps of ``dt`` [s] from time ``t`` [s].

        ``command`` is the tick's :class:`hsc.control.controller.Command`, which the participant
        plans with (its perception is fed by the cell before). Returns the mean wrench the device
        rendered over the period (6,) [N, N m].
        """
        device, op = self.device, self.participant
        if op is not None:
            op.plan(command, device)
            # the participant's device period (locks, fade-in after a clutch, hand, eq 2) renders the
            # wrench and locks this seam was given, not the controller's raw cue
            held = op.hold_device(device, command, t, ticks, dt, master_force=self._wrench, locked_axes=self._locks)
            self.last_drive = held
            mean = held.f_m_mean
        else:
            if not device.locks_are(self._locks):
                if np.any(self._locks):
                    device.lock_axes(self._locks)
                else:
                    device.unlock()
            zero = np.zeros(6)
            for _ in range(ticks):
                device.step(self._wrench, zero, dt)
            mean = self._wrench.copy()
        self._stamp = float(self._clock())
        return mean

    def touch(self) -> None:
        """Restamp the current sample (the simulation has produced a new state without stepping)."""
        self._stamp = float(self._clock())
