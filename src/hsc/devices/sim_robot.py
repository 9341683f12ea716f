"""The MuJoCo plant's arms as :class:`~hsc.devices.base.Robot` backends, and the plant's objects
as an :class:`~hsc.devices.base.ObjectSource`.

Both arms of a :class:`hsc.sim.plant.Plant` are stepped together, so an arm here is a view of a
shared :class:`PlantHub`: ``write_velocity`` records the command, and the simulation
(:class:`hsc.sim.cell.SimulatedCell`) steps the plant with both arms' commands once per control
period. The velocity command is held until the next write (like ros2_control's forward velocity
controller); ``stop`` writes zeros.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hsc.devices.base import JointSample, ObjectSample
from hsc.sim.plant import Plant, PlantState
from hsc.validation import finite_vector

__all__ = ["PlantArm", "PlantHub", "PlantObjects"]


class PlantHub:
    """A plant, its latest state, the held commands of both arms and the clock of the samples."""

    def __init__(self, plant: Plant, state: PlantState, clock: Callable[[], float]) -> None:
        self.plant = plant
        self.state = state
        self.clock = clock
        self.stamp = float(clock())
        self.qdot = {"a": np.zeros(plant.arm_a.dof), "b": np.zeros(plant.arm_b.dof)}
        self.gripper_closed = False

    def step(self) -> PlantState:
        """One control period of the plant with the held commands; the new state is stamped."""
        self.state = self.plant.step(self.qdot["a"], self.qdot["b"], self.gripper_closed)
        self.stamp = float(self.clock())
        return self.state

    def reset(self, state: PlantState) -> None:
        self.state = state
        self.stamp = float(self.clock())
        for v in self.qdot.values():
            v[:] = 0.0
        self.gripper_closed = False


class PlantArm:
    """Arm ``which`` ("a" or "b") of a :class:`PlantHub` (joint order: the arm model's chain)."""

    def __init__(self, hub: PlantHub, which: str) -> None:
        if which not in ("a", "b"):
            raise ValueError(f"which must be 'a' or 'b', got {which!r}")
        self.hub, self.which = hub, which
        arm = hub.plant.arm_a if which == "a" else hub.plant.arm_b
        self.arm = arm
        self.name = arm.name
        self.joint_names: tuple[str, ...] = tuple(arm.joint_names)
        self._n = arm.dof
        self._command_name = f"joint velocity command of arm {which.upper()}"

    def open(self) -> None:
        pass

    def close(self) -> None:
        self.stop()

    def __enter__(self) -> PlantArm:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self) -> JointSample:
        s = self.hub.state
        if self.which == "a":
            return JointSample(self.hub.stamp, s.q_a, s.qdot_a)
        return JointSample(self.hub.stamp, s.q_b, s.qdot_b)

    def write_velocity(self, qdot: np.ndarray) -> None:
        self.hub.qdot[self.which] = finite_vector(qdot, self._n, self._command_name)

    def write_gripper(self, closed: bool) -> None:
        if self.which == "a":  # only arm A carries a gripper in the paper's cell
            self.hub.gripper_closed = bool(closed)

    def stop(self) -> None:
        self.hub.qdot[self.which] = np.zeros(self._n)

    def sample_age(self, now: float) -> float:
        return float(now) - self.hub.stamp


class PlantObjects:
    """The cube (A's object), the parallelepiped (B's target) and the grasp sensor from the plant:
    ground truth, stamped with the plant's state."""

    def __init__(self, hub: PlantHub, object_a: str = "cube", target_b: str = "parallelepiped") -> None:
        self.hub, self.object_a, self.target_b = hub, object_a, target_b

    def read(self) -> ObjectSample:
        s = self.hub.state
        poses = s.object_poses
        target = poses.get(self.target_b)
        pose_a = poses[self.object_a]
        return ObjectSample(self.hub.stamp, pose_a[:3, 3], None if target is None else target[:3, 3],
                            object_held=s.cube_in_gripper, object_a_rotation=pose_a[:3, :3])

    def sample_age(self, now: float) -> float:
        return float(now) - self.hub.stamp
