"""One interactive teleoperation session: plant, controller, master device, input and safety.

No browser and no thread here: :meth:`TeleopSession.tick` is one control period of the same
closed loop as :func:`hsc.trial.run_trial` and ``hsc run`` (:class:`hsc.loop.ClosedLoop` on a
:class:`hsc.sim.cell.SimulatedCell`), with the person's virtual handle
(:class:`hsc.teleop.virtual_handle.VirtualHandle`) or the simulated "ghost" operator as the
haptic device. The input methods (:meth:`grab`, :meth:`update_handle`, :meth:`heartbeat`, ...,
:mod:`hsc.teleop.session_input`) may be called from any thread; they take a lock and only record
what the next tick uses. Settings: :mod:`hsc.teleop.config`; a tick's result: :mod:`hsc.teleop.snapshot`.

Every control tick (``rates.control_hz``, 100 Hz by default), time t_k::

    apply pending changes (parameters, condition, reset, ghost on/off) -- only here, so the
      controller, arms and plant are used by one thread
    live = ghost active, or the handle is held and the watchdog saw a sign of life
    ClosedLoop.tick:
      u_m  = ghost: the device twist (zero while clutched), as in a trial
             person: rate map of the device handle's deflection (hsc.teleop.mapping), locked
             axes of the previous tick zeroed;  not live: the master counts as lost, u_m = 0
      Command = SharedController.step(Observation(q_a, q_b, cube, parallelepiped, held), u_m)  eqs 7-17
      qdot_a = Command.qdot_a if live else 0            (dead-man: A moves only while held)
      qdot_b = Command.qdot_b (B stays autonomous; 0 when not live with stop_b_on_loss)
    master_ticks x (master_hz): device.step(f_m, f_h)                                   eq 2
      ghost: f_h from the simulated hand, f_m faded in after clutches (as hsc.trial)
      person: f_h = hand impedance toward the gizmo set-point; f_m only with "spring"
    plant.step(qdot_a, qdot_b, gripper)                                  physics inside
"""

from __future__ import annotations

import collections
import math
import threading
from typing import Any

import mujoco
import numpy as np

from hsc.conditions import Condition
from hsc.control.controller import Command, SharedController
from hsc.control.status import Mode
from hsc.devices.master_dynamics import MasterDevice
from hsc.errors import HscError, LayoutError
from hsc.loop import ClosedLoop, LoopConfig
from hsc.operator.clutch import FORCE_FADE_IN
from hsc.operator.simulated_operator import SimulatedOperator
from hsc.params import SystemParams
from hsc.sim.cell import SimulatedCell
from hsc.sim.plant import PlantState
from hsc.system import DualArmSystem, paper_system
from hsc.teleop.config import DEFAULT_WATCHDOG_TIMEOUT, MAX_WATCHDOG_TIMEOUT, TeleopConfig
from hsc.teleop.geometry import sphere_clearances
from hsc.teleop.mapping import HandlePose
from hsc.teleop.session_input import GHOST, SessionInput
from hsc.teleop.snapshot import Snapshot
from hsc.teleop.tuning import Tuning
from hsc.teleop.virtual_handle import VirtualHandle

# the session's names with those of its settings, input and snapshot (where users found them)
__all__ = ["DEFAULT_WATCHDOG_TIMEOUT", "GHOST", "MAX_WATCHDOG_TIMEOUT", "Snapshot", "TeleopConfig", "TeleopSession"]


def _system_with(system: DualArmSystem, params: SystemParams) -> DualArmSystem:
    """The same arms, environment and layout with other parameters (a new cost H)."""
    return DualArmSystem(system.arm_a, system.arm_b, system.environment, params, system.layout)


class TeleopSession(SessionInput):
    """Plant + controller + master device of one interactive session (module docstring); the
    input methods (:meth:`grab`, :meth:`update_handle`, ...) are those of
    :class:`~hsc.teleop.session_input.SessionInput`."""

    def __init__(self, config: TeleopConfig | None = None, system: DualArmSystem | None = None) -> None:
        from hsc.trial import STUDY_PARAMS  # local: hsc.trial is heavy and imports this package's deps

        self.config = config or TeleopConfig()
        params = self.config.params or (system.params if system is not None else STUDY_PARAMS)
        base = system if system is not None else paper_system(params)
        if base.layout is None or not {base.layout.grasp_object, base.layout.target_object} <= set(base.layout.objects):
            raise LayoutError("hsc teleop needs a layout with the objects of its [roles] (grasp and target)")
        super().__init__(Condition.parse(self.config.condition), Tuning(params), self.config.timeout)
        self.rates = self.config.rates
        self.mapping = self.config.mapping
        self.system = _system_with(base, params)
        self.cell = SimulatedCell(self.system, self.rates, self.tuning.profile)
        self.plant = self.cell.plant
        self.model: mujoco.MjModel = self.plant.model
        self._plant_lock = threading.Lock()  # plant.data while it is stepped or copied
        self._history: collections.deque[tuple[float, float, float]] = collections.deque(
            maxlen=max(2, int(self.config.history_seconds * self.rates.control_hz)))
        self._tick = 0
        self._snapshot: Snapshot | None = None
        self._build()
        self._reset_state()

    # ------------------------------------------------------------------ set-up (control thread)
    def _build(self) -> None:
        """Controller, devices and ghost operator from the parameters in force; the plant stays."""
        params, profile = self.tuning.params, self.tuning.profile
        self.system = _system_with(self.system, params)
        self.controller = SharedController(self.system, self._condition, device=profile,
                                           control_period=self.rates.control_dt)
        old = getattr(self, "device", None)
        self.device = MasterDevice(profile)
        if old is not None:
            self.device.reset(old.position, old.rotation, old.twist)
        self.handle = VirtualHandle(self.device, self.mapping)
        self.cell.use_master(self.device, self._new_operator() if self._ghost else None)
        self.operator = self.cell.participant
        device = self.cell.device if self._ghost else self.handle
        self.loop = ClosedLoop(self.controller, self.cell.robot_a, self.cell.robot_b, device, self.cell.objects,
                               LoopConfig(control_hz=self.rates.control_hz,
                                          stop_b_without_device=self.config.stop_b_on_loss))

    def _new_operator(self) -> SimulatedOperator:
        from hsc.trial import make_participant

        return make_participant(self.system, self._condition, self.config.subject, self.config.seed, self.rates,
                                self.controller.device, self.cell.state.T_world_cube[:3, 3])

    def _reset_state(self) -> None:
        with self._plant_lock:
            self._state: PlantState = self.cell.reset()
        self.controller.reset()
        self.handle.set_axis_locks(np.zeros(6, dtype=bool))
        self.operator = self.cell.participant
        self._gripper_closed = False
        self._history.clear()
        self._command: Command | None = None

    def snapshot(self) -> Snapshot | None:
        """The state after the last tick (None before the first)."""
        return self._snapshot

    def history(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rolling (t [s], H [J], d_min [m]) of the last ``history_seconds``."""
        with self._lock:
            rows = list(self._history)
        if not rows:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        data = np.array(rows)
        return data[:, 0], data[:, 1], data[:, 2]

    def copy_plant_data(self, out: mujoco.MjData | None = None) -> mujoco.MjData:
        """A consistent copy of the plant's mjData (for rendering from another thread)."""
        with self._plant_lock:
            if out is None:
                out = mujoco.MjData(self.model)
            mujoco.mj_copyData(out, self.model, self.plant.data)
            return out

    # ------------------------------------------------------------------ the control tick
    def tick(self, now: float | None = None) -> Snapshot:
        """One control period (module docstring). Call from one thread only."""
        now = self._now(now)
        with self._lock:
            if self._pending_rebuild:
                self._pending_rebuild = False
                self._build()
            if self._pending_reset:
                self._pending_reset = False
                self._reset_state()
                self._message = "reset"
            ghost = self._ghost
            live = ghost or self.watchdog.live(now)
            displacement = self._displacement
            gripper = self._gripper_closed
            spring = self._spring
            show_spheres = self._show_spheres
            fade = min(1.0, max(0.0, (now - self._grab_time) / FORCE_FADE_IN))
            holder = self.arbiter.holder
            trips = self.watchdog.trips

        state, profile = self._state, self.tuning.profile
        dt_m = self.rates.control_dt / self.rates.master_ticks
        if ghost:
            gripper = False  # the ghost's own button (its sample)
        else:
            self.handle.at(now, live, gripper)
        # the one closed loop (hsc.loop): read arms, device and objects, SharedController.step (eqs 7-17),
        # write cue, locks and joint velocities (A stopped when nobody live holds the handle)
        record = self.loop.tick(state.t)
        command = record.command
        assert command.cost is not None
        qdot_a, qdot_b = record.qdot_a, record.qdot_b
        u_m = record.u_m

        message = None
        try:
            with self._plant_lock:
                if ghost:
                    f_applied = self.cell.advance(record)
                    gripper = record.device.gripper
                    setpoint = HandlePose(self.device.position, self.device.rotation_vector)
                else:
                    setpoint = (self.mapping.hand_setpoint(displacement, profile, command.locked_axes) if live
                                else HandlePose.zero())
                    f_applied = self.handle.advance(setpoint, self.rates.master_ticks, dt_m, fade if spring else 0.0)
                    self.cell.hub.step()
                new_state = self.cell.state
        except HscError as exc:
            message = f"plant failure ({exc}); scene reset"
            with self._lock:
                self._reset_state()
            new_state = self._state
            f_applied = np.zeros(6)
            setpoint = HandlePose.zero()
        self._state = new_state
        self._command = command
        self._tick += 1
        d_min = float(command.cost.margins["collision_ab"])
        with self._lock:
            self._history.append((state.t, float(command.cost.value), d_min))
            if message is not None:
                self._message = message
            message = self._message
        spheres_a = spheres_b = None
        if show_spheres:
            spheres_a, spheres_b = self._spheres(new_state)
        feature = command.feature_b
        data = self.plant.data
        snap = Snapshot(
            tick=self._tick, t=new_state.t, wall=now, q_a=np.array(new_state.q_a), q_b=np.array(new_state.q_b),
            qdot_a=np.array(new_state.qdot_a), qdot_a_cmd=np.array(qdot_a), qdot_b_cmd=np.array(qdot_b),
            T_world_tcp=self.system.arm_a.tool_pose(new_state.q_a), T_world_cube=np.array(new_state.T_world_cube),
            geom_xpos=np.array(data.geom_xpos), geom_xmat=np.array(data.geom_xmat),
            u_m=np.array(u_m), f_m=np.array(command.master_force), f_applied=np.array(f_applied),
            device=HandlePose(self.device.position, self.device.rotation_vector), setpoint=setpoint,
            mode=command.mode.value, status=tuple(command.status.describe()),
            locked_axes=command.locked_axes.copy(), H=float(command.cost.value), d_min=d_min,
            feature=((float(feature.x), float(feature.y), float(feature.Z), feature.status.value) if feature is not None
                     else (math.nan, math.nan, math.nan, "none")),
            feature_desired=tuple(self.tuning.params.control.feature_desired),  # type: ignore[arg-type]
            holder=holder, live=live, watchdog_trips=trips, condition=self._condition.name,
            gripper_closed=bool(gripper), spring=spring, ghost=ghost,
            ghost_phase=self.operator.phase.value if (ghost and self.operator is not None) else None,
            message=message, spheres_a=spheres_a, spheres_b=spheres_b, blocks=tuple(command.blocks))
        self._snapshot = snap
        return snap

    def _spheres(self, state: PlantState) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray],
                                                   tuple[np.ndarray, np.ndarray, np.ndarray]]:
        kin_a = self.system.arm_a.kinematics(state.q_a)
        kin_b = self.system.arm_b.kinematics(state.q_b)
        ca, cb = np.array(kin_a.sphere_centres), np.array(kin_b.sphere_centres)
        ra, rb = np.array(kin_a.sphere_radii), np.array(kin_b.sphere_radii)
        da, db = sphere_clearances(ca, ra, cb, rb)
        return (ca, ra, da), (cb, rb, db)

    @property
    def mode(self) -> Mode | None:
        return self._command.mode if self._command is not None else None

    def describe(self) -> dict[str, Any]:
        """A small JSON-able summary (for logs and the command line)."""
        return {"condition": self._condition.name, "holder": self.holder, "ghost": self._ghost,
                "spring": self._spring, "device": self.profile.name, "max_force": self.profile.max_force}

