"""One interactive teleoperation session: plant, controller, master device, input and safety.

No browser and no thread here: :meth:`TeleopSession.tick` is one control period of the same
closed loop as :func:`hsc.trial.run_trial` and ``hsc run`` (:class:`hsc.loop.ClosedLoop` on a
:class:`hsc.sim.cell.SimulatedCell`), with the person's virtual handle
(:class:`hsc.teleop.virtual_handle.VirtualHandle`) or the simulated "ghost" operator as the
haptic device. The input methods (:meth:`grab`, :meth:`update_handle`, :meth:`heartbeat`, ...) may be
called from any thread; they take a lock and only record what the next tick uses.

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
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from hsc.conditions import Condition
from hsc.control.controller import Command, SharedController
from hsc.control.status import Mode
from hsc.errors import HscError, InvalidConfiguration, InvalidParameter, LayoutError
from hsc.loop import ClosedLoop, LoopConfig
from hsc.master import DeviceProfile, MasterDevice
from hsc.operator.clutch import FORCE_FADE_IN
from hsc.operator.simulated_operator import SimulatedOperator
from hsc.params import SystemParams
from hsc.sim.cell import SimulatedCell
from hsc.sim.config import SimRates
from hsc.sim.plant import PlantState
from hsc.system import DualArmSystem, paper_system
from hsc.teleop.arbiter import HandleArbiter
from hsc.teleop.geometry import sphere_clearances
from hsc.teleop.mapping import HandleMapping, HandlePose
from hsc.teleop.param_files import ParamFolder
from hsc.teleop.tuning import Tuning, TuningResult
from hsc.teleop.virtual_handle import VirtualHandle
from hsc.teleop.watchdog import Watchdog

__all__ = ["DEFAULT_WATCHDOG_TIMEOUT", "GHOST", "MAX_WATCHDOG_TIMEOUT", "Snapshot", "TeleopConfig", "TeleopSession"]

GHOST = "ghost"  # holder name of the simulated operator
DEFAULT_WATCHDOG_TIMEOUT = 0.25  # [s] longest accepted silence of the browser holding the handle
# [s] the longest one may ask for: arm A at its joint-rate limits for 2 s is already ~0.5 m of unattended
# motion, and a larger value would in effect switch the stall stop off
MAX_WATCHDOG_TIMEOUT = 2.0


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of a session.

    Args:
        condition: initial study condition ("SHR", ..., "T").
        params: gains and cost (default: the study's, :data:`hsc.trial.STUDY_PARAMS`).
        rates: loop rates (default 100 Hz control, 1 kHz master, 1 kHz physics).
        mapping: the virtual handle (:class:`~hsc.teleop.mapping.HandleMapping`).
        watchdog_timeout: longest silence of the holder [s] (default :data:`DEFAULT_WATCHDOG_TIMEOUT`,
            at least one control period, at most :data:`MAX_WATCHDOG_TIMEOUT`). A browser answers at
            its frame rate, so the heartbeat round trip is 17 ms at best (60 Hz) and 0.1-0.3 s with
            software WebGL (docs/teleop.md).
        stop_b_on_loss: also stop arm B while nobody drives (default: B stays autonomous).
        subject, seed: the simulated participant of the "ghost" option.
        history_seconds: length of the H / d_min plots [s].
    """

    condition: str = "SHR"
    params: SystemParams | None = None
    rates: SimRates = field(default_factory=SimRates)
    mapping: HandleMapping = field(default_factory=HandleMapping)
    watchdog_timeout: float | None = None
    stop_b_on_loss: bool = False
    subject: int = 0
    seed: int = 0
    history_seconds: float = 10.0

    def __post_init__(self) -> None:
        Condition.parse(self.condition)
        if self.watchdog_timeout is not None and not (
                isinstance(self.watchdog_timeout, int | float) and math.isfinite(self.watchdog_timeout)
                and 0 < self.watchdog_timeout <= MAX_WATCHDOG_TIMEOUT):
            raise InvalidParameter(f"watchdog_timeout must be a number in (0, {MAX_WATCHDOG_TIMEOUT:g}] [s], got "
                                   f"{self.watchdog_timeout!r}")
        if not (isinstance(self.history_seconds, int | float) and 0 < self.history_seconds <= 600):
            raise InvalidParameter(f"history_seconds must be in (0, 600] [s], got {self.history_seconds!r}")

    @property
    def timeout(self) -> float:
        """The watchdog timeout in force [s]: never shorter than one control period."""
        wanted = DEFAULT_WATCHDOG_TIMEOUT if self.watchdog_timeout is None else float(self.watchdog_timeout)
        return max(wanted, self.rates.control_dt)


@dataclass(frozen=True)
class Snapshot:
    """State after a tick, for display and tests (arrays are copies; world frame, SI units).

    ``u_m`` is the twist given to the controller, ``f_m`` the saturated cue it returned,
    ``f_applied`` the mean wrench actually rendered on the device over the period (zero without
    "spring"). ``device`` is the handle's pose in W, ``setpoint`` the hand's.
    """

    tick: int
    t: float  # [s] simulated
    wall: float  # [s] monotonic clock at the tick
    q_a: np.ndarray
    q_b: np.ndarray
    qdot_a: np.ndarray  # measured [rad/s]
    qdot_a_cmd: np.ndarray  # commanded [rad/s]
    qdot_b_cmd: np.ndarray
    T_world_tcp: np.ndarray
    T_world_cube: np.ndarray
    geom_xpos: np.ndarray  # (G, 3)
    geom_xmat: np.ndarray  # (G, 9)
    u_m: np.ndarray
    f_m: np.ndarray
    f_applied: np.ndarray
    device: HandlePose
    setpoint: HandlePose
    mode: str
    status: tuple[str, ...]
    locked_axes: np.ndarray
    H: float
    d_min: float
    feature: tuple[float, float, float, str]  # x, y [-], Z [m], status
    feature_desired: tuple[float, float]
    holder: str | None
    live: bool
    watchdog_trips: int
    condition: str
    gripper_closed: bool
    spring: bool
    ghost: bool
    ghost_phase: str | None
    message: str
    spheres_a: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # centres, radii, clearance
    spheres_b: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _system_with(system: DualArmSystem, params: SystemParams) -> DualArmSystem:
    """The same arms, environment and layout with other parameters (a new cost H)."""
    return DualArmSystem(system.arm_a, system.arm_b, system.environment, params, system.layout)


class TeleopSession:
    """Plant + controller + master device of one interactive session (module docstring)."""

    def __init__(self, config: TeleopConfig | None = None, system: DualArmSystem | None = None) -> None:
        from hsc.trial import STUDY_PARAMS  # local: hsc.trial is heavy and imports this package's deps

        self.config = config or TeleopConfig()
        params = self.config.params or (system.params if system is not None else STUDY_PARAMS)
        base = system if system is not None else paper_system(params)
        if base.layout is None or not {base.layout.grasp_object, base.layout.target_object} <= set(base.layout.objects):
            raise LayoutError("hsc teleop needs a layout with the objects of its [roles] (grasp and target)")
        self.rates = self.config.rates
        self.mapping = self.config.mapping
        self.tuning = Tuning(params)
        self.system = _system_with(base, params)
        self.cell = SimulatedCell(self.system, self.rates, self.tuning.profile)
        self.plant = self.cell.plant
        self.model: mujoco.MjModel = self.plant.model
        self._lock = threading.RLock()  # input state and pending changes
        self._plant_lock = threading.Lock()  # plant.data while it is stepped or copied
        self.arbiter = HandleArbiter()
        self.watchdog = Watchdog(self.config.timeout)
        self._condition = Condition.parse(self.config.condition)
        self._displacement = HandlePose.zero()
        self._gripper_closed = False
        self._spring = False
        self._ghost = False
        self._show_spheres = False
        self._pending_rebuild = False
        self._pending_reset = False
        self._message = "ready"
        self._grab_time = -math.inf  # [s] monotonic, for the cue fade-in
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

    # ------------------------------------------------------------------ input (any thread)
    @staticmethod
    def _now(now: float | None) -> float:
        return time.monotonic() if now is None else float(now)

    def grab(self, who: str, now: float | None = None) -> bool:
        """Take the handle (refused while someone else, or the ghost, holds it)."""
        with self._lock:
            was = self.arbiter.holder
            ok = self.arbiter.grab(who)
            if ok and was != who:
                self._displacement = HandlePose.zero()
                self.watchdog.arm(self._now(now))
                self._grab_time = self._now(now)
                self._message = f"{who} holds the handle"
            elif not ok:
                self._message = f"{who}: the handle is held by {self.arbiter.holder}"
            return ok

    def release(self, who: str) -> bool:
        """Let go (the stick recentres, u_m -> 0). Ignored unless ``who`` holds the handle."""
        with self._lock:
            if who == GHOST or not self.arbiter.release(who):
                return False
            self.watchdog.disarm()
            self._displacement = HandlePose.zero()
            self._message = f"{who} released the handle"
            return True

    def disconnect(self, who: str) -> None:
        """``who`` is gone (tab closed): release whatever it held."""
        if self.release(who):
            with self._lock:
                self._message = f"{who} disconnected; handle released, arms stopped"

    def update_handle(self, who: str, displacement: HandlePose, now: float | None = None) -> bool:
        """New gizmo displacement from its rest pose (world axes: [scene m], [rad]) from the holder.

        Returns False (ignored) if ``who`` does not hold the handle.

        Raises:
            InvalidConfiguration: non-finite or wrongly shaped input. The displacement is then
                set to zero and the watchdog is *not* fed, so a page sending garbage stops the arm.
        """
        with self._lock:
            if not self.arbiter.holds(who) or who == GHOST:
                return False
            try:
                p = np.array(displacement.position, dtype=float)
                r = np.array(displacement.rotation, dtype=float)
                if p.shape != (3,) or r.shape != (3,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
                    raise InvalidConfiguration(f"handle displacement must be 3 + 3 finite numbers, got "
                                               f"{displacement!r}")
            except (TypeError, ValueError, AttributeError) as exc:
                self.drop_input(who, f"bad handle input from {who}: {exc}")
                raise InvalidConfiguration(str(exc)) from exc
            self._displacement = HandlePose(p, r)
            self.watchdog.feed(self._now(now))
            return True

    def drop_input(self, who: str, reason: str) -> None:
        """Discard ``who``'s input (bad sample): the stick recentres, the watchdog is not fed."""
        with self._lock:
            if self.arbiter.holds(who):
                self._displacement = HandlePose.zero()
            self._message = reason

    def heartbeat(self, who: str, now: float | None = None) -> None:
        """A sign of life of ``who`` (its browser answered); feeds the watchdog if it holds the handle."""
        with self._lock:
            if self.arbiter.holds(who):
                self.watchdog.feed(self._now(now))

    def set_gripper(self, closed: bool) -> None:
        with self._lock:
            self._gripper_closed = bool(closed)

    def set_spring(self, on: bool) -> None:
        """With the spring the cue f_m acts on the device handle (and so on u_m)."""
        with self._lock:
            self._spring = bool(on)

    def set_show_spheres(self, on: bool) -> None:
        with self._lock:
            self._show_spheres = bool(on)

    def set_ghost(self, on: bool, who: str | None = None) -> bool:
        """Let the simulated operator drive, or stop it; returns whether the change was made.

        ``who`` is the tab asking (None: the program itself, e.g. ``hsc teleop --ghost``). A tab may
        switch the ghost on only while the handle is free or its own: otherwise ticking the ghost,
        unticking it and grabbing would take the handle from the tab holding it.
        """
        with self._lock:
            on = bool(on)
            if on == self._ghost:
                return True
            holder = self.arbiter.holder
            if on and who is not None and holder is not None and holder != who:
                self._message = f"{who}: ghost refused, the handle is held by {holder}"
                return False
            if on:
                old = self.arbiter.force_release()
                self.arbiter.grab(GHOST)
                self.watchdog.disarm()
                self._message = "ghost operator drives" + (f" (took the handle from {old})" if old else "")
            else:
                self.arbiter.release(GHOST)
                self._message = "ghost operator stopped"
            self._ghost = on
            self._pending_rebuild = True
            return True

    def set_condition(self, name: str) -> Condition:
        """Switch the study condition (InvalidParameter lists the valid names)."""
        cond = Condition.parse(name)
        with self._lock:
            if cond != self._condition:
                self._condition = cond
                self._pending_rebuild = True
                self._message = f"condition {cond.name}"
        return cond

    def request_reset(self) -> None:
        """Arms to home, objects to their layout poses, gripper open (at the next tick)."""
        with self._lock:
            self._pending_reset = True

    def apply_tuning(self, key: str, value: object) -> TuningResult:
        """Validated change of one parameter (hsc.teleop.tuning); in force from the next tick."""
        with self._lock:
            result = self.tuning.apply(key, value)
            if result.ok:
                self._pending_rebuild = True
            self._message = result.message
            return result

    def save_params(self, path: str | Path) -> Path:
        """Write the parameters in force to ``path`` (library use: anywhere it is told)."""
        with self._lock:
            out = self.tuning.save(path)
            self._message = f"saved {out.name}"
            return out

    def save_params_into(self, folder: ParamFolder, name: str) -> Path:
        """Write the parameters in force as ``name`` of ``folder`` (new files or the session's own only)."""
        with self._lock:
            out = folder.write(name, self.tuning.checked_toml())
            self._message = f"saved {out.name}"
            return out

    def load_params(self, path: str | Path) -> SystemParams:
        """Load a parameter file (InvalidParameter leaves everything as it was)."""
        with self._lock:
            params = self.tuning.load(path)
            self._pending_rebuild = True
            self._message = f"loaded {Path(path).name}"
            return params

    @property
    def condition(self) -> Condition:
        return self._condition

    @property
    def ghost(self) -> bool:
        return self._ghost

    @property
    def spring(self) -> bool:
        return self._spring

    @property
    def holder(self) -> str | None:
        return self.arbiter.holder

    @property
    def message(self) -> str:
        return self._message

    @property
    def profile(self) -> DeviceProfile:
        return self.tuning.profile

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
            message=message, spheres_a=spheres_a, spheres_b=spheres_b)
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
