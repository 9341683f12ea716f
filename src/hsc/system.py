"""A dual-arm system: arm A (teleoperated), arm B (autonomous), obstacles, parameters, cost H."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hsc.arm import Arm
from hsc.arm_roles import require_role
from hsc.costs import ConstraintCost, CostTerm
from hsc.environment import Environment
from hsc.errors import LayoutError
from hsc.floor_contact import exclude_always_touching
from hsc.layout import ArmLayout, SceneLayout, load_layout
from hsc.params import SystemParams
from hsc.tool_mount import layout_urdf
from hsc.urdf_model import UrdfModel


@dataclass
class DualArmSystem:
    """Two arms sharing a workspace; works with any two arms (``Arm.from_urdf``)."""

    arm_a: Arm
    arm_b: Arm
    environment: Environment = field(default_factory=Environment)
    params: SystemParams = field(default_factory=SystemParams)
    layout: SceneLayout | None = None
    terms: Sequence[CostTerm] | None = None  # H's terms; None: costs.default_terms for params.cost

    def __post_init__(self) -> None:
        for arm in (self.arm_a, self.arm_b):  # links in an obstacle at every configuration leave h_E
            exclude_always_touching(arm, self.environment)
        self.cost = ConstraintCost(self.arm_a, self.arm_b, self.environment, self.params.cost, self.terms)

    def configuration(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Named configuration (q_a, q_b) of the layout."""
        configs = self.layout.configurations if self.layout else {}
        if name not in configs:
            raise LayoutError(f"unknown configuration {name!r}; known: {', '.join(configs) or 'none'}")
        q_a, q_b = configs[name]
        return (self.arm_a.check_q(q_a, f"configuration {name} q_a"),
                self.arm_b.check_q(q_b, f"configuration {name} q_b"))


def arm_from_layout(layout: ArmLayout, name: str) -> Arm:
    """The arm of a layout table; with a ``gripper``/``camera`` option, the URDF augmented by
    :mod:`hsc.tool_mount` (the plant reads the same ``Arm.urdf``)."""
    urdf: Path | UrdfModel = layout.urdf
    tool, locked = layout.tool_frame, layout.locked_joints
    if layout.mounts:
        urdf, tool = layout_urdf(layout.urdf, layout.tool_frame, layout.gripper, layout.camera, locked)
        moving = {j.name for j in urdf.joints() if j.moving}
        locked = {k: v for k, v in locked.items() if k in moving}  # welded fingers ("none") are no joints now
    return Arm.from_urdf(urdf, tool_frame=tool, base_pose=layout.T_world_base,
                         spheres=layout.spheres, name=name, flange_frame=layout.flange_frame,
                         locked_joints=locked,
                         environment_exclude_links=layout.environment_exclude_links,
                         joint_limits=layout.joint_limits)


def system_from_layout(layout: SceneLayout, params: SystemParams | None = None) -> DualArmSystem:
    """The two arms and the environment of a layout; an arm with too few joints for its role is refused
    in one line (:mod:`hsc.arm_roles`: A at least 6, B at least 5)."""
    arm_a, arm_b = arm_from_layout(layout.arm_a, "A"), arm_from_layout(layout.arm_b, "B")
    require_role(arm_a, "A", str(layout.arm_a.urdf), reach=False)
    require_role(arm_b, "B", str(layout.arm_b.urdf), reach=False)
    return DualArmSystem(arm_a, arm_b, layout.environment, params or SystemParams(), layout)


def paper_system(params: SystemParams | None = None, layout: str | Path | None = None,
                 overrides: dict[str, Any] | None = None) -> DualArmSystem:
    """The paper's scene: Viper 850 + gripper (A), Viper 650 + camera (B), belt, cube, box.

    ``layout`` replaces the shipped layout file; ``overrides`` patches it by dotted keys, e.g.
    ``{"arm_b.base_xyz": [0.3, 0.7, 0.0]}``.
    """
    return system_from_layout(load_layout(layout, overrides), params)
