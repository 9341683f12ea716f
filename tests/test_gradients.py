"""Every analytic derivative against finite differences (Richardson-extrapolated central
differences), on at least 100 random configurations per term, for the paper's arms and for a
7-DoF arm."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import hsc
from hsc.costs import manipulability_and_grad
from tests.conftest import near

N_CONFIGS = 100
REL_TOL = 1e-6


def fd_grad(f: Callable[[np.ndarray], float], x: np.ndarray, h: float = 1e-5) -> np.ndarray:
    g = np.empty_like(x)
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = h
        g[k] = (8 * (f(x + e) - f(x - e)) - (f(x + 2 * e) - f(x - 2 * e))) / (12 * h)
    return g


def fd_jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-5) -> np.ndarray:
    cols = []
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((8 * (f(x + e) - f(x - e)) - (f(x + 2 * e) - f(x - 2 * e))) / (12 * h))
    return np.stack(cols, axis=-1)


def rel_error(analytic: np.ndarray, numeric: np.ndarray, floor: float = 1e-12) -> float:
    return float(np.abs(analytic - numeric).max() / max(np.abs(numeric).max(), floor))


def configurations(system: hsc.DualArmSystem, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Half uniform inside the limits (5 % margin), half near the scene's close configurations,
    where collision and environment gradients are large."""
    rng = np.random.default_rng(seed)
    a, b = system.arm_a, system.arm_b
    out = [(a.random_configuration(rng, 0.05), b.random_configuration(rng, 0.05)) for _ in range(N_CONFIGS // 2)]
    if system.layout is not None and a.dof == 6:
        bases = [system.configuration(n) for n in ("pregrasp", "grasp")]
    else:
        bases = [(a.mid_configuration(), b.random_configuration(rng, 0.2))]
    while len(out) < N_CONFIGS:
        qa, qb = bases[len(out) % len(bases)]
        out.append((near(qa, a, rng, 0.3), near(qb, b, rng, 0.3)))
    return out


def check_term(system: hsc.DualArmSystem, term: hsc.costs.CostTerm, seed: int) -> None:
    a, b = system.arm_a, system.arm_b
    worst = 0.0
    for qa, qb in configurations(system, seed):
        r = term.evaluate(a.kinematics(qa), b.kinematics(qb))
        fa = fd_grad(lambda x, qb=qb: term.evaluate(a.kinematics(x), b.kinematics(qb)).value, qa)
        fb = fd_grad(lambda x, qa=qa: term.evaluate(a.kinematics(qa), b.kinematics(x)).value, qb)
        both_fd, both = np.concatenate([fa, fb]), np.concatenate([r.grad_a, r.grad_b])
        # finite differences carry round-off noise ~ |value| * 1e-16 / h; components far below
        # the value's scale are compared at that noise level instead of relatively
        err = rel_error(both, both_fd, floor=1e-4 * max(abs(r.value), 1e-12))
        worst = max(worst, err)
        assert err < REL_TOL, (term.name, qa, qb, both, both_fd)
    print(f"{term.name}: worst relative error {worst:.2e}")


def terms_of(system: hsc.DualArmSystem) -> list[hsc.costs.CostTerm]:
    params = hsc.CostParams(self_collision=hsc.SelfCollisionParams(enabled=True))
    cost = hsc.ConstraintCost(system.arm_a, system.arm_b, system.environment, params)
    return list(cost.term_list)


PAPER_TERMS = ["joint_limits_a", "joint_limits_b", "singularity_a", "singularity_b", "collision_ab",
               "environment_a", "environment_b", "self_collision_a", "self_collision_b"]


@pytest.mark.parametrize("name", PAPER_TERMS)
def test_paper_term_gradients(system: hsc.DualArmSystem, name: str) -> None:
    term = {t.name: t for t in terms_of(system)}[name]
    check_term(system, term, seed=PAPER_TERMS.index(name))


@pytest.mark.parametrize("name", PAPER_TERMS)
def test_seven_dof_term_gradients(seven_dof_system: hsc.DualArmSystem, name: str) -> None:
    term = {t.name: t for t in terms_of(seven_dof_system)}[name]
    check_term(seven_dof_system, term, seed=100 + PAPER_TERMS.index(name))


def test_environment_gradients_with_tilted_obstacles(system: hsc.DualArmSystem) -> None:
    """h_E with a tilted plane and a rotated box in the arms' reach: every component of the
    obstacles' normals takes part (the paper scene's floor and table are axis aligned)."""
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    tilted = hsc.Environment((hsc.Plane("slope", np.array([0.0, 0.0, 0.1]), np.array([0.3, -0.2, 1.0])),
                              hsc.Box("crate", np.array([0.4, 0.3, 0.3]), np.array([0.2, 0.15, 0.1]), R)))
    a, b = system.arm_a, system.arm_b
    for side, arm, other in ((0, a, b), (1, b, a)):
        term = hsc.costs.EnvironmentCost(side, arm, other, tilted, system.params.cost.environment)
        check_term(system, term, seed=200 + side)


def test_total_gradient_matches_finite_differences(system: hsc.DualArmSystem) -> None:
    for qa, qb in configurations(system, seed=7)[::5]:
        H, ga, gb = system.cost.value_and_grad(qa, qb)
        fa = fd_grad(lambda x, qb=qb: system.cost.value_and_grad(x, qb)[0], qa)
        fb = fd_grad(lambda x, qa=qa: system.cost.value_and_grad(qa, x)[0], qb)
        assert rel_error(np.concatenate([ga, gb]), np.concatenate([fa, fb]), 1e-4 * H) < REL_TOL


@pytest.mark.parametrize("which", ["paper_a", "paper_b", "seven"])
def test_kinematic_derivatives(system: hsc.DualArmSystem, seven_dof_system: hsc.DualArmSystem,
                               which: str) -> None:
    arm = {"paper_a": system.arm_a, "paper_b": system.arm_b, "seven": seven_dof_system.arm_a}[which]
    rng = np.random.default_rng(3)
    for _ in range(N_CONFIGS):
        q = arm.random_configuration(rng)
        kin = arm.kinematics(q)
        # tool linear Jacobian = d(tool position)/dq
        Jv = fd_jacobian(lambda x: arm.kinematics(x).T_world_tool[:3, 3].copy(), q)
        assert rel_error(kin.J_tool[:3], Jv) < REL_TOL
        # angular part: R_dot R^T = [w]x
        dR = fd_jacobian(lambda x: arm.kinematics(x).T_world_tool[:3, :3].copy(), q)
        R = kin.T_world_tool[:3, :3]
        for k in range(arm.dof):
            W = dR[:, :, k] @ R.T
            w = np.array([W[2, 1], W[0, 2], W[1, 0]])
            assert np.abs(w - kin.J_tool[3:, k]).max() < 1e-7
        dJ = fd_jacobian(lambda x: arm.kinematics(x).J_tool.copy(), q)
        assert rel_error(np.moveaxis(kin.dJ_tool_dq, 0, -1), dJ) < REL_TOL
        Js = fd_jacobian(lambda x: arm.kinematics(x).sphere_centres.copy(), q)
        assert rel_error(kin.sphere_jacobians, Js) < REL_TOL


def test_manipulability_gradient_on_random_matrices() -> None:
    """dw/dq of w = prod(sigma) for a synthetic smooth A(q), square and rectangular."""
    rng = np.random.default_rng(11)
    weights = np.array([2.0, 2.0, 2.0, 1.0, 1.0, 1.0])
    for rows, n in ((6, 6), (6, 7), (6, 5)):
        A0, A1, A2 = rng.normal(size=(3, rows, n))

        def A_of(q, A0=A0, A1=A1, A2=A2):  # A(q) = A0 + A1 sum_k sin q_k + A2 cos q_0
            return A0 + A1 * np.sin(q).sum() + A2 * np.cos(q[0])

        def dA_of(q, A1=A1, A2=A2):
            out = np.array([A1 * np.cos(qk) for qk in q])
            out[0] -= A2 * np.sin(q[0])
            return out

        for _ in range(N_CONFIGS):
            q = rng.uniform(-2, 2, n)
            w, g = manipulability_and_grad(A_of(q), dA_of(q), weights)
            fd = fd_grad(lambda x, A_of=A_of, dA_of=dA_of: manipulability_and_grad(A_of(x), dA_of(x), weights)[0], q)
            assert rel_error(g, fd, 1e-12) < REL_TOL
