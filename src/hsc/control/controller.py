"""SharedController: one control tick of the whole dual-arm system (the loop of
docs/architecture.md), for any of the paper's eight conditions.

    observation (q_a, q_b, object poses or B's measured feature), master twist u_m
      -> kinematics of both arms (one pass each) -> H and its gradients (eqs 3-6)
      -> arm B, eq 7 -> arm A, eq 8 | 11 | 13 -> cue, eq 15 | 16 | 17, saturated
         (haptic conditions: law and cue through the same master-side map S that keeps the
         stiffness of H rendered at the handle below b / T, hsc.control.stiffness)
      -> joint acceleration and jerk limits of both arms, braking before the joint limits (hsc.control.limits)
      -> Command(qdot_a, qdot_b, master_force, mode, status, locked master axes)

Pure computation: no simulator import, so the same object drives MuJoCo, a robot or a test.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from hsc.arm import ArmKinematics
from hsc.conditions import Condition
from hsc.control import _kinematic_kernels
from hsc.control.autonomous import BUILTIN_B_TASKS, ArmBTask, autonomous_arm_command
from hsc.control.autonomy import autonomy_level
from hsc.control.guard import all_finite, bounded_vector, check_feature, guard_outputs
from hsc.control.guidance import guidance_force, saturated
from hsc.control.interface_map import InterfaceMap, interface_map
from hsc.control.joint_limit_yield import BOX_TOLERANCE, JointBlock, joint_blocks
from hsc.control.limits import (
    ACCELERATION_LIMITED,
    JERK_LIMITED,
    POSITION_BRAKED,
    SPEED_SCALED,
    JointRateLimiter,
    arm_rate_limits,
)
from hsc.control.operator_arm import LOCKED_AXES, ModeSwitch, OperatorCommand, operator_arm_command
from hsc.control.status import ControlStatus, Mode
from hsc.control.stiffness import (
    HESSIAN_STEP,
    channel_map,
    channel_scaling,
    difference_steps,
    stiffness_bound,
    stiffness_from_differences,
)
from hsc.costs import CostEvaluation
from hsc.devices.profiles import DeviceProfile
from hsc.devices.saturation import wrench_caps
from hsc.errors import InvalidConfiguration
from hsc.system import DualArmSystem
from hsc.validation import positive_number, rotation_matrix
from hsc.vision import CameraIntrinsics, Feature, project_optical_xyz

_CONSTRAINT_VIOLATED = ControlStatus.CONSTRAINT_VIOLATED.value
_FORCE_SATURATED = ControlStatus.FORCE_SATURATED.value
_A_TARGET_TOO_CLOSE = ControlStatus.A_TARGET_TOO_CLOSE.value
_CUE_STIFFNESS_LIMITED = ControlStatus.CUE_STIFFNESS_LIMITED.value
_A_DESCENT_STEP_LIMITED = ControlStatus.A_DESCENT_STEP_LIMITED.value
_A_COMMAND_BLOCKED = ControlStatus.A_COMMAND_BLOCKED.value
_OUTPUT_GUARDED = ControlStatus.OUTPUT_GUARDED.value
_RATE_FLAGS = {"a": (ControlStatus.A_ACCELERATION_LIMITED.value, ControlStatus.A_JERK_LIMITED.value,
                     ControlStatus.A_VELOCITY_SCALED.value, ControlStatus.A_POSITION_BRAKED.value),
               "b": (ControlStatus.B_ACCELERATION_LIMITED.value, ControlStatus.B_JERK_LIMITED.value,
                     ControlStatus.B_VELOCITY_SCALED.value, ControlStatus.B_POSITION_BRAKED.value)}
DEFAULT_CONTROL_PERIOD = 0.01  # [s] the paper's 100 Hz control loop (sec. IV-A)


class _StiffnessChannel(NamedTuple):
    """The stiffness bound's map of a tick: G (n_a, 6), its gain k, the columns stepped, their steps
    h (m, 1) and the stepped configurations Q (m, n_a) (hsc.control.stiffness.channel_map, difference_steps)."""

    G: np.ndarray
    k: float
    used: list[int]
    h: np.ndarray
    Q: np.ndarray


_vector = bounded_vector  # inputs: finite and |entry| <= INPUT_BOUND (hsc.control.guard)


@dataclass(frozen=True)
class Observation:
    """What the controller sees at a tick (world frame, metres, radians).

    ``object_a``: position of the object A is to grasp (the cube); ``object_a_rotation`` its orientation
    (3, 3), world from object axes, which only the autonomy levels with roll need (hsc.control.autonomy).
    Arm B's target is either a
    world point ``target_b`` (ideal vision, projected through B's camera) or a measured
    ``feature_b`` (a real camera); the measurement wins when both are given.
    """

    q_a: np.ndarray
    q_b: np.ndarray
    object_a: np.ndarray  # (3,) [m]
    target_b: np.ndarray | None = None  # (3,) [m]
    feature_b: Feature | None = None
    # the gripper reports that it holds the object (a grasp sensor; in simulation both fingers touch
    # it): shared control's aim is reached, the near phase translates only (A_TARGET_TOO_CLOSE)
    object_held: bool = False
    object_a_rotation: np.ndarray | None = None  # (3, 3) R_world_object [-]


@dataclass(frozen=True)
class Command:
    """Result of one tick. Velocities in rad/s, master wrench [N, N m] in the master frame.

    ``mode`` is the shared-control phase (NEAR below d_th); the law that ran is ``interface.mode``,
    which differs only at autonomy level none near the object (eq 8: TELEOP).
    """

    qdot_a: np.ndarray
    qdot_b: np.ndarray
    master_force: np.ndarray  # (6,), saturated
    mode: Mode
    status: ControlStatus
    locked_axes: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=bool))  # master axes to lock
    cost: CostEvaluation | None = None
    feature_b: Feature | None = None
    distance_a: float = float("nan")  # gripper-object distance d [m]
    unsaturated_force: np.ndarray | None = None
    T_world_tool_a: np.ndarray | None = None  # (4, 4) A's TCP at the observed q_a (the tick's kinematics)
    T_world_tool_b: np.ndarray | None = None  # (4, 4) B's camera at the observed q_b
    # the control laws' joint velocities before the acceleration and jerk limits [rad/s]
    qdot_a_law: np.ndarray | None = None
    qdot_b_law: np.ndarray | None = None
    # S (6, 6) of the stiffness bound: the slave got S u_m and the cue is S^T f (identity when not limited)
    channel_scaling: np.ndarray | None = None
    # the map of eq 8, 11 or 13 arm A's law applied to u_m (hsc.control.interface_map); in a guarded
    # tick that of the phase, without this tick's null-space basis
    interface: InterfaceMap | None = None
    # the joints of arm A at a limit this tick and the commanded master axes each blocks
    # (hsc.control.joint_limit_yield.JointBlock; empty when no joint's speed toward its limit is capped)
    blocks: tuple[JointBlock, ...] = ()
    # J_A qdot_a_law (6,): the TCP twist arm A's law commands this tick, operator's and autonomous parts
    # together, world axes [m/s, rad/s] (before the rate limits; the simulated participant's expectation)
    tcp_twist_law: np.ndarray | None = None


class SharedController:
    """The controller of the paper for one condition (hsc.Condition.parse("SHR") etc.).

    Args:
        system: the two arms, environment and parameters (``system.params.control`` gains).
        condition: T/S, haptics on/off, B reactive/still.
        intrinsics: B's camera model (default hsc.vision.CameraIntrinsics()).
        R_world_master: operator view, master frame -> world axes (default identity).
        device: the master's profile for force saturation (default ``system.params.device_profile()``:
            the named device with ``device_force_cap``).
        control_period: T [s] between two calls of :meth:`step` (default 0.01, the paper's 100 Hz); the
            acceleration and jerk limits and the stiffness bound b / T hold at this rate.
        b_tasks: arm B's primary tasks, stacked (hsc.control.autonomous; default: eq 7's visual
            servoing alone, ``BUILTIN_B_TASKS``).

    Arm A's autonomy level near the object is ``system.params.control.autonomy``
    (hsc.control.autonomy; the paper's: "pointing").

    The controller has state: the near/far phase and, per arm, the previous tick's command and
    acceleration (the rate limits). :meth:`reset` clears it (the arms are then taken to be at rest).
    """

    def __init__(self, system: DualArmSystem, condition: Condition, *, intrinsics: CameraIntrinsics | None = None,
                 R_world_master: np.ndarray | None = None, device: DeviceProfile | None = None,
                 control_period: float = DEFAULT_CONTROL_PERIOD, b_tasks: Sequence[ArmBTask] | None = None) -> None:
        self.system, self.condition = system, condition
        self.b_tasks = tuple(b_tasks) if b_tasks is not None else BUILTIN_B_TASKS
        # decided once, not per tick: the built-in list takes eq 7's compiled path (tasks=None)
        self._stacked_b_tasks = None if self.b_tasks == BUILTIN_B_TASKS else self.b_tasks
        self.params = system.params.control
        self.autonomy = autonomy_level(self.params.autonomy)
        self.intrinsics = intrinsics or CameraIntrinsics()
        R = None if R_world_master is None else np.asarray(R_world_master, dtype=float)
        if R is not None and (R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9)
                              or np.linalg.det(R) < 0):
            raise InvalidConfiguration("R_world_master must be a 3x3 rotation matrix")
        self.R_world_master = R  # None: master axes = world axes
        self.device = device or system.params.device_profile()
        self._caps = wrench_caps(self.device)
        self.switch = ModeSwitch(self.params.d_th, self.params.hysteresis)
        self.k_B2 = self.params.k_B2 if condition.reactive_b else 0.0
        self.control_period = positive_number(control_period, "control_period", unit="s")
        p = self.params
        self.limiters: dict[str, JointRateLimiter] = {}
        if p.limit_joint_rates:
            for name, arm in (("a", system.arm_a), ("b", system.arm_b)):
                acc, jerk = arm_rate_limits(arm, p, name)
                self.limiters[name] = JointRateLimiter(acc, jerk, arm.qdot_max, self.control_period,
                                                       arm.q_min, arm.q_max)
        self._stiffness_bound = stiffness_bound(p, self.control_period)
        limiter_a = self.limiters.get("a")
        # the box of joint speeds toward A's limits that shared control yields to (needs the rate limiter's caps)
        self._yields = (p.joint_limit_yield and condition.shared_control and limiter_a is not None
                        and limiter_a.q_min is not None)

    def reset(self) -> None:
        """Forget the phase and the rate limiters' history (both arms at rest)."""
        self.switch.reset()
        for limiter in self.limiters.values():
            limiter.reset()

    def step(self, observation: Observation, master_twist: np.ndarray) -> Command:
        """One control tick (see the module docstring)."""
        system = self.system
        u_m = _vector(master_twist, 6, "master_twist")
        p_object = _vector(observation.object_a, 3, "observation.object_a")
        kin_a = system.arm_a.kinematics(observation.q_a)
        kin_b = system.arm_b.kinematics(observation.q_b)
        cost = system.cost.evaluate(kin_a, kin_b)
        # status bits as ints, one flag object at the end (enum.Flag operators are slow)
        status = _CONSTRAINT_VIOLATED if any(cost.violated.values()) else 0
        if not all_finite(cost.value, cost.grad_a, cost.grad_b):  # nothing downstream can be trusted
            return self._guarded(observation, kin_a, kin_b, cost, status)

        if observation.feature_b is not None:
            feature = observation.feature_b
            check_feature(feature.x, feature.y, feature.Z)
        elif observation.target_b is not None:
            # ideal vision; the camera pose comes from the kinematics, so it needs no rigidity check,
            # and the camera-frame point is finite when the target is
            target = _vector(observation.target_b, 3, "observation.target_b")
            X, Y, Z = _kinematic_kernels.to_frame(kin_b.T_world_tool, target).tolist()
            x, y, Z, feature_status = project_optical_xyz(X, Y, Z, self.intrinsics)
            feature = Feature(x, y, Z, feature_status)
        else:
            raise InvalidConfiguration("observation needs target_b (a world point) or feature_b (a measurement)")
        b = autonomous_arm_command(feature, kin_b, cost.grad_b, system.arm_b.qdot_max, self.params, self.k_B2,
                                   self._stacked_b_tasks)

        if self.condition.shared_control:
            dx, dy, dz = (kin_a.T_world_tool[:3, 3] - p_object).tolist()
            mode = self.switch.update(math.sqrt(dx * dx + dy * dy + dz * dz))
        else:
            mode = Mode.TELEOP
        law = self._law(mode)
        held = bool(observation.object_held)
        R_object = None
        if law is Mode.NEAR and self.autonomy.roll and observation.object_a_rotation is not None:
            R_object = rotation_matrix(observation.object_a_rotation, "observation.object_a_rotation")
        caps = self._braking_caps(observation.q_a)  # once per tick: the yield's box and the blocks' test
        box = caps if self._yields else None
        a = operator_arm_command(law, kin_a, u_m, p_object, cost.grad_a, system.arm_a.qdot_max, self.params,
                                 self.R_world_master, held, self.autonomy, R_object, box)
        too_close = bool(a.status.value & _A_TARGET_TOO_CLOSE)
        # A (and so G, d) does not depend on u_m or on the descended gradient: the descent's and the
        # stiffness bound's difference steps of grad_qA H are known from this first command, in one batch
        descent = (self._descent_direction(a, cost.grad_a)
                   if law is Mode.FAR and self.params.k_A2 > 0.0 and not too_close else None)
        channel = (self._stiffness_channel(law, a, too_close, observation.q_a)
                   if self.condition.haptics and self.params.stiffness_bound else None)
        grads = self._difference_gradients(observation.q_a, kin_b, descent, channel)
        first = 0 if descent is None else 1  # the channel's rows follow the descent's
        factor = 1.0 if descent is None else self._descent_step_factor(descent, grads[0], cost.grad_a)
        grad_law = cost.grad_a  # the gradient the law of arm A descends (far phase: step-limited)
        if factor < 1.0:
            grad_law = factor * cost.grad_a
            status |= _A_DESCENT_STEP_LIMITED
        S = None
        if self.condition.haptics and channel is not None:
            S = self._channel_scaling(channel, grads[first:], cost.grad_a)
            if S is not None:
                status |= _CUE_STIFFNESS_LIMITED
        if factor < 1.0 or S is not None:  # the law again, with the limited descent and through S
            a = operator_arm_command(law, kin_a, u_m if S is None else S @ u_m, p_object, grad_law,
                                     system.arm_a.qdot_max, self.params, self.R_world_master, held, self.autonomy,
                                     R_object, box)
        if self.condition.haptics:
            # the cue is the adjoint of the map of u_m of the evaluation that commands the arm: the paper's map
            # is the same in both (A does not depend on u_m or the gradient), a law that yielded to a joint
            # limit has its own (its saturated joints depend on both)
            raw = guidance_force(law, a, cost.grad_a, self.params.k_M, self.R_world_master)
            if S is not None:
                raw = S.T @ raw  # the slave gets S u_m and the cue is S^T f: the same map G S (eqs 21-23)
            force, clamped = saturated(raw, self._caps)
            if clamped:
                status |= _FORCE_SATURATED
        else:
            raw = force = np.zeros(6)
        qdot_a, qdot_b = a.qdot, b.qdot
        safe = guard_outputs(qdot_a, qdot_b, force)  # H and the gradients were checked above
        if safe is not None:  # a non-finite intermediate or output: stop demand, no cue (hsc.control.guard)
            qdot_a, qdot_b, force = safe
            raw = force
            status |= _OUTPUT_GUARDED
        if self.limiters:
            qdot_a, qdot_b, flags = self._limit_both(qdot_a, qdot_b, observation)
            status |= flags
        blocks = self._blocks(law, a, u_m if S is None else S @ u_m, caps)
        if any(block.directions for block in blocks):  # eq 8 too: a joint limit cuts a commanded axis
            status |= _A_COMMAND_BLOCKED
        status = ControlStatus(status | a.status.value | b.status.value)
        applied = interface_map(law, self.params, self.R_world_master, null_space_world=a.N_world,
                                translation_only=bool(a.status.value & _A_TARGET_TOO_CLOSE), selection=a.selection,
                                autonomous_columns=self.autonomy.autonomous_columns)
        return Command(qdot_a, qdot_b, force, mode, status,
                       self._locked_axes(law, bool(a.status.value & _A_TARGET_TOO_CLOSE)),
                       cost, feature, a.distance, raw, kin_a.T_world_tool, kin_b.T_world_tool, a.qdot, b.qdot, S,
                       applied, blocks, kin_a.J_tool @ a.qdot)

    def _guarded(self, observation: Observation, kin_a: ArmKinematics, kin_b: ArmKinematics, cost: CostEvaluation,
                 status: int) -> Command:
        """The safe command of hsc.control.guard for a tick whose H or gradients are not finite: zero
        demand through the rate limits, zero cue, the phase kept, OUTPUT_GUARDED set."""
        mode = (self.switch.mode or Mode.FAR) if self.condition.shared_control else Mode.TELEOP
        law = self._law(mode)
        qdot_a, qdot_b, force = np.zeros(self.system.arm_a.dof), np.zeros(self.system.arm_b.dof), np.zeros(6)
        status |= _OUTPUT_GUARDED
        if self.limiters:
            qdot_a, qdot_b, flags = self._limit_both(qdot_a, qdot_b, observation)
            status |= flags
        return Command(qdot_a, qdot_b, force, mode, ControlStatus(status), self._locked_axes(law), cost, None,
                       float("nan"), force, kin_a.T_world_tool, kin_b.T_world_tool, np.zeros_like(qdot_a),
                       np.zeros_like(qdot_b), None,
                       interface_map(law, self.params, self.R_world_master, selection=self.autonomy.selection))

    def _joint_box(self, q_a: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(lo, hi) (n_a,) [rad/s]: the speeds toward A's joint limits the rate limiter allows at q_a
        (JointRateLimiter.braking_caps), or None when shared control does not yield (hsc.control.joint_limit_yield)."""
        return self._braking_caps(q_a) if self._yields else None

    def _braking_caps(self, q_a: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(lo, hi) (n_a,) [rad/s] of JointRateLimiter.braking_caps at q_a, or None without arm A's rate limiter
        or joint range."""
        limiter = self.limiters.get("a")
        if limiter is None or limiter.q_min is None:
            return None
        up, down = limiter.braking_caps(np.asarray(q_a, dtype=float))
        return -down, up

    def _blocks(self, law: Mode, a: OperatorCommand, u_m: np.ndarray,
                caps: tuple[np.ndarray, np.ndarray] | None) -> tuple[JointBlock, ...]:
        """The joints of A at a limit and the commanded axes each blocks: from the yielded law (shared
        control), or, for eq 8 (and shared control that does not yield), the joints whose law speed leaves
        the braking box ``caps`` (:meth:`_braking_caps`), with the axes that push them there."""
        names = self.system.arm_a.joint_names
        limit_yield = a.limit_yield
        if limit_yield is not None:
            return joint_blocks(names, limit_yield.saturated, limit_yield.sides, limit_yield.operator_map, u_m,
                                limit_yield.shortfall, True)
        if caps is None:
            return ()
        lo, hi = caps
        qdot = a.qdot
        over = np.flatnonzero((qdot > hi + BOX_TOLERANCE) | (qdot < lo - BOX_TOLERANCE))
        if over.size == 0:
            return ()
        G, _k = channel_map(law, a, self.params, self.R_world_master, bool(a.status.value & _A_TARGET_TOO_CLOSE))
        sides = tuple(1 if qdot[j] > 0 else -1 for j in over)
        return joint_blocks(names, tuple(int(j) for j in over), sides, G, u_m, None, False)

    def _law(self, mode: Mode) -> Mode:
        """The law arm A runs in phase ``mode``: the phase's, except eq 8 near the object at autonomy level none."""
        return Mode.TELEOP if mode is Mode.NEAR and not self.autonomy.pointing else mode

    def _locked_axes(self, law: Mode, translation_only: bool = False) -> np.ndarray:
        """(6,) bool: the master axes the law leaves unused (footnote 1): near the object the autonomy
        level's; in the near phase's translation fallback those of the paper's level at every level
        (the operator translates along all three axes there)."""
        if law is Mode.NEAR and not translation_only:
            return self.autonomy.locked_axes.copy()
        return LOCKED_AXES[law].copy()

    def _limit_both(self, qdot_a: np.ndarray, qdot_b: np.ndarray,
                    observation: Observation) -> tuple[np.ndarray, np.ndarray, int]:
        """Both arms through their rate limits; a non-finite result (a poisoned limiter state) gives
        zeros, resets the limiters and sets OUTPUT_GUARDED (hsc.control.guard)."""
        qdot_a, flags_a = self._limit("a", qdot_a, observation.q_a)
        qdot_b, flags_b = self._limit("b", qdot_b, observation.q_b)
        if all_finite(qdot_a, qdot_b):
            return qdot_a, qdot_b, flags_a | flags_b
        for limiter in self.limiters.values():
            limiter.reset()
        return np.zeros_like(qdot_a), np.zeros_like(qdot_b), flags_a | flags_b | _OUTPUT_GUARDED

    def _limit(self, arm: str, qdot: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, int]:
        qdot, limited = self.limiters[arm].command(qdot, q)
        acc, jerk, speed, braked = _RATE_FLAGS[arm]
        flags = ((acc if limited & ACCELERATION_LIMITED else 0) | (jerk if limited & JERK_LIMITED else 0)
                 | (speed if limited & SPEED_SCALED else 0) | (braked if limited & POSITION_BRAKED else 0))
        return qdot, flags

    def _stiffness_channel(self, law: Mode, a: OperatorCommand, too_close: bool,
                           q_a: np.ndarray) -> _StiffnessChannel:
        """The stiffness bound's channel map G and gain k of this tick (hsc.control.stiffness.channel_map)
        and its difference steps from ``q_a`` (difference_steps)."""
        G, k = channel_map(law, a, self.params, self.R_world_master, too_close)
        used, h, Q = difference_steps(G, np.asarray(q_a, dtype=float))
        return _StiffnessChannel(G, k, used, h, Q)

    def _channel_scaling(self, channel: _StiffnessChannel, grads: np.ndarray,
                         grad_a: np.ndarray) -> np.ndarray | None:
        """S of hsc.control.stiffness for this tick, or None when no direction exceeds the bound;
        ``grads``: grad_qA H at the channel's difference steps (:meth:`_difference_gradients`)."""
        K = stiffness_from_differences(channel.G, channel.used, channel.h, grads, grad_a, self.params.k_M / channel.k)
        S, limited = channel_scaling(K, self._stiffness_bound)
        return S if limited else None

    def _descent_direction(self, a: OperatorCommand, grad_a: np.ndarray) -> tuple[np.ndarray, float, float] | None:
        """The far phase's descent direction d (n_a,), its slope g.d and the difference step h along it
        [rad / |d|] (see :meth:`_descent_step_factor`), or None when it does not descend (no factor)."""
        rot = a.inverse[:, 3:]
        g = np.asarray(grad_a, dtype=float)
        d = rot @ (rot.T @ g)
        slope = float(g @ d)
        norm = float(np.sqrt(d @ d))
        if slope <= 0.0 or norm < 1e-12:
            return None
        return d, slope, HESSIAN_STEP / norm

    def _difference_gradients(self, q_a: np.ndarray, kin_b: ArmKinematics,
                              descent: tuple[np.ndarray, float, float] | None,
                              channel: _StiffnessChannel | None) -> np.ndarray:
        """grad_qA H (m, n_a), B as observed this tick, at q_a + h d (the descent's step, the first row
        when ``descent`` is given), then at the stiffness bound's steps along the used columns of the
        ``channel``'s G; in one ConstraintCost.grad_a_at_many batch (each row is grad_a_at of that
        configuration to the last bit). No step: an empty (0, n_a) array."""
        q_a = np.asarray(q_a, dtype=float)
        rows = []
        if descent is not None:
            d, _slope, h = descent
            rows.append((q_a + h * d)[None, :])
        if channel is not None and channel.used:
            rows.append(channel.Q)
        if not rows:
            return np.empty((0, q_a.shape[0]))
        return self.system.cost.grad_a_at_many(np.concatenate(rows), kin_b)

    def _descent_step_factor(self, descent: tuple[np.ndarray, float, float], g_h: np.ndarray,
                             grad_a: np.ndarray) -> float:
        """Factor <= 1 on the far phase's orientation descent (eq 13) so that one sampled step does not
        overshoot the minimum of H along it (docs/control.md, "The far phase's orientation descent").

        The descent moves the joints by dq = -k_A2 T d per tick, d = A Z A^T grad H (``descent``: d, g.d
        and the step h of :meth:`_descent_direction`; ``g_h`` = grad H at q_a + h d). Along d, H is
        locally H(q) - alpha g.d + alpha^2 / 2 d^T Hess d; its minimum is at alpha* = g.d / (d^T Hess d)
        (Hess d by one difference of grad H along d). A step k_A2 T > alpha* overshoots it, and beyond
        2 alpha* the sampled descent diverges: near a barrier (curvature ~ 1 / dist^(beta+2)) the
        orientation then flips between the joint-speed limits every tick. The factor caps k_A2 T at alpha*.
        """
        d, slope, h = descent
        curvature = float(d @ (g_h - grad_a)) / h
        if not math.isfinite(curvature) or curvature <= 0.0:
            return 1.0
        alpha = slope / curvature
        step = self.params.k_A2 * self.control_period
        return min(1.0, alpha / step)
