"""Control laws (eqs 7-17): the properties of the paper's appendix and section II as tests."""

from __future__ import annotations

import numpy as np
import pytest

import hsc
import hsc.devices.profiles
from hsc.control.autonomous import visual_task_jacobian
from hsc.control.kinematic_utils import twist_rotation
from hsc.control.operator_arm import (
    P_DESIRED,
    ModeSwitch,
    bearing,
    bearing_interaction_matrix,
    bearing_interaction_pinv,
    operator_arm_command,
    shared_null_space,
)
from hsc.control.status import ControlStatus, Mode
from hsc.trial import STUDY_PARAMS
from hsc.vision import Feature

DT = 1e-3  # [s] kinematic integration step of the closed-loop tests


def unit(v):
    return v / np.linalg.norm(v)


def observation(system, q_a, q_b, cube=None, target=None):
    objects = system.layout.objects
    return hsc.Observation(q_a, q_b, objects["cube"].position if cube is None else cube,
                           objects["parallelepiped"].position if target is None else target)


def random_bearings(n, seed=0):
    rng = np.random.default_rng(seed)
    return [(unit(rng.normal(size=3)), rng.uniform(0.02, 1.0)) for _ in range(n)]


def test_null_space_basis_annihilated_by_bearing_matrix():
    for p, d in random_bearings(200):
        L, N = bearing_interaction_matrix(p, d), shared_null_space(p, d)
        assert np.abs(L @ N).max() < 1e-12  # L_p N = 0 (eq 12)
        assert np.linalg.matrix_rank(N, tol=1e-9) == 4
        assert np.allclose(L @ bearing_interaction_pinv(p, d), np.eye(3) - np.outer(p, p), atol=1e-12)
        assert np.allclose(bearing_interaction_pinv(p, d), np.linalg.pinv(L), atol=1e-10)


def test_bearing_rate_matches_interaction_matrix():
    """p_dot = L_p u_A (eq 10) for a gripper twist in its own frame and a still object."""
    rng = np.random.default_rng(1)
    for _ in range(100):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R *= np.sign(np.linalg.det(R))  # a proper rotation
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, rng.normal(size=3)
        obj = T[:3, 3] + rng.normal(size=3)
        p, d = bearing(T, obj)
        u = rng.normal(size=6)
        h = 1e-6
        T2 = T.copy()  # move the gripper frame by u (expressed in G) for h seconds
        w = u[3:] * h
        W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        T2[:3, :3] = R @ (np.eye(3) + W + W @ W / 2)
        T2[:3, 3] = T[:3, 3] + R @ u[:3] * h
        p2, _ = bearing(T2, obj)
        assert np.allclose((p2 - p) / h, bearing_interaction_matrix(p, d) @ u, atol=1e-4)


def closed_loop(system, condition, q_a, q_b, steps, master=None, move_b=True, cube=None, target=None):
    master = np.zeros(6) if master is None else master
    controller = hsc.SharedController(system, hsc.Condition.parse(condition), control_period=DT)
    history = []
    for _ in range(steps):
        cmd = controller.step(observation(system, q_a, q_b, cube, target), master)
        history.append((q_a.copy(), q_b.copy(), cmd))
        q_a = q_a + DT * cmd.qdot_a
        if move_b:
            q_b = q_b + DT * cmd.qdot_b
    return q_a, q_b, history


def test_near_mode_aligns_gripper_with_zero_master_input(system):
    """With u_m = 0 and d < d_th, eq 11 drives ||p - p_d|| to 0."""
    q_a, q_b = system.configuration("pregrasp")
    cube = system.layout.objects["cube"].position
    for offset in ([0.05, 0.0, 0.0], [0.0, -0.06, 0.02], [0.04, 0.04, 0.0]):
        target = cube + np.array(offset)
        p0, _ = bearing(system.arm_a.tool_pose(q_a), target)
        q_end, _, history = closed_loop(system, "S", q_a, q_b, 5000, cube=target, move_b=False)
        assert all(h[2].mode is Mode.NEAR for h in history)
        p_end, _ = bearing(system.arm_a.tool_pose(q_end), target)
        assert np.linalg.norm(p0 - P_DESIRED) > 0.1
        assert np.linalg.norm(p_end - P_DESIRED) < 1e-3


def test_motion_along_null_space_leaves_bearing_unchanged(system):
    """Operator input in near mode moves along N: p is unchanged to first order."""
    q_a, q_b = system.configuration("pregrasp")
    controller = hsc.SharedController(system, hsc.Condition.parse("S"))
    rng = np.random.default_rng(2)
    for _ in range(20):
        u_m = rng.normal(size=6) * 0.02
        u_m[3:5] = 0.0  # locked axes
        # aligned start (p = p_d): only the operator term of eq 11 acts
        cmd = controller.step(observation(system, q_a, q_b, cube=system.arm_a.tool_pose(q_a)[:3, 3]
                                          + 0.1 * system.arm_a.tool_pose(q_a)[:3, 2]), u_m)
        assert cmd.mode is Mode.NEAR
        obj = system.arm_a.tool_pose(q_a)[:3, 3] + 0.1 * system.arm_a.tool_pose(q_a)[:3, 2]  # on the approach axis
        h = 1e-6
        p_next, _ = bearing(system.arm_a.tool_pose(q_a + h * cmd.qdot_a), obj)
        assert np.linalg.norm((p_next - P_DESIRED) / h) < 1e-4 * max(1.0, np.linalg.norm(cmd.qdot_a))


def test_far_mode_descends_H_without_translation_input(system):
    """Appendix: with S u_m = 0, eq 13 makes H non-increasing (B held still here)."""
    rng = np.random.default_rng(3)
    q_b = system.configuration("home")[1]
    far_cube = np.array([0.8, -0.6, 0.3])  # keeps d >= d_th
    for _ in range(10):
        q_a = system.configuration("pregrasp")[0] + rng.normal(0, 0.15, 6)
        master = np.concatenate([np.zeros(3), rng.normal(size=3)])  # rotations: ignored by S
        _, _, history = closed_loop(system, "S", q_a, q_b, 400, master=master, move_b=False, cube=far_cube)
        H = np.array([h[2].cost.value for h in history])
        assert all(h[2].mode is Mode.FAR for h in history)
        assert np.all(np.diff(H) <= 1e-9 * (1 + H[:-1]))
        assert H[-1] < H[0]


def test_arm_b_servoes_feature_and_null_space_keeps_feature(system):
    q_a, q_b = system.configuration("home")
    target = system.layout.objects["parallelepiped"].position + np.array([0.04, -0.03, 0.0])
    _, q_b_end, history = closed_loop(system, "SR", q_a, q_b, 5000, target=target)
    s0, s_end = history[0][2].feature_b.s, history[-1][2].feature_b.s
    assert np.linalg.norm(s0) > 0.1
    assert np.linalg.norm(s_end) < 1e-3
    # the null-space term of eq 7 leaves s_dot unchanged: M P grad H = 0
    kin_b = system.arm_b.kinematics(q_b_end)
    feature = history[-1][2].feature_b
    M = visual_task_jacobian(feature, kin_b)
    grad = system.cost.evaluate(system.arm_a.kinematics(q_a), kin_b).grad_b
    P = np.eye(6) - np.linalg.pinv(M) @ M
    assert np.abs(M @ P @ grad).max() < 1e-9 * max(1.0, np.abs(M).max() * np.abs(grad).max())
    # and finite differences of the real projection agree: moving along -P grad H keeps s
    controller = hsc.SharedController(system, hsc.Condition.parse("SR"))
    cmd = controller.step(observation(system, q_a, q_b_end, target=target), np.zeros(6))
    null_motion = -system.params.control.k_B2 * (P @ grad)
    h = 1e-6
    T1 = system.arm_b.tool_pose(q_b_end + h * null_motion)
    p_cam = T1[:3, :3].T @ (target - T1[:3, 3])
    s1 = p_cam[:2] / p_cam[2]
    assert np.linalg.norm((s1 - cmd.feature_b.s) / h) < 1e-4


def test_teleoperation_tracks_master_twist(system):
    q_a, q_b = system.configuration("home")
    controller = hsc.SharedController(system, hsc.Condition.parse("T"))
    u_m = np.array([0.02, -0.01, 0.015, 0.05, -0.02, 0.03])
    cmd = controller.step(observation(system, q_a, q_b), u_m)
    assert cmd.mode is Mode.TELEOP
    J = system.arm_a.kinematics(q_a).J_tool
    assert np.allclose(J @ cmd.qdot_a_law, system.params.control.k_A * u_m, atol=1e-10)  # eq 8
    # from rest, the command sent is the law's, scaled to one tick of jerk-limited acceleration
    assert ControlStatus.A_JERK_LIMITED in cmd.status
    assert np.allclose(cmd.qdot_a / np.linalg.norm(cmd.qdot_a), cmd.qdot_a_law / np.linalg.norm(cmd.qdot_a_law))


def test_haptic_cue_points_downhill(system):
    """Moving the master along the cue lowers H (eq 15-17), in every mode."""
    q_a, q_b = system.configuration("pregrasp")
    for condition, cube in (("TH", None), ("SH", None), ("SH", np.array([0.8, -0.6, 0.3]))):
        controller = hsc.SharedController(system, hsc.Condition.parse(condition))
        obs = observation(system, q_a, q_b, cube=cube)
        cmd = controller.step(obs, np.zeros(6))
        f = cmd.unsaturated_force
        assert np.linalg.norm(f) > 0
        controller.reset()
        step = controller.step(obs, 1e-3 * unit(f))
        H0 = system.cost.evaluate_q(q_a, q_b).value
        H1 = system.cost.evaluate_q(q_a + 1e-4 * (step.qdot_a - cmd.qdot_a), q_b).value
        assert H1 < H0, (condition, cmd.mode)


def test_saturation_and_haptics_off(system):
    q_a, q_b = system.configuration("pregrasp")
    cmd = hsc.SharedController(system, hsc.Condition.parse("TH")).step(observation(system, q_a, q_b), np.zeros(6))
    device = hsc.devices.profiles.device_profile(system.params.device)
    assert np.all(np.abs(cmd.master_force[:3]) <= device.max_force + 1e-12)
    assert np.all(np.abs(cmd.master_force[3:]) <= device.max_torque + 1e-12)
    assert np.abs(cmd.unsaturated_force).max() > device.max_force
    assert ControlStatus.FORCE_SATURATED in cmd.status
    off = hsc.SharedController(system, hsc.Condition.parse("T")).step(observation(system, q_a, q_b), np.zeros(6))
    assert np.all(off.master_force == 0)


def test_velocity_limits_scale_uniformly(system):
    q_a, q_b = system.configuration("home")
    controller = hsc.SharedController(system, hsc.Condition.parse("T"))
    u_m = np.array([3.0, 1.0, -2.0, 5.0, 0.0, 1.0])
    cmd = controller.step(observation(system, q_a, q_b), u_m)
    small = controller.step(observation(system, q_a, q_b), 1e-3 * u_m)
    assert ControlStatus.A_VELOCITY_SCALED in cmd.status
    assert np.all(np.abs(cmd.qdot_a) <= system.arm_a.qdot_max * (1 + 1e-12))
    # the law's command, scaled uniformly: direction kept (the rate limiter after it brakes joint 3,
    # whose 4.4 rad/s would not stop before its limit, on its own: A_POSITION_BRAKED)
    assert np.all(np.abs(cmd.qdot_a_law) <= system.arm_a.qdot_max * (1 + 1e-12))
    assert np.allclose(unit(cmd.qdot_a_law), unit(small.qdot_a_law), atol=1e-9)  # direction kept


def test_mode_switch_hysteresis():
    switch = ModeSwitch(0.2, 0.02)
    assert switch.update(0.5) is Mode.FAR
    assert switch.update(0.195) is Mode.FAR  # inside the band: stays
    assert switch.update(0.189) is Mode.NEAR
    assert switch.update(0.205) is Mode.NEAR
    assert switch.update(0.211) is Mode.FAR


def test_target_behind_camera_is_safe(system):
    q_a, q_b = system.configuration("home")
    T = system.arm_b.tool_pose(q_b)
    behind = T[:3, 3] - 0.3 * T[:3, 2]
    for condition in ("SHR", "SH"):
        cmd = hsc.SharedController(system, hsc.Condition.parse(condition)).step(
            observation(system, q_a, q_b, target=behind), np.zeros(6))
        assert ControlStatus.B_TARGET_LOST in cmd.status
        assert np.all(np.isfinite(cmd.qdot_b))
        if condition == "SH":
            assert np.all(cmd.qdot_b == 0)
    measured = hsc.Observation(q_a, q_b, system.layout.objects["cube"].position,
                               feature_b=Feature.from_measurement(0.1, -0.05, 0.3))
    cmd = hsc.SharedController(system, hsc.Condition.parse("SHR")).step(measured, np.zeros(6))
    assert cmd.feature_b.x == 0.1 and np.all(np.isfinite(cmd.qdot_b))


def test_bad_input_and_parameters(system):
    with pytest.raises(hsc.InvalidParameter, match="valid: SHR"):
        hsc.Condition.parse("XYZ")
    with pytest.raises(hsc.InvalidParameter, match="ControlParams.k_M"):
        hsc.ControlParams(k_M=0.0)
    with pytest.raises(hsc.InvalidParameter, match="ControlParams.k_B2"):
        hsc.ControlParams(k_B2=-1.0)
    with pytest.raises(hsc.InvalidParameter, match="hysteresis"):
        hsc.ControlParams(d_th=0.1, hysteresis=0.5)
    with pytest.raises(hsc.InvalidParameter, match="virtuose"):
        hsc.SystemParams(device="nope")
    controller = hsc.SharedController(system, hsc.Condition.parse("SHR"))
    q_a, q_b = system.configuration("home")
    with pytest.raises(hsc.InvalidConfiguration, match="master_twist"):
        controller.step(observation(system, q_a, q_b), np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(hsc.InvalidConfiguration, match="shape"):
        controller.step(observation(system, q_a[:5], q_b), np.zeros(6))
    with pytest.raises(hsc.InvalidConfiguration, match="target_b"):
        controller.step(hsc.Observation(q_a, q_b, system.layout.objects["cube"].position), np.zeros(6))


def test_all_conditions_give_finite_commands_at_edges(system):
    q_a, q_b = system.configuration("pregrasp")
    edge_a = q_a.copy()
    edge_a[4] = 0.0  # wrist singular
    for condition in hsc.ALL_CONDITIONS:
        controller = hsc.SharedController(system, condition)
        for qa in (q_a, edge_a, np.where(np.arange(6) == 1, system.arm_a.q_max[1] + 0.1, q_a)):
            cmd = controller.step(observation(system, qa, q_b), np.array([0.05, 0.0, -0.05, 0.0, 0.0, 0.1]))
            for v in (cmd.qdot_a, cmd.qdot_b, cmd.master_force):
                assert np.all(np.isfinite(v)), condition.name
            assert cmd.locked_axes.shape == (6,)
    assert twist_rotation(np.eye(3)).shape == (6, 6)


def test_alignment_twist_closed_form():
    from hsc.control.operator_arm import alignment_twist

    for p, d in random_bearings(100, seed=5):
        assert np.allclose(alignment_twist(p, d), bearing_interaction_pinv(p, d) @ (P_DESIRED - p), atol=1e-12)


# --- the compiled laws against NumPy transcriptions of the equations --------------------------

def _reference_damped_inverse(M, threshold, lambda_max):
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    lam2 = lambda_max**2 * (1 - (s[-1] / threshold) ** 2) if s[-1] < threshold else 0.0
    return Vt.T @ np.diag(s / (s**2 + lam2)) @ U.T, lam2 > 0


def _reference_scale(qdot, qdot_max):
    ratio = np.max(np.abs(qdot) / qdot_max)
    return (qdot, False) if ratio <= 1 else (qdot / ratio, True)


def _reference_operator(mode, kin, u_m, obj, grad, qdot_max, c, R_view):
    """Eqs 8, 11, 13 written with the module's matrices (S, Z, Lambda, L_p^+, N)."""
    from hsc.control.operator_arm import MIN_BEARING_DISTANCE, S_TRANSLATION, SELECTION, Z_ROTATION

    A, damped = _reference_damped_inverse(kin.J_tool, c.damping_threshold, c.damping_max)
    R, t = kin.T_world_tool[:3, :3], kin.T_world_tool[:3, 3]
    P = R.T @ (obj - t)
    d = np.linalg.norm(P)
    p = P_DESIRED if d < MIN_BEARING_DISTANCE else P / d
    u_view = twist_rotation(R_view) @ u_m
    N_world = None
    if mode is Mode.TELEOP:
        u = c.k_A * u_view
    elif mode is Mode.FAR:
        u = c.k_A1 * S_TRANSLATION @ u_view - c.k_A2 * Z_ROTATION @ A.T @ grad
    elif d < MIN_BEARING_DISTANCE:
        u = c.k_A2 * S_TRANSLATION @ u_view
    else:
        T_g = twist_rotation(R)
        N = shared_null_space(p, d, c.orbit_distance)
        u = T_g @ (c.k_A1 * bearing_interaction_pinv(p, d) @ (P_DESIRED - p) + c.k_A2 * N @ SELECTION @ u_m)
        N_world = T_g @ N
    qdot, scaled = _reference_scale(A @ u, qdot_max)
    return qdot, u, A, N_world, p, d, damped, scaled


@pytest.mark.parametrize("orbit_distance", [0.0, 0.1])
def test_operator_law_matches_the_equations(system, orbit_distance):
    from hsc.control.operator_arm import operator_arm_command

    params = hsc.ControlParams(orbit_distance=orbit_distance)
    rng = np.random.default_rng(11)
    th = 0.7
    views = [np.eye(3), np.array([[np.cos(th), -np.sin(th), 0.0], [np.sin(th), np.cos(th), 0.0], [0.0, 0.0, 1.0]])]
    for k in range(120):
        q_a = system.arm_a.random_configuration(rng)
        kin = system.arm_a.kinematics(q_a)
        scale = rng.choice([1e-4, 0.05, 0.5])  # includes the too-close case
        obj = kin.T_world_tool[:3, 3] + rng.normal(0, scale, 3)
        grad = rng.normal(0, rng.choice([0.1, 10.0]), 6)
        u_m = rng.normal(0, rng.choice([0.01, 1.0]), 6)
        R_view = views[k % 2]
        for mode in Mode:
            cmd = operator_arm_command(mode, kin, u_m, obj, grad, system.arm_a.qdot_max, params,
                                       None if k % 2 == 0 else R_view)
            qdot, u, A, N_world, p, d, damped, scaled = _reference_operator(
                mode, kin, u_m, obj, grad, system.arm_a.qdot_max, params, R_view)
            np.testing.assert_allclose(cmd.qdot, qdot, rtol=1e-11, atol=1e-11 * np.abs(qdot).max())
            np.testing.assert_allclose(cmd.u_world, u, rtol=1e-11, atol=1e-11 * np.abs(u).max())
            np.testing.assert_allclose(cmd.inverse, A, rtol=1e-11, atol=1e-11 * np.abs(A).max())
            np.testing.assert_allclose(cmd.bearing, p, atol=1e-14)
            assert cmd.distance == pytest.approx(d, rel=1e-14)
            assert (cmd.N_world is None) == (N_world is None)
            if N_world is not None:
                np.testing.assert_allclose(cmd.N_world, N_world, atol=1e-12 * np.abs(N_world).max())
            assert bool(cmd.status & ControlStatus.A_NEAR_SINGULAR) == damped
            assert bool(cmd.status & ControlStatus.A_VELOCITY_SCALED) == scaled


def test_visual_servo_law_matches_eq_7(system):
    from hsc.control.autonomous import autonomous_arm_command

    params = system.params.control
    rng = np.random.default_rng(12)
    for _ in range(200):
        kin = system.arm_b.kinematics(system.arm_b.random_configuration(rng))
        feature = Feature(rng.normal(0, 0.4), rng.normal(0, 0.4), rng.uniform(0.05, 2.0))
        grad = rng.normal(0, rng.choice([0.1, 10.0]), 6)
        k_B2 = rng.choice([0.0, 0.2])
        cmd = autonomous_arm_command(feature, kin, grad, system.arm_b.qdot_max, params, k_B2)
        R = kin.T_world_tool[:3, :3]
        M = feature.interaction_matrix() @ twist_rotation(R.T) @ kin.J_tool
        M_pinv, damped = _reference_damped_inverse(M, params.damping_threshold, params.damping_max)
        P = np.eye(6) - M_pinv @ M
        qdot, scaled = _reference_scale(params.k_B1 * M_pinv @ (np.asarray(params.feature_desired) - feature.s)
                                        - k_B2 * P @ grad, system.arm_b.qdot_max)
        np.testing.assert_allclose(cmd.task_jacobian, M, atol=1e-13 * np.abs(M).max())
        np.testing.assert_allclose(cmd.null_projector, P, atol=1e-11)
        np.testing.assert_allclose(cmd.qdot, qdot, rtol=1e-10, atol=1e-11 * np.abs(qdot).max())
        assert bool(cmd.status & ControlStatus.B_NEAR_SINGULAR) == damped
        assert bool(cmd.status & ControlStatus.B_VELOCITY_SCALED) == scaled
        np.testing.assert_array_equal(visual_task_jacobian(feature, kin), cmd.task_jacobian)


def test_visual_task_jacobian_rejects_features_without_depth(system):
    kin = system.arm_b.kinematics(system.arm_b.mid_configuration())
    for bad in (Feature(0.0, 0.0, -1.0), Feature(float("nan"), 0.0, 1.0), Feature(0.0, 0.0, 0.0)):
        with pytest.raises(hsc.InvalidConfiguration):
            visual_task_jacobian(bad, kin)


@pytest.mark.parametrize("shape", [(6, 6), (2, 6), (6, 2), (6, 7), (7, 6)])
def test_compiled_svd_matches_lapack_including_rank_loss(shape):
    """_linalg_kernels.svd (one-sided Jacobi) behind the damped inverses and the manipulability."""
    from hsc import _linalg_kernels

    rng = np.random.default_rng(13)
    m, n = shape
    r = min(shape)
    for k in range(300):
        A = rng.normal(size=shape) * (np.logspace(-9, 0, n) if k % 5 == 0 else 1.0)
        if k % 3 == 1:  # exact rank loss: a dependent column, or a zero one
            A[:, 1] = 0.0 if k % 2 else A[:, 0] * 0.5
        U, s, Vt = _linalg_kernels.svd(A)
        s0 = np.linalg.svd(A, compute_uv=False)
        np.testing.assert_allclose(s, s0, atol=1e-14 * s0[0])
        assert np.all(np.diff(s) <= 0.0)
        np.testing.assert_allclose(U.T @ U, np.eye(r), atol=1e-14)
        np.testing.assert_allclose(Vt @ Vt.T, np.eye(r), atol=1e-14)
        np.testing.assert_allclose((U * s) @ Vt, A, atol=1e-14 * np.abs(A).max())
    for A in (np.zeros(shape), np.eye(*shape)):
        U, s, Vt = _linalg_kernels.svd(A)
        np.testing.assert_allclose(U.T @ U, np.eye(r), atol=1e-15)
        np.testing.assert_allclose((U * s) @ Vt, A, atol=1e-15)


def test_scale_and_saturation_helpers():
    from hsc.control.guidance import saturated
    from hsc.control.kinematic_utils import scale_to_limits

    rng = np.random.default_rng(14)
    limits = np.array([1.0, 2.0, 0.5, 3.0, 1.5, 1.0])
    for _ in range(200):
        qdot = rng.normal(0, 2.0, 6)
        out, scaled = scale_to_limits(qdot, limits)
        ref, ref_scaled = _reference_scale(qdot, limits)
        assert scaled == ref_scaled
        np.testing.assert_array_equal(out, ref)
        force = rng.normal(0, 10.0, 6)
        clamped, flag = saturated(force, limits)
        np.testing.assert_array_equal(clamped, np.clip(force, -limits, limits))
        assert flag == bool(np.any(np.abs(force) > limits))


def test_device_force_cap_lowers_the_cue_saturation_and_only_lowers() -> None:
    """SystemParams.device_force_cap caps every translational axis of the cue below the device's
    max_force (the controller saturates there); 0 keeps the device limit; larger or bad values are refused."""
    base = hsc.SystemParams()
    assert base.device_profile().max_force == 10.0
    capped = hsc.SystemParams(device_force_cap=4.0)
    system = hsc.paper_system(capped)
    controller = hsc.SharedController(system, hsc.Condition.parse("TH"))
    assert controller.device.max_force == 4.0
    q_a, _ = system.configuration("pregrasp")
    _, q_b = system.configuration("home")
    command = controller.step(hsc.Observation(q_a, q_b, np.array([-0.05, 0.0, 0.225]),
                                              np.array([0.12, 0.03, 0.26])), np.zeros(6))
    assert np.max(np.abs(command.unsaturated_force[:3])) > 4.0  # near B the raw cue exceeds the cap
    assert np.max(np.abs(command.master_force[:3])) == pytest.approx(4.0)
    for bad in (-1.0, 10.5, float("nan"), True):
        with pytest.raises(hsc.InvalidParameter):
            hsc.SystemParams(device_force_cap=bad)
    assert hsc.SystemParams.from_dict(capped.to_dict()) == capped


def test_hold_distance_switches_the_near_law_to_translation() -> None:
    """Within ControlParams.hold_distance of the object the near phase stops aligning (eq 11) and
    the operator only translates: u_A = k_A2 S T u_m, status A_TARGET_TOO_CLOSE; farther, eq 11."""
    system = hsc.paper_system()
    q_a, _ = system.configuration("grasp")
    kin = system.arm_a.kinematics(q_a)
    p_object = kin.T_world_tool[:3, 3] + kin.T_world_tool[:3, :3] @ np.array([0.01, 0.0, 0.02])  # 2.2 cm ahead
    u_m = np.array([0.01, -0.02, 0.03, 0.1, 0.2, 0.3])
    grad = np.zeros(6)
    default = hsc.ControlParams()
    holding = hsc.ControlParams(hold_distance=0.03)
    near = operator_arm_command(Mode.NEAR, kin, u_m, p_object, grad, system.arm_a.qdot_max, default)
    held = operator_arm_command(Mode.NEAR, kin, u_m, p_object, grad, system.arm_a.qdot_max, holding)
    assert ControlStatus.A_TARGET_TOO_CLOSE not in near.status
    assert ControlStatus.A_TARGET_TOO_CLOSE in held.status
    twist = kin.J_tool @ held.qdot  # the TCP twist the law asks for (world)
    np.testing.assert_allclose(twist, holding.k_A2 * np.concatenate([u_m[:3], np.zeros(3)]), atol=1e-9)
    with pytest.raises(hsc.InvalidParameter):
        hsc.ControlParams(hold_distance=0.0)


def test_a_held_object_ends_the_alignment() -> None:
    """Observation.object_held (a grasp sensor) puts the near phase on the translation-only form
    whatever the bearing: the operator lifts the cube along u_m, not along the skewed bearing."""
    system = hsc.paper_system()
    controller = hsc.SharedController(system, hsc.Condition.parse("SR"))
    q_a, q_b = system.configuration("grasp")
    T_tcp = system.arm_a.tool_pose(q_a)
    held_cube = T_tcp[:3, 3] + T_tcp[:3, :3] @ np.array([-0.016, 0.013, 0.015])  # 2.5 cm, off the axis
    u_m = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    free = controller.step(hsc.Observation(q_a, q_b, held_cube, np.array([0.12, 0.03, 0.26])), u_m)
    controller.reset()
    held = controller.step(hsc.Observation(q_a, q_b, held_cube, np.array([0.12, 0.03, 0.26]), object_held=True), u_m)
    assert free.mode is held.mode is Mode.NEAR
    assert ControlStatus.A_TARGET_TOO_CLOSE not in free.status and ControlStatus.A_TARGET_TOO_CLOSE in held.status
    twist = system.arm_a.kinematics(q_a).J_tool @ held.qdot_a_law
    np.testing.assert_allclose(twist, system.params.control.k_A2 * u_m, atol=1e-9)  # straight up, no rotation


# SR, subject 0, seed 0 at t = 15.8 s: far phase, A's joint 5 5 mrad from its upper limit (H = 153 J)
_FAR_QA = np.array([-0.32338058, 0.42331108, -0.36443156, 0.04582746, 2.08952633, -0.34137263])
_FAR_QB = np.array([-0.84918017, -1.68107014, 3.0872631, 0.60566189, 1.5671246, -0.80555304])
_FAR_CUBE = np.array([-4.99718434e-02, -1.17208624e-05, 2.24999219e-01])
_FAR_BOX = np.array([0.12, 0.03, 0.2599992])


def _far_descent(system, factor_off):
    controller = hsc.SharedController(system, hsc.Condition.parse("SR"))
    if factor_off:
        controller._descent_step_factor = lambda *args: 1.0
    q, values, limited, cosines, previous = _FAR_QA.copy(), [], 0, [], None
    for _ in range(30):  # the operator lets go; ideal integration of the law's command
        cmd = controller.step(hsc.Observation(q, _FAR_QB, _FAR_CUBE, _FAR_BOX), np.zeros(6))
        assert cmd.mode is Mode.FAR
        values.append(cmd.cost.value)
        limited += bool(cmd.status & ControlStatus.A_DESCENT_STEP_LIMITED)
        if previous is not None:
            cosines.append(float(cmd.qdot_a @ previous) / (np.linalg.norm(cmd.qdot_a) * np.linalg.norm(previous)))
        previous = cmd.qdot_a
        q = q + 0.01 * cmd.qdot_a
    return np.array(values), limited, np.array(cosines)


def test_far_orientation_descent_never_overshoots_near_a_barrier():
    """Eq 13's orientation descent sampled at 100 Hz next to a joint-limit barrier: with the step capped at
    the minimum along it, H falls at every tick; as printed, the step overshoots and H rises by ~3 J."""
    system = hsc.paper_system(STUDY_PARAMS.with_overrides({"control.limit_joint_rates": False}))
    values, limited, cosines = _far_descent(system, factor_off=False)
    assert limited > 0
    assert np.all(np.diff(values) < 0.0)
    assert values[-1] < 0.1 * values[0]
    # the step lands near the minimum along it: the next command does not turn back (cos -0.07 here; a
    # step at 2 alpha* crosses to the other side of the minimum: cos -0.23)
    assert cosines.min() > -0.15
    values, _, cosines = _far_descent(system, factor_off=True)
    assert np.diff(values).max() > 1.0  # the test would see an overshoot
