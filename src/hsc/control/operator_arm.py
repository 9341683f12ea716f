"""Arm A: full teleoperation (eq 8) and the two shared-control phases (eqs 9-14).

Frames: the master twist u_m = [v; w] (6,) is in the master's workspace frame M; the slave
command u_A is built in world axes at the gripper TCP and turned into joint velocities with a
damped inverse A of J_A (world axes, hsc.arm). R_world_master maps the operator's view: a
master motion along its x axis moves the gripper along R_world_master[:, 0]. The near-phase
quantities of the paper (p, L_p, N) live in the gripper frame G, as in eqs 9-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hsc.arm import ArmKinematics
from hsc.control import _operator_arm_kernels
from hsc.control._kinematic_kernels import scale_to_limits
from hsc.control.autonomy import DEFAULT_AUTONOMY, AutonomyLevel, autonomy_level
from hsc.control.joint_limit_yield import BLOCK_SHARE, LimitYield, leaves_box, yield_to_joint_limits
from hsc.control.status import ControlStatus, Mode
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.geometry import skew
from hsc.params import ControlParams

P_DESIRED = np.array([0.0, 0.0, 1.0])  # p_d = Z_G, the approach axis, in G (eq 9)
MIN_BEARING_DISTANCE = 1e-3  # [m] below this the bearing p is undefined

# Lambda (eq 11, 4x6): which master components drive n1..n4 (master frame M).
#   n1 (approach along p)      <- v_z      n2 (roll about p)            <- w_z
#   n3 (orbit, gripper x side) <- v_x      n4 (orbit, gripper y side)   <- v_y
# The two unselected components, w_x and w_y, are locked on the device (footnote 1).
SELECTION = np.zeros((4, 6))
SELECTION[np.arange(4), _operator_arm_kernels.LAMBDA_COMPONENTS] = 1.0  # declared once, for the compiled law
S_TRANSLATION = np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])  # S of eq 14
Z_ROTATION = np.diag([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])  # Z of eq 14

LOCKED_AXES = {
    Mode.TELEOP: np.zeros(6, dtype=bool),
    Mode.NEAR: np.array([False, False, False, True, True, False]),  # w_x, w_y unselected by Lambda
    Mode.FAR: np.array([False, False, False, True, True, True]),  # rotations ignored by S (our choice)
}


def _f64(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 view (no copy for the arrays the snapshots already hold)."""
    return np.ascontiguousarray(a, dtype=float)


def bearing(T_world_gripper: np.ndarray, p_world_object: np.ndarray) -> tuple[np.ndarray, float]:
    """p = G_P_O / |G_P_O| in the gripper frame and d = |G_P_O| [m] (eq 9); p = p_d when d < 1 mm.

    G_P_O = R^T (p_object - t) for T_world_gripper = [R t; 0 1] (compiled: _operator_arm_kernels.bearing).
    """
    return _operator_arm_kernels.bearing(_f64(T_world_gripper), _f64(p_world_object), P_DESIRED, MIN_BEARING_DISTANCE)


def bearing_interaction_matrix(p: np.ndarray, d: float) -> np.ndarray:
    """L_p = [-(1/d) P_p, [p]x] (3, 6), p_dot = L_p u_A with u_A in the gripper frame (eq 10)."""
    P_p = np.eye(3) - np.outer(p, p)
    return np.hstack([-P_p / d, skew(p)])


def bearing_interaction_pinv(p: np.ndarray, d: float) -> np.ndarray:
    """L_p^+ (6, 3) in closed form: L_p L_p^T = (1 + 1/d^2) P_p, and P_p is its own inverse on
    the tangent plane, so L_p^+ = L_p^T P_p / (1 + 1/d^2)."""
    P_p = np.eye(3) - np.outer(p, p)
    return bearing_interaction_matrix(p, d).T @ P_p / (1.0 + 1.0 / d**2)


def alignment_twist(p: np.ndarray, d: float) -> np.ndarray:
    """L_p^+ (p_d - p) (6,), the direction of eq 11's primary task, gripper frame.

    With e = P_p (p_d - p): L_p^T e = [-e / d; -p x e], so this equals
    ``bearing_interaction_pinv(p, d) @ (P_DESIRED - p)`` without building matrices
    (compiled: _operator_arm_kernels.alignment_twist).
    """
    return _operator_arm_kernels.alignment_twist(_f64(p), float(d), P_DESIRED)


def shared_null_space(p: np.ndarray, d: float, orbit_distance: float = 0.0) -> np.ndarray:
    """N = [n1 n2 n3 n4] (6, 4), a basis of the null space of L_p (eq 12), gripper frame.

    n3 = [-p x e_y; -P_p e_y / d] and n4 = [p x e_x; P_p e_x / d], with the cross products
    written out (p x e_y = (-p_z, 0, p_x), p x e_x = (0, p_z, -p_y)). With ``orbit_distance``
    d0 > 0 and d < d0, n3 and n4 are scaled by d / d0 (still a basis of the same null space), so
    their rotation rate stays below 1/d0 rad/s per m/s instead of growing as 1/d
    (compiled: _operator_arm_kernels.shared_null_space).
    """
    return _operator_arm_kernels.shared_null_space(_f64(p), float(d), float(orbit_distance))


class ModeSwitch:
    """Near/far phase with a hysteresis band: near below d_th - h/2, far above d_th + h/2.

    The band keeps the controller from chattering between eqs 11 and 13 when the gripper hovers
    at d_th (the paper switches at d_th exactly; its footnote 2 notes the switch is not covered
    by the passivity analysis).
    """

    def __init__(self, d_th: float, hysteresis: float) -> None:
        if not 0.0 <= hysteresis < 2 * d_th:
            raise InvalidParameter(f"hysteresis must be in [0, 2 d_th), got {hysteresis}")
        self.d_th, self.half_band = d_th, hysteresis / 2
        self.mode: Mode | None = None

    def update(self, d: float) -> Mode:
        if self.mode is None:
            self.mode = Mode.NEAR if d < self.d_th else Mode.FAR
        elif self.mode is Mode.FAR and d < self.d_th - self.half_band:
            self.mode = Mode.NEAR
        elif self.mode is Mode.NEAR and d > self.d_th + self.half_band:
            self.mode = Mode.FAR
        return self.mode

    def reset(self) -> None:
        self.mode = None


@dataclass(frozen=True, slots=True)
class OperatorCommand:
    """Arm A's command and what the haptic guidance needs from it."""

    qdot: np.ndarray  # (n_a,) [rad/s]
    u_world: np.ndarray  # (6,) commanded gripper twist, world axes [m/s, rad/s]
    inverse: np.ndarray  # A (n_a, 6), damped inverse of J_A: qdot = A u
    N_world: np.ndarray | None  # (6, 4) near-phase null-space basis in world axes
    bearing: np.ndarray  # p (3,) in G
    distance: float  # d [m]
    status: ControlStatus
    # Lambda_l (4, 6) of the autonomy level applied with N_world (hsc.control.autonomy); None with N_world
    selection: np.ndarray | None = None
    # the command re-solved so the autonomous part yields to the joint limits (hsc.control.joint_limit_yield);
    # None: the paper's law. Its operator_map (n_a, 6) is then the law's map of u_m, which the cue transposes.
    limit_yield: LimitYield | None = None


_MODE_CODE = {Mode.TELEOP: _operator_arm_kernels.MODE_TELEOP, Mode.FAR: _operator_arm_kernels.MODE_FAR,
              Mode.NEAR: _operator_arm_kernels.MODE_NEAR}
_IDENTITY = np.eye(3)
_PAPER_LEVEL = autonomy_level(DEFAULT_AUTONOMY)
_PAPER_COMPONENTS = _PAPER_LEVEL.components
_A_NEAR_SINGULAR = ControlStatus.A_NEAR_SINGULAR.value
_A_TARGET_TOO_CLOSE = ControlStatus.A_TARGET_TOO_CLOSE.value
_A_VELOCITY_SCALED = ControlStatus.A_VELOCITY_SCALED.value
_A_AUTONOMY_YIELDED = ControlStatus.A_AUTONOMY_YIELDED.value
_A_COMMAND_BLOCKED = ControlStatus.A_COMMAND_BLOCKED.value
_TRANSLATION_COLUMNS = np.array([True, True, True, False, False, False])


def operator_arm_command(mode: Mode, kin_a: ArmKinematics, u_m: np.ndarray, p_world_object: np.ndarray,
                         grad_qa_H: np.ndarray, qdot_max: np.ndarray, params: ControlParams,
                         R_world_master: np.ndarray | None = None, object_held: bool = False,
                         level: AutonomyLevel | None = None,
                         R_world_object: np.ndarray | None = None,
                         joint_box: tuple[np.ndarray, np.ndarray] | None = None) -> OperatorCommand:
    """Eq 8 (TELEOP), eq 11 (NEAR) or eq 13 (FAR) for one control tick (view: identity if None).

    With T = blockdiag(R_world_master, R_world_master), A the damped inverse of J_A, p and d
    the bearing (eq 9) and T_g = blockdiag(R_world_gripper, R_world_gripper):

        TELEOP  u = k_A T u_m                                              (eq 8)
        FAR     u = k_A1 S T u_m - k_A2 Z A^T grad_qA H                     (eq 13, S and Z of eq 14)
        NEAR    u = T_g (k_A1 L_p^+ (p_d - p) + k_A2 N Lambda_l u_m + autonomous columns)
                                                                  (eq 11, N of eq 12, the ``level``'s Lambda_l)
                (d < params.hold_distance, or ``object_held``: u = k_A2 S T u_m, A_TARGET_TOO_CLOSE)

    and qdot = A u, scaled to the joint limits. With ``joint_box`` (lo, hi) (n_a,) [rad/s], the speeds
    toward the joint limits the rate limiter allows (``JointRateLimiter.braking_caps``), a shared-control
    command A u outside the box is solved again so that the autonomous part yields first
    (hsc.control.joint_limit_yield; A_AUTONOMY_YIELDED, A_COMMAND_BLOCKED when the operator's part is cut
    too); eq 8 has no autonomous part and is left as it is. ``level`` (default: the paper's pointing level) is a
    level with pointing (the caller runs ``none`` as TELEOP); its roll needs ``R_world_object`` (3, 3),
    the object's orientation in the world. The arithmetic runs in one compiled call
    (_operator_arm_kernels.operator_arm, built from the kernels behind bearing, alignment_twist and
    shared_null_space).
    """
    if level is None or level is _PAPER_LEVEL:
        level, components = _PAPER_LEVEL, _PAPER_COMPONENTS
    else:
        if not level.pointing and mode is Mode.NEAR:
            raise InvalidConfiguration("autonomy level 'none' runs eq 8 near the object: call with Mode.TELEOP")
        components = level.components
    if R_world_object is None:
        if level.roll and mode is Mode.NEAR:
            raise InvalidConfiguration(f"autonomy level {level.name!r} needs the object's orientation "
                                       "(Observation.object_a_rotation)")
        R_object = _IDENTITY
    else:
        R_object = _f64(R_world_object)
    R = _IDENTITY if R_world_master is None else _f64(R_world_master)
    qdot, u, A, N_world, p, d, damped, too_close, scaled = _operator_arm_kernels.operator_arm(
        _MODE_CODE[mode], _f64(kin_a.J_tool), _f64(kin_a.T_world_tool), _f64(u_m), _f64(p_world_object),
        _f64(grad_qa_H), _f64(qdot_max), R, params.k_A, params.k_A1, params.k_A2, params.orbit_distance,
        params.damping_threshold, params.damping_max, P_DESIRED, math.inf if object_held else params.hold_distance,
        components, R_object, float(params.roll_symmetry), params.approach_distance, params.approach_speed)
    # status bits as ints, one flag object at the end (enum.Flag operators are slow)
    status = ((_A_NEAR_SINGULAR if damped else 0) | (_A_TARGET_TOO_CLOSE if too_close else 0)
              | (_A_VELOCITY_SCALED if scaled else 0))
    near = mode is Mode.NEAR and not too_close
    limit_yield = None
    if joint_box is not None and mode is not Mode.TELEOP:
        lo, hi = joint_box
        qdot_law = A @ u
        if leaves_box(qdot_law, lo, hi):  # the task basis only in the ticks that need it
            basis, operator_columns, M, gain = _task_basis(near, N_world, kin_a.T_world_tool, p, d, components, R,
                                                           params, mode)
            limit_yield = yield_to_joint_limits(kin_a.J_tool, basis, operator_columns, M, u, qdot_law, lo, hi, gain)
            if limit_yield is not None:
                qdot, scaled = scale_to_limits(limit_yield.qdot, _f64(qdot_max))
                status = ((status & ~_A_VELOCITY_SCALED) | (_A_VELOCITY_SCALED if scaled else 0)
                          | _A_AUTONOMY_YIELDED)
                commanded = np.abs(_f64(u_m)) * (M.any(axis=0))
                if np.any(np.abs(limit_yield.shortfall) >= BLOCK_SHARE * np.maximum(commanded, 1e-9)):
                    status |= _A_COMMAND_BLOCKED
    return OperatorCommand(qdot, u, A, N_world if near else None, p, d, ControlStatus(status),
                           level.selection if near else None, limit_yield)


def _task_basis(near: bool, N_world: np.ndarray, T_world_gripper: np.ndarray, p: np.ndarray, d: float,
                components: np.ndarray, R_world_master: np.ndarray, params: ControlParams,
                mode: Mode) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(E (6, 6), operator columns (6,) bool, M (m1, 6), its gain k) of hsc.control.joint_limit_yield for this law.

    Near (eq 11): E = [N_w, T_g L_p^T t1, T_g L_p^T t2], the null space of eq 12 and the two directions
    of the pointing task (t1, t2 a basis across p; L_p^T t = [-t / d; -p x t] in G); the operator drives
    the columns of N its Lambda_l keeps, with coordinate k_A2 u_m[component]. Far (eq 13) and the near
    fallback: E = I, the operator drives the translation, k T u_m (k = k_A1 far, k_A2 in the fallback).
    """
    if near:
        P = skew(p)  # P t = p x t
        t1 = P[:, 0] if abs(p[0]) < 0.9 else P[:, 1]  # p x e_x, or p x e_y when p is near e_x
        t1 = t1 / math.sqrt(float(t1 @ t1))
        t2 = P @ t1
        R_g = T_world_gripper[:3, :3]
        basis = np.empty((6, 6))
        basis[:, :4] = N_world
        for column, t in ((4, t1), (5, t2)):
            basis[:3, column] = R_g @ (-t / d)
            basis[3:, column] = -(R_g @ (P @ t))
        kept = [int(c) for c in components if c >= 0]
        operator_columns = np.array([c >= 0 for c in components] + [False, False])
        M = np.zeros((len(kept), 6))
        M[np.arange(len(kept)), kept] = params.k_A2
        return basis, operator_columns, M, params.k_A2
    k = params.k_A1 if mode is Mode.FAR else params.k_A2
    M = np.zeros((3, 6))
    M[:, :3] = k * R_world_master
    return np.eye(6), _TRANSLATION_COLUMNS, M, k
