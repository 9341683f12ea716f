"""The constraint cost H of the paper (section II-B) and its analytic gradients.

Terms (each with value and gradient w.r.t. both arms' joints):

* :class:`JointLimitCost`    h_J, eq 3, one per arm
* :class:`SingularityCost`   h_S, eq 4, one per arm
* :class:`CollisionCost`     h_C, eq 5, A-B sphere pairs
* :class:`EnvironmentCost`   h_E, eq 5's form between one arm's spheres and static obstacles
* :class:`SelfCollisionCost` optional, eq 5's form within one arm
* :class:`ConstraintCost`    H, eq 6 extended by h_E (and self-collision when enabled)

All terms share :func:`barrier` ``rho * exp(-alpha x) * x**-beta`` continued by its tangent
line below ``floor``: at or beyond a constraint (x <= 0) values and gradients stay finite and
keep pointing away from it, and the term reports ``violated``. No finite differences here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import cast

import numpy as np

from hsc import _kernels
from hsc.arm import Arm, ArmKinematics
from hsc.environment import Box, Environment, Plane
from hsc.params import (
    BarrierParams,
    CollisionParams,
    CostParams,
    EnvironmentParams,
    JointLimitParams,
    SelfCollisionParams,
    SingularityParams,
)


def barrier(x: np.ndarray, p: BarrierParams) -> tuple[np.ndarray, np.ndarray]:
    """Value and derivative d/dx of the paper's barrier ``rho e^{-alpha x} x^{-beta}``.

    For x < floor the tangent line at floor is used (value rises linearly, slope constant), which
    is C1 at floor and finite for any x, including x <= 0.
    """
    x = np.ascontiguousarray(x, dtype=float)
    f, df = _kernels.barrier_array(x.ravel(), p.rho, p.alpha, p.beta, p.floor)
    return f.reshape(x.shape), df.reshape(x.shape)


def _shape(p: BarrierParams) -> tuple[float, float, float, float]:
    return (float(p.rho), float(p.alpha), float(p.beta), float(p.floor))


@dataclass(frozen=True, slots=True)
class TermValue:
    """One term at one state: value [J], gradients (n_a,), (n_b,), closest margin and flag."""

    value: float
    grad_a: np.ndarray
    grad_b: np.ndarray
    margin: float  # smallest barrier argument (distance [m], range fraction, or w)
    violated: bool


class CostTerm(ABC):
    """A term of H: a value and its gradient from the two arms' snapshots."""

    name: str

    @abstractmethod
    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        """Value, gradients and violation flag of this term."""


def _one_arm(side: int, value: float, grad: np.ndarray, other_dof: int, margin: float,
             violated: bool) -> TermValue:
    zeros = np.zeros(other_dof)
    if side == 0:
        return TermValue(value, grad, zeros, margin, violated)
    return TermValue(value, zeros, grad, margin, violated)


class JointLimitCost(CostTerm):
    """h_J (eq 3) of one arm.

    With ``params.normalised`` the distances to the limits are fractions of each joint's range
    (eq 3 with per-joint alpha and rho scaled by the range), so one (alpha, beta) gives every
    joint the same "last ~10 % of the range" behaviour. Violated when a joint is at or beyond
    a limit. A continuous joint (``arm.bounded`` False, no position limits) has no term.
    """

    def __init__(self, side: int, arm: Arm, other: Arm, params: JointLimitParams) -> None:
        self.name = f"joint_limits_{'ab'[side]}"
        self.side, self.params = side, params
        self.q_min, self.q_max = arm.q_min, arm.q_max
        span = np.where(arm.bounded, arm.joint_range(), 1.0)  # continuous joints: skipped by the kernel
        self.scale = 1.0 / span if params.normalised else np.ones(arm.dof)
        self.other_dof = other.dof
        self.shape = _shape(params)

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        q = (kin_a, kin_b)[self.side].q
        value, grad, margin = _kernels.joint_limits(q, self.q_min, self.q_max, self.scale, *self.shape)
        return _one_arm(self.side, value, grad, self.other_dof, margin, margin <= 0.0)


def manipulability_and_grad(A: np.ndarray, dA_dq: np.ndarray,
                            row_weights: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """w = product of the singular values of ``W A`` (W = diag(row_weights)) and dw/dq.

    A is (6, n), dA_dq (n, 6, n) with dA_dq[k] = dA/dq_k. For n = 6, w = |det(W A)|; for n > 6,
    w = sqrt(det(W A A^T W)) (Yoshikawa); for n < 6, w = sqrt(det(A^T W^2 A)). The derivative
    is dw/dq_k = sum_i c_i u_i^T W dA_k v_i with c_i the product of the other singular values,
    i.e. <W dA_k, U diag(c) V^T>; it stays exact at rank loss (no division by a singular value).
    """
    weights = np.ones(A.shape[0]) if row_weights is None else np.asarray(row_weights, float)
    return _kernels.manipulability(np.ascontiguousarray(A, float), np.ascontiguousarray(dA_dq, float), weights)


class SingularityCost(CostTerm):
    """h_S (eq 4) of one arm on the manipulability of Gamma J_tool.

    The determinant's sign is dropped: w = |det(Gamma J)| for 6 dof (the sign only says on which
    side of a singular surface the arm is, and det^-beta is undefined for det < 0), and the
    measure generalises to the product of the singular values of Gamma J: sqrt(det(Gamma J J^T
    Gamma)) for redundant arms, sqrt(det(J^T Gamma^2 J)) for arms with fewer than 6 dof. Gamma
    is block diagonal (gamma_linear I3, gamma_angular I3); for n >= 6, w then depends neither on
    the frame in which J is expressed nor on the Jacobian's reference point (for n < 6 it does
    depend on the reference point, here the tool point). Violated when w <= floor.
    """

    def __init__(self, side: int, arm: Arm, other: Arm, params: SingularityParams) -> None:
        self.name = f"singularity_{'ab'[side]}"
        self.side, self.params = side, params
        self.gamma = np.array([params.gamma_linear] * 3 + [params.gamma_angular] * 3)
        self.other_dof = other.dof
        self.shape = _shape(params)

    def manipulability(self, kin: ArmKinematics) -> tuple[float, np.ndarray]:
        return manipulability_and_grad(kin.J_tool, kin.dJ_tool_dq, self.gamma)

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        w, dw = self.manipulability((kin_a, kin_b)[self.side])
        f, df = _kernels.barrier_scalar(w, *self.shape)
        return _one_arm(self.side, f, df * dw, self.other_dof, w, w <= self.params.floor)


class CollisionCost(CostTerm):
    """h_C (eq 5): all pairs of A and B spheres, d_ij = centre distance minus both radii.

    dH/dq_A = sum_i J_i^T sum_j h'(d_ij) (a_i - b_j) / |a_i - b_j| (and the mirror for B);
    coincident centres contribute no direction.
    """

    name = "collision_ab"

    def __init__(self, arm_a: Arm, arm_b: Arm, params: CollisionParams) -> None:
        self.params, self.shape = params, _shape(params)
        self.radii_a, self.radii_b = arm_a.sphere_radii, arm_b.sphere_radii

    def distances(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> np.ndarray:
        """d_ij (Sa, Sb) [m]."""
        diff = kin_a.sphere_centres[:, None, :] - kin_b.sphere_centres[None, :, :]
        return np.sqrt((diff * diff).sum(-1)) - self.radii_a[:, None] - self.radii_b[None, :]

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        value, grad_a, grad_b, margin = _kernels.sphere_pairs(
            kin_a.sphere_centres, self.radii_a, kin_a.sphere_jacobians,
            kin_b.sphere_centres, self.radii_b, kin_b.sphere_jacobians, *self.shape)
        return TermValue(value, grad_a, grad_b, margin, margin <= 0.0)


class EnvironmentCost(CostTerm):
    """h_E: eq 5's form between one arm's (movable, not excluded) spheres and each obstacle."""

    def __init__(self, side: int, arm: Arm, other: Arm, environment: Environment,
                 params: EnvironmentParams) -> None:
        self.name = f"environment_{'ab'[side]}"
        self.side, self.params, self.environment = side, params, environment
        self.use = arm.sphere_in_environment
        self.radii = arm.sphere_radii
        self.other_dof = other.dof
        self.shape = _shape(params)
        planes = [o for o in environment.obstacles if isinstance(o, Plane)]
        boxes = [o for o in environment.obstacles if isinstance(o, Box)]
        self.plane_points = np.array([o.point for o in planes]).reshape(-1, 3)
        self.plane_normals = np.array([o.normal for o in planes]).reshape(-1, 3)
        self.box_centres = np.array([o.centre for o in boxes]).reshape(-1, 3)
        self.box_halves = np.array([o.half_extents for o in boxes]).reshape(-1, 3)
        self.box_rotations = np.array([o.rotation for o in boxes]).reshape(-1, 3, 3)

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        kin = (kin_a, kin_b)[self.side]
        value, grad, margin = _kernels.environment(
            kin.sphere_centres, self.radii, self.use, kin.sphere_jacobians, self.plane_points,
            self.plane_normals, self.box_centres, self.box_halves, self.box_rotations, *self.shape)
        return _one_arm(self.side, value, grad, self.other_dof, margin, margin <= 0.0)


class SelfCollisionCost(CostTerm):
    """Optional self-collision of one arm: eq 5's form over sphere pairs of non-neighbour links.

    A pair counts when the spheres' parent joints are at least ``min_joint_gap`` apart: closer
    links overlap by construction at the joints they share.
    """

    def __init__(self, side: int, arm: Arm, other: Arm, params: SelfCollisionParams) -> None:
        self.name = f"self_collision_{'ab'[side]}"
        self.side, self.params = side, params
        j = arm.sphere_joint
        i_idx, k_idx = np.nonzero(np.abs(j[:, None] - j[None, :]) >= params.min_joint_gap)
        keep = i_idx < k_idx
        self.first, self.second = i_idx[keep], k_idx[keep]
        self.radii = arm.sphere_radii
        self.other_dof = other.dof
        self.shape = _shape(params)

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        kin = (kin_a, kin_b)[self.side]
        value, grad, margin = _kernels.listed_pairs(kin.sphere_centres, self.radii, kin.sphere_jacobians,
                                                    self.first, self.second, *self.shape)
        return _one_arm(self.side, value, grad, self.other_dof, margin, margin <= 0.0)


@dataclass(frozen=True, slots=True)
class CostEvaluation:
    """H and its gradients at one state, with every term's value, margin and violation flag."""

    value: float  # H [J]
    grad_a: np.ndarray  # dH/dq_a (n_a,)
    grad_b: np.ndarray  # dH/dq_b (n_b,)
    terms: dict[str, float]
    margins: dict[str, float]
    violated: dict[str, bool]

    @property
    def any_violated(self) -> bool:
        return any(self.violated.values())


class ConstraintCost:
    """H(q_a, q_b) (eq 6): h_J and h_S of both arms, h_C, plus h_E per arm (and self-collision
    when enabled), from shared kinematic snapshots."""

    def __init__(self, arm_a: Arm, arm_b: Arm, environment: Environment, params: CostParams) -> None:
        self.arm_a, self.arm_b, self.params = arm_a, arm_b, params
        terms: list[CostTerm] = []
        for side, (arm, other) in enumerate(((arm_a, arm_b), (arm_b, arm_a))):
            terms.append(JointLimitCost(side, arm, other, params.joint_limits))
            terms.append(SingularityCost(side, arm, other, params.singularity))
        terms.append(CollisionCost(arm_a, arm_b, params.collision))
        if params.use_environment and environment.obstacles:
            for side, (arm, other) in enumerate(((arm_a, arm_b), (arm_b, arm_a))):
                terms.append(EnvironmentCost(side, arm, other, environment, params.environment))
        if params.self_collision.enabled:
            for side, (arm, other) in enumerate(((arm_a, arm_b), (arm_b, arm_a))):
                terms.append(SelfCollisionCost(side, arm, other, params.self_collision))
        self.term_list = tuple(terms)
        self._fused = self._fused_arguments(params)

    def _fused_arguments(self, params: CostParams) -> tuple:
        """The fixed arrays of _kernels.constraint_cost, built once from the term objects."""
        terms = {t.name: t for t in self.term_list}
        jl_a = cast(JointLimitCost, terms["joint_limits_a"])
        jl_b = cast(JointLimitCost, terms["joint_limits_b"])
        singularity_a = cast(SingularityCost, terms["singularity_a"])
        env_a = cast("EnvironmentCost | None", terms.get("environment_a"))
        env_b = cast("EnvironmentCost | None", terms.get("environment_b"))
        self_a = cast("SelfCollisionCost | None", terms.get("self_collision_a"))
        self_b = cast("SelfCollisionCost | None", terms.get("self_collision_b"))
        no_pairs = np.zeros((2, 0), dtype=np.intp)
        if env_a is not None and env_b is not None:
            obstacles = (env_a.plane_points, env_a.plane_normals, env_a.box_centres, env_a.box_halves,
                         env_a.box_rotations)
            env_use = (env_a.use, env_b.use)
        else:
            obstacles = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)))
            env_use = (np.zeros(0, dtype=bool), np.zeros(0, dtype=bool))
        shapes = np.array([_shape(params.joint_limits), _shape(params.singularity), _shape(params.collision),
                           _shape(params.environment), _shape(params.self_collision)])
        return (
            self.arm_a.sphere_radii, self.arm_b.sphere_radii,
            np.array([jl_a.q_min, jl_a.q_max, jl_a.scale]), np.array([jl_b.q_min, jl_b.q_max, jl_b.scale]),
            singularity_a.gamma, shapes, *env_use, *obstacles, env_a is not None,
            no_pairs if self_a is None else np.array([self_a.first, self_a.second], dtype=np.intp),
            no_pairs if self_b is None else np.array([self_b.first, self_b.second], dtype=np.intp),
            self_a is not None,
        ), self.term_list, tuple(t.name for t in self.term_list)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.term_list)

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> CostEvaluation:
        """H, gradients and per-term details from two snapshots (no kinematics recomputed).

        One compiled call (_kernels.constraint_cost) runs the terms' kernels in the order of
        ``term_list``; it equals summing each term's ``evaluate`` (the reference, used here
        if ``term_list`` was replaced) without a Python round trip per term.
        """
        fixed, fused_terms, names = self._fused
        if self.term_list is not fused_terms:
            return self.evaluate_by_term(kin_a, kin_b)
        total, grad_a, grad_b, values, margins, violated = _kernels.constraint_cost(
            kin_a.q, kin_b.q, kin_a.J_tool, kin_a.dJ_tool_dq, kin_b.J_tool, kin_b.dJ_tool_dq,
            kin_a.sphere_centres, kin_a.sphere_jacobians, kin_b.sphere_centres, kin_b.sphere_jacobians, *fixed)
        return CostEvaluation(total, grad_a, grad_b, dict(zip(names, values.tolist(), strict=True)),
                              dict(zip(names, margins.tolist(), strict=True)),
                              dict(zip(names, violated.tolist(), strict=True)))

    def evaluate_by_term(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> CostEvaluation:
        """:meth:`evaluate` as the sum of each term's ``evaluate``, one Python call per term."""
        grad_a = np.zeros(self.arm_a.dof)
        grad_b = np.zeros(self.arm_b.dof)
        values, margins, violated = {}, {}, {}
        total = 0.0
        for term in self.term_list:
            r = term.evaluate(kin_a, kin_b)
            total += r.value
            grad_a += r.grad_a
            grad_b += r.grad_b
            values[term.name], margins[term.name], violated[term.name] = r.value, r.margin, r.violated
        return CostEvaluation(total, grad_a, grad_b, values, margins, violated)

    def evaluate_q(self, q_a: np.ndarray, q_b: np.ndarray) -> CostEvaluation:
        return self.evaluate(self.arm_a.kinematics(q_a), self.arm_b.kinematics(q_b))

    def value_and_grad(self, q_a: np.ndarray, q_b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(H, dH/dq_a, dH/dq_b) with both arms' kinematics computed once."""
        e = self.evaluate_q(q_a, q_b)
        return e.value, e.grad_a, e.grad_b

    def terms(self, q_a: np.ndarray, q_b: np.ndarray) -> dict[str, float]:
        """{term name: value}; the values sum to H."""
        return self.evaluate_q(q_a, q_b).terms
