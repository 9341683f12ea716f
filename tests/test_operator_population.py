"""Populations of virtual participants (hsc.operator.population): the mechanics of the skill model.

These tests check what each parameter does to the simulated operator (serial allocation, the
believed master frame, the mental-rotation pause, crosstalk, slower and noisier rotation, depth
misjudgement, learning), not what a study gives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hsc
from hsc.devices.master_dynamics import MasterDevice
from hsc.errors import InvalidParameter
from hsc.operator import Percept, Phase, SimulatedOperator, sample_subject
from hsc.operator.interface import handle_twist
from hsc.operator.population import (
    EXPERT,
    LEARNING_EXPONENT,
    NOVICE,
    PRACTICE_TRIALS,
    Skill,
    crosstalk_axes,
    is_expert,
    learning_factor,
    population_skill,
    skill_at,
    view_angle,
)
from hsc.trial import STUDY_PARAMS, make_participant, study_position

CUBE = np.array([-0.05, 0.0, 0.225])


@pytest.fixture(scope="module")
def system() -> hsc.DualArmSystem:
    return hsc.paper_system(STUDY_PARAMS)


def _operator(system: hsc.DualArmSystem, condition: str = "T", skill: Skill | None = None,
              profile_changes: dict[str, float] | None = None,
              **kwargs: object) -> tuple[SimulatedOperator, hsc.Command, MasterDevice, np.ndarray]:
    quiet = {"tremor_rms": 0.0, "motor_noise": 0.0, "depth_bias": 0.0}
    profile = dataclasses.replace(sample_subject(0, 0), **{**quiet, **(profile_changes or {})})
    controller = hsc.SharedController(system, hsc.Condition.parse(condition))
    device = MasterDevice(controller.device)
    operator = SimulatedOperator(profile, condition, device=controller.device,
                                 line_of_sight=np.array([0.0, 1.0, 0.0]), skill=skill, **kwargs)
    operator.reset(device)
    q_a, q_b = system.configuration("home")
    command = controller.step(hsc.Observation(q_a, q_b, CUBE, np.array([0.12, 0.03, 0.26])), np.zeros(6))
    return operator, command, device, system.arm_a.tool_pose(q_a)


def _cube_pose(yaw: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = CUBE
    return T


def test_learning_factor_is_the_power_law_of_practice() -> None:
    assert learning_factor(1) == 1.0
    assert learning_factor(0) == 1.0  # a practice trial at the end of the practice
    p = PRACTICE_TRIALS
    assert learning_factor(8) == pytest.approx(((p + 1) / (p + 8)) ** LEARNING_EXPONENT)
    values = [learning_factor(k) for k in range(1, 9)]
    assert all(a > b for a, b in zip(values, values[1:], strict=False))
    for bad in (-1, 1.5, True):
        with pytest.raises(InvalidParameter):
            learning_factor(bad)  # type: ignore[arg-type]


def test_skill_at_shrinks_every_deficit_toward_the_expert() -> None:
    assert skill_at(EXPERT, 8) is EXPERT
    assert skill_at(NOVICE, 1) == NOVICE
    late, share = skill_at(NOVICE, 8), learning_factor(8)
    for name in ("serial_share", "view_compensation", "crosstalk", "angular_speed_factor", "rotation_noise_factor",
                 "depth_bias_gain"):
        expert, novice = getattr(EXPERT, name), getattr(NOVICE, name)
        assert getattr(late, name) == pytest.approx(expert + (novice - expert) * share), name
        assert abs(getattr(late, name) - expert) < abs(novice - expert), name
    # the mental rotation: its time per radian shrinks with the same factor
    assert 1.0 / late.mental_rotation_rate == pytest.approx(share / NOVICE.mental_rotation_rate)
    assert EXPERT.is_expert and not NOVICE.is_expert and not late.is_expert


def test_skill_rejects_bad_values() -> None:
    for change in ({"serial_share": 1.5}, {"view_compensation": -0.1}, {"crosstalk": math.nan},
                   {"mental_rotation_rate": 0.0}, {"angular_speed_factor": 0.0}, {"rotation_noise_factor": 0.5}):
        with pytest.raises(InvalidParameter, match="Skill"):
            Skill(**change)  # type: ignore[arg-type]


def test_populations_and_positions() -> None:
    assert population_skill("expert", 3, 5) is EXPERT
    assert population_skill("novice", 3, 1) == NOVICE
    # the paper's mix: 4 experts in every 15 subjects
    experts = [s for s in range(30) if is_expert("paper", s)]
    assert experts == [0, 1, 2, 3, 15, 16, 17, 18]
    assert population_skill("paper", 4, 1) == NOVICE and population_skill("paper", 2, 1) is EXPERT
    with pytest.raises(InvalidParameter, match="population"):
        is_expert("martian", 0)
    from hsc.study.design import condition_order
    for subject in (0, 5, 9):
        order = condition_order(subject)
        assert [study_position(subject, c) for c in order] == list(range(1, 9))


def test_view_angle_of_the_paper_scene(system: hsc.DualArmSystem) -> None:
    assert view_angle(np.array([0.0, 1.0, 0.0])) == pytest.approx(math.pi / 2)
    assert view_angle(np.array([1.0, -1.0, 0.0])) == pytest.approx(-math.pi / 4)
    # the operator behind arm A looks from A's base to the cube, ~73 deg from the master (world) x axis
    los = CUBE - system.arm_a.T_world_base[:3, 3]
    assert math.degrees(view_angle(los)) == pytest.approx(72.9, abs=0.1)


def test_crosstalk_turns_the_handle_across_the_stroke() -> None:
    assert not np.any(crosstalk_axes(EXPERT, 0, 0))
    C = crosstalk_axes(NOVICE, 0, 3)
    np.testing.assert_array_equal(C, crosstalk_axes(NOVICE, 0, 3))  # fixed per subject
    assert not np.allclose(C, crosstalk_axes(NOVICE, 0, 4))
    np.testing.assert_allclose(C, -C.T)  # a x v: perpendicular to the stroke
    rng = np.random.default_rng(1)
    for v in rng.standard_normal((20, 3)):
        w = C @ v
        assert abs(float(w @ v)) < 1e-12
        assert np.linalg.norm(w) <= NOVICE.crosstalk * np.linalg.norm(v) + 1e-12


def test_serial_allocation_in_teleoperation(system: hsc.DualArmSystem) -> None:
    """With the orientation error over twice its tolerance the expert keeps 20 % of its translation,
    a strictly serial novice none; below one tolerance both translate fully; shared control never
    slows the translation."""
    for skill, share in ((EXPERT, 0.2), (dataclasses.replace(EXPERT, serial_share=0.0), 0.0)):
        operator, _, _, T_tcp = _operator(system, "T", skill)
        goal = T_tcp[:3, 3] + [0.3, 0.0, 0.0]
        free = operator.task.wanted_gripper_twist(Percept(0.0, T_tcp, _cube_pose(0.0), 0.085), goal, False)
        tol = operator.profile.orientation_tolerance
        # a cube turned so that the fingers must turn by 4 tolerances (yaw)
        turned = Percept(0.0, T_tcp, _cube_pose(4 * tol), 0.085)
        u = operator.task.wanted_gripper_twist(turned, goal, True)
        assert operator.task.orientation_error(turned) == pytest.approx(4 * tol, rel=1e-6)
        np.testing.assert_allclose(u[:3], share * free[:3], atol=1e-12)
        assert np.linalg.norm(u[3:]) > 0.0
        aligned = Percept(0.0, T_tcp, _cube_pose(0.5 * tol), 0.085)
        np.testing.assert_allclose(operator.task.wanted_gripper_twist(aligned, goal, True)[:3], free[:3])
    shared, _, _, T_tcp = _operator(system, "S", dataclasses.replace(EXPERT, serial_share=0.0))
    goal = T_tcp[:3, 3] + [0.3, 0.0, 0.0]
    u = shared.task.wanted_gripper_twist(Percept(0.0, T_tcp, _cube_pose(4 * shared.profile.orientation_tolerance),
                                              0.085), goal, True)
    assert np.linalg.norm(u[:3]) == pytest.approx(shared.profile.peak_speed)


def test_novice_rotates_slower(system: hsc.DualArmSystem) -> None:
    """The angular speed aimed for is capped at angular_speed_factor x the subject's peak."""
    for factor in (1.0, 0.5):
        operator, _, _, T_tcp = _operator(system, "T", dataclasses.replace(EXPERT, angular_speed_factor=factor))
        seen = Percept(0.0, T_tcp, _cube_pose(0.7), 0.085)  # a large yaw error: the cap binds
        u = operator.task.wanted_gripper_twist(seen, T_tcp[:3, 3].copy(), True)
        assert np.linalg.norm(u[3:]) == pytest.approx(factor * operator.profile.peak_angular_speed)


def test_depth_misjudgement_grows_with_the_gain(system: hsc.DualArmSystem) -> None:
    far = CUBE + [0.0, -0.4, 0.2]
    for gain in (1.0, 2.0):
        operator, _, _, _ = _operator(system, "T", dataclasses.replace(EXPERT, depth_bias_gain=gain),
                                      {"depth_bias": 0.05})
        np.testing.assert_allclose(operator.task.judged_cube_position(far, CUBE), CUBE + [0.0, 0.05 * gain, 0.0])


def _first_moves(operator: SimulatedOperator, command: hsc.Command, device: MasterDevice,
                 T_tcp: np.ndarray, ticks: int) -> list[bool]:
    moving = []
    for k in range(ticks):
        operator.perceive(0.01 * k, T_tcp, _cube_pose(), 0.085)
        operator.plan(command, device)
        moving.append(bool(operator.wanted_handle_twist.any()))
    return moving


def test_mental_rotation_pause_before_the_first_movement(system: hsc.DualArmSystem) -> None:
    """The operator holds still for movement_pause after its reaction time, then moves; without a
    pause it moves at the first decision after the delay."""
    plain, command, device, T_tcp = _operator(system, "T")
    moving = _first_moves(plain, command, device, T_tcp, 80)
    start = moving.index(True)
    assert start == plain.delay_ticks + (-plain.delay_ticks % plain.plan_every)
    paused, command, device, T_tcp = _operator(system, "T", movement_pause=0.4)
    moving = _first_moves(paused, command, device, T_tcp, 120)
    assert moving.index(True) == pytest.approx(start + 40, abs=paused.plan_every)
    assert paused.phase is Phase.APPROACH
    with pytest.raises(InvalidParameter, match="movement_pause"):
        _operator(system, "T", movement_pause=-1.0)


def test_crosstalk_and_rotation_noise_enter_the_handle_twist(system: hsc.DualArmSystem) -> None:
    """u_handle[3:] gains C u_handle[:3]; the rotational motor noise is rotation_noise_factor times
    the translational one."""
    C = np.array([[0.0, -0.5, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    base, command, device, T_tcp = _operator(system, "T")
    cross, _, _, _ = _operator(system, "T", crosstalk=C)
    _first_moves(base, command, device, T_tcp, 40)
    _first_moves(cross, command, device, T_tcp, 40)
    u0, u1 = base.wanted_handle_twist, cross.wanted_handle_twist
    np.testing.assert_allclose(u1[:3], u0[:3])
    np.testing.assert_allclose(u1[3:], u0[3:] + C @ u0[:3])
    # noise: same seed, same Gauss-Markov draws; the angular part is scaled by the factor
    noisy = []
    for factor in (1.0, 3.0):
        op, command, device, T_tcp = _operator(system, "T", dataclasses.replace(EXPERT, rotation_noise_factor=factor),
                                               {"motor_noise": 0.1})
        _first_moves(op, command, device, T_tcp, 40)
        noisy.append((op.wanted_handle_twist.copy(), op._noise.copy()))
    (u_a, n_a), (u_b, n_b) = noisy
    np.testing.assert_array_equal(n_a, n_b)
    np.testing.assert_allclose(u_a[:3], u_b[:3])
    clean = u_a[3:] / (1.0 + 0.1 * n_a[3:])
    np.testing.assert_allclose(u_b[3:], clean * (1.0 + 0.3 * n_a[3:]))


def test_novice_believes_a_turned_master_frame(system: hsc.DualArmSystem) -> None:
    """make_participant: an expert gets the exact map; a novice maps with the master frame turned
    toward its line of sight by (1 - view_compensation) x the view angle, so its handle twist drives
    the true teleoperation map (k_A T, eq 8) in a direction turned by minus that angle, and it
    pauses that angle / mental_rotation_rate before each movement."""
    from hsc.sim.config import SimRates
    rates = SimRates()
    cond = hsc.Condition.parse("T")
    device = hsc.SharedController(system, cond).device
    expert = make_participant(system, cond, 0, 0, rates, device, CUBE)
    assert expert.skill is EXPERT and expert._crosstalk is None and expert.movement_pause == 0.0
    novice = make_participant(system, cond, 0, 0, rates, device, CUBE, population="novice", position=1)
    assert novice.skill == NOVICE
    missed = (1.0 - NOVICE.view_compensation) * view_angle(CUBE - system.arm_a.T_world_base[:3, 3])
    assert novice.movement_pause == pytest.approx(abs(missed) / NOVICE.mental_rotation_rate)
    np.testing.assert_allclose(novice._crosstalk, crosstalk_axes(NOVICE, 0, 0))
    command = hsc.SharedController(system, cond).step(
        hsc.Observation(*system.configuration("home"), CUBE, np.array([0.12, 0.03, 0.26])), np.zeros(6))
    G_believed = novice.interface_map(command, Percept(0.0, np.eye(4), _cube_pose(), 0.085))
    wanted = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    u = handle_twist(G_believed, wanted)
    actual = system.params.control.k_A * u  # the controller's map: R_world_master = identity
    heading = math.atan2(actual[1], actual[0])
    assert heading == pytest.approx(-missed, abs=1e-3)
    later = make_participant(system, cond, 0, 0, rates, device, CUBE, population="novice", position=8)
    assert later.movement_pause < novice.movement_pause
