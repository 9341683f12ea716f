"""Whether an arm can take a role of the task, and the one line saying why not.

* **Arm A** follows the haptic handle's motion, a 6-D twist (the tool's linear and angular
  velocity): it needs at least :data:`A_MIN_DOF` = 6 joints on its chain to the tool frame. A
  5-DoF arm (the SO-100 and SO-101 without their jaw) cannot follow an arbitrary orientation.
* **Arm B** points its camera at the target: a position and a viewing direction (the roll about
  the optical axis is free), so at least :data:`B_MIN_DOF` = 5 joints. In the cell of
  ``hsc layout init`` (docs/scene-layout.md) its camera sits 0.3 m above the target with its base
  on the floor at least 0.35 m from the belt's centre line, so its tool frame must reach at
  least :func:`b_reach_needed` (0.65 m) from its base origin. The arm's reach is bounded above by
  the sum of the lengths of its chain (the distances between consecutive joint origins and from
  the last joint to the tool frame: the triangle inequality), so an arm refused by this bound can
  never reach, whatever its configuration.

:func:`role_problem` gives the reason or None; :func:`require_role` raises it as a
:class:`~hsc.errors.LayoutError`. ``hsc layout init`` checks both arms, ``hsc spheres`` refuses an
arm that fits neither role, and :func:`hsc.system.system_from_layout` checks the joint counts of
a layout's arms.
"""

from __future__ import annotations

import numpy as np

from hsc.arm import Arm
from hsc.cell_geometry import B_ABOVE, MIN_SETBACK, TARGET
from hsc.errors import LayoutError

__all__ = ["A_MIN_DOF", "B_MIN_DOF", "b_reach_needed", "chain_length", "require_role", "role_problem",
           "roles_problem"]

A_MIN_DOF = 6  # the handle's twist: 3 linear + 3 angular velocities
B_MIN_DOF = 5  # the camera's position (3) and viewing direction (2)


def chain_length(arm: Arm) -> float:
    """Upper bound [m] of the distance of the tool frame from the base origin: the sum of the joint
    placements' translations along the chain and the tool frame's offset from its joint."""
    model = arm.model
    first = arm._T_base_world @ model.jointPlacements[1].homogeneous  # the first joint in the base frame
    total = float(np.linalg.norm(first[:3, 3]))
    total += sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(2, model.njoints))
    tool = model.frames[arm._tool_id]
    return total + float(np.linalg.norm(tool.placement.translation))


def b_reach_needed() -> float:
    """[m] the least distance from B's base origin to its camera's home in the cell of hsc layout init."""
    base = np.array([TARGET[0] + 0.08, MIN_SETBACK, 0.0])  # the nearest base hsc layout init places
    camera = TARGET + np.array([0.0, 0.0, B_ABOVE])
    return float(np.linalg.norm(camera - base))


def role_problem(arm: Arm, role: str, *, reach: bool = True) -> str | None:
    """Why ``arm`` cannot be arm ``role`` ("A" or "B"), or None (module docstring). ``reach``: also
    check B's reach against the cell of hsc layout init (not for a hand-placed layout)."""
    n = arm.dof
    chain = f"{n} joint{'s' if n != 1 else ''} on its chain to {arm.tool_frame!r}"
    if role == "A":
        if n < A_MIN_DOF:
            return (f"cannot be arm A: A follows the handle's 6-D motion (the tool's position and orientation) and "
                    f"needs at least {A_MIN_DOF} joints; it has {chain}")
        return None
    if role != "B":
        raise ValueError(f"role must be 'A' or 'B', got {role!r}")
    if n < B_MIN_DOF:
        return (f"cannot be arm B: B points its camera at the target (a position and a viewing direction) and needs "
                f"at least {B_MIN_DOF} joints; it has {chain}")
    if reach:
        needed, longest = b_reach_needed(), chain_length(arm)
        if longest < needed:
            return (f"cannot be arm B: its camera must reach {needed:.2f} m from its base (0.3 m above the target, "
                    f"the base 0.35 m from the belt's centre line), and its chain is {longest:.2f} m long")
    return None


def roles_problem(arm: Arm) -> str | None:
    """Why ``arm`` can be neither arm A nor arm B, or None when it can be one of them."""
    a, b = role_problem(arm, "A"), role_problem(arm, "B")
    if a is None or b is None:
        return None
    return f"{a}; and it {b}"


def require_role(arm: Arm, role: str, where: str = "", *, reach: bool = True) -> None:
    """LayoutError ``<where>: [arm <name>] <reason>`` when ``arm`` cannot be arm ``role``."""
    why = role_problem(arm, role, reach=reach)
    if why is not None:
        prefix = f"{where}: " if where else ""
        named = "" if arm.name == role else f"arm {arm.name!r} "  # hsc layout init names its arms A and B
        raise LayoutError(f"{prefix}{named}{why}")
