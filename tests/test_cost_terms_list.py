"""H as a list of terms: ConstraintCost(terms=...) / DualArmSystem(terms=...) with a user term
from its own file (tests/extra_term.py), reordered and partial built-in lists, repeated terms."""

from __future__ import annotations

import numpy as np
import pytest

import hsc
from hsc.costs import CostTerm, TermValue
from tests.extra_term import ToolSeparationCost
from tests.test_gradients import check_term


def _snapshots(system, name="pregrasp", scale=0.0, seed=0):
    rng = np.random.default_rng(seed)
    qa, qb = system.configuration(name)
    qa, qb = qa + rng.normal(0, scale, qa.size), qb + rng.normal(0, scale, qb.size)
    return system.arm_a.kinematics(qa), system.arm_b.kinematics(qb)


def _extended(system, *extra):
    return hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, system.params, system.layout,
                             terms=[*system.cost.term_list, *extra])


def test_user_term_gradients_by_finite_differences(system):
    check_term(system, ToolSeparationCost(), seed=5)


def test_user_term_is_part_of_h(system):
    """The former crash (a CostTerm appended to the system's terms) now adds the term to H."""
    extended = _extended(system, ToolSeparationCost())
    assert extended.cost.names == (*system.cost.names, "tool_separation")
    for seed in range(5):
        ka, kb = _snapshots(system, scale=0.2, seed=seed)
        base, e = system.cost.evaluate(ka, kb), extended.cost.evaluate(ka, kb)
        mine = ToolSeparationCost().evaluate(ka, kb)
        assert mine.value > 1e-4
        assert e.terms["tool_separation"] == mine.value
        assert e.value == pytest.approx(base.value + mine.value, rel=1e-12)
        assert np.allclose(e.grad_a, base.grad_a + mine.grad_a, rtol=1e-12, atol=1e-14)
        assert np.allclose(e.grad_b, base.grad_b + mine.grad_b, rtol=1e-12, atol=1e-14)
        by_term = extended.cost.evaluate_by_term(ka, kb)
        assert e.terms == by_term.terms and e.margins == by_term.margins and e.violated == by_term.violated
        assert e.value == by_term.value  # H summed in list order on both paths
        assert np.allclose(e.grad_a, by_term.grad_a, rtol=1e-12, atol=1e-14)


def test_user_term_first_and_twice(system):
    """A user term anywhere in the list, and a term listed twice, each count once per listing."""
    base = list(system.cost.term_list)
    extra = ToolSeparationCost()
    cost = hsc.ConstraintCost(system.arm_a, system.arm_b, system.environment, system.params.cost,
                              terms=[extra, *base, base[4], extra])
    assert cost.names[0] == "tool_separation" and cost.names[-1] == "tool_separation#2"
    assert cost.names[-2] == "collision_ab#2"
    ka, kb = _snapshots(system, scale=0.2, seed=1)
    e, ref = cost.evaluate(ka, kb), system.cost.evaluate(ka, kb)
    mine, collision = extra.evaluate(ka, kb), base[4].evaluate(ka, kb)
    assert e.value == pytest.approx(ref.value + 2 * mine.value + collision.value, rel=1e-12)
    assert np.allclose(e.grad_a, ref.grad_a + 2 * mine.grad_a + collision.grad_a, rtol=1e-12, atol=1e-14)
    assert e.terms["collision_ab#2"] == e.terms["collision_ab"] == ref.terms["collision_ab"]


@pytest.mark.parametrize("pick", [
    lambda ts: ts[::-1],  # reversed
    lambda ts: [t for t in ts if not t.name.startswith("environment")],  # no h_E
    lambda ts: [ts[6], ts[4], ts[0]],  # partial, out of order
    lambda ts: [*ts, ts[0], ts[6]],  # repeats
    lambda ts: [ts[3]],  # one term
])
def test_any_built_in_list_is_fused_and_equals_the_terms(system, pick):
    terms = pick(list(system.cost.term_list))
    cost = hsc.ConstraintCost(system.arm_a, system.arm_b, system.environment, system.params.cost, terms=terms)
    assert len(cost._plan.indices) == len(terms)  # all built in: one compiled call
    for seed in range(5):
        ka, kb = _snapshots(system, scale=0.3, seed=seed)
        fused, by_term = cost.evaluate(ka, kb), cost.evaluate_by_term(ka, kb)
        assert list(fused.terms) == list(cost.names)
        assert fused.terms == by_term.terms and fused.margins == by_term.margins
        assert fused.violated == by_term.violated and fused.value == by_term.value
        assert np.array_equal(fused.grad_a, by_term.grad_a) and np.array_equal(fused.grad_b, by_term.grad_b)


def test_built_ins_of_other_arms_or_parameters_are_not_mixed_up(system, seven_dof_system):
    """Built-in terms whose data differ from their slot (other rho, other obstacles' mask, other
    arms) are evaluated by themselves; H still equals the sum of the terms."""
    p = system.params.cost
    stiff = hsc.costs.SingularityCost(0, system.arm_a, system.arm_b,
                                      hsc.SingularityParams(gamma_linear=2.0 * p.singularity.gamma_linear))
    normalised = hsc.costs.JointLimitCost(1, system.arm_b, system.arm_a,
                                          hsc.JointLimitParams(normalised=not p.joint_limits.normalised))
    terms = [*system.cost.term_list, stiff, normalised]
    cost = hsc.ConstraintCost(system.arm_a, system.arm_b, system.environment, p, terms=terms)
    assert set(cost._others) == {len(terms) - 2, len(terms) - 1}
    ka, kb = _snapshots(system, scale=0.3, seed=2)
    e, by_term = cost.evaluate(ka, kb), cost.evaluate_by_term(ka, kb)
    assert e.terms == by_term.terms and e.value == by_term.value
    assert np.allclose(e.grad_a, by_term.grad_a, rtol=1e-12, atol=1e-14)
    assert np.allclose(e.grad_b, by_term.grad_b, rtol=1e-12, atol=1e-14)
    assert e.terms["singularity_a#2"] != e.terms["singularity_a"]


def test_replacing_term_list_replans(system):
    cost = hsc.ConstraintCost(system.arm_a, system.arm_b, system.environment, system.params.cost)
    cost.term_list = (*cost.term_list, ToolSeparationCost())
    ka, kb = _snapshots(system)
    e = cost.evaluate(ka, kb)
    assert "tool_separation" in e.terms
    assert e.value == pytest.approx(system.cost.evaluate(ka, kb).value + e.terms["tool_separation"], rel=1e-12)


class _Broken(CostTerm):
    name = "broken"

    def __init__(self, grad_size: int, value: float = 0.0) -> None:
        self.grad_size, self.value = grad_size, value

    def evaluate(self, kin_a, kin_b) -> TermValue:
        return TermValue(self.value, np.zeros(self.grad_size), np.zeros(kin_b.q.size), 0.0, False)


def test_bad_terms_give_clear_errors(system):
    with pytest.raises(TypeError, match="CostTerm"):
        hsc.ConstraintCost(system.arm_a, system.arm_b, system.environment, system.params.cost, terms=[object()])
    ka, kb = _snapshots(system)
    for term, match in ((_Broken(2), "shape"), (_Broken(system.arm_a.dof, np.nan), "non-finite")):
        cost = hsc.ConstraintCost(system.arm_a, system.arm_b, system.environment, system.params.cost,
                                  terms=[*system.cost.term_list, term])
        with pytest.raises(ValueError, match=match):
            cost.evaluate(ka, kb)
