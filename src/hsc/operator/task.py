"""The participant's task (docs/human-model.md, "The task"): the grasp as phases, advanced on what the
operator sees, and the gripper twist it wants in each.

APPROACH (TCP ``approach_height`` above the cube, gripper pointing down) -> DESCEND (TCP at the cube
centre; align first, then go down) -> CLOSE (close the gripper, wait for the fingers) -> LIFT (raise
LIFT_HEIGHT) -> DONE; a missed or dropped grasp starts again at APPROACH, and a blocked approach backs
off (BACK_OFF) first. The operator aims straight at each goal (no anticipation of arm B) from its
delayed view of the scene (:class:`Percept`).

Frames and units: gripper and cube poses are world poses (z up); m, rad, s.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from typing import NamedTuple

import numpy as np

from hsc.conditions import Condition
from hsc.devices.master_dynamics import kernel_so3_log as so3_log
from hsc.errors import InvalidParameter
from hsc.operator._vectors import norm as _norm
from hsc.operator.population import Skill
from hsc.operator.subject import SubjectProfile

__all__ = ["BACK_OFF_DISTANCE", "BIAS_LEARNING", "CLOSE_MIN_TIME", "CLOSE_SETTLE_RATE", "CLOSE_SETTLE_TIME",
           "DEPTH_BIAS_RANGE", "DOWN", "DROP_CHECK_HEIGHT", "FOLLOW_SHARE", "LIFT_HEIGHT", "MAX_RAISES",
           "MISSED_GRASP_OPENING", "STUCK_EXPECTED", "STUCK_EXPECTED_TURN", "STUCK_PROGRESS", "STUCK_TIME",
           "GraspTask", "Percept", "Phase", "desired_rotation", "horizontal_unit"]

DEPTH_BIAS_RANGE = 0.15  # [m] closer than this to the cube the depth misjudgement shrinks in proportion
#                          (the gripper and the cube are judged against each other; at contact no error)
LIFT_HEIGHT = 0.10  # [m] the cube is raised this much (>= 8 cm)
CLOSE_MIN_TIME = 0.3  # [s] shortest wait after commanding the gripper closed (perceived time)
CLOSE_SETTLE_RATE = 2e-3  # [m/s] fingers count as stopped below this opening rate ...
CLOSE_SETTLE_TIME = 0.1  # [s] ... for this long
MISSED_GRASP_OPENING = 0.6  # [-] fingers settled below this share of the object size: nothing grasped
DROP_CHECK_HEIGHT = 0.03  # [m] after raising the gripper this much the cube must have followed
STUCK_TIME = 1.5  # [s] approaching or descending without STUCK_PROGRESS of progress for this long
STUCK_PROGRESS = 0.005  # [m] ... means the arm is blocked (it touches B, or a cue holds it back) ...
STUCK_EXPECTED = 0.03  # [m] ... when the handle commanded at least this much gripper motion toward the goal
BACK_OFF_DISTANCE = 0.06  # [m] a blocked operator backs the gripper off this far (up and toward itself)
BIAS_LEARNING = 0.5  # [-] after a blocked approach the depth misjudgement shrinks by this factor
FOLLOW_SHARE = 0.5  # [-] the gripper "does not follow" when it moved less than this share of the commanded motion
#                     along the commanded direction over STUCK_TIME (with at least STUCK_EXPECTED commanded)
STUCK_EXPECTED_TURN = 0.2  # [rad] ... and, for the gripper's turning, at least this much commanded turn (amendment 3)
MAX_RAISES = 2  # the pre-grasp point is raised by BACK_OFF_DISTANCE after each blocked approach, at most this often
DOWN = np.array([0.0, 0.0, -1.0])  # the gripper's approach axis z_G, pointing down (world)


class Phase(enum.Enum):
    APPROACH = "APPROACH"
    BACK_OFF = "BACK_OFF"
    DESCEND = "DESCEND"
    CLOSE = "CLOSE"
    LIFT = "LIFT"
    DONE = "DONE"


class Percept(NamedTuple):
    """What the operator sees at time t [s]: TCP and cube poses (4, 4, world), finger gap [m]."""

    t: float
    T_world_gripper: np.ndarray
    T_world_cube: np.ndarray
    gripper_opening: float


_HORIZONTAL = np.array([1.0, 1.0, 0.0])  # keeps the horizontal part of a world vector
_MOVEMENTS = (Phase.APPROACH, Phase.BACK_OFF, Phase.DESCEND, Phase.LIFT)  # phases that start a movement


def desired_rotation(R_world_gripper: np.ndarray, R_world_cube: np.ndarray,
                     approach_axis: np.ndarray | None = None, reference_x: np.ndarray | None = None) -> np.ndarray:
    """Grasp orientation that needs the least yaw: the gripper's z axis on ``approach_axis`` (unit,
    world; default DOWN) and its x axis (finger opening) on the cube face normal, projected
    across the approach axis, nearest to ``reference_x`` (world; default the current x axis)."""
    z = DOWN if approach_axis is None else approach_axis
    zx, zy, zz = z.tolist()  # plain floats: this runs at every decision
    g0, g1, g2 = (R_world_gripper[:, 0] if reference_x is None else reference_x).tolist()
    cube = R_world_cube.tolist()
    best, best_dot = None, -math.inf
    for k in range(3):
        a0, a1, a2 = cube[0][k], cube[1][k], cube[2][k]
        along = a0 * zx + a1 * zy + a2 * zz
        a0, a1, a2 = a0 - along * zx, a1 - along * zy, a2 - along * zz  # part across the approach axis
        n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        if n < 0.5:  # the cube axis (nearly) along the approach
            continue
        for sign in (1.0, -1.0):
            c = (sign * a0 / n, sign * a1 / n, sign * a2 / n)
            dot = c[0] * g0 + c[1] * g1 + c[2] * g2
            if dot > best_dot:
                best, best_dot = c, dot
    assert best is not None
    cx, cy, cz = best
    # columns x = c, y = z x c, z
    return np.array([[cx, zy * cz - zz * cy, zx],
                     [cy, zz * cx - zx * cz, zy],
                     [cz, zx * cy - zy * cx, zz]])


def horizontal_unit(direction: np.ndarray, what: str) -> np.ndarray:
    """The horizontal part of ``direction`` (3,), made unit (InvalidParameter if it has none)."""
    v = np.array(direction, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or math.hypot(v[0], v[1]) < 1e-9:
        raise InvalidParameter(f"{what} must be a finite (3,) direction with a horizontal part, got {direction!r}")
    return np.array([v[0], v[1], 0.0]) / math.hypot(v[0], v[1])


def _capped(vector: np.ndarray, gain: float, cap: float) -> np.ndarray:
    """gain * vector with its norm capped at cap."""
    n = _norm(vector)
    if n == 0.0:
        return np.zeros_like(vector)
    return vector * (min(gain * n, cap) / n)


class GraspTask:
    """The phases of one trial's grasp and the gripper twist wanted in each (module docstring).

    Args:
        profile: the subject (tolerances, speeds, approach height, depth misjudgement).
        skill: the participant's skill (serial allocation, angular speed, depth gain).
        condition: the trial's condition (shared control changes the pre-grasp reach and the wanted
            orientation: the two pointing DoF belong to the autonomy, eqs 11-14).
        decision_period: [s] time between two decisions (the commanded-motion bookkeeping of the
            blocked check).
        object_size: [m] smallest edge of the cube (a grasp closing below MISSED_GRASP_OPENING x this
            is retried).
        line_of_sight: (3,) horizontal unit direction of the operator's view (depth axis of the
            misjudgement), or None: the horizontal direction from the gripper to the cube.
        movement_pause: [s] hold still this long before each new movement (mental rotation).
    """

    def __init__(self, profile: SubjectProfile, skill: Skill, condition: Condition, *, decision_period: float,
                 object_size: float, line_of_sight: np.ndarray | None, movement_pause: float) -> None:
        self.profile, self.skill, self.condition = profile, skill, condition
        self.decision_period = float(decision_period)
        self.object_size = float(object_size)  # [m] smallest edge of the cube (judged by eye)
        self.line_of_sight = line_of_sight
        self.movement_pause = float(movement_pause)
        self.reset()

    def reset(self) -> None:
        """Start of a trial: APPROACH, nothing seen yet."""
        self.phase = Phase.APPROACH
        self.phase_times: dict[str, float] = {Phase.APPROACH.value: 0.0}  # [s] first entry of each phase
        self.phase_log: list[tuple[float, str]] = [(0.0, Phase.APPROACH.value)]  # every phase change
        self.retries = 0
        self.now = 0.0  # [s] time of the current decision (latest percept); set by the operator
        self._lift_start = (0.0, 0.0)  # [m] seen TCP and cube heights when the lift began
        self._close_started: float | None = None
        self._close_at = np.zeros(3)  # [m] seen TCP position when the gripper was closed
        self._settled_since: float | None = None
        self._last_opening: tuple[float, float] | None = None
        self._lift_goal: np.ndarray | None = None
        self.blocked_count = 0  # approaches abandoned because the gripper stopped making progress
        self._bias_scale = 1.0  # share of depth_bias left (BIAS_LEARNING after each blocked approach)
        # progress window: (start [s], distance to goal [m], phase, commanded motion toward it [m])
        self._progress: tuple[float, float, Phase, float] | None = None
        # following window, in the time of the percepts: (start [s], seen TCP pose there (4, 4)); the
        # commanded gripper motions (decision time [s], displacement and turn (6,) [m, rad]) it is compared
        # with, kept until they are seen
        self._following: tuple[float, np.ndarray] | None = None
        self._commanded: deque[tuple[float, np.ndarray]] = deque()
        # a changed approach after each block (docs/human-model.md, "A stall the participant sees"): the
        # pre-grasp point raised this many times, and the finger axis to grasp by (None: nearest to the current)
        self.raises = 0
        self._face_axis: np.ndarray | None = None
        self.not_following_count = 0  # blocks seen as "the gripper does not follow the command"
        self._back_off_goal = np.zeros(3)
        self._residual_for: Percept | None = None  # the percept _residual belongs to
        self._residual = np.zeros(3)
        self.pause_until = -math.inf  # [s] mental rotation before a movement (movement_pause)
        self.started = False  # whether the first percept has been acted on
        # whether the interface's autonomy drives the distance to the cube (an autonomy level with the
        # approach, hsc.control.autonomy); set by the operator from each tick's published map
        self.approach_autonomous = False
        # whether the interface lets the operator turn the gripper about its approach axis now (eq 8, or eq
        # 11 with the roll left to the operator); set by the operator from each tick's published map. Where it
        # does not (eq 13 far from the object: the orientation descends H), the pre-grasp point is reached on
        # the position alone: there is no orientation to wait for
        self.yaw_commandable = True

    @property
    def gripper_closed(self) -> bool:
        return self.phase in (Phase.CLOSE, Phase.LIFT, Phase.DONE)

    def start(self) -> None:
        """The first percept is acted on: the first movement is planned too (movement_pause)."""
        self.started = True
        self.pause_until = self.now + self.movement_pause

    def goal_and_orientation(self, seen: Percept) -> tuple[np.ndarray | None, bool]:
        """Advance the phase on what is seen; return the TCP goal (None: hold still) and whether the
        orientation is to be corrected."""
        prof = self.profile
        T_g, T_c = seen.T_world_gripper, seen.T_world_cube
        p_g = T_g[:3, 3]
        p_c = T_c[:3, 3]
        if self.phase in (Phase.APPROACH, Phase.DESCEND):
            p_c = self.judged_cube_position(p_g, p_c)
        # an orientation the interface does not let the operator command is not waited for (yaw_commandable)
        ori_ok = self.orientation_error(seen) < prof.orientation_tolerance or not self.yaw_commandable
        if self.phase is Phase.BACK_OFF:
            if _norm(self._back_off_goal - p_g) < prof.position_tolerance:
                self._enter(Phase.APPROACH)
            else:
                return self._back_off_goal.copy(), False
        if self.phase is Phase.APPROACH:
            goal = p_c + np.array([0.0, 0.0, prof.approach_height + self.raises * BACK_OFF_DISTANCE])
            # in shared control the descent runs along the bearing the autonomy points (eq 11): the
            # pre-grasp point only needs to be reached roughly (twice the tolerance)
            reach = prof.position_tolerance * (2.0 if self.condition.shared_control else 1.0)
            # when the autonomy drives the distance, the height above the cube is not the operator's to
            # set: the gripper is over the cube once it is there horizontally
            offset = goal - p_g
            if self.approach_autonomous:
                offset = offset * _HORIZONTAL
            if _norm(offset) < reach and ori_ok:
                self._enter(Phase.DESCEND)
        if self.phase is Phase.DESCEND:
            goal = p_c.copy()
            if _norm(goal - p_g) < prof.position_tolerance and ori_ok:
                self._enter(Phase.CLOSE)
                self._close_started = seen.t
                self._close_at = p_g.copy()
        if self.phase is Phase.CLOSE:
            assert self._close_started is not None
            if self._last_opening is not None and seen.t > self._last_opening[0]:
                rate = abs(seen.gripper_opening - self._last_opening[1]) / (seen.t - self._last_opening[0])
                if rate > CLOSE_SETTLE_RATE:
                    self._settled_since = None
                elif self._settled_since is None:
                    self._settled_since = seen.t
            self._last_opening = (seen.t, seen.gripper_opening)
            settled = self._settled_since is not None and seen.t - self._settled_since >= CLOSE_SETTLE_TIME
            if settled and seen.t - self._close_started >= CLOSE_MIN_TIME:
                if seen.gripper_opening < MISSED_GRASP_OPENING * self.object_size:  # closed on nothing
                    self._retry()
                    return self.goal_and_orientation(seen)
                self._enter(Phase.LIFT)
                self._lift_goal = p_g + np.array([0.0, 0.0, LIFT_HEIGHT])
                self._lift_start = (float(p_g[2]), float(p_c[2]))
            else:
                return self._close_at.copy(), True  # hold the gripper where it was while the fingers close
        if self.phase is Phase.LIFT:
            assert self._lift_goal is not None
            risen = float(p_g[2]) - self._lift_start[0]
            if risen > DROP_CHECK_HEIGHT and float(p_c[2]) - self._lift_start[1] < 0.5 * risen:
                self._retry()  # the cube stays behind: open, go back up and try again
                return self.goal_and_orientation(seen)
            goal = self._lift_goal
            if _norm(goal - p_g) < prof.position_tolerance:
                self._enter(Phase.DONE)
            else:
                return goal, False
        if self.phase is Phase.DONE:
            return None, False
        return goal, True

    def judged_cube_position(self, p_gripper: np.ndarray, p_cube: np.ndarray,
                             p_target: np.ndarray | None = None) -> np.ndarray:
        """Where the operator believes the cube is (3,) [m]: shifted by ``depth_bias`` along the
        line of sight, the shift shrinking in proportion to the distance between the gripper and
        the point it is brought to (``p_target``, default the cube) below DEPTH_BIAS_RANGE: the two
        are compared side by side at the end of a movement, so each movement ends where it should
        but its path bends toward the misjudged point on the way."""
        bias = self.profile.depth_bias * self._bias_scale * self.skill.depth_bias_gain
        if bias == 0.0:
            return p_cube
        offset = (p_cube if p_target is None else p_target) - p_gripper
        distance = math.sqrt(float(offset.dot(offset)))
        axis = self.line_of_sight
        if axis is None:
            horizontal = math.hypot(float(offset[0]), float(offset[1]))
            if horizontal < 1e-9:
                return p_cube
            axis = np.array([offset[0] / horizontal, offset[1] / horizontal, 0.0])
        return p_cube + (bias * min(1.0, distance / DEPTH_BIAS_RANGE)) * axis

    def blocked(self, seen: Percept, goal: np.ndarray | None, u_expected: np.ndarray, clutched: bool,
                u_produced: np.ndarray | None = None) -> bool:
        """Whether the operator gives up the current approach: approaching or descending, the handle
        has commanded STUCK_EXPECTED of gripper motion toward the goal (``u_expected`` (6,): the
        gripper twist the interface should give; none counted while ``clutched``) over at least
        STUCK_TIME while the gripper came less than STUCK_PROGRESS closer. The arm is then blocked
        (the operator sees it press on arm B, or feels a cue hold it back): back off and approach
        again, judging depth better (BIAS_LEARNING). A blocked back-off ends it (approach again from
        there)."""
        if goal is None or self.phase not in (Phase.APPROACH, Phase.DESCEND, Phase.BACK_OFF):
            self._progress = self._following = None
            return False
        lagging = self._not_following(seen, u_expected if u_produced is None else u_produced, clutched)
        if lagging is not None:
            self.not_following_count += 1
            return self._block(seen, turn=lagging == "turn")
        offset = goal - seen.T_world_gripper[:3, 3]
        distance = _norm(offset)
        ref = self._progress
        if ref is None or ref[2] is not self.phase or ref[1] - distance > STUCK_PROGRESS:
            self._progress = (seen.t, distance, self.phase, 0.0)
            return False
        commanded = ref[3]  # [m] gripper motion toward the goal commanded since the window began
        if not clutched and distance > 0.0:
            toward = float(u_expected[:3].dot(offset)) / distance  # [m/s] commanded speed toward the goal
            commanded += max(0.0, toward) * self.decision_period
            self._progress = (ref[0], ref[1], ref[2], commanded)
        if (seen.t - ref[0] < STUCK_TIME or commanded < STUCK_EXPECTED
                or distance < 2.0 * self.profile.position_tolerance):
            return False
        return self._block(seen)

    def _not_following(self, seen: Percept, u_command: np.ndarray, clutched: bool) -> str | None:
        """Whether the seen gripper has not followed the handle, and how ("move" or "turn"; None: it
        has): over STUCK_TIME the handle commanded at least STUCK_EXPECTED of gripper motion (or
        STUCK_EXPECTED_TURN of turning; ``u_command`` (6,): the gripper twist the handle's own motion gives
        through the interface, any direction; none while clutched) and the gripper moved (turned) less
        than FOLLOW_SHARE of it along the commanded direction (about the commanded axis). Both are
        taken over the same window of the percepts' time: a command shows in the view a visual delay
        after it was given (amendment 3, docs/human-model.md)."""
        T_g = seen.T_world_gripper
        if not clutched:
            self._commanded.append((self.now, u_command * self.decision_period))
        ref = self._following
        if ref is None:
            self._following = (seen.t, T_g.copy())
            return None
        start, T0 = ref
        if seen.t - start < STUCK_TIME:
            return None
        self._following = (seen.t, T_g.copy())  # the next window
        commanded = np.zeros(6)
        while self._commanded and self._commanded[0][0] < seen.t:
            t_command, step = self._commanded.popleft()
            if t_command >= start:
                commanded += step
        moved = T_g[:3, 3] - T0[:3, 3]
        turned = so3_log(T_g[:3, :3] @ T0[:3, :3].T)  # [rad] world axes
        for what, want, seen_change, least in (("move", commanded[:3], moved, STUCK_EXPECTED),
                                               ("turn", commanded[3:], turned, STUCK_EXPECTED_TURN)):
            length = _norm(want)
            if length >= least and float(seen_change.dot(want)) / length < FOLLOW_SHARE * length:
                return what
        return None

    def _block(self, seen: Percept, turn: bool = False) -> bool:
        """The participant gives up this approach and changes it (docs/human-model.md, "A stall the
        participant sees"): back off, judge depth better, and come again another way: from a pre-grasp
        point BACK_OFF_DISTANCE higher after a block on the way there (at most MAX_RAISES times), with
        the fingers on the other pair of faces after a block in the descent, or after a gripper seen not
        to turn as commanded (``turn``, amendment 3)."""
        self._progress = self._following = None
        if self.phase is Phase.BACK_OFF:  # cannot back off further: approach again from here
            self._enter(Phase.APPROACH)
            return True
        if self.phase is Phase.APPROACH and self.raises < MAX_RAISES and not turn:
            self.raises += 1
        else:  # in the descent, after the raises, or a gripper that would not turn
            x_axis = seen.T_world_gripper[:3, 0]  # the other pair of faces: the finger axis turned a quarter
            self._face_axis = np.cross(DOWN, x_axis) if self._face_axis is None else np.cross(DOWN, self._face_axis)
        self.blocked_count += 1
        self._bias_scale *= BIAS_LEARNING
        back = -BACK_OFF_DISTANCE * (self.line_of_sight if self.line_of_sight is not None else np.zeros(3))
        self._back_off_goal = seen.T_world_gripper[:3, 3] + np.array([back[0], back[1], BACK_OFF_DISTANCE])
        self._enter(Phase.BACK_OFF)
        return True

    def _retry(self) -> None:
        """A failed grasp: open the gripper and start again from the pre-grasp point."""
        self.retries += 1
        self._close_started = self._settled_since = None
        self._last_opening = None
        self._lift_goal = None
        self._enter(Phase.APPROACH)

    def _enter(self, phase: Phase) -> None:
        """Switch phase; the logs get the current time (that of the triggering percept + the delay)."""
        self.phase = phase
        self.phase_times.setdefault(phase.value, self.now)
        self.phase_log.append((self.now, phase.value))
        if phase in _MOVEMENTS:
            self.pause_until = self.now + self.movement_pause

    def grasp_rotation(self, R_g: np.ndarray, R_c: np.ndarray) -> np.ndarray:
        """The orientation the operator wants: pointing down, fingers on two cube faces. In shared
        control the two pointing DoF belong to the autonomy (eqs 11-14), so the operator keeps the
        gripper's current approach axis and only judges the yaw about it."""
        return desired_rotation(R_g, R_c, R_g[:, 2] if self.condition.shared_control else None, self._face_axis)

    def orientation_residual(self, seen: Percept) -> np.ndarray:
        """Rotation vector (3,) [rad, world] from the seen gripper to :meth:`grasp_rotation` (kept
        for the percept: phase logic and the wanted twist both use it)."""
        if self._residual_for is not seen:
            R_g = seen.T_world_gripper[:3, :3]
            self._residual = so3_log(self.grasp_rotation(R_g, seen.T_world_cube[:3, :3]) @ R_g.T)
            self._residual_for = seen
        return self._residual

    def orientation_error(self, seen: Percept) -> float:
        """Angle [rad] of the rotation from the seen gripper to :meth:`grasp_rotation`."""
        return _norm(self.orientation_residual(seen))

    def wanted_gripper_twist(self, seen: Percept, goal: np.ndarray | None, orient: bool) -> np.ndarray:
        """Gripper twist (6,) [m/s, rad/s] in world axes the operator wants now (straight at the goal,
        speed min(peak, gain x error))."""
        prof = self.profile
        u = np.zeros(6)
        if goal is None:
            return u
        T_g = seen.T_world_gripper
        error = goal - T_g[:3, 3]
        if self.phase is Phase.DESCEND:
            # align first, then go down: the descent slows to zero as the lateral (or orientation)
            # error grows from one to two tolerances (coarse-to-fine positioning)
            lateral = _norm(error[:2]) / prof.position_tolerance
            # an orientation the interface does not let the operator command is not waited for (yaw_commandable)
            tilt = self.orientation_error(seen) / prof.orientation_tolerance if self.yaw_commandable else 0.0
            error[2] *= min(1.0, max(0.0, 2.0 - max(lateral, tilt)))
        u[:3] = _capped(error, prof.feedback_gain, prof.peak_speed)
        if orient:
            rot = self.orientation_residual(seen)
            u[3:] = _capped(rot, prof.feedback_gain, prof.peak_angular_speed * self.skill.angular_speed_factor)
            if not self.condition.shared_control:
                # serial allocation of 6-DoF control (Masliah & Milgram 2000): with a large orientation
                # error the operator mostly rotates, translating at the skill's serial_share of the speed
                # (the expert's is 0.2, hsc.operator.population.EXPERT)
                excess = _norm(rot) / prof.orientation_tolerance - 1.0
                u[:3] *= 1.0 - (1.0 - self.skill.serial_share) * min(1.0, max(0.0, excess))
        return u
