"""The composed participant (hsc.operator.simulated_operator.SimulatedOperator): it holds still through
its reaction time, then aims the handle through the published map; it yields to a felt cue in
transit only; it clutches at the edge of the workspace; a Command without a map is refused clearly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hsc
from hsc.devices.master_dynamics import MasterDevice
from hsc.operator import Phase, SimulatedOperator, sample_subject
from hsc.trial import STUDY_PARAMS
from tests.operator_support import CUBE, cube_pose, still_operator, tcp_down


@pytest.fixture(scope="module")
def study() -> hsc.DualArmSystem:
    return hsc.paper_system(STUDY_PARAMS)


def test_operator_holds_then_moves_toward_the_goal(study: hsc.DualArmSystem) -> None:
    """Before its reaction time the operator holds still; then it pushes the handle so that the
    teleoperated gripper (u_A = k_A u_m, eq 8) heads for the pre-grasp point above the cube."""
    system = study
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0, depth_bias=0.0,
                                  approach_height=0.12)
    controller = hsc.SharedController(system, hsc.Condition.parse("T"))
    operator = SimulatedOperator(profile, "T", device=controller.device)
    device = MasterDevice(controller.device)
    operator.reset(device)
    q_a, q_b = system.configuration("home")
    T_tcp = system.arm_a.tool_pose(q_a)
    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    command = controller.step(hsc.Observation(q_a, q_b, T_cube[:3, 3], np.array([0.12, 0.03, 0.26])), np.zeros(6))
    assert operator.plan_every == 2  # decisions at 50 Hz (PLAN_PERIOD) on the 100 Hz loop
    for k in range(operator.delay_ticks + operator.plan_every):  # the first decision after the delay
        operator.perceive(0.01 * k, T_tcp, T_cube, 0.085)
        operator.plan(command, device)
        if k < operator.delay_ticks:
            assert not np.any(operator.wanted_handle_twist)
    goal = T_cube[:3, 3] + [0.0, 0.0, 0.12]
    v = system.params.control.k_A * operator.wanted_handle_twist[:3]
    assert float(v @ (goal - T_tcp[:3, 3])) / (np.linalg.norm(v) * np.linalg.norm(goal - T_tcp[:3, 3])) > 0.999
    assert np.linalg.norm(v) == pytest.approx(profile.peak_speed, rel=1e-3)  # the regularisation shrinks it
    assert operator.phase is Phase.APPROACH and not operator.clutched and not operator.gripper_closed
    assert math.isclose(operator.delay_ticks * 0.01, profile.visual_delay, abs_tol=0.005)


def test_operator_yields_to_the_cue_in_transit_only() -> None:
    """With cue_compliance c the wanted handle twist moves by about c f along a steady felt cue f
    far from the goal, and not at all within two position tolerances of it."""
    c = 0.01
    free, command, device = still_operator(cue_compliance=0.0, depth_bias=0.0)
    yielding, _, _ = still_operator(cue_compliance=c, depth_bias=0.0)
    f = np.array([0.0, -4.0, 0.0, 0.0, 0.0, 0.0])
    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    pregrasp = T_cube[:3, 3] + [0.0, 0.0, yielding.profile.approach_height]
    beside = 1.4 * yielding.profile.position_tolerance  # still approaching, within two tolerances
    for p_tcp, expect in ((pregrasp + [0.0, 0.0, 0.3], c * f[:3]), (pregrasp + [beside, 0.0, 0.0], np.zeros(3))):
        T_tcp = np.eye(4)
        T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T_tcp[:3, 3] = p_tcp
        for op in (free, yielding):
            op.reset(device)
            # 1.4 s: the felt cue has settled (CUE_REACTION_TIME) and the still scene is not yet seen as a
            # gripper that does not follow (STUCK_TIME)
            for k in range(140):
                op.perceive(0.01 * k, T_tcp, T_cube, 0.085)
                op.feel(f)
                op.plan(command, device)
        shift = yielding.wanted_handle_twist[:3] - free.wanted_handle_twist[:3]
        np.testing.assert_allclose(shift, expect, atol=2e-4)


def test_operator_clutches_at_the_edge_and_the_loop_gets_no_cue() -> None:
    """Handle beyond the comfort radius with the wanted stroke pointing further out: the operator
    clutches; while clutched hold_device renders no cue and no locks (the far phase locks rotations)."""
    operator, command, device = still_operator("S", depth_bias=0.0)
    assert command.mode is hsc.Mode.FAR and np.any(command.locked_axes)
    T_tcp = tcp_down(CUBE + [0.0, -0.3, 0.25])  # far from the goal: a long stroke
    for k in range(operator.delay_ticks + 2 * operator.plan_every):
        operator.perceive(0.01 * k, T_tcp, cube_pose(), 0.085)
        operator.plan(command, device)
    stroke = operator.wanted_handle_twist[:3]
    assert np.linalg.norm(stroke) > 0.0 and not operator.clutched
    device.reset(position=1.05 * operator.comfort_radius * stroke / np.linalg.norm(stroke))
    operator.perceive(1.0, T_tcp, cube_pose(), 0.085)
    for _ in range(operator.plan_every):
        operator.plan(command, device)
    assert operator.clutched and operator.clutch_count == 1
    pushed = dataclasses.replace(command, master_force=np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    held = operator.hold_device(device, pushed, 1.0, 10, 1e-3)
    np.testing.assert_array_equal(held.f_m_mean, np.zeros(6))
    assert not np.any(device.locked_axes)


def test_a_command_without_its_interface_map_is_refused_in_one_line() -> None:
    operator, command, device = still_operator("T")
    bare = dataclasses.replace(command, interface=None)
    for k in range(operator.delay_ticks + 1):
        operator.perceive(0.01 * k, tcp_down(CUBE + [0.0, 0.0, 0.3]), cube_pose(), 0.085)
    with pytest.raises(hsc.InvalidConfiguration, match="no interface map"):
        for _ in range(operator.plan_every):
            operator.plan(bare, device)


def test_bad_inputs() -> None:
    with pytest.raises(hsc.InvalidParameter, match="SubjectProfile"):
        SimulatedOperator("subject 0", "T")  # type: ignore[arg-type]
    with pytest.raises(hsc.InvalidParameter, match="line_of_sight"):
        SimulatedOperator(sample_subject(0, 0), "T", line_of_sight=np.array([0.0, 0.0, 1.0]))
    with pytest.raises(hsc.InvalidParameter, match="control_dt"):
        SimulatedOperator(sample_subject(0, 0), "T", control_dt=0.0)
    with pytest.raises(hsc.InvalidParameter, match="rotation matrix"):
        SimulatedOperator(sample_subject(0, 0), "T", R_world_master=2.0 * np.eye(3))
    assert math.isfinite(SimulatedOperator(sample_subject(0, 0), "T").comfort_radius)


def test_hold_device_with_the_seams_cue_and_locks_equals_a_replaced_command() -> None:
    """hold_device(..., master_force=, locked_axes=) (what SimulatedMaster passes: the wrench and locks
    its seam was given) renders exactly what a Command carrying that cue and those locks renders."""
    cue = np.array([1.5, -0.5, 0.25, 0.02, 0.0, -0.01])
    locks = np.array([False, False, False, True, True, False])
    runs = []
    for override in (False, True):
        operator, command, device = still_operator("S", depth_bias=0.0)
        for k in range(operator.delay_ticks + operator.plan_every):
            operator.perceive(0.01 * k, tcp_down(CUBE + [0.0, -0.05, 0.1]), cube_pose(), 0.085)
            operator.plan(command, device)
        helds = []
        for t in (1.0, 2.0):  # the second period is past the cue's fade-in
            if override:
                helds.append(operator.hold_device(device, command, t, 10, 1e-3, master_force=cue, locked_axes=locks))
            else:
                replaced = dataclasses.replace(command, master_force=cue, locked_axes=locks)
                helds.append(operator.hold_device(device, replaced, t, 10, 1e-3))
        runs.append((helds, device.position.copy(), device.locked_axes.copy()))
    (plain, p_plain, l_plain), (seam, p_seam, l_seam) = runs
    assert np.abs(plain[1].f_m_mean).max() > 0.1 and np.array_equal(l_plain, locks)
    for a, b in zip(plain, seam, strict=True):
        np.testing.assert_array_equal(a.f_m_mean, b.f_m_mean)
        np.testing.assert_array_equal(a.f_h_mean, b.f_h_mean)
    np.testing.assert_array_equal(p_plain, p_seam)
    np.testing.assert_array_equal(l_plain, l_seam)


def test_felt_cue_and_motor_noise_follow_their_first_order_laws() -> None:
    """The felt cue lags a step of the rendered cue with CUE_REACTION_TIME (63 % after that time);
    the motor noise is a unit-variance Gauss-Markov process whose correlation over one decision is
    exp(-PLAN_PERIOD / NOISE_CORRELATION_TIME)."""
    from hsc.operator.simulated_operator import CUE_REACTION_TIME, NOISE_CORRELATION_TIME, PLAN_PERIOD

    operator, command, device = still_operator()
    f = np.array([0.0, -4.0, 0.0, 0.0, 0.0, 1.0])
    for _ in range(round(CUE_REACTION_TIME / operator.control_dt)):
        operator.feel(f)
    np.testing.assert_allclose(operator._felt_cue, (1.0 - math.exp(-1.0)) * f, rtol=1e-12)
    samples = []
    for _ in range(4000 * operator.plan_every):  # no percept: the noise evolves, the hand holds still
        operator.plan(command, device)
        samples.append(operator._noise.copy())
    noise = np.array(samples[::operator.plan_every])
    assert np.std(noise) == pytest.approx(1.0, abs=0.06)
    lag1 = np.mean([np.corrcoef(noise[:-1, i], noise[1:, i])[0, 1] for i in range(6)])
    assert lag1 == pytest.approx(math.exp(-PLAN_PERIOD / NOISE_CORRELATION_TIME), abs=0.03)


def test_the_operator_reads_from_the_published_map_whether_it_can_turn_the_gripper() -> None:
    """yaw_commandable follows the Command's interface map: eq 8 and eq 11 (the roll the operator's) yes,
    eq 13 (far: the orientation descends H) and the near fallback (translation only) no."""
    from hsc.control.interface_map import interface_map
    from hsc.control.status import Mode

    operator, command, device = still_operator("S")
    params = STUDY_PARAMS.control
    T_tcp = np.eye(4)
    T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T_tcp[:3, 3] = [-0.25, -0.17, 0.473]
    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    for mode, fallback, expected in ((Mode.FAR, False, False), (Mode.TELEOP, False, True),
                                     (Mode.NEAR, True, False), (Mode.NEAR, False, True)):
        published = dataclasses.replace(command, interface=interface_map(mode, params, translation_only=fallback,
                                                                null_space_world=np.eye(6)[:, :4]))
        operator.reset(device)
        for k in range(operator.delay_ticks + operator.plan_every + 1):
            operator.perceive(0.01 * k, T_tcp, T_cube, 0.085)
            operator.plan(published, device)
        assert operator.task.yaw_commandable is expected, (mode, fallback)


def test_the_visual_check_expects_the_law_s_whole_motion() -> None:
    """Amendment 2: the motion the participant expects is the Command's tcp_twist_law (the operator's
    part and the autonomy's). A gripper that moves as the law commands is followed; one that stays still
    under the same command is not."""
    from hsc.operator.task import STUCK_TIME

    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    law = np.array([0.0, 0.04, 0.0, 0.0, 0.0, 0.0])  # [m/s] the law moves the TCP along +y (the autonomy's part)
    for moves, expected in ((True, 0), (False, 1)):
        operator, command, device = still_operator("S")
        published = dataclasses.replace(command, tcp_twist_law=law)
        operator.reset(device)
        steps = int((operator.profile.visual_delay + 2 * STUCK_TIME) / 0.01)
        for k in range(steps):
            T_tcp = np.eye(4)
            T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])
            T_tcp[:3, 3] = [-0.25, -0.17 + (law[1] * 0.01 * k if moves else 0.0), 0.473]
            operator.perceive(0.01 * k, T_tcp, T_cube, 0.085)
            operator.plan(published, device)
        assert operator.task.not_following_count == expected, (moves, operator.task.not_following_count)
