"""What the plant reports after each control period (:class:`PlantState`), apart from the plant so
that consumers (the loop's robots, teleop, the ROS 2 stand-in) name it without the stepping code."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class PlantState:
    """Snapshot of the plant after a control period (arrays are read-only copies).

    Joint vectors are (n,) in Pinocchio's joint order [rad, rad/s]; ``q_ref_*`` are the servo
    targets. Poses ``T_world_*`` are (4, 4). ``gripper_opening`` [m] is the sum of A's finger
    joint positions (the gap between the pads of the generated gripper). Contacts are the
    ground truth of MuJoCo (module :mod:`hsc.sim.contacts`): ``new_ab_contacts`` A-B collision
    events started during this period, ``ab_contact_events`` since ``reset``, ``ab_in_contact``
    whether A and B touch at the end of the period and ``ab_contact_bodies`` which bodies.
    "Cube" is the object A grasps and "parallelepiped" B's target: the layout's ``[roles]``
    (those names in the paper scene). Cube: ``cube_lifted_height`` [m] is its centre height above
    its resting (layout) height,
    ``cube_clearance`` [m] the height of its lowest corner above the belt top, ``cube_in_gripper``
    whether it touches both fingers.
    """

    t: float
    q_a: np.ndarray
    q_b: np.ndarray
    qdot_a: np.ndarray
    qdot_b: np.ndarray
    q_ref_a: np.ndarray
    q_ref_b: np.ndarray
    T_world_cube: np.ndarray
    T_world_parallelepiped: np.ndarray | None
    object_poses: Mapping[str, np.ndarray]
    gripper_opening: float
    gripper_closed: bool
    new_ab_contacts: int
    ab_contact_events: int
    ab_in_contact: bool
    ab_contact_bodies: tuple[tuple[str, str], ...]
    cube_lifted_height: float
    cube_clearance: float
    cube_in_gripper: bool
    conveyor_speed: float = 0.0  # [m/s]

    @classmethod
    def from_fields(cls, values: dict[str, object]) -> PlantState:
        """The state of ``values``, every field by name, built without the frozen dataclass's
        ``object.__setattr__`` per field (a fifth of the plant's state snapshot, once per period);
        the same object as ``PlantState(**values)``."""
        if values.keys() != _FIELD_NAMES:
            raise TypeError(f"PlantState fields {sorted(_FIELD_NAMES)} expected, got {sorted(values)}")
        state = cls.__new__(cls)
        state.__dict__.update(values)
        return state

    def cube_grasped_and_lifted(self, min_height: float = 0.05) -> bool:
        """Task success (sec. IV-A, "the object is lifted from the ground"): the cube touches both
        fingers and its bottom is at least ``min_height`` [m] above the belt top."""
        return self.cube_in_gripper and self.cube_clearance >= min_height


_FIELD_NAMES = frozenset(field.name for field in fields(PlantState))
