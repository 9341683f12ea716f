"""Properties of the cost terms (eqs 3-6), their edge cases and the chosen defaults."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hsc
from hsc.costs import barrier
from hsc.robots.dh import homogeneous

SETTINGS = settings(max_examples=60, deadline=None)


def moved_b(system: hsc.DualArmSystem, offset: np.ndarray) -> hsc.DualArmSystem:
    """The paper system with arm B's base shifted by ``offset`` [m] (world)."""
    xyz = (system.arm_b.T_world_base[:3, 3] + offset).tolist()
    return hsc.paper_system(overrides={"arm_b.base_xyz": xyz})


@SETTINGS
@given(joint=st.integers(0, 5), t1=st.floats(0.0, 0.499), t2=st.floats(0.0, 0.499), upper=st.booleans())
def test_joint_limit_cost_minimal_at_mid_and_growing_to_limits(system, joint, t1, t2, upper):
    arm = system.arm_a
    term = [t for t in system.cost.term_list if t.name == "joint_limits_a"][0]
    kb = system.arm_b.kinematics(system.arm_b.mid_configuration())

    def h(t: float) -> float:  # joint moved a fraction t of the range from mid toward a limit
        q = arm.mid_configuration()
        q[joint] += (1 if upper else -1) * t * arm.joint_range()[joint]
        return term.evaluate(arm.kinematics(q), kb).value

    lo, hi = sorted((t1, t2))
    assert h(0.0) <= h(lo) + 1e-15
    assert h(lo) <= h(hi) + 1e-15
    if hi - lo > 0.05 and hi > 0.3:
        assert h(hi) > h(lo)


@SETTINGS
@given(seed=st.integers(0, 10_000))
def test_total_is_sum_of_terms(system, seed):
    rng = np.random.default_rng(seed)
    qa, qb = system.arm_a.random_configuration(rng), system.arm_b.random_configuration(rng)
    e = system.cost.evaluate_q(qa, qb)
    assert e.value == pytest.approx(sum(e.terms.values()), rel=1e-12)
    assert system.cost.terms(qa, qb) == e.terms
    H, ga, gb = system.cost.value_and_grad(qa, qb)
    assert e.value == H and np.array_equal(ga, e.grad_a) and np.array_equal(gb, e.grad_b)


@SETTINGS
@given(seed=st.integers(0, 10_000), dx=st.floats(-0.6, 0.6), dy=st.floats(-0.6, 0.6))
def test_collision_cost_bounded_by_closest_pair(system, seed, dx, dy):
    """rho e^{-a d} / d of the closest pair <= h_C <= Sa*Sb times that: h_C blows up as the
    closest distance goes to 0 and vanishes as the arms separate."""
    sys2 = moved_b(system, np.array([dx, dy, 0.0]))
    rng = np.random.default_rng(seed)
    qa, qb = sys2.arm_a.random_configuration(rng), sys2.arm_b.random_configuration(rng)
    ka, kb = sys2.arm_a.kinematics(qa), sys2.arm_b.kinematics(qb)
    term = [t for t in sys2.cost.term_list if t.name == "collision_ab"][0]
    d = term.distances(ka, kb)
    f_closest = float(barrier(np.array([d.min()]), sys2.params.cost.collision)[0][0])
    value = term.evaluate(ka, kb).value
    assert f_closest <= value * (1 + 1e-12)
    assert value <= d.size * f_closest * (1 + 1e-12)


def test_collision_cost_vanishes_far_and_explodes_at_contact(system):
    qa, qb = system.configuration("home")
    far = moved_b(system, np.array([5.0, 5.0, 0.0])).cost.evaluate_q(qa, qb)
    assert far.terms["collision_ab"] < 1e-30
    values = []
    for gap in (0.3, 0.15, 0.1, 0.05, 0.02, 0.005):  # move B until the closest pair is `gap` apart
        offset = np.zeros(3)
        sys2 = system
        for _ in range(30):
            e = sys2.cost.evaluate_q(qa, qb)
            offset[1] -= e.margins["collision_ab"] - gap
            sys2 = moved_b(system, offset)
            if abs(sys2.cost.evaluate_q(qa, qb).margins["collision_ab"] - gap) < 1e-4:
                break
        values.append(sys2.cost.evaluate_q(qa, qb).terms["collision_ab"])
    assert all(b > a for a, b in zip(values, values[1:], strict=False))
    assert values[-1] > 1e3 * values[0]


def test_edges_are_finite_and_flagged(system):
    arm_a, arm_b = system.arm_a, system.arm_b
    qa, qb = system.configuration("home")
    cases = {
        "at a limit": (np.where(np.arange(6) == 1, arm_a.q_max, qa), qb, "joint_limits_a"),
        "beyond a limit": (np.where(np.arange(6) == 2, arm_a.q_min - 0.2, qa), qb, "joint_limits_a"),
        "wrist singular": (np.where(np.arange(6) == 4, 0.0, qa), qb, "singularity_a"),
        "arm B at q = 0 (singular)": (qa, np.zeros(6), "singularity_b"),
    }
    for label, (q1, q2, term) in cases.items():
        e = system.cost.evaluate_q(q1, q2)
        assert e.violated[term], label
        assert np.isfinite(e.value) and np.all(np.isfinite(e.grad_a)) and np.all(np.isfinite(e.grad_b)), label
    # interpenetrating arms: B's base moved onto A's base
    offset = arm_a.T_world_base[:3, 3] - arm_b.T_world_base[:3, 3]
    e = moved_b(system, offset).cost.evaluate_q(qa, qb)
    assert e.violated["collision_ab"] and e.margins["collision_ab"] < 0
    assert np.isfinite(e.value) and np.all(np.isfinite(e.grad_a)) and np.all(np.isfinite(e.grad_b))
    # the gradient still points out of the violation: a step against it lowers H
    H, ga, gb = moved_b(system, offset).cost.value_and_grad(qa, qb)
    H2, _, _ = moved_b(system, offset).cost.value_and_grad(qa - 1e-4 * ga / np.linalg.norm(ga), qb)
    assert H2 < H
    # gripper pushed into the belt
    qg = system.configuration("grasp")[0].copy()
    qg[1] += 0.25
    e = system.cost.evaluate_q(qg, qb)
    assert e.violated["environment_a"] and np.all(np.isfinite(e.grad_a))


def test_barrier_is_c1_at_floor_and_linear_below():
    p = hsc.CollisionParams()
    x = np.array([p.floor - 1e-9, p.floor, p.floor + 1e-9, -0.5, 0.0])
    f, df = barrier(x, p)
    assert f[0] == pytest.approx(f[1], rel=1e-5) and f[2] == pytest.approx(f[1], rel=1e-5)
    assert df[0] == df[1] == pytest.approx(df[2], rel=1e-5)
    assert f[3] == pytest.approx(f[1] + df[1] * (-0.5 - p.floor))
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(df))


def test_defaults_negligible_far_and_steep_near():
    """The documented default shapes: gradient large within ~0.10-0.15 m of a collision and in
    the last ~10 % of a joint range, negligible beyond ~0.3 m / 30 %."""
    col, env, jl = hsc.CollisionParams(), hsc.EnvironmentParams(), hsc.JointLimitParams()
    slope = lambda p, x: abs(float(barrier(np.array([x]), p)[1][0]))  # noqa: E731
    value = lambda p, x: float(barrier(np.array([x]), p)[0][0])  # noqa: E731
    assert slope(col, 0.10) > 0.5 and slope(col, 0.15) > 0.1  # [N per pair]
    assert slope(col, 0.10) > 1e3 * slope(col, 0.40)
    assert value(col, 0.5) < 1e-5
    assert slope(jl, 0.10) > 1e3 * slope(jl, 0.30) and value(jl, 0.5) < 1e-7
    assert slope(env, 0.02) > 1e2 * slope(env, 0.10)


def test_home_configuration_cost_is_small(system):
    e = system.cost.evaluate_q(*system.configuration("home"))
    assert e.terms["collision_ab"] < 0.1 and not e.any_violated  # B's camera is 0.25 m from A's gripper
    assert system.cost.evaluate_q(*system.configuration("pregrasp")).terms["collision_ab"] > 1.0


def test_self_collision_off_by_default_and_finite_when_on(system):
    assert not any(n.startswith("self_collision") for n in system.cost.names)
    params = hsc.SystemParams(cost=hsc.CostParams(self_collision=hsc.SelfCollisionParams(enabled=True)))
    sys2 = hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, params)
    qa, qb = system.configuration("home")
    folded = qa.copy()
    folded[2] = system.arm_a.q_max[2] - 0.05  # elbow folded onto the upper arm
    e_home, e_folded = sys2.cost.evaluate_q(qa, qb), sys2.cost.evaluate_q(folded, qb)
    assert e_folded.terms["self_collision_a"] > e_home.terms["self_collision_a"]


def test_box_and_plane_distances():
    box = hsc.Box("b", np.array([0.0, 0.0, 0.5]), np.array([1.0, 0.5, 0.5]))
    pts = np.array([[0, 0, 1.5], [2.0, 0, 0.5], [0, 0, 0.9], [2.0, 1.5, 0.5]])
    d, g = box.signed_distance(pts)
    assert np.allclose(d, [0.5, 1.0, -0.1, np.sqrt(2)])
    assert np.allclose(g[0], [0, 0, 1]) and np.allclose(g[2], [0, 0, 1])
    assert np.allclose(g[3], [1 / np.sqrt(2), 1 / np.sqrt(2), 0])
    rotated = hsc.Box("r", np.zeros(3), np.array([1.0, 0.1, 0.1]),
                      homogeneous(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]), np.zeros(3))[:3, :3])
    assert np.allclose(rotated.signed_distance(np.array([[0.0, 1.5, 0.0]]))[0], [0.5])
    plane = hsc.Plane("p", np.zeros(3), np.array([0, 0, 2.0]))
    assert np.allclose(plane.signed_distance(pts)[0], pts[:, 2])


def test_invalid_parameters_name_the_parameter():
    for cls, field in ((hsc.CollisionParams, "rho"), (hsc.JointLimitParams, "alpha"),
                       (hsc.EnvironmentParams, "beta"), (hsc.SingularityParams, "gamma_linear")):
        for bad in (0.0, -1.0, float("nan"), float("inf")):
            with pytest.raises(hsc.InvalidParameter, match=f"{cls.__name__}.{field}"):
                cls(**{field: bad})
    with pytest.raises(hsc.InvalidParameter, match="min_joint_gap"):
        hsc.SelfCollisionParams(min_joint_gap=0)


def test_parameter_toml_round_trip_and_overrides(tmp_path):
    params = hsc.SystemParams().with_overrides({"cost.collision.rho": 0.05, "cost.self_collision.enabled": True})
    assert params.cost.collision.rho == 0.05 and params.cost.self_collision.enabled
    path = tmp_path / "params.toml"
    params.save(path)
    assert hsc.SystemParams.load(path) == params
    with pytest.raises(hsc.InvalidParameter, match="unknown parameter"):
        params.with_overrides({"cost.collision.nope": 1.0})
    path.write_text("[cost.collision]\nrho = -1.0\n")
    with pytest.raises(hsc.InvalidParameter, match="CollisionParams.rho"):
        hsc.SystemParams.load(path)
    path.write_text("[cost.collision\nrho = ")
    with pytest.raises(hsc.InvalidParameter, match="cannot read"):
        hsc.SystemParams.load(path)
    path.write_text("[cost.collision]\nrho = 'big'\n")
    with pytest.raises(hsc.InvalidParameter, match="number"):
        hsc.SystemParams.load(path)


def _assert_same_evaluation(fused, by_term) -> None:
    """The fused kernel runs the same per-term kernels in the same order: equal to the last bit."""
    assert list(fused.terms) == list(by_term.terms)
    assert fused.terms == by_term.terms and fused.margins == by_term.margins and fused.violated == by_term.violated
    assert fused.value == by_term.value
    assert np.array_equal(fused.grad_a, by_term.grad_a) and np.array_equal(fused.grad_b, by_term.grad_b)
    assert fused.value == pytest.approx(sum(by_term.terms.values()), rel=1e-12)


def _random_near_named(system, rng, scale):
    names = list(system.layout.configurations)
    qa, qb = system.configuration(names[rng.integers(len(names))])
    return qa + rng.normal(0, scale, qa.size), qb + rng.normal(0, scale, qb.size)


@SETTINGS
@given(seed=st.integers(0, 10_000), scale=st.sampled_from([0.02, 0.2, 1.0]))
def test_fused_evaluate_equals_sum_of_term_evaluations(system, seed, scale):
    """ConstraintCost.evaluate (one compiled call) == summing each CostTerm.evaluate."""
    rng = np.random.default_rng(seed)
    qa, qb = _random_near_named(system, rng, scale)
    ka, kb = system.arm_a.kinematics(qa), system.arm_b.kinematics(qb)
    by_term = system.cost.evaluate_by_term(ka, kb)
    _assert_same_evaluation(system.cost.evaluate(ka, kb), by_term)
    # and evaluate_by_term is the plain sum of the public term objects
    results = [t.evaluate(ka, kb) for t in system.cost.term_list]
    assert by_term.value == sum(r.value for r in results)
    assert np.array_equal(by_term.grad_a, np.sum([r.grad_a for r in results], axis=0))
    assert by_term.violated == {t.name: r.violated for t, r in zip(system.cost.term_list, results, strict=True)}


@pytest.mark.parametrize("self_collision, use_environment", [(True, True), (True, False), (False, False)])
def test_fused_evaluate_with_optional_terms(system, self_collision, use_environment):
    params = hsc.SystemParams(cost=hsc.CostParams(self_collision=hsc.SelfCollisionParams(enabled=self_collision),
                                                  use_environment=use_environment))
    sys2 = hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, params, layout=system.layout)
    assert any(n.startswith("self_collision") for n in sys2.cost.names) == self_collision
    assert any(n.startswith("environment") for n in sys2.cost.names) == use_environment
    rng = np.random.default_rng(3)
    for _ in range(20):
        qa, qb = _random_near_named(sys2, rng, 0.3)
        ka, kb = sys2.arm_a.kinematics(qa), sys2.arm_b.kinematics(qb)
        _assert_same_evaluation(sys2.cost.evaluate(ka, kb), sys2.cost.evaluate_by_term(ka, kb))


def test_fused_evaluate_with_a_seven_dof_arm(seven_dof_system):
    rng = np.random.default_rng(4)
    for _ in range(10):
        qa = seven_dof_system.arm_a.random_configuration(rng)
        qb = seven_dof_system.arm_b.random_configuration(rng)
        ka, kb = seven_dof_system.arm_a.kinematics(qa), seven_dof_system.arm_b.kinematics(qb)
        _assert_same_evaluation(seven_dof_system.cost.evaluate(ka, kb), seven_dof_system.cost.evaluate_by_term(ka, kb))


def test_replaced_term_list_is_evaluated(system):
    """A cost whose term_list was replaced evaluates the new list (re-planned, still fused)."""
    params = hsc.SystemParams()
    sys2 = hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, params, layout=system.layout)
    sys2.cost.term_list = sys2.cost.term_list[:4]
    ka, kb = (arm.kinematics(q) for arm, q in zip((sys2.arm_a, sys2.arm_b), system.configuration("home"),
                                                   strict=True))
    e = sys2.cost.evaluate(ka, kb)
    assert list(e.terms) == ["joint_limits_a", "singularity_a", "joint_limits_b", "singularity_b"]


def _assert_grad_a_at_is_evaluate(cost, arm_a, q_a, kin_b) -> None:
    """ConstraintCost.grad_a_at (B's terms and forces skipped) == the full evaluation's dH/dq_a, bitwise,
    alone and as one row of grad_a_at_many between two other configurations."""
    want = cost.evaluate(arm_a.kinematics(q_a), kin_b).grad_a
    assert np.array_equal(cost.grad_a_at(q_a, kin_b), want)
    rows = cost.grad_a_at_many(np.array([q_a + 0.1, q_a, q_a - 0.1]), kin_b)
    assert rows.shape == (3, arm_a.dof) and np.array_equal(rows[1], want)
    assert np.array_equal(rows[0], cost.evaluate(arm_a.kinematics(q_a + 0.1), kin_b).grad_a)


@pytest.mark.parametrize("self_collision, use_environment", [(True, True), (False, True), (False, False)])
def test_grad_a_at_equals_the_full_evaluation(system, self_collision, use_environment):
    """The controller's difference steps (grad_qA H at perturbed q_A, B fixed) take the A-only path."""
    params = hsc.SystemParams(cost=hsc.CostParams(self_collision=hsc.SelfCollisionParams(enabled=self_collision),
                                                  use_environment=use_environment))
    sys2 = hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, params, layout=system.layout)
    rng = np.random.default_rng(11)
    for scale in (0.02, 0.2, 1.0):
        for _ in range(10):
            qa, qb = _random_near_named(sys2, rng, scale)
            _assert_grad_a_at_is_evaluate(sys2.cost, sys2.arm_a, qa, sys2.arm_b.kinematics(qb))
    qa, qb = sys2.configuration("pregrasp")  # A at the cube, close to B: every term of A matters
    _assert_grad_a_at_is_evaluate(sys2.cost, sys2.arm_a, qa + 1e-5, sys2.arm_b.kinematics(qb))


def test_grad_a_at_with_a_seven_dof_arm_and_a_user_term(seven_dof_system, system):
    rng = np.random.default_rng(5)
    for _ in range(10):
        qa = seven_dof_system.arm_a.random_configuration(rng)
        kb = seven_dof_system.arm_b.kinematics(seven_dof_system.arm_b.random_configuration(rng))
        _assert_grad_a_at_is_evaluate(seven_dof_system.cost, seven_dof_system.arm_a, qa, kb)
    from tests.extra_term import ToolSeparationCost  # a user term: grad_a_at is the full evaluation

    extended = hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, system.params, system.layout,
                                 terms=[*system.cost.term_list, ToolSeparationCost()])
    qa, qb = _random_near_named(system, rng, 0.2)
    kb = system.arm_b.kinematics(qb)
    _assert_grad_a_at_is_evaluate(extended.cost, system.arm_a, qa, kb)
    assert not np.array_equal(extended.cost.grad_a_at(qa, kb), system.cost.grad_a_at(qa, kb))
