"""The haptic cues of the real SharedController against eqs 15, 16 and 17, typed here from the
paper, and the interconnection-power identity of eqs 21-23 on the real controller.

Everything the expected values need is computed in this file from the arm's kinematics
(J_A = ArmKinematics.J_tool, checked against finite differences of the tool pose), the cost
(grad_qA H from ConstraintCost.value_and_grad, checked against finite differences of H), the
bearing of eq 9, the null-space basis of eq 12, Lambda of eq 11 (the master-component table of
docs/control.md) and S of eq 14:

    TELEOP (eq 15)  f_m = -k_M T^T J_A^-T grad_qA H
    NEAR   (eq 16)  f_m = -k_M Lambda^T N^T J_A^-T grad_qA H        (N in world axes)
    FAR    (eq 17)  f_m = -k_M S T^T J_A^-T grad_qA H

(T = blockdiag(R, R) of the operator's view R_world_master). Configurations are away from A's
singularities, so the controller's damped inverse is J_A^-1 exactly. Where the controller
limits the channel's stiffness (Command.channel_scaling S, hsc.control.stiffness), the slave gets
S u_m and the cue is S^T f_m; the tests apply the same S to the formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hsc
from hsc.control.status import ControlStatus, Mode
from hsc.devices.profiles import DeviceProfile
from hsc.trial import STUDY_PARAMS

UNSATURATED = DeviceProfile(name="unsaturated", max_force=1e6, max_torque=1e6, workspace_radius=1.0,
                            rotation_limit=2.5)
S_EQ14 = np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
Z_EQ14 = np.diag([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
# Lambda (eq 11): n1 <- v_z, n2 <- w_z, n3 <- v_x, n4 <- v_y (docs/control.md)
LAMBDA = np.zeros((4, 6))
LAMBDA[0, 2] = LAMBDA[1, 5] = LAMBDA[2, 0] = LAMBDA[3, 1] = 1.0
# flags that mean the slave did not get the law's velocity (any that this version defines)
LIMIT_FLAGS = [getattr(ControlStatus, name) for name in (
    "A_VELOCITY_SCALED", "A_ACCELERATION_LIMITED", "A_JERK_LIMITED") if hasattr(ControlStatus, name)]


def skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def blockdiag(R: np.ndarray) -> np.ndarray:
    T = np.zeros((6, 6))
    T[:3, :3] = T[3:, 3:] = R
    return T


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = skew(axis)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def null_space_eq12(p: np.ndarray, d: float, orbit_distance: float) -> np.ndarray:
    """N = [n1 n2 n3 n4] (6, 4) of eq 12 in the gripper frame; n3, n4 scaled by d / d0 below the
    orbit distance d0 (ControlParams.orbit_distance, docs/control.md)."""
    P = np.eye(3) - np.outer(p, p)
    e_x, e_y = np.eye(3)[0], np.eye(3)[1]
    n1 = np.concatenate([p, np.zeros(3)])
    n2 = np.concatenate([np.zeros(3), p])
    n3 = np.concatenate([-skew(p) @ e_y, -P @ e_y / d])
    n4 = np.concatenate([skew(p) @ e_x, P @ e_x / d])
    if orbit_distance > 0.0 and d < orbit_distance:
        n3, n4 = n3 * d / orbit_distance, n4 * d / orbit_distance
    return np.column_stack([n1, n2, n3, n4])


@pytest.fixture(scope="module")
def systems() -> dict[str, hsc.DualArmSystem]:
    return {"default": hsc.paper_system(), "study": hsc.paper_system(STUDY_PARAMS)}


def configurations(system: hsc.DualArmSystem, count: int, seed: int,
                   gentle: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random (q_a, q_b) near home and pregrasp (``gentle``: near home only, where FAR's autonomous
    orientation -k_A2 Z J_A^-T grad H stays below 0.3 rad/s, far from the velocity limits), A well
    away from its singularities."""
    rng = np.random.default_rng(seed)
    out = []
    starts = [system.configuration("home")] if gentle else [system.configuration("home"),
                                                            system.configuration("pregrasp")]
    k_A2 = system.params.control.k_A2
    while len(out) < count:
        q_a0, q_b0 = starts[len(out) % len(starts)]
        q_a = q_a0 + rng.normal(0.0, 0.15, 6)
        q_b = q_b0 + rng.normal(0.0, 0.05, 6)
        J = system.arm_a.kinematics(q_a).J_tool
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.1:
            continue
        e = system.cost.evaluate_q(q_a, q_b)
        if any(e.violated.values()):
            continue
        if gentle:
            J_inv = np.linalg.inv(J)
            autonomous = J_inv @ (k_A2 * Z_EQ14 @ J_inv.T @ np.asarray(e.grad_a))
            if float(np.max(np.abs(autonomous))) > 0.3:
                continue
        out.append((q_a, q_b))
    return out


def expected_terms(system: hsc.DualArmSystem, q_a: np.ndarray, q_b: np.ndarray):
    """J_A (6, 6), J_A^-1, grad_qA H (6,), the tool pose; J_A and grad H checked by finite differences."""
    kin = system.arm_a.kinematics(q_a)
    J = np.array(kin.J_tool)
    T0 = system.arm_a.tool_pose(q_a)
    h = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        Tp, Tm = system.arm_a.tool_pose(q_a + dq), system.arm_a.tool_pose(q_a - dq)
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T0[:3, :3].T
        w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        np.testing.assert_allclose(J[:, j], np.concatenate([v, w]), atol=1e-6)
    _, grad_a, _ = system.cost.value_and_grad(q_a, q_b)
    grad_a = np.array(grad_a)
    for j in range(0, 6, 2):  # spot-check the gradient (a full check lives in test_gradients.py)
        dq = np.zeros(6)
        dq[j] = 1e-7
        fd = (system.cost.value_and_grad(q_a + dq, q_b)[0] - system.cost.value_and_grad(q_a - dq, q_b)[0]) / 2e-7
        assert fd == pytest.approx(grad_a[j], rel=1e-4, abs=1e-6)
    return J, np.linalg.inv(J), grad_a, T0


def settled(controller: hsc.SharedController, observation: hsc.Observation, u_m: np.ndarray, ticks: int = 60):
    """The command after ``ticks`` identical ticks: any joint-rate limiter has caught up with the law."""
    command = None
    for _ in range(ticks):
        command = controller.step(observation, u_m)
    assert command is not None
    return command


def channel(command) -> np.ndarray:
    S = getattr(command, "channel_scaling", None)
    return np.eye(6) if S is None else np.asarray(S)


def target_b(system: hsc.DualArmSystem, q_b: np.ndarray) -> np.ndarray:
    T_b = system.arm_b.tool_pose(q_b)
    return T_b[:3, 3] + 0.3 * T_b[:3, 2]


CASES = [(name, mode) for name in ("default", "study") for mode in (Mode.TELEOP, Mode.FAR, Mode.NEAR)]


def observation_for(system: hsc.DualArmSystem, mode: Mode, q_a: np.ndarray, q_b: np.ndarray,
                    rng: np.random.Generator, on_axis: bool = False) -> hsc.Observation:
    T_a = system.arm_a.tool_pose(q_a)
    if mode is Mode.NEAR:
        d = float(rng.uniform(0.05, 0.15))
        direction = T_a[:3, 2] if on_axis else T_a[:3, :3] @ np.array([*rng.uniform(-0.4, 0.4, 2), 1.0])
        cube = T_a[:3, 3] + d * direction / np.linalg.norm(direction)
    else:
        cube = T_a[:3, 3] + np.array([1.5, -1.5, 0.0])  # far: d > d_th throughout
    return hsc.Observation(q_a, q_b, cube, target_b(system, q_b))


@pytest.mark.parametrize(("params_name", "mode"), CASES)
@pytest.mark.parametrize("view", ["identity", "rotated"])
def test_each_cue_matches_its_equation(systems, params_name: str, mode: Mode, view: str) -> None:
    system = systems[params_name]
    c = system.params.control
    R_view = None if view == "identity" else rotation(np.array([0.3, -0.5, 0.8]), 0.9)
    T = np.eye(6) if R_view is None else blockdiag(R_view)
    condition = hsc.Condition.parse("THR" if mode is Mode.TELEOP else "SHR")
    rng = np.random.default_rng(hash((params_name, mode.value, view)) % 2**32)
    checked = 0
    for q_a, q_b in configurations(system, 12, seed=11):
        if checked == 6:
            break
        J, J_inv, grad_a, T_tool = expected_terms(system, q_a, q_b)
        observation = observation_for(system, mode, q_a, q_b, rng)
        controller = hsc.SharedController(system, condition, R_world_master=R_view, device=UNSATURATED)
        command = controller.step(observation, rng.normal(0.0, 0.01, 6))
        if ControlStatus.A_AUTONOMY_YIELDED in command.status:
            continue  # near a joint limit the law yields (test_joint_limit_yield.py checks that cue)
        assert command.mode is mode
        assert ControlStatus.A_NEAR_SINGULAR not in command.status
        wrench = J_inv.T @ grad_a  # J_A^-T grad_qA H, world axes at the TCP
        if mode is Mode.TELEOP:
            expected = -c.k_M * T.T @ wrench  # eq 15
        elif mode is Mode.FAR:
            expected = -c.k_M * S_EQ14 @ T.T @ wrench  # eq 17
        else:
            R_g = T_tool[:3, :3]
            offset = R_g.T @ (observation.object_a - T_tool[:3, 3])
            d = float(np.linalg.norm(offset))
            p = offset / d  # eq 9
            N_world = blockdiag(R_g) @ null_space_eq12(p, d, c.orbit_distance)
            expected = -c.k_M * LAMBDA.T @ N_world.T @ wrench  # eq 16
        S = channel(command)
        expected = S.T @ expected
        raw = command.unsaturated_force
        assert raw is not None
        scale = max(1.0, float(np.max(np.abs(expected))))
        np.testing.assert_allclose(raw, expected, rtol=1e-8, atol=1e-9 * scale)
        np.testing.assert_allclose(command.master_force, raw)  # no saturation on this profile
        if mode is Mode.FAR:
            assert float(np.max(np.abs(raw[3:]))) <= 1e-12 * scale  # eq 17: no torques
        if mode is Mode.NEAR:
            # the near cue lies in the span of Lambda^T N^T: the unselected w_x, w_y carry nothing
            assert abs(raw[3]) <= 1e-12 * scale and abs(raw[4]) <= 1e-12 * scale
            basis = LAMBDA.T @ N_world.T
            residual = raw - basis @ np.linalg.lstsq(basis, raw, rcond=None)[0]
            assert float(np.linalg.norm(residual)) <= 1e-9 * scale
        checked += 1
    assert checked == 6


def test_cue_saturates_per_axis_and_is_zero_without_haptics(systems) -> None:
    system = systems["default"]
    q_a, q_b = system.configuration("pregrasp")  # close to B: a large cue
    observation = hsc.Observation(q_a, q_b, system.arm_a.tool_pose(q_a)[:3, 3] + np.array([1.5, -1.5, 0.0]),
                                  target_b(system, q_b))
    u_m = np.zeros(6)
    device = system.params.device_profile()
    caps = np.array([device.max_force] * 3 + [device.max_torque] * 3)
    command = hsc.SharedController(system, hsc.Condition.parse("THR")).step(observation, u_m)
    raw = command.unsaturated_force
    assert raw is not None and np.any(np.abs(raw) > caps)
    np.testing.assert_array_equal(command.master_force, np.clip(raw, -caps, caps))
    assert ControlStatus.FORCE_SATURATED in command.status
    for name in ("TR", "T", "SR", "S"):
        quiet = hsc.SharedController(system, hsc.Condition.parse(name)).step(observation, u_m)
        np.testing.assert_array_equal(quiet.master_force, np.zeros(6))


@pytest.mark.parametrize(("params_name", "mode"), CASES)
def test_interconnection_power_identity(systems, params_name: str, mode: Mode) -> None:
    """u_m^T f_m + grad_qA H^T qdot_A = 0 in TELEOP and NEAR (eqs 21, 22: J skew) and
    = -k_A2 |Z J_A^-T grad_qA H|^2 in FAR (eq 23: the autonomous orientation dissipates), for the
    controller's own qdot_A and unsaturated cue, with k_M matched to the mode's operator gain and
    the primary task at steady state (NEAR: the cube on A's approach axis, p = p_d)."""
    system = systems[params_name]
    c = system.params.control
    assert c.k_M == c.k_A == c.k_A1 == c.k_A2  # matched gains (eqs 21-23)
    condition = hsc.Condition.parse("THR" if mode is Mode.TELEOP else "SHR")
    rng = np.random.default_rng({Mode.TELEOP: 21, Mode.FAR: 22, Mode.NEAR: 23}[mode] + len(params_name))
    for q_a, q_b in configurations(system, 5, seed=31, gentle=True):
        J_inv = np.linalg.inv(system.arm_a.kinematics(q_a).J_tool)
        _, grad_a, _ = system.cost.value_and_grad(q_a, q_b)
        observation = observation_for(system, mode, q_a, q_b, rng, on_axis=True)
        u_m = rng.normal(0.0, 0.004, 6)
        controller = hsc.SharedController(system, condition, device=UNSATURATED)
        command = settled(controller, observation, u_m)
        assert command.mode is mode
        for flag in LIMIT_FLAGS:
            assert flag not in command.status, command.status.describe()
        assert ControlStatus.A_NEAR_SINGULAR not in command.status
        f_m = command.unsaturated_force
        assert f_m is not None
        cue_power = float(u_m @ f_m)  # [W] into the master
        slave_power = float(grad_a @ command.qdot_a)  # [W] dH/dt from A's motion
        if mode is Mode.FAR:
            dissipation = c.k_A2 * float(np.sum((J_inv.T @ grad_a)[3:] ** 2))  # eq 23, R of q_A
            expected = -dissipation
        else:
            expected = 0.0
        scale = abs(cue_power) + abs(slave_power - expected)
        assert abs(cue_power) > 1e-7  # the identity is not trivially 0 = 0
        assert cue_power + slave_power == pytest.approx(expected, abs=1e-7 * scale + 1e-14)


def test_power_identity_fails_with_a_mismatched_cue_gain(systems) -> None:
    """The same check is sensitive: with k_M = k_A / 2 the cue's power is half the slave's."""
    base = systems["default"]
    system = hsc.paper_system(base.params.with_overrides({"control.k_M": base.params.control.k_A / 2}))
    rng = np.random.default_rng(5)
    q_a, q_b = configurations(system, 1, seed=31, gentle=True)[0]
    _, grad_a, _ = system.cost.value_and_grad(q_a, q_b)
    u_m = rng.normal(0.0, 0.004, 6)
    command = settled(hsc.SharedController(system, hsc.Condition.parse("THR"), device=UNSATURATED),
                      observation_for(system, Mode.TELEOP, q_a, q_b, rng), u_m)
    cue_power, slave_power = float(u_m @ command.unsaturated_force), float(grad_a @ command.qdot_a)
    assert cue_power == pytest.approx(-0.5 * slave_power, rel=1e-6)
