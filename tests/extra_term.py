"""A cost term written outside hsc, as a user would: one file, one CostTerm subclass.

h_T = rho exp(-alpha d), d = |p_A - p_B| [m] the distance between the two arms' tool points
(world frame), a soft wish to keep the tools apart. dh/dq_A = h'(d) u^T J_A,lin and
dh/dq_B = -h'(d) u^T J_B,lin with u = (p_A - p_B) / d and J_*,lin the linear rows of J_tool.
"""

from __future__ import annotations

import numpy as np

from hsc.arm import ArmKinematics
from hsc.costs import CostTerm, TermValue


class ToolSeparationCost(CostTerm):
    def __init__(self, rho: float = 0.05, alpha: float = 4.0, name: str = "tool_separation") -> None:
        self.name, self.rho, self.alpha = name, rho, alpha

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        diff = kin_a.T_world_tool[:3, 3] - kin_b.T_world_tool[:3, 3]
        d = float(np.linalg.norm(diff))
        value = self.rho * np.exp(-self.alpha * d)
        u = diff / d if d > 0.0 else np.zeros(3)
        dvalue_dd = -self.alpha * value
        grad_a = dvalue_dd * (u @ kin_a.J_tool[:3])
        grad_b = -dvalue_dd * (u @ kin_b.J_tool[:3])
        return TermValue(float(value), grad_a, grad_b, d, False)
