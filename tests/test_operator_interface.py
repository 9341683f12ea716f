"""The participant's interface inversion (hsc.operator.interface) against the map the controller
publishes (hsc.control.interface_map, Command.interface): the published G is the law's linear
response to u_m (eqs 8, 11, 13), evaluating it at the controller's own pose gives it back, and the
operator's least-squares handle twist, sent to the real controller, moves the gripper as wanted."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hsc
from hsc.control.interface_map import interface_map
from hsc.control.kinematic_utils import twist_rotation
from hsc.control.operator_arm import S_TRANSLATION, SELECTION
from hsc.control.status import ControlStatus, Mode
from hsc.operator.interface import REGULARISATION, InterfaceInversion, handle_twist, least_squares_map
from hsc.params import ControlParams
from tests.operator_support import TARGET_B

U_M = np.array([0.01, -0.02, 0.015, 0.03, -0.02, 0.04])  # [m/s, rad/s] a small master twist (no speed scaling)


def _scene(system: hsc.DualArmSystem, mode: Mode) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(condition, q_a, q_b, object position) for which the controller is in ``mode`` (no haptics, so no
    channel scaling): T for TELEOP; S with the object 40 cm or 8 cm in front of the gripper."""
    q_a, q_b = system.configuration("home")
    T_tcp = system.arm_a.tool_pose(q_a)
    distance = {Mode.TELEOP: 0.4, Mode.FAR: 0.4, Mode.NEAR: 0.08}[mode]
    p_object = T_tcp[:3, 3] + distance * T_tcp[:3, 2] + np.array([0.01, -0.005, 0.0])
    return ("T" if mode is Mode.TELEOP else "S"), q_a, q_b, p_object


def _step(system: hsc.DualArmSystem, condition: str, q_a: np.ndarray, q_b: np.ndarray, p_object: np.ndarray,
          u_m: np.ndarray, R_world_master: np.ndarray | None = None, held: bool = False) -> hsc.Command:
    controller = hsc.SharedController(system, hsc.Condition.parse(condition), R_world_master=R_world_master)
    return controller.step(hsc.Observation(q_a, q_b, p_object, TARGET_B, object_held=held), u_m)


def _gripper_twist(system: hsc.DualArmSystem, q_a: np.ndarray, command: hsc.Command,
                   rest: hsc.Command) -> np.ndarray:
    """The part of the gripper twist (world, TCP) the law commanded for u_m: J (qdot(u_m) - qdot(0))."""
    assert command.qdot_a_law is not None and rest.qdot_a_law is not None
    return system.arm_a.kinematics(q_a).J_tool @ (command.qdot_a_law - rest.qdot_a_law)


@pytest.mark.parametrize("mode", [Mode.TELEOP, Mode.FAR, Mode.NEAR])
def test_published_map_is_the_laws_response_to_the_master_twist(system: hsc.DualArmSystem, mode: Mode) -> None:
    """G u_m equals what the law adds to the gripper twist for u_m (the descent and the alignment do
    not depend on u_m), with a turned view for the constant maps."""
    condition, q_a, q_b, p_object = _scene(system, mode)
    c, s = math.cos(0.7), math.sin(0.7)
    R_view = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    command = _step(system, condition, q_a, q_b, p_object, U_M, R_view)
    rest = _step(system, condition, q_a, q_b, p_object, np.zeros(6), R_view)
    published = command.interface
    assert published is not None and command.mode is mode and published.mode is mode
    assert not command.status & (ControlStatus.A_NEAR_SINGULAR | ControlStatus.A_VELOCITY_SCALED)
    np.testing.assert_allclose(published.matrix @ U_M, _gripper_twist(system, q_a, command, rest), atol=1e-9)
    p = system.params.control
    gain, selection = {Mode.TELEOP: (p.k_A, None), Mode.FAR: (p.k_A1, S_TRANSLATION),
                       Mode.NEAR: (p.k_A2, SELECTION)}[mode]
    assert published.gain == gain and published.follows_bearing is (mode is Mode.NEAR)
    assert (published.selection is None) if selection is None else np.array_equal(published.selection, selection)
    if mode is Mode.NEAR:
        assert published.null_space_world is not None and published.null_space_world.shape == (6, 4)


def test_map_at_the_controllers_own_pose_is_the_applied_map(system: hsc.DualArmSystem) -> None:
    """Evaluated at the controller's pose, the rule gives the applied map back, also with the orbit
    directions of eq 12 scaled within orbit_distance (here 15 cm, the gripper 8 cm away)."""
    orbiting = hsc.paper_system(dataclasses.replace(
        system.params, control=dataclasses.replace(system.params.control, orbit_distance=0.15)))
    for scene, mode in ((system, Mode.TELEOP), (system, Mode.NEAR), (orbiting, Mode.NEAR)):
        condition, q_a, q_b, p_object = _scene(scene, mode)
        command = _step(scene, condition, q_a, q_b, p_object, U_M)
        published = command.interface
        assert published is not None and published.orbit_distance == scene.params.control.orbit_distance
        G = published.at(scene.arm_a.tool_pose(q_a), p_object, None)
        np.testing.assert_allclose(G, published.matrix, atol=1e-12)
        rest = _step(scene, condition, q_a, q_b, p_object, np.zeros(6))
        np.testing.assert_allclose(G @ U_M, _gripper_twist(scene, q_a, command, rest), atol=1e-9)


def test_near_map_falls_back_to_translation_when_too_close_or_held(system: hsc.DualArmSystem) -> None:
    condition, q_a, q_b, p_object = _scene(system, Mode.NEAR)
    k = system.params.control.k_A2
    fallback = k * S_TRANSLATION
    held = _step(system, condition, q_a, q_b, p_object, U_M, held=True)
    assert held.interface is not None and held.interface.translation_only and not held.interface.follows_bearing
    assert ControlStatus.A_TARGET_TOO_CLOSE in held.status
    np.testing.assert_array_equal(held.interface.matrix, fallback)
    rest = _step(system, condition, q_a, q_b, p_object, np.zeros(6), held=True)
    np.testing.assert_allclose(held.interface.matrix @ U_M, _gripper_twist(system, q_a, held, rest), atol=1e-9)
    # evaluated at a pose closer than hold_distance, the near rule itself falls back
    near = _step(system, condition, q_a, q_b, p_object, U_M).interface
    assert near is not None and near.follows_bearing
    T_at_object = system.arm_a.tool_pose(q_a)
    T_at_object[:3, 3] = p_object + [0.5 * near.hold_distance, 0.0, 0.0]
    np.testing.assert_array_equal(near.at(T_at_object, p_object, None), fallback)


def test_operators_handle_twist_moves_the_real_gripper_as_wanted(system: hsc.DualArmSystem) -> None:
    """Round trip: the operator inverts the published map at the controller's pose; the controller,
    given that handle twist, commands the gripper twist the operator predicts (G u_handle) and wants:
    in T every axis, shrunk only by the regularisation (k^2 w^2 / (k^2 w^2 + mu^2) per axis, w = 1 or
    ROTATION_WEIGHT); in the near phase a wanted twist in the range of G (approach, roll, orbits)."""
    from hsc.operator.interface import ROTATION_WEIGHT

    k = system.params.control.k_A
    w2 = np.array([1.0] * 3 + [ROTATION_WEIGHT**2] * 3)
    for mode in (Mode.TELEOP, Mode.NEAR):
        condition, q_a, q_b, p_object = _scene(system, mode)
        published = _step(system, condition, q_a, q_b, p_object, np.zeros(6)).interface
        assert published is not None
        T_tcp = system.arm_a.tool_pose(q_a)
        G, M = InterfaceInversion().maps(published, T_tcp, p_object)
        if mode is Mode.NEAR:
            wanted = G @ np.array([0.01, -0.01, 0.02, 0.0, 0.0, 0.05])
        else:
            wanted = np.array([0.02, 0.01, -0.015, 0.0, 0.05, -0.03])
        u_handle = (M if M is not None else least_squares_map(G)) @ wanted
        command = _step(system, condition, q_a, q_b, p_object, u_handle)
        rest = _step(system, condition, q_a, q_b, p_object, np.zeros(6))
        moved = _gripper_twist(system, q_a, command, rest)
        np.testing.assert_allclose(moved, G @ u_handle, atol=1e-9)
        if mode is Mode.TELEOP:
            np.testing.assert_allclose(moved, wanted * k * k * w2 / (k * k * w2 + REGULARISATION**2), atol=1e-9)
        else:
            assert np.linalg.norm(moved - wanted) < 0.15 * np.linalg.norm(wanted)
            assert float(moved @ wanted) / (np.linalg.norm(moved) * np.linalg.norm(wanted)) > 0.99


def test_least_squares_weights_rotation_errors_less_and_regularises() -> None:
    """For G = k I: u = k / (k^2 + mu^2 / w^2) u_d per axis, w = 1 (translation) or ROTATION_WEIGHT."""
    from hsc.operator.interface import ROTATION_WEIGHT

    k = 2.0
    u = handle_twist(k * np.eye(6), np.ones(6))
    w2 = np.array([1.0] * 3 + [ROTATION_WEIGHT**2] * 3)
    np.testing.assert_allclose(u, k * w2 / (k * k * w2 + REGULARISATION**2), rtol=1e-12)
    assert u[3] < u[0]  # rotations are regularised more (they weigh less)


def test_inversion_uses_the_believed_view_and_follows_the_published_gain() -> None:
    """A novice's turned view replaces the controller's in the constant maps; a changed gain (live
    tuning) is used at once."""
    c, s = math.cos(0.4), math.sin(0.4)
    R_believed = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    inversion = InterfaceInversion(R_believed)
    T_tcp = np.eye(4)
    p_object = np.array([0.0, 0.0, -0.3])
    for k_A in (2.0, 3.0):
        published = interface_map(Mode.TELEOP, ControlParams(k_A=k_A))  # the controller's view: identity
        G, M = inversion.maps(published, T_tcp, p_object)
        np.testing.assert_allclose(G, k_A * twist_rotation(R_believed), atol=1e-15)
        assert M is not None
        np.testing.assert_allclose(M, least_squares_map(G), atol=1e-15)
    gains = ControlParams(k_A=1.0, k_A1=2.5, k_A2=3.0)
    assert [interface_map(m, gains).gain for m in (Mode.TELEOP, Mode.FAR, Mode.NEAR)] == [1.0, 2.5, 3.0]
    assert interface_map(Mode.NEAR, gains, translation_only=True).gain == 3.0  # the fallback k_A2 S T
    assert not interface_map(Mode.FAR, gains, translation_only=True).translation_only  # a NEAR-only flag
    far = interface_map(Mode.FAR, ControlParams())
    np.testing.assert_allclose(inversion.maps(far, T_tcp, p_object)[0],
                               ControlParams().k_A1 * S_TRANSLATION @ twist_rotation(R_believed), atol=1e-15)
    with pytest.raises(hsc.InvalidParameter, match="rotation matrix"):
        InterfaceInversion(np.diag([1.0, 1.0, -1.0]))


def test_guarded_tick_publishes_the_phase_map_without_a_basis(system: hsc.DualArmSystem) -> None:
    """A tick whose H is not finite stops the arms (hsc.control.guard); the Command still names the
    phase's map (the operator keeps planning), without this tick's null-space basis."""
    condition, q_a, q_b, p_object = _scene(system, Mode.NEAR)
    controller = hsc.SharedController(system, hsc.Condition.parse(condition))
    controller.step(hsc.Observation(q_a, q_b, p_object, TARGET_B), np.zeros(6))  # enters NEAR
    kin_a, kin_b = system.arm_a.kinematics(q_a), system.arm_b.kinematics(q_b)
    cost = system.cost.evaluate(kin_a, kin_b)
    command = controller._guarded(hsc.Observation(q_a, q_b, p_object, TARGET_B), kin_a, kin_b, cost, 0)
    assert ControlStatus.OUTPUT_GUARDED in command.status and command.mode is Mode.NEAR
    published = command.interface
    assert published is not None and published.mode is Mode.NEAR and published.null_space_world is None
    with pytest.raises(ValueError, match="unknown"):
        _ = published.matrix
    assert published.at(system.arm_a.tool_pose(q_a), p_object, None).shape == (6, 6)
