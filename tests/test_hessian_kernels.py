"""The analytic Hessian-vector products of H with respect to q_A (hsc._hessian_kernels,
ConstraintCost.hessian_a_times): every term kind against central differences of its own gradient,
where each term is large, and the skipped sphere pairs within their bound."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import hsc
from hsc import _hessian_kernels
from hsc.costs import (
    CollisionCost,
    ConstraintCost,
    EnvironmentCost,
    JointLimitCost,
    SelfCollisionCost,
    SingularityCost,
)
from hsc.environment import Box, Environment, Plane

H_STEP = 1e-6  # [rad] central differences: truncation O(h^2)


@pytest.fixture(scope="module")
def system():
    return hsc.paper_system()


def _central(cost, q_a, kin_b, V):
    out = np.zeros_like(V)
    for k in range(V.shape[1]):
        plus = cost.evaluate(cost.arm_a.kinematics(q_a + H_STEP * V[:, k]), kin_b).grad_a
        minus = cost.evaluate(cost.arm_a.kinematics(q_a - H_STEP * V[:, k]), kin_b).grad_a
        out[:, k] = (plus - minus) / (2.0 * H_STEP)
    return out


def _check(cost, q_a, q_b, rtol=1e-6, seed=0):
    kin_a, kin_b = cost.arm_a.kinematics(q_a), cost.arm_b.kinematics(q_b)
    V = np.random.default_rng(seed).normal(0.0, 1.0, (cost.arm_a.dof, 5))
    got = cost.hessian_a_times(kin_a, kin_b, V)
    want = _central(cost, q_a, kin_b, V)
    scale = np.abs(want).max()
    assert scale > 1e-6, "the term does not curve here: the comparison would mean nothing"
    np.testing.assert_allclose(got, want, rtol=0.0, atol=rtol * scale)
    return scale


def _single(system, term):
    return ConstraintCost(system.arm_a, system.arm_b, system.environment, system.params.cost, [term])


def test_joint_limits_near_a_limit(system):
    arm = system.arm_a
    q_a = arm.mid_configuration()
    q_a[4] = arm.q_max[4] - 0.03  # the wrist 3 cm from its limit
    _check(_single(system, JointLimitCost(0, arm, system.arm_b, system.params.cost.joint_limits)), q_a,
           system.configuration("home")[1])


@pytest.mark.parametrize("near_singular", [False, True])
def test_singularity(system, near_singular):
    arm = system.arm_a
    q_a, q_b = system.configuration("home")
    if near_singular:
        q_a = q_a.copy()
        q_a[4] = 0.02  # the wrist nearly straight: w small, the barrier steep
    params = dataclasses.replace(system.params.cost.singularity, rho=1.0, alpha=5.0)  # a term that matters here
    _check(_single(system, SingularityCost(0, arm, system.arm_b, params)), q_a, q_b, rtol=1e-5)


def test_collision_between_the_arms(system):
    q_a, q_b = system.configuration("pregrasp")
    _check(_single(system, CollisionCost(system.arm_a, system.arm_b, system.params.cost.collision)), q_a, q_b)


def test_environment_planes_and_the_box_edges(system):
    """A plane, a box face, and a box edge and corner (where the distance curves) near arm A's spheres."""
    arm = system.arm_a
    q_a, q_b = system.configuration("pregrasp")
    kin = arm.kinematics(q_a)
    c = kin.sphere_centres[-1]  # the gripper's last sphere
    env = Environment((Plane("floor", np.array([0.0, 0.0, c[2] - 0.08]), np.array([0.0, 0.0, 1.0])),
                       Box("edge", c + np.array([0.1, 0.1, 0.0]), np.array([0.04, 0.04, 0.3]), np.eye(3)),
                       Box("corner", c + np.array([-0.09, 0.08, 0.1]), np.array([0.03, 0.03, 0.03]), np.eye(3))))
    params = dataclasses.replace(system.params.cost.environment, rho=0.02, alpha=20.0)
    _check(_single(system, EnvironmentCost(0, arm, system.arm_b, env, params)), q_a, q_b)


def test_self_collision(system):
    params = dataclasses.replace(system.params.cost.self_collision, enabled=True, rho=0.5, alpha=10.0)
    _check(_single(system, SelfCollisionCost(0, system.arm_a, system.arm_b, params)), *system.configuration("pregrasp"))


def test_the_whole_cost_and_a_user_term(system):
    """The default terms together, and a user term (no compiled curvature: one-sided differences of its
    own gradient) beside them."""
    q_a, q_b = system.configuration("pregrasp")
    _check(system.cost, q_a, q_b)

    class Doubled(CollisionCost):  # a user term: not one of the fused kinds
        name = "doubled_collision"

    user = Doubled(system.arm_a, system.arm_b, system.params.cost.collision)
    cost = ConstraintCost(system.arm_a, system.arm_b, system.environment, system.params.cost,
                          [*system.cost.term_list, user])
    assert cost._others
    _check(cost, q_a, q_b, rtol=1e-3)  # the user term's differences are one-sided: O(h) truncation


def test_the_skipped_pairs_change_the_product_by_less_than_their_bound(system):
    """Leaving out the A-B pairs below 1e-12 H changes the product by under 1e-8 H |g| (the bound of
    hsc._hessian_kernels, "Skipped terms"), and some pairs are skipped."""
    cost = system.cost
    for config in ("pregrasp", "home"):
        q_a, q_b = system.configuration(config)
        kin_a, kin_b = system.arm_a.kinematics(q_a), system.arm_b.kinematics(q_b)
        H = cost.evaluate(kin_a, kin_b).value
        V = np.random.default_rng(1).normal(0.0, 1.0, (6, 4))
        full = cost.hessian_a_times(kin_a, kin_b, V)
        skipped = cost.hessian_a_times(kin_a, kin_b, V, skip=1e-12 * H)
        gap = np.abs(full - skipped).max(axis=0)
        assert np.all(gap <= 1e-8 * H * np.linalg.norm(V, axis=0)), gap
        spheres_b = kin_b.sphere_centres
        dist = np.linalg.norm(kin_a.sphere_centres[:, None, :] - spheres_b[None, :, :], axis=2)
        p = system.params.cost.collision
        cut = _hessian_kernels.skip_distance(1e-12 * H, p.rho, p.alpha, p.beta, p.floor)
        d = dist - kin_a.sphere_radii[:, None] - system.arm_b.sphere_radii[None, :]
        assert (d > cut).sum() > 0


def test_skip_distance_is_where_the_barrier_falls_below(system):
    p = system.params.cost.collision
    for skip in (1e-6, 1e-11, 1e-14):
        d = _hessian_kernels.skip_distance(skip, p.rho, p.alpha, p.beta, p.floor)
        f = p.rho * np.exp(-p.alpha * d) / d ** p.beta
        assert f == pytest.approx(skip, rel=1e-9)
    assert _hessian_kernels.skip_distance(0.0, p.rho, p.alpha, p.beta, p.floor) == np.inf
