"""Operating modes of arm A and status flags of a control step."""

from __future__ import annotations

import enum


class Mode(enum.Enum):
    """How arm A is driven: full teleoperation (eq 8) or one of the two shared-control phases."""

    TELEOP = "teleop"  # eq 8
    FAR = "far"  # eq 13, d >= d_th
    NEAR = "near"  # eq 11, d < d_th


class ControlStatus(enum.IntFlag):
    """Safety decisions taken in a step (several may be set). ``describe`` gives the messages."""

    OK = 0
    A_VELOCITY_SCALED = enum.auto()
    B_VELOCITY_SCALED = enum.auto()
    A_NEAR_SINGULAR = enum.auto()
    B_NEAR_SINGULAR = enum.auto()
    B_TARGET_OUT_OF_VIEW = enum.auto()
    B_TARGET_LOST = enum.auto()
    A_TARGET_TOO_CLOSE = enum.auto()
    FORCE_SATURATED = enum.auto()
    CONSTRAINT_VIOLATED = enum.auto()
    A_ACCELERATION_LIMITED = enum.auto()
    B_ACCELERATION_LIMITED = enum.auto()
    A_JERK_LIMITED = enum.auto()
    B_JERK_LIMITED = enum.auto()
    CUE_STIFFNESS_LIMITED = enum.auto()
    A_POSITION_BRAKED = enum.auto()
    B_POSITION_BRAKED = enum.auto()
    A_DESCENT_STEP_LIMITED = enum.auto()
    OUTPUT_GUARDED = enum.auto()
    A_AUTONOMY_YIELDED = enum.auto()
    A_COMMAND_BLOCKED = enum.auto()

    def describe(self) -> list[str]:
        return [_MESSAGES[flag] for flag in ControlStatus if flag and flag in self]


_MESSAGES = {
    ControlStatus.A_VELOCITY_SCALED: "arm A joint velocities scaled down uniformly to respect the limits",
    ControlStatus.B_VELOCITY_SCALED: "arm B joint velocities scaled down uniformly to respect the limits",
    ControlStatus.A_NEAR_SINGULAR: "arm A near a singularity: damped inverse of J_A in use",
    ControlStatus.B_NEAR_SINGULAR: "arm B near rank loss of L_s J_B: damped inverse in use",
    ControlStatus.B_TARGET_OUT_OF_VIEW: "arm B's target is outside the image (servoing continues on the projection)",
    ControlStatus.B_TARGET_LOST: "arm B's target is behind the camera or unmeasured: visual servoing paused",
    ControlStatus.A_TARGET_TOO_CLOSE: "gripper-object distance below 1 mm: bearing undefined, alignment paused",
    ControlStatus.FORCE_SATURATED: "master force clamped at the device's per-axis limits",
    ControlStatus.CONSTRAINT_VIOLATED: "a constraint of H is violated (at or beyond a limit, or in contact)",
    ControlStatus.A_ACCELERATION_LIMITED: "arm A's velocity change scaled (one factor) to the acceleration limits",
    ControlStatus.B_ACCELERATION_LIMITED: "arm B's velocity change scaled (one factor) to the acceleration limits",
    ControlStatus.A_JERK_LIMITED: "arm A's change of joint acceleration scaled (one factor) to the jerk limits",
    ControlStatus.B_JERK_LIMITED: "arm B's change of joint acceleration scaled (one factor) to the jerk limits",
    ControlStatus.CUE_STIFFNESS_LIMITED: ("haptic channel scaled where the stiffness of H it renders exceeds the "
                                          "sampled passivity bound b / T (law and cue alike)"),
    ControlStatus.A_POSITION_BRAKED: "arm A: a joint's speed capped to stop before its position limit",
    ControlStatus.B_POSITION_BRAKED: "arm B: a joint's speed capped to stop before its position limit",
    ControlStatus.A_DESCENT_STEP_LIMITED: ("far phase: the orientation's descent of H shortened so one 100 Hz step "
                                           "does not overshoot the minimum along it"),
    ControlStatus.OUTPUT_GUARDED: ("a non-finite intermediate or command (H, a gradient, a law's velocities or the "
                                   "cue): zero velocity demand and zero cue this tick (hsc.control.guard)"),
    ControlStatus.A_AUTONOMY_YIELDED: ("shared control: a joint of arm A near its limit; the autonomous part of the "
                                       "law yields so the operator's command goes on (hsc.control.joint_limit_yield)"),
    ControlStatus.A_COMMAND_BLOCKED: ("arm A: a joint limit blocks part of the operator's commanded motion "
                                      "(Command.blocks names the joint and the master axes)"),
}
