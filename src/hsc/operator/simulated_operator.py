"""A virtual participant of the user study (paper sec. IV-A): the simulated operator on the haptic handle.

:class:`SimulatedOperator` composes the parts of hsc.operator (docs/human-model.md has the model and
the literature behind every number):

- the person, :class:`~hsc.operator.subject.SubjectProfile`, and its skill,
  :class:`~hsc.operator.population.Skill`;
- the task, :class:`~hsc.operator.task.GraspTask`: phases advanced on a delayed view of the scene
  (a FIFO of percepts, one per control tick) and the gripper twist wanted in each;
- the interface inversion, :class:`~hsc.operator.interface.InterfaceInversion`: the handle twist that
  gives the wanted gripper twist through the map the controller published in its
  :class:`~hsc.control.Command` (eqs 8, 11, 13);
- the hand, :class:`~hsc.operator.hand.Hand`: an impedance to an equilibrium that moves at the wanted
  handle twist, with tremor and motor noise, so the cue f_m deflects the handle and the operator
  yields to it (passively, and voluntarily by ``cue_compliance``);
- the clutch, :class:`~hsc.operator.clutch.Clutch`: near the edge of the comfortable workspace the
  operator clutches and brings the handle back.

Frames and units: the handle pose, twist and wrenches are in the device workspace frame W
(hsc.devices.master_dynamics), which is also the controller's master frame M; gripper and cube poses are world poses
(z up); SI units (m, rad, s, N, N m).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from hsc.conditions import Condition
from hsc.control.autonomy import APPROACH_COLUMN, ROLL_COLUMN
from hsc.control.controller import Command
from hsc.control.status import Mode
from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DeviceProfile
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.operator._vectors import norm as _norm
from hsc.operator.clutch import FORCE_FADE_IN, Clutch
from hsc.operator.hand import Hand, HandDrive
from hsc.operator.interface import InterfaceInversion, least_squares_map
from hsc.operator.population import EXPERT, Skill
from hsc.operator.subject import ROTATION_LENGTH, SubjectProfile
from hsc.operator.task import GraspTask, Percept, Phase, horizontal_unit
from hsc.tank import EnergyTank, TankParams

__all__ = ["COMPLIANCE_RANGE", "CUE_REACTION_TIME", "NOISE_CORRELATION_TIME", "PLAN_PERIOD", "SimulatedOperator"]

PLAN_PERIOD = 0.02  # [s] the operator decides at 50 Hz: a 20 ms hold adds at most 10 ms to the 150-300 ms
#                    visual delay, well above the 10.5 rad/s neuromuscular bandwidth (docs/human-model.md)
NOISE_CORRELATION_TIME = 0.1  # [s] motor noise is low-pass (first-order Gauss-Markov)
COMPLIANCE_RANGE = 0.05  # [m] closer than this to the current goal the operator yields less to cues
CUE_REACTION_TIME = 0.12  # [s] first-order lag of the voluntary response to a felt cue (70-320 ms, Crago 1976)

_NO_LOCKS = np.zeros(6, dtype=bool)
_NO_LOCKS.setflags(write=False)
_CUE_AXIS_SCALE = np.array([1.0, 1.0, 1.0] + [1.0 / ROTATION_LENGTH**2] * 3)  # [-, 1/m^2]: omega = c tau / L^2
_V_Z = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


class SimulatedOperator:
    """Virtual participant driving the handle for one trial (module docstring, docs/human-model.md).

    Use per control tick: :meth:`perceive` (what the scene looks like now; the operator sees it
    ``visual_delay`` later), then :meth:`plan` with the tick's Command and the device (phase,
    wanted handle twist, clutch); then :meth:`hold_device` for the period's master ticks (hand,
    device, felt cue). :attr:`clutched` says
    whether the loop must send a zero twist to the controller and no force to the device,
    :attr:`gripper_closed` is the gripper command.

    Args:
        subject: the participant (:func:`hsc.operator.subject.sample_subject`).
        condition: the trial's condition (kept for the record: the operator always wants the grasp
            pose, and the interface map of the current mode decides what of it the handle can
            command: all six axes in T, translation far from the cube and approach, roll and the
            two orbits near it in S).
        device: the handle's profile (workspace radius and rotation limit set the clutch radii).
        control_dt: control period [s] (percept FIFO length = round(visual_delay / control_dt)).
        R_world_master: the operator's view (master frame -> world), as given to the controller.
        noise_seed: seed (int or sequence of ints) of the tremor phases and the motor noise.
        force_fade_in: [s] how long the loop takes to fade f_m back in after a clutch release.
        object_size: [m] smallest edge of the cube (a grasp that closes the fingers below
            MISSED_GRASP_OPENING x this is retried).
        line_of_sight: (3,) world direction in which the operator looks at the scene (the depth
            axis of ``depth_bias``; it is made horizontal and unit); None: the horizontal direction
            from the gripper to the cube at each percept.
        tank: the energy tank between the cue and the device (hsc.tank, docs/passivity.md); default
            ``TankParams()`` (on). ``TankParams(enabled=False)`` renders the cue unchanged and
            only accounts (the level then shows what the cue drew).
        skill: how the participant commands the 6-DoF handle (hsc.operator.population; default the
            expert, the original model). Its interface map is the one of ``R_world_master``, so a
            novice is given the view it believes in (docs/human-model.md, "Populations").
        crosstalk: (3, 3) [rad/m] unintended handle angular velocity per handle velocity (W), added
            to the wanted handle twist (None: none).
        movement_pause: [s] the operator holds still this long before each new movement (the
            first one and every APPROACH, BACK_OFF, DESCEND and LIFT) to rotate the map mentally.

    The gains of the interface come with each Command (:attr:`hsc.control.Command.interface`).
    """

    def __init__(self, subject: SubjectProfile, condition: Condition | str, *,
                 device: DeviceProfile | None = None, control_dt: float = 0.01,
                 R_world_master: np.ndarray | None = None, noise_seed: int | tuple[int, ...] = 0,
                 force_fade_in: float = FORCE_FADE_IN, object_size: float = 0.05,
                 line_of_sight: np.ndarray | None = None, tank: TankParams | None = None,
                 skill: Skill | None = None, crosstalk: np.ndarray | None = None,
                 movement_pause: float = 0.0) -> None:
        if not isinstance(subject, SubjectProfile):
            raise InvalidParameter(f"subject must be a SubjectProfile, got {type(subject).__name__}")
        self.profile = subject
        self.skill = skill if skill is not None else EXPERT
        if not isinstance(self.skill, Skill):
            raise InvalidParameter(f"skill must be a hsc.operator.population.Skill, got {type(skill).__name__}")
        self._crosstalk = None if crosstalk is None else np.array(crosstalk, dtype=float).reshape(3, 3)
        if self._crosstalk is not None and not np.all(np.isfinite(self._crosstalk)):
            raise InvalidParameter("crosstalk must be a finite (3, 3) matrix [rad/m]")
        if not (math.isfinite(movement_pause) and movement_pause >= 0.0):
            raise InvalidParameter(f"movement_pause must be >= 0 [s], got {movement_pause!r}")
        self.movement_pause = float(movement_pause)
        f = self.skill.rotation_noise_factor
        self._noise_scale = None if f == 1.0 else np.array([1.0, 1.0, 1.0, f, f, f])
        self.condition = Condition.parse(condition) if isinstance(condition, str) else condition
        self.device_profile = device or DeviceProfile()
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise InvalidParameter(f"control_dt must be > 0 [s], got {control_dt!r}")
        self.control_dt = float(control_dt)
        self._cue_lag = 1.0 - math.exp(-self.control_dt / CUE_REACTION_TIME)  # [-] per control period (feel)
        self._noise_seed = noise_seed
        self.interface = InterfaceInversion(R_world_master)
        self.force_fade_in = float(force_fade_in)
        self.object_size = float(object_size)  # [m] smallest edge of the cube (judged by eye)
        self.line_of_sight = None if line_of_sight is None else horizontal_unit(line_of_sight, "line_of_sight")
        self.delay_ticks = max(0, round(subject.visual_delay / self.control_dt))
        self.plan_every = max(1, round(PLAN_PERIOD / self.control_dt))  # control ticks per decision
        self.plan_dt = self.plan_every * self.control_dt  # [s]
        # motor noise per decision: n <- a n + sqrt(1 - a^2) w, a = exp(-plan_dt / NOISE_CORRELATION_TIME)
        a = math.exp(-self.plan_dt / NOISE_CORRELATION_TIME)
        self._noise_memory = (a, math.sqrt(1.0 - a * a))
        self.comfort_radius = subject.comfort_fraction * self.device_profile.workspace_radius  # [m]
        self.comfort_angle = subject.comfort_fraction * self.device_profile.rotation_limit  # [rad]
        self.clutch = Clutch(self.comfort_radius, self.comfort_angle, self.force_fade_in)
        self.task = GraspTask(subject, self.skill, self.condition, decision_period=self.plan_dt,
                              object_size=self.object_size, line_of_sight=self.line_of_sight,
                              movement_pause=self.movement_pause)
        # the tank between the cue and the device; in hold_device it is credited with the device's own
        # damping (the kernel reads B_m from the device), so no damping is given here
        self.tank = EnergyTank(tank if tank is not None else TankParams())
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self, device: MasterDevice | None = None) -> None:
        """Start of a trial: APPROACH, gripper open, not clutched, hand on the handle at rest."""
        rng = np.random.default_rng(self._noise_seed)
        self.hand = Hand(self.profile, rng)
        self.tank.reset()
        self._rng = rng
        if device is not None:
            self.hand.reset(device.position, device.rotation)
        self._noise = np.zeros(6)
        self._buffer: deque[Percept] = deque(maxlen=self.delay_ticks + 1)
        self.task.reset()
        self.clutch.reset()
        self._felt_cue = np.zeros(6)  # [N, N m] in W, the cue as the operator has registered it
        self._coupled_since = 0.0  # [s] end of the last clutch (the cue fades in from there)
        self._plan_ticks = 0  # calls of plan() since reset
        self.wanted_gripper_twist = np.zeros(6)  # [m/s, rad/s] world, from the last plan
        self.wanted_handle_twist = np.zeros(6)  # [m/s, rad/s] W, from the last plan (after noise)
        self.goal: np.ndarray | None = None  # current TCP goal (world) [m]

    # the task's and the clutch's record, as the trial logs it
    @property
    def phase(self) -> Phase:
        return self.task.phase

    @property
    def phase_times(self) -> dict[str, float]:
        """[s] first entry of each phase."""
        return self.task.phase_times

    @property
    def phase_log(self) -> list[tuple[float, str]]:
        """(time [s], phase) of every phase change."""
        return self.task.phase_log

    @property
    def retries(self) -> int:
        """Grasps started again after a miss or a drop."""
        return self.task.retries

    @property
    def blocked_count(self) -> int:
        """Approaches abandoned because the gripper stopped making progress."""
        return self.task.blocked_count

    @property
    def gripper_closed(self) -> bool:
        return self.task.gripper_closed

    @property
    def clutched(self) -> bool:
        """Whether the clutch is pressed (the loop sends a zero twist and no force)."""
        return self.clutch.engaged

    @property
    def clutch_count(self) -> int:
        return self.clutch.count

    # ----------------------------------------------------------------- perception
    def perceive(self, t: float, T_world_gripper: np.ndarray, T_world_cube: np.ndarray,
                 gripper_opening: float) -> None:
        """Scene at time t [s]: gripper TCP pose, cube pose (4, 4, world) and finger gap [m]."""
        self._buffer.append(Percept(float(t), np.array(T_world_gripper, dtype=float),
                                    np.array(T_world_cube, dtype=float), float(gripper_opening)))

    def feel(self, wrench: np.ndarray) -> None:
        """The cue (6,) [N, N m] in W the device rendered over the last control period; the
        operator registers it with the lag CUE_REACTION_TIME."""
        self._felt_cue = self._felt_cue + self._cue_lag * (np.asarray(wrench, dtype=float) - self._felt_cue)

    def delayed_percept(self) -> Percept | None:
        """The percept the operator acts on (``visual_delay`` old), None during the reaction time."""
        if len(self._buffer) <= self.delay_ticks:
            return None
        return self._buffer[0]

    # ----------------------------------------------------------------- decisions (control rate)
    def _aim(self, command: Command, seen: Percept, goal: np.ndarray | None,
             orient: bool) -> tuple[np.ndarray, np.ndarray]:
        """(G, handle twist): the interface map of the current mode and the handle twist (6,) that
        moves the gripper toward ``goal`` through it (before motor noise and cue yielding)."""
        self.goal = goal
        u_gripper = self.task.wanted_gripper_twist(seen, goal, orient)
        self.wanted_gripper_twist = u_gripper
        G, M = self._interface(command, seen)
        if self.task.phase is Phase.LIFT and command.mode is Mode.NEAR:
            # lifting, the operator only pulls the handle's v_z: the approach direction n1 of eq 11,
            # or straight up once the gripper reports the cube held (the translation fallback)
            G, M = G * _V_Z, None
        return G, (M if M is not None else least_squares_map(G)).dot(u_gripper)

    def interface_map(self, command: Command, seen: Percept) -> np.ndarray:
        """G (6, 6): gripper twist in world axes per master twist, the map ``command`` published
        (eq 8, eq 13, eq 11) as the operator sees it: the bearing of eq 9 from the seen gripper and
        cube, the view it believes in."""
        return self._interface(command, seen)[0]

    def _interface(self, command: Command, seen: Percept) -> tuple[np.ndarray, np.ndarray | None]:
        if command.interface is None:
            raise InvalidConfiguration("the Command carries no interface map (Command.interface); the simulated "
                                       "operator needs the map the controller applied")
        return self.interface.maps(command.interface, seen.T_world_gripper, seen.T_world_cube[:3, 3])

    def plan(self, command: Command, device: MasterDevice) -> None:
        """One control tick: every PLAN_PERIOD (the first tick and then every ``plan_every``
        ticks) update the phase from the delayed percept, choose the wanted handle twist through
        the interface map of ``command``, clutch or release; in between the hand keeps its command."""
        self._plan_ticks += 1
        if (self._plan_ticks - 1) % self.plan_every:
            return
        a, b = self._noise_memory
        self._noise = a * self._noise + b * self._rng.standard_normal(6)
        now = self._buffer[-1].t if self._buffer else 0.0  # [s] time of the latest perceive()
        task, clutch = self.task, self.clutch
        task.now = now
        seen = self.delayed_percept()
        if seen is None:  # reaction time: holding still
            self.hand.command(np.zeros(6))
            return
        if not task.started:  # the first movement is planned too (movement_pause)
            task.start()
        interface = command.interface
        task.approach_autonomous = interface is not None and APPROACH_COLUMN in interface.autonomous_columns
        task.yaw_commandable = interface is None or interface.mode is Mode.TELEOP or (
            interface.mode is Mode.NEAR and not interface.translation_only
            and ROLL_COLUMN not in interface.autonomous_columns)
        goal, orient = task.goal_and_orientation(seen)
        if now < task.pause_until and not clutch.engaged:  # rotating the map mentally: hold still
            self.wanted_handle_twist = np.zeros(6)
            self.hand.command(np.zeros(6))
            return
        G, u_handle = self._aim(command, seen, goal, orient)
        # the progress check counts the motion the operator wants; the visual comparison the motion the
        # interface makes of what its hand did: the law's whole TCP twist (the operator's part and, in shared
        # control, the autonomy's; amendment 2, docs/human-model.md) against what it sees
        if command.tcp_twist_law is not None:
            produced = command.tcp_twist_law
        else:  # a Command without it: the operator's part alone, through the map applied
            S = command.channel_scaling
            produced = G.dot(device.twist if S is None else S.dot(device.twist))
        if task.blocked(seen, goal, G.dot(u_handle), clutch.engaged, produced):  # now backing off
            goal, orient = task.goal_and_orientation(seen)
            G, u_handle = self._aim(command, seen, goal, orient)
        noise = self._noise if self._noise_scale is None else self._noise * self._noise_scale
        u_handle = u_handle * (1.0 + self.profile.motor_noise * noise)  # signal-dependent noise
        c = self.profile.cue_compliance
        if c > 0.0 and goal is not None:
            # voluntary yielding: go where the cue pushes (torques through ROTATION_LENGTH), fully in
            # transit, less and less within COMPLIANCE_RANGE of the goal and not at all within two
            # position tolerances of it (the fine positioning overrides the cue)
            distance = _norm(goal - seen.T_world_gripper[:3, 3])
            reach = (distance - 2.0 * self.profile.position_tolerance) / COMPLIANCE_RANGE
            u_handle = u_handle + (c * min(1.0, max(0.0, reach))) * self._felt_cue * _CUE_AXIS_SCALE
        if self._crosstalk is not None:  # the hand turns the handle while translating it
            u_handle = u_handle.copy()
            u_handle[3:] += self._crosstalk.dot(u_handle[:3])
        self.wanted_handle_twist = u_handle
        if not clutch.engaged and clutch.wants_to_engage(device.position, device.rotation_vector, u_handle):
            clutch.engage(self.hand, u_handle, command.master_force, now)
        if clutch.engaged:
            clutch.follow(self.hand, device, now)
        else:
            self.hand.command(u_handle)

    # ----------------------------------------------------------------- the hand (master rate)
    def hold_device(self, device: MasterDevice, command: Command, t: float, ticks: int, dt: float, *,
                    master_force: np.ndarray | None = None, locked_axes: np.ndarray | None = None) -> HandDrive:
        """The control period after :meth:`plan`, on the device: the command's axis locks (none
        while clutched), then ``ticks`` device steps of ``dt`` [s] from time t [s] with the hand
        (:meth:`Hand.drive`) and the cue, which is off while clutched, fades in over
        ``force_fade_in`` after each release (and at the start) and passes through the energy tank
        (:attr:`tank`); the rendered cue is then felt (:meth:`feel`). The result carries the tank's
        state at the end of the period (:class:`HandDrive`). ``master_force`` and ``locked_axes``
        replace the command's cue and locks (what a device seam was given, hsc.devices.sim_master)."""
        cue = command.master_force if master_force is None else master_force
        locks = command.locked_axes if locked_axes is None else locked_axes
        wanted = _NO_LOCKS if self.clutched else locks
        if not device.locks_are(wanted):
            if np.any(wanted):
                device.lock_axes(wanted)
            else:
                device.unlock()
        if self.clutched:
            self._coupled_since = math.inf
        elif self._coupled_since == math.inf:
            self._coupled_since = float(t)
        self.tank.start_period()
        held = self.hand.drive(device, cue, ticks, dt, t0=t, fade_from=self._coupled_since,
                               fade_time=self.force_fade_in, tank=self.tank)
        self.feel(held.f_m_mean)
        return held
