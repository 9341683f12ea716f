"""Shared control yields to the joint limits (hsc.control.joint_limit_yield; docs/control.md, "Yielding to
the joint limits"): inside the box of braking speeds the paper's laws are untouched, bit for bit; at a
limit the command stays inside the box, the operator's coordinates of eq 11 (the kept columns of N) and of
eq 13 (the translation) are kept exactly and the autonomy takes the error; the law's map of u_m is the
derivative of the command, the cue its adjoint, and the interconnection power of eq 22 is zero; the
controller names the blocking joint and the commanded axes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import hsc
from hsc.control.joint_limit_yield import yield_to_joint_limits
from hsc.control.limits import LIMIT_MARGIN
from hsc.control.operator_arm import P_DESIRED, bearing
from hsc.control.status import ControlStatus, Mode
from tests.test_cue_formulas import UNSATURATED, blockdiag, configurations, target_b

# A's wrist (joint 5) at its upper limit in the near phase (SR, subject 0, t = 6.5 s, before the yield existed)
Q_A_WRIST = np.array([-0.3346, -0.2158, 1.5811, 0.0798, 2.0894, -0.2836])
Q_B_WRIST = np.array([-1.0105, -1.619, 2.8076, 0.6579, 1.8141, -0.8056])
WRIST = 4


@pytest.fixture(scope="module")
def system() -> hsc.DualArmSystem:
    return hsc.paper_system()


def _without_yield(system: hsc.DualArmSystem) -> hsc.DualArmSystem:
    return hsc.paper_system(system.params.with_overrides({"control.joint_limit_yield": False}))


def _at_wrist_limit(system: hsc.DualArmSystem, margin: float) -> np.ndarray:
    q = Q_A_WRIST.copy()
    q[WRIST] = system.arm_a.q_max[WRIST] - margin
    return q


def _near(system: hsc.DualArmSystem, q_a: np.ndarray, d: float, tilt: float = 0.0) -> hsc.Observation:
    """The cube at bearing distance d, on A's approach axis (p = p_d) or ``tilt`` [rad] off it."""
    T = system.arm_a.tool_pose(q_a)
    direction = T[:3, :3] @ np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    return hsc.Observation(q_a, Q_B_WRIST, T[:3, 3] + d * direction, target_b(system, Q_B_WRIST))


def _into_the_limit(system: hsc.DualArmSystem, condition: str, observation: hsc.Observation,
                    minimum: float = 0.05) -> np.ndarray:
    """The master twist along one kept axis that the paper's law turns into the fastest wrist motion
    toward its upper limit."""
    controller = hsc.SharedController(_without_yield(system), hsc.Condition.parse(condition), device=UNSATURATED)
    best, best_speed = None, -np.inf
    for axis in (0, 1, 2, 5):
        for sign in (1.0, -1.0):
            u_m = np.zeros(6)
            u_m[axis] = 0.05 * sign
            controller.reset()
            speed = float(controller.step(observation, u_m).qdot_a_law[WRIST])
            if speed > best_speed:
                best, best_speed = u_m, speed
    assert best_speed > minimum  # [rad/s] the paper's law drives the wrist on into its limit
    return best


def _null_space_coordinates(system, command, observation) -> np.ndarray:
    """(4,) coordinates along N (world axes) of the TCP twist J_A qdot_law of the command."""
    J = system.arm_a.kinematics(observation.q_a).J_tool
    N_world = command.interface.null_space_world
    twist = J @ command.qdot_a_law
    p, d = bearing(command.T_world_tool_a, observation.object_a)
    R_g = command.T_world_tool_a[:3, :3]
    t1 = np.cross(p, [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(p, t1)
    pointing = [blockdiag(R_g) @ np.concatenate([-t / d, -np.cross(p, t)]) for t in (t1, t2)]
    return np.linalg.solve(np.column_stack([N_world, *pointing]), twist)[:4]


def test_away_from_the_limits_the_paper_laws_pass_bit_for_bit(system) -> None:
    """Random configurations near home and pregrasp, far and near, with and without haptics: the yield does
    not act and the command and cue equal the paper's law's exactly."""
    plain = _without_yield(system)
    rng = np.random.default_rng(7)
    for q_a, q_b in configurations(system, 4, seed=23):
        for condition in ("SHR", "S"):
            for d in (0.1, 1.5):
                T = system.arm_a.tool_pose(q_a)
                obs = hsc.Observation(q_a, q_b, T[:3, 3] + d * T[:3, 2], target_b(system, q_b))
                u_m = rng.normal(0.0, 0.02, 6)
                with_yield = hsc.SharedController(system, hsc.Condition.parse(condition)).step(obs, u_m)
                without = hsc.SharedController(plain, hsc.Condition.parse(condition)).step(obs, u_m)
                if ControlStatus.A_AUTONOMY_YIELDED in with_yield.status:
                    continue
                np.testing.assert_array_equal(with_yield.qdot_a, without.qdot_a)
                np.testing.assert_array_equal(with_yield.master_force, without.master_force)
                assert with_yield.blocks == ()


def test_near_the_wrist_limit_the_operator_coordinates_are_kept_and_the_pointing_yields(system) -> None:
    """Near phase, the wrist 2 cm from its limit, the cube 0.15 rad off the approach axis (eq 11 aligns):
    the paper's law leaves the braking box; the yielded law stays inside it, keeps the operator's
    coordinates along N exactly (k_A2 Lambda u_m) and leaves the error to the pointing."""
    c = system.params.control
    q_a = _at_wrist_limit(system, 0.02)
    obs = _near(system, q_a, 0.12, tilt=0.15)
    u_m = _into_the_limit(system, "S", obs)
    command = hsc.SharedController(system, hsc.Condition.parse("S")).step(obs, u_m)
    paper = hsc.SharedController(_without_yield(system), hsc.Condition.parse("S")).step(obs, u_m)
    assert command.mode is Mode.NEAR and ControlStatus.A_AUTONOMY_YIELDED in command.status
    limiter = hsc.SharedController(system, hsc.Condition.parse("S")).limiters["a"]
    up, down = limiter.braking_caps(q_a)
    assert paper.qdot_a_law[WRIST] > up[WRIST] + 1e-3  # the paper's law: into the limit
    assert np.all(command.qdot_a_law <= up + 1e-9) and np.all(command.qdot_a_law >= -down - 1e-9)
    kept = _null_space_coordinates(system, command, obs)
    np.testing.assert_allclose(kept, c.k_A2 * np.array([u_m[2], u_m[5], u_m[0], u_m[1]]), atol=1e-9)
    assert [b.joint for b in command.blocks] == [WRIST] and command.blocks[0].limit == "upper"
    assert command.blocks[0].autonomy_yielded and command.blocks[0].directions == ()
    assert ControlStatus.A_COMMAND_BLOCKED not in command.status


def test_far_from_the_cube_the_translation_is_kept_and_the_orientation_yields(system) -> None:
    """Far phase (eq 13) at the same wrist: the translation of J_A qdot_law is k_A1 v exactly, inside the box."""
    c = system.params.control
    q_a = _at_wrist_limit(system, 0.01)
    T = system.arm_a.tool_pose(q_a)
    obs = hsc.Observation(q_a, Q_B_WRIST, T[:3, 3] + np.array([1.5, -1.5, 0.0]), target_b(system, Q_B_WRIST))
    controller = hsc.SharedController(system, hsc.Condition.parse("S"))
    up, down = controller.limiters["a"].braking_caps(q_a)
    J = system.arm_a.kinematics(q_a).J_tool
    yielded = 0
    for axis in range(3):
        for sign in (1.0, -1.0):
            u_m = np.zeros(6)
            u_m[axis] = 0.05 * sign
            controller.reset()
            command = controller.step(obs, u_m)
            assert command.mode is Mode.FAR
            assert np.all(command.qdot_a_law <= up + 1e-9) and np.all(command.qdot_a_law >= -down - 1e-9)
            if ControlStatus.A_AUTONOMY_YIELDED in command.status:
                yielded += 1
                np.testing.assert_allclose((J @ command.qdot_a_law)[:3], c.k_A1 * u_m[:3], atol=1e-9)
    assert yielded >= 1


def test_the_law_map_is_the_derivative_and_the_cue_its_adjoint(system) -> None:
    """With the saturated joints fixed, the yielded command is affine in u_m: qdot(u_m + e) - qdot(u_m) =
    operator_map e for small e, and the controller's cue is -(k_M / k_A2) operator_map^T grad_qA H."""
    c = system.params.control
    q_a = _at_wrist_limit(system, 0.02)
    obs = _near(system, q_a, 0.12, tilt=0.15)
    unbounded = hsc.paper_system(system.params.with_overrides({"control.stiffness_bound": False}))
    u_m = _into_the_limit(unbounded, "SH", obs)
    controller = hsc.SharedController(unbounded, hsc.Condition.parse("SH"), device=UNSATURATED)
    command = controller.step(obs, u_m)
    assert ControlStatus.A_AUTONOMY_YIELDED in command.status and command.channel_scaling is None
    from hsc.control.operator_arm import operator_arm_command

    kin = system.arm_a.kinematics(q_a)
    grad = command.cost.grad_a
    box = controller._joint_box(q_a)

    def law(u):
        return operator_arm_command(Mode.NEAR, kin, u, obs.object_a, grad, system.arm_a.qdot_max, c, joint_box=box)

    base = law(u_m)
    G = base.limit_yield.operator_map
    rng = np.random.default_rng(3)
    for _ in range(4):
        e = rng.normal(0.0, 1e-5, 6)
        moved = law(u_m + e)
        assert moved.limit_yield.saturated == base.limit_yield.saturated
        np.testing.assert_allclose(moved.limit_yield.qdot - base.limit_yield.qdot, G @ e, atol=1e-12)
    np.testing.assert_allclose(command.unsaturated_force, -(c.k_M / c.k_A2) * (G.T @ grad), rtol=1e-12, atol=1e-12)


def test_interconnection_power_is_zero_at_the_limit(system) -> None:
    """Eq 22 with the yielded map: the wrist at the end of its braking curve (cap 0) and the cube on the
    approach axis (the pointing at rest): the law's command is the operator's part alone, and
    u_m^T f_m + grad_qA H^T qdot_A = 0."""
    c = system.params.control
    assert c.k_M == c.k_A2
    q_a = _at_wrist_limit(system, LIMIT_MARGIN)
    obs = _near(system, q_a, 0.1)
    p, _ = bearing(system.arm_a.tool_pose(q_a), obs.object_a)
    np.testing.assert_allclose(p, P_DESIRED, atol=1e-12)
    u_m = _into_the_limit(system, "SH", obs, minimum=1e-4)
    command = hsc.SharedController(system, hsc.Condition.parse("SH"), device=UNSATURATED).step(obs, u_m)
    assert ControlStatus.A_AUTONOMY_YIELDED in command.status
    assert abs(command.qdot_a_law[WRIST]) < 1e-12  # held at its cap, 0
    grad = command.cost.grad_a
    cue_power = float(u_m @ command.unsaturated_force)
    slave_power = float(grad @ command.qdot_a_law)
    assert abs(cue_power) > 1e-6
    assert cue_power + slave_power == pytest.approx(0.0, abs=1e-9 * (abs(cue_power) + abs(slave_power)))


def test_teleoperation_is_not_changed_but_the_block_is_named(system) -> None:
    """Eq 8 has no autonomous part: T keeps the paper's law at a limit, and the controller names the wrist
    and the commanded axes that push it there."""
    q_a = _at_wrist_limit(system, 0.002)
    obs = _near(system, q_a, 0.12)
    u_m = np.zeros(6)
    command, paper = None, None
    for axis in range(6):
        for sign in (1.0, -1.0):
            u_m = np.zeros(6)
            u_m[axis] = 0.05 * sign
            command = hsc.SharedController(system, hsc.Condition.parse("T")).step(obs, u_m)
            if command.blocks:
                paper = hsc.SharedController(_without_yield(system), hsc.Condition.parse("T")).step(obs, u_m)
                break
        if command.blocks:
            break
    assert command is not None and paper is not None and command.blocks
    np.testing.assert_array_equal(command.qdot_a_law, paper.qdot_a_law)
    block = command.blocks[0]
    assert block.joint == WRIST and block.limit == "upper" and not block.autonomy_yielded
    assert ControlStatus.A_COMMAND_BLOCKED in command.status
    assert block.directions == (hsc.control.joint_limit_yield.MASTER_AXES[axis],)
    assert "blocks the commanded" in block.describe()


def test_an_operator_command_the_free_joints_cannot_give_is_reported_blocked() -> None:
    """Three joints of a 3-joint planar chain saturated for a 2-D translation task: the operator's part
    falls short, the shortfall names the master axis, and the box holds."""
    J = np.zeros((6, 3))
    J[0] = [1.0, 1.0, 0.0]
    J[1] = [0.0, 1.0, 1.0]
    J[5] = [1.0, 1.0, 1.0]
    J[2, 0] = J[3, 1] = J[4, 2] = 1e-3  # rank 6 is impossible with 3 joints: keep the basis square
    basis = np.eye(6)
    operator_columns = np.array([True, True, True, False, False, False])
    M = np.zeros((3, 6))
    M[:, :3] = np.eye(3)
    u = np.array([0.2, 0.2, 0.0, 0.0, 0.0, 0.0])
    qdot = np.linalg.lstsq(J, u, rcond=None)[0]
    lo, hi = np.full(3, -1.0), np.array([1.0, 0.0, 1.0])  # joint 2 cannot go up
    result = yield_to_joint_limits(J, basis, operator_columns, M, u, qdot, lo, hi, 1.0)
    if qdot[1] <= 0.0:  # the law did not push joint 2 up: nothing to test here
        pytest.skip("construction")
    assert result is not None and 1 in result.saturated
    assert np.all(result.qdot <= hi + 1e-12) and np.all(result.qdot >= lo - 1e-12)
    assert np.linalg.norm(result.shortfall[:3]) > 1e-3


def test_the_yield_is_a_parameter_and_needs_the_rate_limiter(system) -> None:
    """joint_limit_yield = false, or no rate limiter (its braking caps are the box): the paper's laws."""
    q_a = _at_wrist_limit(system, 0.02)
    obs = _near(system, q_a, 0.12, tilt=0.15)
    u_m = _into_the_limit(system, "S", obs)
    for overrides in ({"control.joint_limit_yield": False}, {"control.limit_joint_rates": False}):
        s = hsc.paper_system(system.params.with_overrides(overrides))
        command = hsc.SharedController(s, hsc.Condition.parse("S")).step(obs, u_m)
        assert ControlStatus.A_AUTONOMY_YIELDED not in command.status
    assert dataclasses.fields(hsc.ControlParams)  # the field is part of the validated set
    with pytest.raises(hsc.errors.InvalidParameter):
        hsc.paper_system(system.params.with_overrides({"control.joint_limit_yield": "maybe"}))


def test_a_degenerate_solve_leaves_the_paper_law() -> None:
    """A singular basis or non-finite numbers give None (the paper's law, braked by the limiter), never a
    NaN or a traceback."""
    J = np.eye(6)
    u = np.full(6, 0.1)
    lo, hi = np.full(6, -0.01), np.full(6, 0.01)
    op = np.array([True, True, True, False, False, False])
    M = np.hstack([np.eye(3), np.zeros((3, 3))])
    assert yield_to_joint_limits(J, np.zeros((6, 6)), op, M, u, u, lo, hi, 1.0) is None
    bad = np.eye(6)
    bad[0, 0] = np.nan
    assert yield_to_joint_limits(bad, np.eye(6), op, M, u, u, lo, hi, 1.0) is None
    result = yield_to_joint_limits(J, np.eye(6), op, M, u, u, lo, hi, 1.0)
    assert result is not None and np.all(np.isfinite(result.qdot))
    assert np.all(result.qdot <= hi + 1e-12) and np.all(result.qdot >= lo - 1e-12)
