"""Autonomy levels near the object (hsc.control.autonomy), tested as eqs 11-12 and 16 are: the law of
each level against its equation typed here, the null space of the kept columns, the convergence of
the autonomous roll and approach, the cue projected on the kept columns, the interconnection-power
identity on the real controller and the port-Hamiltonian form of eq 22 with the level's basis.

Everything expected is typed in this file from docs/control.md ("Autonomy levels"):

    u_G = k_A1 L_p^+ (p_d - p) + k_A2 N Lambda_l u_m  [+ c n1]  [+ k_A1 e_r n2]
    c   = clip(k_A1 (d - d_a), -v_a, v_a),   e_r = sin(m theta) / m
    f_m = -k_M Lambda_l^T N^T J_A^-T grad_qA H

with N of eq 12 (tests.test_cue_formulas.null_space_eq12), L_p of eq 10 and Lambda_l the rows of
eq 11's Lambda that the level keeps.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import hsc
from hsc.control.autonomy import AUTONOMY_LEVELS, autonomy_level
from hsc.control.operator_arm import operator_arm_command
from hsc.control.status import ControlStatus, Mode
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.passivity import shared_near_form, teleoperation_form
from tests.test_cue_formulas import (
    UNSATURATED,
    blockdiag,
    configurations,
    expected_terms,
    null_space_eq12,
    rotation,
    settled,
    skew,
    target_b,
)

P_D = np.array([0.0, 0.0, 1.0])
# per level: column of N (0 n1 approach, 1 n2 roll, 2 n3, 3 n4) -> master component (v_x v_y v_z w_x w_y w_z)
KEPT = {"pointing": {0: 2, 1: 5, 2: 0, 3: 1}, "pointing+roll": {0: 2, 2: 0, 3: 1},
        "pointing+approach": {1: 5, 2: 0, 3: 1}, "pointing+roll+approach": {2: 0, 3: 1}}
LOCKED = {"none": [], "pointing": [3, 4], "pointing+roll": [3, 4, 5], "pointing+approach": [2, 3, 4],
          "pointing+roll+approach": [2, 3, 4, 5]}
POINTING_LEVELS = list(KEPT)


def lambda_of(level: str) -> np.ndarray:
    L = np.zeros((4, 6))
    for column, component in KEPT[level].items():
        L[column, component] = 1.0
    return L


def bearing_matrix(p: np.ndarray, d: float) -> np.ndarray:
    """L_p (3, 6) of eq 10."""
    return np.hstack([-(np.eye(3) - np.outer(p, p)) / d, skew(p)])


def roll_error_world(R_g: np.ndarray, R_o: np.ndarray, p: np.ndarray, m: int) -> float:
    """e_r = sin(m theta) / m, theta computed in world axes from the gripper's x axis to the object
    axis most across the approach (the kernel works in the gripper frame)."""
    p_w = R_g @ p
    x = R_g[:, 0] - (p_w @ R_g[:, 0]) * p_w
    k = int(np.argmin(np.abs(R_o.T @ p_w)))
    a = R_o[:, k] - (p_w @ R_o[:, k]) * p_w
    theta = math.atan2(float(p_w @ np.cross(x, a)), float(x @ a))
    return math.sin(m * theta) / m


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return rotation(rng.normal(size=3), float(rng.uniform(-math.pi, math.pi)))


def params_with(level: str, **extra) -> hsc.ControlParams:
    return hsc.ControlParams(autonomy=level, **extra)


@pytest.fixture(scope="module")
def system() -> hsc.DualArmSystem:
    return hsc.paper_system()


def systems_at(level: str, **control) -> hsc.DualArmSystem:
    base = hsc.paper_system().params
    overrides = {"control.autonomy": level, **{f"control.{k}": v for k, v in control.items()}}
    return hsc.paper_system(base.with_overrides(overrides))


# --------------------------------------------------------------------------- the law and its null space
@pytest.mark.parametrize("level", POINTING_LEVELS)
def test_each_level_law_matches_its_equation(system, level: str) -> None:
    params = params_with(level, approach_distance=0.03, approach_speed=0.08)
    c = params
    rng = np.random.default_rng(len(level))
    no_limit = np.full(6, 1e9)
    checked = 0
    for q_a, q_b in configurations(system, 8, seed=3):
        J, J_inv, grad_a, T_tool = expected_terms(system, q_a, q_b)
        R_g, t = T_tool[:3, :3], T_tool[:3, 3]
        d = float(rng.choice([0.01, rng.uniform(0.02, 0.18)]))  # includes the approach's linear range
        obj = t + d * R_g @ (P_D + np.array([*rng.uniform(-0.5, 0.5, 2), 0.0]))
        R_o = random_rotation(rng)
        u_m = rng.normal(0.0, 0.05, 6)
        cmd = operator_arm_command(Mode.NEAR, system.arm_a.kinematics(q_a), u_m, obj, grad_a, no_limit, params,
                                   None, False, autonomy_level(level), R_o)
        offset = R_g.T @ (obj - t)
        dist = float(np.linalg.norm(offset))
        p = offset / dist  # eq 9
        N = null_space_eq12(p, dist, c.orbit_distance)
        u_g = c.k_A1 * np.linalg.pinv(bearing_matrix(p, dist)) @ (P_D - p) + c.k_A2 * N @ lambda_of(level) @ u_m
        if "approach" in level:
            u_g += float(np.clip(c.k_A1 * (dist - c.approach_distance), -c.approach_speed, c.approach_speed)) * N[:, 0]
        if "roll" in level:
            u_g += c.k_A1 * roll_error_world(R_g, R_o, p, c.roll_symmetry) * N[:, 1]
        u = blockdiag(R_g) @ u_g
        np.testing.assert_allclose(cmd.u_world, u, rtol=1e-9, atol=1e-10 * max(1.0, np.abs(u).max()))
        np.testing.assert_allclose(cmd.qdot, J_inv @ u, rtol=1e-8, atol=1e-9 * max(1.0, np.abs(u).max()))
        np.testing.assert_array_equal(cmd.selection, lambda_of(level))
        checked += 1
    assert checked == 8


@pytest.mark.parametrize("level", POINTING_LEVELS)
def test_kept_columns_span_the_pointing_null_space_orthogonal_to_the_autonomous_ones(level: str) -> None:
    rng = np.random.default_rng(7)
    L_l = lambda_of(level)
    kept = sorted(KEPT[level])
    autonomous = [c for c in range(4) if c not in kept]
    for _ in range(100):
        p = rng.normal(size=3)
        p /= np.linalg.norm(p)
        d = float(rng.uniform(0.02, 1.0))
        N = null_space_eq12(p, d, 0.0)
        operator_map = N @ L_l  # (6, 6): gripper twist per master twist
        assert np.abs(bearing_matrix(p, d) @ operator_map).max() < 1e-12  # keeps p (eq 12)
        assert np.linalg.matrix_rank(operator_map, tol=1e-9) == len(kept)
        for column in autonomous:
            assert np.abs(bearing_matrix(p, d) @ N[:, column]).max() < 1e-12  # the autonomy keeps p too
            assert np.abs(N[:, column] @ operator_map).max() < 1e-12  # and moves nothing the operator drives


def free_gripper(T: np.ndarray) -> SimpleNamespace:
    """A free-flying gripper: J = I (qdot is the world twist), tool pose T."""
    return SimpleNamespace(J_tool=np.eye(6), T_world_tool=T)


def integrate(T: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """The pose after a world twist u (6,) for dt [s] (rotation about the TCP)."""
    out = T.copy()
    out[:3, 3] += u[:3] * dt
    out[:3, :3] = rotation(u[3:], float(np.linalg.norm(u[3:])) * dt) @ T[:3, :3] if np.any(u[3:]) else T[:3, :3]
    return out


@pytest.mark.parametrize(("theta0", "settles_at"), [(0.6, 0.0), (-0.6, 0.0), (1.0, math.pi / 2), (-2.5, -math.pi)])
def test_autonomous_roll_turns_the_fingers_onto_the_nearest_face(theta0: float, settles_at: float) -> None:
    """The cube turned by theta0 about A's approach axis: with u_m = 0 the gripper rolls onto the
    nearest face normal (period 90 deg, a cube), the bearing stays p_d and the position stays."""
    params = params_with("pointing+roll")
    level = autonomy_level("pointing+roll")
    T = np.eye(4)
    obj = np.array([0.0, 0.0, 0.1])  # on the approach axis, d = 0.1 m
    R_o = rotation(np.array([0.0, 0.0, 1.0]), theta0)
    errors = []
    for _ in range(2500):  # 5 s at 2 ms
        cmd = operator_arm_command(Mode.NEAR, free_gripper(T), np.zeros(6), obj, np.zeros(6), np.full(6, 1e9),
                                   params, None, False, level, R_o)
        T = integrate(T, cmd.u_world, 2e-3)
        x = T[:3, 0]
        errors.append(math.remainder(math.atan2(x[1], x[0]) - (theta0 - settles_at), 2 * math.pi))
    assert abs(errors[-1]) < 2e-3  # k_A1 = 2/s: 5 s is ten time constants (slower at large theta)
    assert all(abs(b) <= abs(a) + 1e-12 for a, b in zip(errors, errors[1:], strict=False))  # monotone
    np.testing.assert_allclose(T[:3, 3], 0.0, atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, 1.0], atol=1e-9)


def test_autonomous_approach_drives_the_distance_at_the_capped_rate() -> None:
    params = params_with("pointing+approach", approach_distance=0.02, approach_speed=0.05)
    level = autonomy_level("pointing+approach")
    T = np.eye(4)
    obj = np.array([0.0, 0.0, 0.15])
    dt = 2e-3
    distances = [0.15]
    for _ in range(2500):
        cmd = operator_arm_command(Mode.NEAR, free_gripper(T), np.zeros(6), obj, np.zeros(6), np.full(6, 1e9),
                                   params, None, False, level)
        T = integrate(T, cmd.u_world, dt)
        distances.append(float(np.linalg.norm(obj - T[:3, 3])))
    rates = -np.diff(distances) / dt  # d_dot = -c at the start of each step (the twist is held)
    d = np.array(distances[:-1])
    expected = np.minimum(0.05, params.k_A1 * (d - 0.02))  # c = clip(k_A1 (d - d_a), -v_a, v_a)
    np.testing.assert_allclose(rates, expected, rtol=1e-7, atol=1e-12)
    assert np.count_nonzero(expected == 0.05) > 100 and np.count_nonzero(expected < 0.05) > 100  # both regimes
    assert distances[-1] == pytest.approx(0.02, abs=1e-4)


# --------------------------------------------------------------------------- the controller: cue, locks, power
def near_observation(system: hsc.DualArmSystem, q_a: np.ndarray, q_b: np.ndarray, d: float,
                     rng: np.random.Generator | None, R_o: np.ndarray | None) -> hsc.Observation:
    T_a = system.arm_a.tool_pose(q_a)
    direction = T_a[:3, 2] if rng is None else T_a[:3, :3] @ np.array([*rng.uniform(-0.4, 0.4, 2), 1.0])
    cube = T_a[:3, 3] + d * direction / np.linalg.norm(direction)
    return hsc.Observation(q_a, q_b, cube, target_b(system, q_b), object_a_rotation=R_o)


@pytest.mark.parametrize("level", POINTING_LEVELS)
def test_each_level_cue_is_eq_16_on_the_kept_columns(level: str) -> None:
    system = systems_at(level)
    c = system.params.control
    rng = np.random.default_rng(41)
    for q_a, q_b in configurations(system, 4, seed=13):
        J, J_inv, grad_a, T_tool = expected_terms(system, q_a, q_b)
        observation = near_observation(system, q_a, q_b, float(rng.uniform(0.05, 0.15)), rng, random_rotation(rng))
        command = hsc.SharedController(system, hsc.Condition.parse("SHR"), device=UNSATURATED).step(
            observation, rng.normal(0.0, 0.01, 6))
        assert command.mode is Mode.NEAR and command.interface.mode is Mode.NEAR
        R_g = T_tool[:3, :3]
        offset = R_g.T @ (observation.object_a - T_tool[:3, 3])
        d = float(np.linalg.norm(offset))
        N_world = blockdiag(R_g) @ null_space_eq12(offset / d, d, c.orbit_distance)
        S = np.eye(6) if command.channel_scaling is None else command.channel_scaling
        expected = S.T @ (-c.k_M * lambda_of(level).T @ N_world.T @ (J_inv.T @ grad_a))
        scale = max(1.0, float(np.abs(expected).max()))
        np.testing.assert_allclose(command.unsaturated_force, expected, rtol=1e-8, atol=1e-9 * scale)
        assert float(np.abs(command.unsaturated_force[LOCKED[level]]).max()) <= 1e-12 * scale
        assert np.flatnonzero(command.locked_axes).tolist() == LOCKED[level]
        assert command.interface.autonomous_columns == tuple(sorted(set(range(4)) - set(KEPT[level])))
        np.testing.assert_allclose(command.interface.matrix, c.k_A2 * N_world @ lambda_of(level), atol=1e-12)


@pytest.mark.parametrize("level", POINTING_LEVELS)
def test_interconnection_power_identity_at_each_level(level: str) -> None:
    """u_m^T f_m + grad_qA H^T qdot_A = 0 (eq 22 with the level's basis) for the real controller,
    the autonomous tasks at steady state: the cube on A's approach axis (p = p_d), its faces on the
    fingers (e_r = 0) and at the approach distance (d = d_a)."""
    d = 0.1
    system = systems_at(level, approach_distance=d)
    c = system.params.control
    assert c.k_M == c.k_A2
    rng = np.random.default_rng(51)
    for q_a, q_b in configurations(system, 4, seed=31, gentle=True):
        _, grad_a, _ = system.cost.value_and_grad(q_a, q_b)
        R_o = system.arm_a.tool_pose(q_a)[:3, :3] @ rotation(np.array([0.0, 0.0, 1.0]), math.pi / 2)  # a face
        observation = near_observation(system, q_a, q_b, d, None, R_o)
        u_m = rng.normal(0.0, 0.004, 6)
        command = settled(hsc.SharedController(system, hsc.Condition.parse("SHR"), device=UNSATURATED),
                          observation, u_m)
        assert command.mode is Mode.NEAR
        assert not command.status & (ControlStatus.A_VELOCITY_SCALED | ControlStatus.A_ACCELERATION_LIMITED
                                     | ControlStatus.A_JERK_LIMITED | ControlStatus.A_NEAR_SINGULAR)
        cue_power = float(u_m @ command.unsaturated_force)
        slave_power = float(grad_a @ command.qdot_a)
        assert abs(cue_power) > 1e-7
        assert cue_power + slave_power == pytest.approx(0.0, abs=1e-7 * (abs(cue_power) + abs(slave_power)))


@pytest.mark.parametrize("level", POINTING_LEVELS)
def test_port_hamiltonian_form_of_each_level_is_the_controllers_loop(system, level: str) -> None:
    """shared_near_form with N and Lambda_l: skew-symmetric, and its blocks are the law's map from u_m
    to qdot_A and the cue's map from grad_qA H (both read off the real law and cue, which are linear
    in these inputs)."""
    from hsc.control.guidance import guidance_force
    from hsc.control.stiffness import channel_map

    params = params_with(level)
    lvl = autonomy_level(level)
    rng = np.random.default_rng(61)
    q_a, q_b = configurations(system, 1, seed=5)[0]
    kin = system.arm_a.kinematics(q_a)
    T = kin.T_world_tool
    obj = T[:3, 3] + 0.1 * T[:3, 2]
    R_o = T[:3, :3]
    no_limit = np.full(6, 1e9)

    def law(u_m: np.ndarray) -> np.ndarray:
        return operator_arm_command(Mode.NEAR, kin, u_m, obj, np.zeros(6), no_limit, params, None, False, lvl,
                                    R_o).qdot

    base = law(np.zeros(6))
    block21 = np.column_stack([law(e) - base for e in np.eye(6)])  # k_A2 A N Lambda_l
    cmd = operator_arm_command(Mode.NEAR, kin, np.zeros(6), obj, np.zeros(6), no_limit, params, None, False, lvl, R_o)
    block12 = np.column_stack([guidance_force(Mode.NEAR, cmd, e, params.k_M) for e in np.eye(6)])
    form = shared_near_form(cmd.inverse, cmd.N_world, lvl.selection, np.full(6, 2.0), 0.2 * np.eye(6), params.k_A2)
    assert form.check()
    assert form.skew_error() < 1e-12
    np.testing.assert_allclose(form.J[6:12, :6], block21, atol=1e-10)
    np.testing.assert_allclose(form.J[:6, 6:12], block12, atol=1e-10)
    np.testing.assert_allclose(block12, -block21.T, atol=1e-10)
    G, gain = channel_map(Mode.NEAR, cmd, params, None, False)  # the stiffness bound's map is the law's
    assert gain == params.k_A2
    np.testing.assert_allclose(G, block21, atol=1e-10)
    grad_V = rng.normal(size=form.dim)
    assert grad_V @ (form.J @ grad_V) == pytest.approx(0.0, abs=1e-10)


# --------------------------------------------------------------------------- level none, errors, a trial
def test_level_none_runs_eq_8_near_the_object() -> None:
    system = systems_at("none")
    c = system.params.control
    q_a, q_b = configurations(system, 1, seed=31, gentle=True)[0]
    J, J_inv, grad_a, T_tool = expected_terms(system, q_a, q_b)
    observation = near_observation(system, q_a, q_b, 0.1, np.random.default_rng(2), None)
    u_m = np.array([0.003, -0.002, 0.001, 0.02, -0.01, 0.015])
    command = settled(hsc.SharedController(system, hsc.Condition.parse("SHR"), device=UNSATURATED), observation,
                      u_m)
    assert command.mode is Mode.NEAR and command.interface.mode is Mode.TELEOP
    np.testing.assert_allclose(command.qdot_a, J_inv @ (c.k_A * u_m), rtol=1e-8)  # eq 8
    np.testing.assert_allclose(command.unsaturated_force, -c.k_M * J_inv.T @ grad_a, rtol=1e-8)  # eq 15
    assert not command.locked_axes.any()
    form = teleoperation_form(J_inv, np.full(6, 2.0), np.eye(6), c.k_A)
    assert form.check()


def test_level_none_and_the_fallback_keep_their_locks() -> None:
    system = systems_at("pointing+approach")
    q_a, q_b = system.configuration("pregrasp")
    T = system.arm_a.tool_pose(q_a)
    held = hsc.Observation(q_a, q_b, T[:3, 3] + 0.03 * T[:3, 2], target_b(system, q_b), object_held=True)
    command = hsc.SharedController(system, hsc.Condition.parse("SHR")).step(held, np.zeros(6))
    assert command.mode is Mode.NEAR and ControlStatus.A_TARGET_TOO_CLOSE in command.status
    assert np.flatnonzero(command.locked_axes).tolist() == [3, 4]  # the paper's: the lift needs v_z


def test_bad_levels_and_orientations_give_one_line_errors(system) -> None:
    with pytest.raises(InvalidParameter, match=r"autonomy must be one of none, pointing, .*got 'full'"):
        hsc.ControlParams(autonomy="full")
    with pytest.raises(InvalidParameter, match="unknown autonomy level"):
        autonomy_level("roll")
    roll = systems_at("pointing+roll")
    q_a, q_b = roll.configuration("pregrasp")
    controller = hsc.SharedController(roll, hsc.Condition.parse("SHR"))
    with pytest.raises(InvalidConfiguration, match=r"needs the object's orientation \(Observation.object_a_rotation\)"):
        controller.step(near_observation(roll, q_a, q_b, 0.1, None, None), np.zeros(6))
    for bad in (np.full((3, 3), np.nan), 2 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.eye(4), [["a"] * 3] * 3):
        controller.reset()
        with pytest.raises(InvalidConfiguration, match=r"must be a \(3, 3\) rotation matrix") as info:
            controller.step(near_observation(roll, q_a, q_b, 0.1, None, bad), np.zeros(6))
        assert "\n" not in str(info.value)
    # far from the object the orientation is not needed
    T = roll.arm_a.tool_pose(q_a)
    far = hsc.Observation(q_a, q_b, T[:3, 3] + np.array([1.5, -1.5, 0.0]), target_b(roll, q_b))
    controller.reset()
    assert controller.step(far, np.zeros(6)).mode is Mode.FAR
    with pytest.raises(InvalidConfiguration, match="level 'none' runs eq 8"):
        operator_arm_command(Mode.NEAR, system.arm_a.kinematics(q_a), np.zeros(6), T[:3, 3] + 0.1 * T[:3, 2],
                             np.zeros(6), system.arm_a.qdot_max, hsc.ControlParams(), None, False,
                             AUTONOMY_LEVELS["none"])


def test_a_trial_at_each_level_grasps_with_finite_commands() -> None:
    """The closed loop (plant, simulated participant) at every level: SHR, subject 0, study parameters."""
    from hsc.trial import STUDY_PARAMS, run_trial

    for level in AUTONOMY_LEVELS:
        system = hsc.paper_system(STUDY_PARAMS.with_overrides({"control.autonomy": level}))
        result = run_trial("SHR", 0, 0, system=system, timeout=40.0)
        assert result.metrics["success"], (level, result.metrics["reason"])
        assert np.all(np.isfinite(result.series["qdot_a_cmd"])) and np.all(np.isfinite(result.series["f_m"]))


@pytest.mark.parametrize("level", list(AUTONOMY_LEVELS))
def test_inequality_20_holds_in_closed_loop_at_each_level(level: str) -> None:
    """Eq 20 (storage of eq 18) on the closed loop at every level: the real controller and the
    simulated master at 1 kHz, the arms as integrators, the level's locks on the device, a held
    handle pushed by a random smooth wrench; the autonomous tasks start at steady state (the cube on
    A's approach axis at d = d_a, its faces on the fingers)."""
    from hsc.devices.master_dynamics import MasterDevice
    from hsc.passivity import PassivityMonitor
    from tests.test_closed_loop_passivity import DT, HELD, SCALED, human_force, start_state
    from tests.test_closed_loop_passivity import UNSATURATED as CAPS

    system = systems_at(level, approach_distance=0.15)
    rng = np.random.default_rng(71)
    checked, worst = 0, 0.0
    for _ in range(8):
        q_a, q_b, cube, target_b, _condition = start_state(system, Mode.NEAR, rng)
        R_o = system.arm_a.tool_pose(q_a)[:3, :3]
        controller = hsc.SharedController(system, hsc.Condition.parse("SHR"), device=CAPS)
        device = MasterDevice(CAPS, HELD)
        # matched gains leave no surplus at all here; a cue 4 times too strong leaves 0.3-0.8 mJ
        monitor = PassivityMonitor(tolerance=1e-4)
        f_h = human_force(rng, 0.3)
        flags, locked, t = ControlStatus.OK, np.zeros(6, dtype=bool), 0.0
        for _ in range(300):
            cmd = controller.step(hsc.Observation(q_a, q_b, cube, target_b, object_a_rotation=R_o), device.twist)
            assert cmd.mode is Mode.NEAR
            flags |= cmd.status
            monitor.update(t, device.kinetic_energy() + device.potential_energy() + cmd.cost.value)
            if not np.array_equal(cmd.locked_axes, locked):
                locked = cmd.locked_axes
                device.lock_axes(locked) if locked.any() else device.unlock()
            monitor.add_work(device.step(cmd.master_force, f_h(t), DT).human_work)
            q_a, q_b, t = q_a + DT * cmd.qdot_a, q_b + DT * cmd.qdot_b, t + DT
        H = system.cost.evaluate_q(q_a, q_b).value
        monitor.update(t, device.kinetic_energy() + device.potential_energy() + H)
        if flags & SCALED:
            continue
        checked += 1
        worst = max(worst, monitor.max_surplus)
        assert not monitor.violated, (level, monitor.verdict)
    assert checked >= 6, checked
    print(f"{level}: worst surplus {worst:.2e} J over {checked} trajectories")
