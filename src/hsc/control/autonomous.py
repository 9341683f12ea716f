"""Arm B: visual servoing with null-space avoidance (paper eq 7).

    qdot_B = k_B1 (L_s J_B)^+ (s_d - s) - k_B2 (I - (L_s J_B)^+ (L_s J_B)) grad_qB H

L_s (2x6, hsc.vision) maps the camera twist in the camera frame to s_dot; J_B is arm B's tool
(camera optical frame) Jacobian, [v; w] in world axes, so the product uses
L_s blockdiag(R_cw, R_cw) J_B. k_B2 = 0 gives the "still" behaviour (primary task only).

Safe behaviour (documented in docs/control.md): when the target is behind the camera or not
measured, the primary task and its projector are undefined; arm B then only descends H
(-k_B2 grad H, still arm: zero velocity) and reports B_TARGET_LOST. Near rank loss of L_s J_B
the damped inverse is used (B_NEAR_SINGULAR). The command is finally scaled uniformly to the
joint velocity limits (B_VELOCITY_SCALED).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hsc.arm import ArmKinematics
from hsc.control import _autonomous_kernels
from hsc.control.kinematic_utils import scale_to_limits
from hsc.control.status import ControlStatus
from hsc.params import ControlParams
from hsc.vision import MIN_DEPTH, Feature, FeatureStatus


@dataclass(frozen=True, slots=True)
class AutonomousCommand:
    qdot: np.ndarray  # (n_b,) [rad/s]
    task_jacobian: np.ndarray | None  # L_s J_B (2, n_b), None when the target is lost
    null_projector: np.ndarray | None  # I - (L_s J_B)^+ L_s J_B (n_b, n_b)
    status: ControlStatus


def _f64(a: np.ndarray | tuple[float, ...]) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def _feature_xyz(feature: Feature) -> tuple[float, float, float]:
    """(x, y, Z) of a feature that has an interaction matrix; otherwise the InvalidConfiguration
    of Feature.interaction_matrix (checked without building L_s in the common case)."""
    x, y, Z = float(feature.x), float(feature.y), float(feature.Z)
    if not (feature.usable and math.isfinite(x + y + Z) and Z >= MIN_DEPTH):
        feature.interaction_matrix()  # raises with the reason (huge finite values pass)
    return x, y, Z


def visual_task_jacobian(feature: Feature, kin_b: ArmKinematics) -> np.ndarray:
    """L_s J_B (2, n): image-feature velocity per joint velocity (eq 7's task Jacobian),
    L_s blockdiag(R_cw, R_cw) J_B (compiled: _autonomous_kernels.visual_task_jacobian)."""
    return _autonomous_kernels.visual_task_jacobian(*_feature_xyz(feature), _f64(kin_b.T_world_tool),
                                                    _f64(kin_b.J_tool))


_B_TARGET_LOST = ControlStatus.B_TARGET_LOST.value
_B_TARGET_OUT_OF_VIEW = ControlStatus.B_TARGET_OUT_OF_VIEW.value
_B_NEAR_SINGULAR = ControlStatus.B_NEAR_SINGULAR.value
_B_VELOCITY_SCALED = ControlStatus.B_VELOCITY_SCALED.value


def autonomous_arm_command(feature: Feature, kin_b: ArmKinematics, grad_qb_H: np.ndarray,
                           qdot_max: np.ndarray, params: ControlParams, k_B2: float) -> AutonomousCommand:
    """Eq 7 for one control tick; ``k_B2`` is passed separately (0 in the still conditions).

    With M = L_s J_B (visual_task_jacobian) and M^+ its damped inverse:
    qdot = k_B1 M^+ (s_d - s) - k_B2 (I - M^+ M) grad_qB H, then scaled to the joint limits
    (compiled: _autonomous_kernels.visual_servo).
    """
    # status bits as ints, one flag object at the end (enum.Flag operators are slow)
    if not feature.usable:
        qdot, scaled = scale_to_limits(-k_B2 * grad_qb_H, qdot_max)
        status = _B_TARGET_LOST | (_B_VELOCITY_SCALED if scaled else 0)
        return AutonomousCommand(qdot, None, None, ControlStatus(status))
    qdot, M, P, damped, scaled = _autonomous_kernels.visual_servo(
        *_feature_xyz(feature), _f64(kin_b.T_world_tool), _f64(kin_b.J_tool),
        _f64(grad_qb_H), _f64(qdot_max), _f64(params.feature_desired), params.k_B1, float(k_B2),
        params.damping_threshold, params.damping_max)
    status = ((_B_TARGET_OUT_OF_VIEW if feature.status is FeatureStatus.OUT_OF_VIEW else 0)
              | (_B_NEAR_SINGULAR if damped else 0) | (_B_VELOCITY_SCALED if scaled else 0))
    return AutonomousCommand(qdot, M, P, ControlStatus(status))
