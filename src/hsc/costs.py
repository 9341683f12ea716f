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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from hsc import _cost_kernels
from hsc.arm import Arm, ArmKinematics
from hsc.cost_curvature import CurvatureOfH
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
    f, df = _cost_kernels.barrier_array(x.ravel(), p.rho, p.alpha, p.beta, p.floor)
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
        value, grad, margin = _cost_kernels.joint_limits(q, self.q_min, self.q_max, self.scale, *self.shape)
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
    return _cost_kernels.manipulability(np.ascontiguousarray(A, float), np.ascontiguousarray(dA_dq, float), weights)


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
        f, df = _cost_kernels.barrier_scalar(w, *self.shape)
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
        value, grad_a, grad_b, margin = _cost_kernels.sphere_pairs(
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
        value, grad, margin = _cost_kernels.environment(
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
        value, grad, margin = _cost_kernels.listed_pairs(kin.sphere_centres, self.radii, kin.sphere_jacobians,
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


FUSED_KINDS: dict[type[CostTerm], int] = {
    JointLimitCost: _cost_kernels.KIND_JOINT_LIMITS, SingularityCost: _cost_kernels.KIND_SINGULARITY,
    CollisionCost: _cost_kernels.KIND_COLLISION, EnvironmentCost: _cost_kernels.KIND_ENVIRONMENT,
    SelfCollisionCost: _cost_kernels.KIND_SELF_COLLISION}
"""Built-in term types the compiled kernel evaluates (by exact type: a subclass is a user term)."""


def default_terms(arm_a: Arm, arm_b: Arm, environment: Environment, params: CostParams) -> list[CostTerm]:
    """The terms of H for ``params`` (eq 6 extended): h_J and h_S of both arms, h_C, h_E per arm
    when ``use_environment`` and there are obstacles, self-collision per arm when enabled."""
    pairs = ((arm_a, arm_b), (arm_b, arm_a))
    terms: list[CostTerm] = []
    for side, (arm, other) in enumerate(pairs):
        terms.append(JointLimitCost(side, arm, other, params.joint_limits))
        terms.append(SingularityCost(side, arm, other, params.singularity))
    terms.append(CollisionCost(arm_a, arm_b, params.collision))
    if params.use_environment and environment.obstacles:
        terms += [EnvironmentCost(s, arm, other, environment, params.environment)
                  for s, (arm, other) in enumerate(pairs)]
    if params.self_collision.enabled:
        terms += [SelfCollisionCost(s, arm, other, params.self_collision) for s, (arm, other) in enumerate(pairs)]
    return terms


def unique_names(terms: Sequence[CostTerm]) -> tuple[str, ...]:
    """Each term's name; a name met again gets ``#2``, ``#3``, ... so per-term results stay apart."""
    seen: dict[str, int] = {}
    names = []
    for term in terms:
        seen[term.name] = seen.get(term.name, 0) + 1
        names.append(term.name if seen[term.name] == 1 else f"{term.name}#{seen[term.name]}")
    return tuple(names)


class _FusedPlan:
    """Which terms of a list the compiled kernel evaluates, and its fixed inputs.

    A built-in term is fused when its data agree with its arm's slot (the first term of that kind
    and side fills the slot; radii and dof must be the cost's arms'); any other term (a user term,
    a built-in subclass, a built-in built for other arms or other obstacles) is evaluated by its
    own ``evaluate`` beside the kernel.
    """

    def __init__(self, arms: tuple[Arm, Arm], terms: Sequence[CostTerm]) -> None:
        slots: list[dict[str, object]] = [{}, {}]
        obstacles: tuple[np.ndarray, ...] | None = None
        plan, shapes, fused = [], [], []
        for index, term in enumerate(terms):
            kind = FUSED_KINDS.get(type(term))
            entry = None if kind is None else self._entry(kind, term, arms)
            if entry is None:
                continue
            side, wanted, term_obstacles = entry
            if term_obstacles is not None:
                obstacles = term_obstacles if obstacles is None else obstacles
                if not all(np.array_equal(x, y) for x, y in zip(obstacles, term_obstacles, strict=True)):
                    continue
            slot = slots[side]
            if not all(np.array_equal(slot.setdefault(k, v), v) for k, v in wanted.items()):  # type: ignore[arg-type]
                continue
            plan.append((kind, side))
            shapes.append(cast(tuple, term.shape))  # type: ignore[attr-defined]
            fused.append(index)
        self.indices = tuple(fused)
        self.plan = np.array(plan, dtype=np.int64).reshape(-1, 2)
        self.shapes = np.array(shapes, dtype=float).reshape(-1, 4)
        self.data = tuple(self._data(arm, slot) for arm, slot in zip(arms, slots, strict=True))
        self.obstacles = obstacles or (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                                       np.zeros((0, 3, 3)))

    @staticmethod
    def _entry(kind: int, term: CostTerm, arms: tuple[Arm, Arm]
               ) -> tuple[int, dict[str, np.ndarray], tuple[np.ndarray, ...] | None] | None:
        """(side, slot data the term needs, its obstacles) or None when it cannot be fused."""
        if kind == _cost_kernels.KIND_COLLISION:
            c = cast(CollisionCost, term)
            same = (np.array_equal(c.radii_a, arms[0].sphere_radii) and np.array_equal(c.radii_b, arms[1].sphere_radii))
            return (0, {}, None) if same else None
        side = cast(int, term.side)  # type: ignore[attr-defined]
        arm = arms[side]
        if kind == _cost_kernels.KIND_JOINT_LIMITS:
            j = cast(JointLimitCost, term)
            if j.q_min.size != arm.dof or cast(Arm, arms[1 - side]).dof != j.other_dof:
                return None
            return side, {"limits": np.array([j.q_min, j.q_max, j.scale])}, None
        if kind == _cost_kernels.KIND_SINGULARITY:
            g = cast(SingularityCost, term)
            return (side, {"gamma": g.gamma}, None) if arms[1 - side].dof == g.other_dof else None
        radii = cast("EnvironmentCost | SelfCollisionCost", term).radii
        if not np.array_equal(radii, arm.sphere_radii) or arms[1 - side].dof != term.other_dof:  # type: ignore[attr-defined]
            return None
        if kind == _cost_kernels.KIND_ENVIRONMENT:
            e = cast(EnvironmentCost, term)
            return side, {"use": e.use}, (e.plane_points, e.plane_normals, e.box_centres, e.box_halves,
                                          e.box_rotations)
        s = cast(SelfCollisionCost, term)
        return side, {"pairs": np.array([s.first, s.second], dtype=np.intp).reshape(2, -1)}, None

    @staticmethod
    def _data(arm: Arm, slot: dict[str, object]) -> tuple[np.ndarray, ...]:
        n, n_spheres = arm.dof, arm.sphere_radii.size
        return (arm.sphere_radii,
                cast(np.ndarray, slot.get("limits", np.zeros((3, n)))),
                cast(np.ndarray, slot.get("gamma", np.ones(6))),
                cast(np.ndarray, slot.get("use", np.zeros(n_spheres, dtype=bool))),
                cast(np.ndarray, slot.get("pairs", np.zeros((2, 0), dtype=np.intp))))


class ConstraintCost(CurvatureOfH):
    """H(q_a, q_b) (eq 6): the sum of a list of :class:`CostTerm` from shared kinematic snapshots.

    ``terms`` default to :func:`default_terms` (h_J and h_S of both arms, h_C, plus h_E per arm and
    self-collision when enabled); any list works, in any order, a term may appear twice, and user
    terms (any :class:`CostTerm`) are summed in beside the built-in ones. ``term_list`` is the list
    in use (assigning it re-plans the evaluation).
    """

    def __init__(self, arm_a: Arm, arm_b: Arm, environment: Environment, params: CostParams,
                 terms: Sequence[CostTerm] | None = None) -> None:
        self.arm_a, self.arm_b, self.params = arm_a, arm_b, params
        chosen = default_terms(arm_a, arm_b, environment, params) if terms is None else list(terms)
        for term in chosen:
            if not isinstance(term, CostTerm):
                raise TypeError(f"a cost term must be a hsc.costs.CostTerm, not {type(term).__name__}")
        self.term_list = tuple(chosen)

    @property
    def term_list(self) -> tuple[CostTerm, ...]:
        """The terms of H in use, in the order of the per-term results."""
        return self._term_list

    @term_list.setter
    def term_list(self, terms: Sequence[CostTerm]) -> None:
        self._term_list = tuple(terms)
        self._names = unique_names(self._term_list)
        self._plan = _FusedPlan((self.arm_a, self.arm_b), self._term_list)
        fused = set(self._plan.indices)
        self._others = tuple(i for i in range(len(self._term_list)) if i not in fused)

    @property
    def names(self) -> tuple[str, ...]:
        """Per-term result keys: each term's name, repeats suffixed ``#2``, ``#3``, ..."""
        return self._names

    def evaluate(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> CostEvaluation:
        """H, gradients and per-term details from two snapshots (no kinematics recomputed).

        One compiled call (_cost_kernels.constraint_cost) evaluates the built-in terms of ``term_list``
        in their order; the other terms' ``evaluate`` are added beside it. With built-in terms only
        the result equals :meth:`evaluate_by_term` to the last bit; with user terms H is summed in
        list order and the gradients equal it to rounding (the fused part is added first).
        """
        plan, names = self._plan, self._names
        if not self._others:
            total, grad_a, grad_b, values, margins, violated = self._fused(kin_a, kin_b)
            return CostEvaluation(total, grad_a, grad_b, dict(zip(names, values.tolist(), strict=True)),
                                  dict(zip(names, margins.tolist(), strict=True)),
                                  dict(zip(names, violated.tolist(), strict=True)))
        n = len(names)
        value_of, margin_of, flag_of = [0.0] * n, [0.0] * n, [False] * n
        if plan.indices:
            _, grad_a, grad_b, values, margins, violated = self._fused(kin_a, kin_b)
            for k, i in enumerate(plan.indices):
                value_of[i], margin_of[i], flag_of[i] = float(values[k]), float(margins[k]), bool(violated[k])
        else:
            grad_a, grad_b = np.zeros(self.arm_a.dof), np.zeros(self.arm_b.dof)
        for i in self._others:
            r = self._checked(self._term_list[i], kin_a, kin_b)
            grad_a += r.grad_a
            grad_b += r.grad_b
            value_of[i], margin_of[i], flag_of[i] = r.value, r.margin, r.violated
        total = 0.0
        for v in value_of:
            total += v
        return CostEvaluation(total, grad_a, grad_b, dict(zip(names, value_of, strict=True)),
                              dict(zip(names, margin_of, strict=True)), dict(zip(names, flag_of, strict=True)))

    def grad_a_at(self, q_a: np.ndarray, kin_b: ArmKinematics) -> np.ndarray:
        """dH/dq_a (n_a,) at another configuration ``q_a`` of arm A, arm B at its snapshot ``kin_b``
        (the controller's difference steps of grad_qA H): ``evaluate(arm_a.kinematics(q_a), kin_b).grad_a``
        to the last bit, without what does not depend on q_a (B's own terms, B's forces of h_C, the
        per-term results). One row of :meth:`grad_a_at_many`, without its stacking (cheaper for one)."""
        kin_a = self.arm_a.kinematics(q_a)
        if self._others:
            return self.evaluate(kin_a, kin_b).grad_a
        plan = self._plan
        return _cost_kernels.grad_a(self._snapshot(kin_a), self._snapshot(kin_b), plan.data[0], plan.data[1],
                                    plan.obstacles, plan.plan, plan.shapes)

    def grad_a_at_many(self, Q_a: np.ndarray, kin_b: ArmKinematics) -> np.ndarray:
        """dH/dq_a (m, n_a) at each row of ``Q_a`` (m, n_a), arm B at its snapshot ``kin_b``: row k is
        ``evaluate(arm_a.kinematics(Q_a[k]), kin_b).grad_a`` to the last bit, without what does not
        depend on q_a (B's own terms, B's forces of h_C, the per-term results): Arm.kinematics_many,
        then one compiled call of the cost for all rows (one row: :meth:`grad_a_at`, cheaper without
        the stacking). With user terms in the list, it is that evaluation row by row."""
        Q_a = np.asarray(Q_a, dtype=float)
        if Q_a.shape == (1, self.arm_a.dof):
            return self.grad_a_at(Q_a[0], kin_b)[None, :]
        if self._others:
            rows = [self.evaluate(self.arm_a.kinematics(q), kin_b).grad_a for q in Q_a]
            return np.array(rows).reshape(len(rows), self.arm_a.dof)
        plan = self._plan
        return _cost_kernels.grad_a_many(
            self.arm_a.kinematics_many(Q_a),
            self._snapshot(kin_b), plan.data[0], plan.data[1], plan.obstacles, plan.plan, plan.shapes)

    def _fused(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> tuple:
        """The compiled call: (H, dH/dq_a, dH/dq_b, per-term values, margins, violation flags)."""
        plan = self._plan
        # a_only left out: the kernel is compiled with it constant (its default), not as a runtime flag
        return _cost_kernels.constraint_cost(self._snapshot(kin_a), self._snapshot(kin_b), plan.data[0], plan.data[1],
                                             plan.obstacles, plan.plan, plan.shapes)

    @staticmethod
    def _snapshot(kin: ArmKinematics) -> tuple[np.ndarray, ...]:
        """A snapshot's arrays in the order the kernels take them."""
        return (kin.q, kin.J_tool, kin.dJ_tool_dq, kin.sphere_centres, kin.sphere_jacobians)

    def _checked(self, term: CostTerm, kin_a: ArmKinematics, kin_b: ArmKinematics) -> TermValue:
        """A term's result with its shapes and finiteness checked (a clear error, never a NaN H)."""
        r = term.evaluate(kin_a, kin_b)
        if np.shape(r.grad_a) != (self.arm_a.dof,) or np.shape(r.grad_b) != (self.arm_b.dof,):
            raise ValueError(f"cost term {term.name!r}: gradients of shape {np.shape(r.grad_a)}, "
                             f"{np.shape(r.grad_b)}, expected ({self.arm_a.dof},), ({self.arm_b.dof},)")
        if not (np.isfinite(r.value) and np.isfinite(r.grad_a).all() and np.isfinite(r.grad_b).all()):
            raise ValueError(f"cost term {term.name!r}: non-finite value or gradient")
        return r

    def evaluate_by_term(self, kin_a: ArmKinematics, kin_b: ArmKinematics) -> CostEvaluation:
        """:meth:`evaluate` as the sum of each term's ``evaluate``, one Python call per term."""
        grad_a = np.zeros(self.arm_a.dof)
        grad_b = np.zeros(self.arm_b.dof)
        values, margins, violated = {}, {}, {}
        total = 0.0
        for name, term in zip(self._names, self._term_list, strict=True):
            r = self._checked(term, kin_a, kin_b)
            total += r.value
            grad_a += r.grad_a
            grad_b += r.grad_b
            values[name], margins[name], violated[name] = r.value, r.margin, r.violated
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
