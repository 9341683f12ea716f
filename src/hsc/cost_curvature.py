"""The curvature of H along directions of arm A's joints (d^2 H / dq_A^2 V), for ConstraintCost.

Kept apart from hsc.costs, which evaluates H and its gradients: the built-in terms' products come from
the compiled kernels of hsc._hessian_kernels (which documents the maths), a user term's from one-sided
differences of its own gradient.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hsc import _hessian_kernels
from hsc.errors import InvalidConfiguration

__all__ = ["USER_TERM_STEP", "CurvatureOfH"]

USER_TERM_STEP = 1e-5  # [rad] one-sided difference step of a user term's gradient (hessian_a_times)


class CurvatureOfH:
    """ConstraintCost's ``hessian_a_times`` (a base of hsc.costs.ConstraintCost: it uses the cost's
    fused plan, its user terms and its snapshots' arrays)."""

    arm_a: Any
    _plan: Any
    _others: tuple[int, ...]
    _term_list: tuple[Any, ...]
    _snapshot: Any  # the snapshot's arrays in the kernels' order
    _checked: Any  # one term evaluated and checked

    def hessian_a_times(self, kin_a: Any, kin_b: Any, V: np.ndarray,
                        skip: float = 0.0) -> np.ndarray:
        """d^2 H / dq_a^2 V (n_a, m) for the directions V (n_a, m), arm B fixed at ``kin_b``: the
        directional derivatives of dH/dq_a along each column, computed analytically from the snapshots
        (hsc._hessian_kernels, which documents the maths; the controller's stiffness bound and far-phase
        descent). With user terms in the list (no compiled second derivative), theirs are one-sided
        differences of their gradient of step USER_TERM_STEP / |column| (the built-in ones stay analytic).
        ``skip`` [J] > 0 leaves out the sphere pairs of h_C and an h_S whose barrier value is below it
        (hsc._hessian_kernels, "Skipped terms")."""
        V = np.ascontiguousarray(V, dtype=float)
        n = self.arm_a.dof
        if V.ndim != 2 or V.shape[0] != n:
            raise InvalidConfiguration(f"directions must be an ({n}, m) array, got shape {V.shape}")
        out = np.zeros((n, V.shape[1]))
        plan = self._plan
        if plan.indices:
            if kin_a.J_spatial is None:
                raise InvalidConfiguration("the snapshot of arm A has no spatial Jacobian (Arm.kinematics gives it)")
            arm = self.arm_a
            spatial = (kin_a.J_spatial, np.ascontiguousarray(kin_a.T_world_tool[:3, 3]), arm.tool_columns,
                       arm.sphere_columns)
            out += _hessian_kernels.hessian_a_times(self._snapshot(kin_a), self._snapshot(kin_b), spatial,
                                                    plan.data[0], plan.data[1], plan.obstacles, plan.plan,
                                                    plan.shapes, V, float(skip))
        for i in self._others:
            term = self._term_list[i]
            g0 = self._checked(term, kin_a, kin_b).grad_a
            for k in range(V.shape[1]):
                norm = float(np.linalg.norm(V[:, k]))
                if norm < 1e-12:
                    continue
                h = USER_TERM_STEP / norm
                g1 = self._checked(term, self.arm_a.kinematics(kin_a.q + h * V[:, k]), kin_b).grad_a
                out[:, k] += (g1 - g0) / h
        return out
