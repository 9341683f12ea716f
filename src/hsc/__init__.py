"""hsc: haptic shared control of two arms sharing a workspace.

Implements "Haptic-based Shared-Control Methods for a Dual-Arm System" (Selvaggio et al.,
IEEE RA-L 2018); equation numbers in docstrings are the paper's.
"""

from __future__ import annotations

import logging

from hsc._version import __version__
from hsc.arm import Arm, ArmKinematics
from hsc.conditions import ALL_CONDITIONS, Condition
from hsc.control import Command, ControlStatus, Mode, Observation, SharedController
from hsc.costs import (
    CollisionCost,
    ConstraintCost,
    CostEvaluation,
    EnvironmentCost,
    JointLimitCost,
    SelfCollisionCost,
    SingularityCost,
)
from hsc.environment import Box, Environment, Plane
from hsc.errors import HscError, InvalidConfiguration, InvalidParameter, LayoutError, ModelError
from hsc.layout import SceneLayout, load_layout
from hsc.params import (
    CollisionParams,
    ControlParams,
    CostParams,
    EnvironmentParams,
    JointLimitParams,
    SelfCollisionParams,
    SingularityParams,
    SystemParams,
)
from hsc.spheres import SphereModel, spheres_from_urdf
from hsc.system import DualArmSystem, paper_system

# the library logs (one logger per module under "hsc"); the CLI installs a handler, a host program may
logging.getLogger("hsc").addHandler(logging.NullHandler())

__all__ = [
    "ALL_CONDITIONS", "Arm", "ArmKinematics", "Command", "Condition", "ControlParams", "ControlStatus", "Mode",
    "Observation", "SharedController", "Box", "CollisionCost", "CollisionParams", "ConstraintCost",
    "CostEvaluation", "CostParams", "DualArmSystem", "Environment", "EnvironmentCost",
    "EnvironmentParams", "HscError", "InvalidConfiguration", "InvalidParameter",
    "JointLimitCost", "JointLimitParams", "LayoutError", "ModelError", "Plane", "SceneLayout",
    "SelfCollisionCost", "SelfCollisionParams", "SingularityCost", "SingularityParams",
    "SphereModel", "SystemParams", "__version__", "load_layout", "paper_system",
    "spheres_from_urdf",
]
