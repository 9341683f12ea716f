"""The controller's input bounds and output guard (hsc.control.guard): absurd but finite inputs
are refused by name, and a non-finite intermediate gives the safe command, never a NaN."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

import hsc
from hsc.control import _guidance_kernels
from hsc.control.guard import INPUT_BOUND
from hsc.control.kinematic_utils import scale_to_limits
from hsc.trial import STUDY_PARAMS
from hsc.vision import Feature


@pytest.fixture(scope="module")
def study_system():
    return hsc.paper_system(STUDY_PARAMS)


def _observation(system, **kw):
    objects = system.layout.objects
    q_a, q_b = system.configuration("pregrasp")
    return hsc.Observation(q_a, q_b, kw.pop("cube", objects["cube"].position),
                           kw.pop("target", objects["parallelepiped"].position), **kw)


def test_limits_helpers_never_pass_nan() -> None:
    qdot, scaled = scale_to_limits(np.array([np.nan, 1.0, 0.0]), np.ones(3))
    assert scaled and np.array_equal(qdot, np.zeros(3))
    qdot, scaled = scale_to_limits(np.array([np.inf, 1.0]), np.ones(2))
    assert scaled and np.array_equal(qdot, np.zeros(2))
    assert np.allclose(scale_to_limits(np.array([2.0, 1.0]), np.ones(2))[0], [1.0, 0.5])
    out, changed = _guidance_kernels.clamp(np.array([np.nan, 5.0, -5.0, 0.5]), np.ones(4))
    assert changed and np.array_equal(out, [0.0, 1.0, -1.0, 0.5])


@pytest.mark.parametrize("condition", ["SHR", "THR"])
def test_absurd_finite_inputs_are_refused_by_name(study_system, condition) -> None:
    """The inputs that used to give all-NaN qdot: a master twist ~1e308, a feature |x| > 1e154."""
    controller = hsc.SharedController(study_system, hsc.Condition.parse(condition))
    obs = _observation(study_system)
    with pytest.raises(hsc.InvalidConfiguration, match="master_twist .* magnitude <= 1e\\+06"):
        controller.step(obs, np.full(6, 1e308))
    with pytest.raises(hsc.InvalidConfiguration, match="feature_b.x"):
        controller.step(dataclasses.replace(obs, feature_b=Feature(1e200, 0.0, 0.5)), np.zeros(6))
    with pytest.raises(hsc.InvalidConfiguration, match="object_a"):
        controller.step(_observation(study_system, cube=np.array([1e300, 0.0, 0.0])), np.zeros(6))


def test_inputs_up_to_the_bound_give_finite_commands(study_system) -> None:
    """Hostile but in-bound observations and twists: every command finite, within the rates."""
    rng = np.random.default_rng(7)
    qdot_max_a, qdot_max_b = study_system.arm_a.qdot_max, study_system.arm_b.qdot_max
    for condition in ("SHR", "SH", "THR"):
        controller = hsc.SharedController(study_system, hsc.Condition.parse(condition))
        for _ in range(60):
            scale = 10.0 ** rng.uniform(-3, 6)
            u_m = rng.uniform(-1, 1, 6) * scale
            feature = Feature(*(rng.uniform(-1, 1, 2) * scale), Z=10.0 ** rng.uniform(-6, 6))
            cube = rng.uniform(-1, 1, 3) * min(scale, INPUT_BOUND)
            obs = _observation(study_system, cube=cube, feature_b=feature if rng.random() < 0.5 else None)
            command = controller.step(obs, u_m)
            for value in (command.qdot_a, command.qdot_b, command.master_force):
                assert np.all(np.isfinite(value))
            assert np.all(np.abs(command.qdot_a) <= qdot_max_a + 1e-9)
            assert np.all(np.abs(command.qdot_b) <= qdot_max_b + 1e-9)


class _PoisonedCost:
    """The system's cost with a non-finite H and gradient (a fault injected into the intermediate)."""

    def __init__(self, cost, value=np.inf, grad=np.nan):
        self._cost, self._value, self._grad = cost, value, grad

    def __getattr__(self, name):
        return getattr(self._cost, name)

    def evaluate(self, kin_a, kin_b):
        e = self._cost.evaluate(kin_a, kin_b)
        return dataclasses.replace(e, value=self._value, grad_a=np.full_like(e.grad_a, self._grad),
                                   grad_b=np.full_like(e.grad_b, self._grad))


def _poisoned(system):
    poisoned = copy.copy(system)
    poisoned.cost = _PoisonedCost(system.cost)
    return poisoned


@pytest.mark.parametrize("condition", ["SHR", "THR", "SR"])
def test_non_finite_intermediate_gives_the_safe_command(study_system, condition) -> None:
    system = _poisoned(study_system)
    controller = hsc.SharedController(system, hsc.Condition.parse(condition))
    command = controller.step(_observation(system), np.array([0.05, 0, 0, 0, 0, 0]))
    assert hsc.ControlStatus.OUTPUT_GUARDED in command.status
    assert np.array_equal(command.qdot_a, np.zeros(6)) and np.array_equal(command.qdot_b, np.zeros(6))
    assert np.array_equal(command.master_force, np.zeros(6))
    healthy = hsc.SharedController(study_system, hsc.Condition.parse(condition)).step(
        _observation(study_system), np.array([0.05, 0, 0, 0, 0, 0]))
    assert hsc.ControlStatus.OUTPUT_GUARDED not in healthy.status


def test_guard_brakes_through_the_rate_limits_and_recovers(study_system) -> None:
    """A moving arm whose next tick is poisoned decelerates within the acceleration limit (the zero
    demand still passes the limiter), and a poisoned limiter state is reset, not propagated."""
    controller = hsc.SharedController(study_system, hsc.Condition.parse("THR"))
    obs = _observation(study_system)
    u_m = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    moving = None
    for _ in range(30):
        moving = controller.step(obs, u_m)
    assert np.abs(moving.qdot_a).max() > 1e-3
    controller.system = _poisoned(study_system)
    braked = controller.step(obs, u_m)
    assert hsc.ControlStatus.OUTPUT_GUARDED in braked.status
    assert np.all(np.isfinite(braked.qdot_a)) and np.abs(braked.qdot_a).max() < np.abs(moving.qdot_a).max()
    dv = np.abs(braked.qdot_a - moving.qdot_a)
    assert np.all(dv <= np.asarray(STUDY_PARAMS.control.acceleration_limit_a) * controller.control_period + 1e-9)
    controller.system = study_system
    limiter = controller.limiters["a"]
    limiter.velocity[:] = np.nan  # poison the limiter's history
    limiter.acceleration[:] = np.nan
    poisoned = controller.step(obs, u_m)
    assert hsc.ControlStatus.OUTPUT_GUARDED in poisoned.status and np.all(poisoned.qdot_a == 0.0)
    after = controller.step(obs, u_m)
    assert np.all(np.isfinite(after.qdot_a)) and hsc.ControlStatus.OUTPUT_GUARDED not in after.status


@pytest.mark.parametrize("limits", [True, False])
def test_non_finite_law_output_with_finite_h_gives_the_safe_command(study_system, monkeypatch, limits) -> None:
    """H and its gradients finite, a law's joint velocities not (the output guard, not the early exit):
    zero command and cue, OUTPUT_GUARDED, with and without the rate limiters behind it."""
    import hsc.control.controller as controller_module

    real = controller_module.autonomous_arm_command

    def nan_law(*args, **kwargs):
        command = real(*args, **kwargs)
        return dataclasses.replace(command, qdot=np.full_like(command.qdot, np.nan))

    monkeypatch.setattr(controller_module, "autonomous_arm_command", nan_law)
    system = study_system
    if not limits:
        params = dataclasses.replace(STUDY_PARAMS, control=dataclasses.replace(STUDY_PARAMS.control,
                                                                               limit_joint_rates=False))
        system = hsc.paper_system(params)
    command = hsc.SharedController(system, hsc.Condition.parse("SHR")).step(
        _observation(system), np.array([0.05, 0, 0, 0, 0, 0]))
    assert np.isfinite(command.cost.value)
    assert hsc.ControlStatus.OUTPUT_GUARDED in command.status
    assert np.array_equal(command.qdot_b, np.zeros(6)) and np.array_equal(command.qdot_a, np.zeros(6))
    assert np.array_equal(command.master_force, np.zeros(6))
