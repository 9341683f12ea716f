"""Arm B: visual servoing with null-space avoidance (paper eq 7).

    qdot_B = k_B1 (L_s J_B)^+ (s_d - s) - k_B2 (I - (L_s J_B)^+ (L_s J_B)) grad_qB H

L_s (2x6, hsc.vision) maps the camera twist in the camera frame to s_dot; J_B is arm B's tool
(camera optical frame) Jacobian, [v; w] in world axes, so the product uses
L_s blockdiag(R_cw, R_cw) J_B. k_B2 = 0 gives the "still" behaviour (primary task only).

Tasks: eq 7's primary task is one :class:`ArmBTask`, :class:`VisualServoTask`. A controller may
be given a list of B tasks (``SharedController(..., b_tasks=[VisualServoTask(), MyTask()])``):
their Jacobians and errors are stacked, ``M = [J_1; J_2; ...]``, ``e = [e_1; e_2; ...]``, and the
law stays eq 7 with M for L_s J_B and e for s_d - s, so H is descended in the null space of all of
them. The built-in list alone runs the compiled path; any other list the stacked one (NumPy).

Safe behaviour (documented in docs/control.md): when the target is behind the camera or not
measured, the primary task and its projector are undefined; arm B then only descends H
(-k_B2 grad H, still arm: zero velocity) and reports B_TARGET_LOST. Near rank loss of L_s J_B
the damped inverse is used (B_NEAR_SINGULAR). The command is finally scaled uniformly to the
joint velocity limits (B_VELOCITY_SCALED).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hsc.arm import ArmKinematics
from hsc.control import _autonomous_kernels
from hsc.control.kinematic_utils import damped_inverse, scale_to_limits
from hsc.control.status import ControlStatus
from hsc.errors import InvalidConfiguration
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


class ArmBTask(Protocol):
    """A primary task of arm B: at each tick its Jacobian J (m, n_b) (the task's rate per joint
    velocity, e_dot = J qdot_B) and its error e (m,) (the change the task wants; the law moves by
    k_B1 J^+ e), or None when the task is undefined this tick (it then drops out of the stack)."""

    @property
    def name(self) -> str: ...

    def jacobian_and_error(self, feature: Feature, kin_b: ArmKinematics,
                           params: ControlParams) -> tuple[np.ndarray, np.ndarray] | None: ...


@dataclass(frozen=True)
class VisualServoTask:
    """Eq 7's primary task: the image feature s = (x, y) to s_d, with J = L_s J_B (2, n_b)."""

    name: str = "visual_servo"

    def jacobian_and_error(self, feature: Feature, kin_b: ArmKinematics,
                           params: ControlParams) -> tuple[np.ndarray, np.ndarray] | None:
        if not feature.usable:
            return None
        J = visual_task_jacobian(feature, kin_b)
        return J, np.asarray(params.feature_desired, dtype=float) - np.array([float(feature.x), float(feature.y)])


BUILTIN_B_TASKS: tuple[ArmBTask, ...] = (VisualServoTask(),)


_B_TARGET_LOST = ControlStatus.B_TARGET_LOST.value
_B_TARGET_OUT_OF_VIEW = ControlStatus.B_TARGET_OUT_OF_VIEW.value
_B_NEAR_SINGULAR = ControlStatus.B_NEAR_SINGULAR.value
_B_VELOCITY_SCALED = ControlStatus.B_VELOCITY_SCALED.value


def autonomous_arm_command(feature: Feature, kin_b: ArmKinematics, grad_qb_H: np.ndarray,
                           qdot_max: np.ndarray, params: ControlParams, k_B2: float,
                           tasks: Sequence[ArmBTask] | None = None) -> AutonomousCommand:
    """Eq 7 for one control tick; ``k_B2`` is passed separately (0 in the still conditions).

    With M = L_s J_B (visual_task_jacobian) and M^+ its damped inverse:
    qdot = k_B1 M^+ (s_d - s) - k_B2 (I - M^+ M) grad_qB H, then scaled to the joint limits
    (compiled: _autonomous_kernels.visual_servo). Other ``tasks`` than the built-in list: the
    stacked form of the module docstring (:func:`stacked_task_command`).
    """
    if tasks is not None and tuple(tasks) != BUILTIN_B_TASKS:
        return stacked_task_command(tasks, feature, kin_b, grad_qb_H, qdot_max, params, k_B2)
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


def stacked_task_command(tasks: Sequence[ArmBTask], feature: Feature, kin_b: ArmKinematics, grad_qb_H: np.ndarray,
                         qdot_max: np.ndarray, params: ControlParams, k_B2: float) -> AutonomousCommand:
    """Eq 7 with the tasks stacked: qdot = k_B1 M^+ e - k_B2 (I - M^+ M) grad_qB H (module docstring).

    No task defined this tick: the H descent alone (B_TARGET_LOST when the feature is unusable).
    A task's Jacobian must be (m, n_b) and its error (m,), finite: otherwise InvalidConfiguration
    naming the task.
    """
    n = grad_qb_H.shape[0]
    rows, errors = [], []
    for task in tasks:
        out = task.jacobian_and_error(feature, kin_b, params)
        if out is None:
            continue
        J, e = np.asarray(out[0], dtype=float), np.asarray(out[1], dtype=float)
        if J.ndim != 2 or J.shape[1] != n or e.shape != (J.shape[0],):
            raise InvalidConfiguration(f"B task {task.name}: Jacobian must be (m, {n}) and error (m,), got "
                                       f"{J.shape} and {e.shape}")
        if not (np.isfinite(J).all() and np.isfinite(e).all()):
            raise InvalidConfiguration(f"B task {task.name}: non-finite Jacobian or error")
        rows.append(J)
        errors.append(e)
    lost = 0 if feature.usable else _B_TARGET_LOST
    if not rows:
        qdot, scaled = scale_to_limits(-k_B2 * grad_qb_H, qdot_max)
        return AutonomousCommand(qdot, None, None, ControlStatus(lost | (_B_VELOCITY_SCALED if scaled else 0)))
    M = np.vstack(rows)
    M_inv, damped = damped_inverse(M, params.damping_threshold, params.damping_max)
    P = np.eye(n) - M_inv @ M
    qdot, scaled = scale_to_limits(params.k_B1 * (M_inv @ np.concatenate(errors)) - k_B2 * (P @ grad_qb_H), qdot_max)
    status = (lost | (_B_TARGET_OUT_OF_VIEW if feature.usable and feature.status is FeatureStatus.OUT_OF_VIEW else 0)
              | (_B_NEAR_SINGULAR if damped else 0) | (_B_VELOCITY_SCALED if scaled else 0))
    return AutonomousCommand(qdot, M, P, ControlStatus(status))
