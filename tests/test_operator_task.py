"""The participant's task (hsc.operator.task): the grasp's phases advance on what is seen (approach,
descend, close and wait for the fingers, lift, done; a missed or dropped grasp starts again; a blocked
approach backs off), the grasp orientation, and the depth misjudgement."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hsc.conditions import Condition
from hsc.operator import Phase
from hsc.operator.population import EXPERT
from hsc.operator.subject import sample_subject
from hsc.operator.task import (
    CLOSE_MIN_TIME,
    CLOSE_SETTLE_TIME,
    DOWN,
    DROP_CHECK_HEIGHT,
    LIFT_HEIGHT,
    MISSED_GRASP_OPENING,
    GraspTask,
    Percept,
    desired_rotation,
)
from tests.operator_support import CUBE, cube_pose, still_operator, tcp_down

OBJECT = 0.05  # [m] cube edge


def _task(condition: str = "T", movement_pause: float = 0.0) -> GraspTask:
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0, depth_bias=0.0)
    return GraspTask(profile, EXPERT, Condition.parse(condition), decision_period=0.02, object_size=OBJECT,
                     line_of_sight=None, movement_pause=movement_pause)


def _see(task: GraspTask, t: float, p_tcp: np.ndarray, opening: float = 0.085,
         T_cube: np.ndarray | None = None) -> tuple[np.ndarray | None, bool]:
    task.now = t
    return task.goal_and_orientation(Percept(t, tcp_down(p_tcp), cube_pose() if T_cube is None else T_cube,
                                             opening))


def _close(task: GraspTask, t0: float, opening: float) -> float:
    """Bring the task to CLOSE at time t0 (gripper at the cube), then let the fingers settle at ``opening``;
    returns the time of the decision that left CLOSE."""
    pre = CUBE + [0.0, 0.0, task.profile.approach_height]
    _see(task, t0, pre)
    assert task.phase is Phase.DESCEND
    _see(task, t0 + 0.02, CUBE)
    assert task.phase is Phase.CLOSE and task.gripper_closed
    t = t0 + 0.02
    while task.phase is Phase.CLOSE:
        t += 0.02
        goal, orient = _see(task, t, CUBE, opening)
        if task.phase is Phase.CLOSE:
            np.testing.assert_array_equal(goal, CUBE)  # held where the gripper closed
        assert t < t0 + 2.0
    return t


def test_approach_then_descend_when_there_and_aligned() -> None:
    task = _task()
    far = CUBE + [0.2, 0.1, 0.3]
    goal, orient = _see(task, 0.0, far)
    assert task.phase is Phase.APPROACH and orient
    np.testing.assert_allclose(goal, CUBE + [0.0, 0.0, task.profile.approach_height])
    pre = CUBE + [0.0, 0.0, task.profile.approach_height]
    turned = cube_pose(3.0 * task.profile.orientation_tolerance)  # fingers off the faces: not yet
    _see(task, 0.02, pre, T_cube=turned)
    assert task.phase is Phase.APPROACH
    goal, _ = _see(task, 0.04, pre)
    assert task.phase is Phase.DESCEND
    np.testing.assert_allclose(goal, CUBE)
    assert task.phase_times[Phase.DESCEND.value] == 0.04 and task.phase_log[-1] == (0.04, "DESCEND")


def test_shared_control_reaches_the_pre_grasp_point_roughly() -> None:
    """S: the descent follows the autonomy's bearing, so 1.5 tolerances off the pre-grasp point is close
    enough; T needs one."""
    for condition, expected in (("T", Phase.APPROACH), ("S", Phase.DESCEND)):
        task = _task(condition)
        off = CUBE + [1.5 * task.profile.position_tolerance, 0.0, task.profile.approach_height]
        _see(task, 0.0, off)
        assert task.phase is expected, condition


def test_fingers_settle_then_lift() -> None:
    """CLOSE lasts at least CLOSE_MIN_TIME and until the opening has been still for CLOSE_SETTLE_TIME;
    a grasp on the cube (opening above MISSED_GRASP_OPENING x size) goes on to LIFT LIFT_HEIGHT up."""
    task = _task()
    left = _close(task, 0.0, 0.9 * OBJECT)
    closed_at = task.phase_times[Phase.CLOSE.value]
    assert left - closed_at >= CLOSE_MIN_TIME and left - closed_at >= CLOSE_SETTLE_TIME
    assert left - closed_at < CLOSE_MIN_TIME + 0.05
    assert task.phase is Phase.LIFT and task.retries == 0
    goal, orient = _see(task, left + 0.02, CUBE)
    np.testing.assert_allclose(goal, CUBE + [0.0, 0.0, LIFT_HEIGHT])
    assert not orient


def test_moving_fingers_keep_the_operator_waiting() -> None:
    task = _task()
    pre = CUBE + [0.0, 0.0, task.profile.approach_height]
    _see(task, 0.0, pre)
    _see(task, 0.02, CUBE)
    for k in range(60):  # the fingers keep closing at 10 mm/s, above CLOSE_SETTLE_RATE
        _see(task, 0.04 + 0.02 * k, CUBE, 0.085 - 0.01 * 0.02 * k)
    assert task.phase is Phase.CLOSE


def test_missed_grasp_starts_again() -> None:
    task = _task()
    _close(task, 0.0, 0.5 * MISSED_GRASP_OPENING * OBJECT)  # closed on nothing
    assert task.phase is Phase.APPROACH and task.retries == 1 and not task.gripper_closed


def test_lift_ends_done_or_retries_when_the_cube_stays_behind() -> None:
    for cube_follows in (True, False):
        task = _task()
        t = _close(task, 0.0, 0.9 * OBJECT)
        up = CUBE + [0.0, 0.0, LIFT_HEIGHT]
        T_cube = cube_pose()
        if cube_follows:
            T_cube[:3, 3] = CUBE + [0.0, 0.0, LIFT_HEIGHT]
        else:
            up = CUBE + [0.0, 0.0, 2.0 * DROP_CHECK_HEIGHT]
        goal, _ = _see(task, t + 0.02, up, 0.9 * OBJECT, T_cube)
        if cube_follows:
            assert task.phase is Phase.DONE and goal is None
        else:
            assert task.phase is Phase.APPROACH and task.retries == 1


def test_each_new_movement_starts_with_the_pause() -> None:
    task = _task(movement_pause=0.3)
    task.now = 1.0
    task.start()
    assert task.started and task.pause_until == pytest.approx(1.3)
    _see(task, 2.0, CUBE + [0.0, 0.0, task.profile.approach_height])  # enters DESCEND: a new movement
    assert task.pause_until == pytest.approx(2.3)


def test_grasp_orientation_points_down_with_the_fingers_on_two_faces() -> None:
    rng = np.random.default_rng(3)
    for yaw in rng.uniform(-math.pi, math.pi, 10):
        R_cube = cube_pose(yaw)[:3, :3]
        R_g = tcp_down(CUBE)[:3, :3]
        R = desired_rotation(R_g, R_cube)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], DOWN)
        # the finger axis on a face normal (+-x or +-y of the cube), the one nearest the current x axis
        faces = [s * R_cube[:, k] for k in (0, 1) for s in (1.0, -1.0)]
        best = max(faces, key=lambda n: float(n @ R_g[:, 0]))
        np.testing.assert_allclose(R[:, 0], best, atol=1e-12)


def test_depth_misjudgement_bends_the_path_but_not_its_end() -> None:
    """The cube is seen depth_bias farther along the line of sight while the gripper is far from it,
    proportionally less within DEPTH_BIAS_RANGE, and exactly where it is at the grasp."""
    from hsc.operator.task import DEPTH_BIAS_RANGE
    operator, _, _ = still_operator(depth_bias=0.05)
    cube = np.array([-0.05, 0.0, 0.225])
    far = operator.task.judged_cube_position(cube + [0.0, -0.4, 0.2], cube)
    np.testing.assert_allclose(far, cube + [0.0, 0.05, 0.0])
    half = operator.task.judged_cube_position(cube + [0.0, 0.0, 0.5 * DEPTH_BIAS_RANGE], cube)
    np.testing.assert_allclose(half, cube + [0.0, 0.025, 0.0])
    np.testing.assert_allclose(operator.task.judged_cube_position(cube, cube), cube)
    unbiased, _, _ = still_operator(depth_bias=0.0)
    np.testing.assert_array_equal(unbiased.task.judged_cube_position(cube + [0.3, 0.0, 0.0], cube), cube)


def test_blocked_operator_backs_off_and_judges_better() -> None:
    """A gripper that does not follow the handle (pressed on B, or held by a cue) is given up after
    STUCK_TIME: the operator backs off 6 cm up and toward itself, and halves its depth misjudgement."""
    from hsc.operator.task import BACK_OFF_DISTANCE, BIAS_LEARNING, STUCK_TIME
    operator, command, device = still_operator(depth_bias=0.04)
    T_tcp = np.eye(4)
    T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])  # pointing down
    T_tcp[:3, 3] = [-0.25, -0.17, 0.473]
    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    steps = int((operator.profile.visual_delay + STUCK_TIME + 1.0) / 0.01)
    for k in range(steps):
        operator.perceive(0.01 * k, T_tcp, T_cube, 0.085)  # the gripper never moves
        operator.plan(command, device)
        if operator.phase is Phase.BACK_OFF:
            break
    assert operator.phase is Phase.BACK_OFF and operator.blocked_count == 1
    assert 0.01 * k > operator.profile.visual_delay + STUCK_TIME - 0.02
    np.testing.assert_allclose(operator.goal, T_tcp[:3, 3] + [0.0, -BACK_OFF_DISTANCE, BACK_OFF_DISTANCE])
    far = operator.task.judged_cube_position(T_tcp[:3, 3], T_cube[:3, 3])
    assert far[1] == pytest.approx(0.04 * BIAS_LEARNING)




def test_a_gripper_seen_a_visual_delay_late_follows_its_command() -> None:
    """Amendment 3 (docs/human-model.md): the view lags the command by the visual delay, so a quick
    movement at the end of a window is seen in the next one. A gripper that follows the command exactly,
    seen 0.28 s late, is not taken for one that does not follow; the same gripper stopped is blocked."""
    from hsc.operator.task import STUCK_TIME

    delay, dt = 0.28, 0.02  # [s] the paper population's visual delay is of this size (28 control ticks)
    start = CUBE + [0.0, 0.3, 0.3]
    # [s] commanded at 0.2 m/s toward the cube, else at rest: 6.6 cm in the last visual delay of the first
    # window, hardly any of it seen there
    burst = (STUCK_TIME - 0.05, STUCK_TIME + delay)
    velocity = np.array([0.0, -0.2, 0.0])

    def commanded(t: float) -> np.ndarray:
        return velocity if burst[0] <= t < burst[1] else np.zeros(3)

    def position(t: float, moving: bool) -> np.ndarray:  # the true gripper: follows the command
        return start + velocity * (min(max(t, burst[0]), burst[1]) - burst[0]) * moving

    for moving in (True, False):
        task = _task("S")
        t, blocked = delay, False
        while t < 3 * STUCK_TIME and not blocked:
            task.now = t
            seen = Percept(t - delay, tcp_down(position(t - delay, moving)), cube_pose(), 0.085)
            goal, _ = task.goal_and_orientation(seen)
            blocked = task.blocked(seen, goal, np.concatenate([commanded(t), np.zeros(3)]), False)
            t += dt
        assert blocked is (not moving), moving  # the stopped one: by the progress check or the visual one
        if moving:
            assert task.not_following_count == 0 and task.phase is Phase.APPROACH


def test_a_gripper_that_does_not_turn_as_commanded_is_grasped_by_the_other_faces() -> None:
    """Amendment 3: the visual check compares the seen turning too. Commanded to turn about the vertical
    (STUCK_EXPECTED_TURN and more over the window) while the seen gripper keeps its orientation, the
    operator backs off and goes for the other pair of faces at once (no raise: a higher pre-grasp point
    does not turn a wrist); the same turn seen, no block."""
    from hsc.operator.task import STUCK_EXPECTED_TURN, STUCK_TIME

    yaw_rate = 2.0 * STUCK_EXPECTED_TURN / STUCK_TIME  # [rad/s] about world z
    start = CUBE + [0.0, 0.2, 0.3]

    def pose(yaw: float) -> np.ndarray:
        T = tcp_down(start)
        c, s_ = math.cos(yaw), math.sin(yaw)
        T[:3, :3] = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ T[:3, :3]
        return T

    for turning in (True, False):
        task = _task("T")
        x_before = pose(0.0)[:3, 0]
        t, blocked = 0.0, False
        while t < 2 * STUCK_TIME and not blocked:
            task.now = t
            seen = Percept(t, pose(yaw_rate * t if turning else 0.0), cube_pose(), 0.085)
            goal, _ = task.goal_and_orientation(seen)
            blocked = task.blocked(seen, goal, np.array([0.0, 0.0, 0.0, 0.0, 0.0, yaw_rate]), False)
            t += 0.02
        assert blocked is (not turning), turning
        if not turning:
            assert task.phase is Phase.BACK_OFF and task.not_following_count == 1 and task.raises == 0
            assert task._face_axis is not None and abs(float(task._face_axis.dot(x_before))) < 1e-9


def test_a_gripper_that_moves_elsewhere_is_seen_not_to_follow_and_the_approach_changes() -> None:
    """The gripper moves, but across the commanded direction: the progress check alone would not see it
    (it moves), the visual comparison of commanded and seen motion does (FOLLOW_SHARE) and the operator
    backs off; its next approach aims at a pre-grasp point BACK_OFF_DISTANCE higher (at most MAX_RAISES
    times), and a block in the descent puts the fingers on the other pair of faces."""
    from hsc.operator.task import BACK_OFF_DISTANCE, MAX_RAISES, STUCK_EXPECTED, STUCK_TIME

    task = _task("S")
    start = CUBE + [0.0, 0.0, 0.3]
    toward = np.array([0.0, 0.0, -0.05])  # [m/s] commanded gripper velocity: straight down
    sideways = np.array([0.04, 0.0, 0.0])  # [m/s] seen: the gripper slides sideways instead
    t, blocked = 0.0, False
    while t < STUCK_TIME + 0.1 and not blocked:
        p = start + sideways * t
        goal, _ = _see(task, t, p)
        u = np.concatenate([toward, np.zeros(3)])
        blocked = task.blocked(Percept(t, tcp_down(p), cube_pose(), 0.085), goal, u, False)
        t += 0.02
    assert blocked and task.phase is Phase.BACK_OFF and task.not_following_count == 1
    assert STUCK_EXPECTED <= 0.05 * STUCK_TIME  # the window did command enough motion
    assert task.raises == 1
    task._enter(Phase.APPROACH)  # backed off
    goal, _ = _see(task, t, start)
    np.testing.assert_allclose(goal[2], CUBE[2] + task.profile.approach_height + BACK_OFF_DISTANCE)
    # the same motion, followed: no block
    followed = _task("S")
    t, blocked = 0.0, False
    while t < 2 * STUCK_TIME:
        p = start + toward * t
        goal, _ = _see(followed, t, p)
        blocked |= followed.blocked(Percept(t, tcp_down(p), cube_pose(), 0.085), goal,
                                    np.concatenate([toward, np.zeros(3)]), False)
        t += 0.02
    assert not blocked and followed.not_following_count == 0
    # raises stop at MAX_RAISES; then (and after a block in the descent) the other pair of faces
    for _ in range(MAX_RAISES):  # one more raise, then a quarter turn of the finger axis
        task._enter(Phase.APPROACH)
        task._block(Percept(t, tcp_down(start), cube_pose(), 0.085))
    assert task.raises == MAX_RAISES
    R_g = tcp_down(start)[:3, :3]
    x_after = task.grasp_rotation(R_g, cube_pose()[:3, :3])[:, 0]
    assert abs(float(x_after @ R_g[:, 0])) < 1e-9  # the finger axis a quarter turn from the current one


def test_an_orientation_the_interface_does_not_give_is_not_waited_for() -> None:
    """Far from the cube in shared control (eq 13) the orientation is the autonomy's: with the yaw off by
    more than the tolerance the operator still ends APPROACH at the pre-grasp point and descends at full
    rate; where it can turn the gripper (yaw_commandable) it waits for the orientation, as before."""
    # 0.5 rad about the vertical from the grasp orientation, still pointing down
    c, s_ = np.cos(0.5), np.sin(0.5)
    yaw = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    for commandable, expected in ((True, Phase.APPROACH), (False, Phase.DESCEND)):
        task = _task("S")
        task.yaw_commandable = commandable
        T_g = tcp_down(CUBE + [0.0, 0.0, task.profile.approach_height])
        T_g[:3, :3] = yaw @ T_g[:3, :3]
        task.now = 0.0
        task.goal_and_orientation(Percept(0.0, T_g, cube_pose(), 0.085))
        assert task.orientation_error(Percept(0.0, T_g, cube_pose(), 0.085)) > task.profile.orientation_tolerance
        assert task.phase is expected
        if expected is Phase.DESCEND:
            goal, _ = task.goal_and_orientation(Percept(0.02, T_g, cube_pose(), 0.085))
            u = task.wanted_gripper_twist(Percept(0.02, T_g, cube_pose(), 0.085), goal, True)
            assert u[2] < -0.5 * task.profile.peak_speed  # the descent is not held back by the yaw
