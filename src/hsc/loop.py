"""The one closed loop of hsc: robots and haptic device in, :class:`SharedController` in the
middle, velocity commands and the cue out. ``run_trial``, ``hsc teleop`` and ``hsc run`` all
drive their hardware (simulated or real) through :meth:`ClosedLoop.tick`.

One tick at time ``now`` (seconds on the loop's clock: simulated time in a simulation,
``time.monotonic()`` on hardware)::

    joints_a, joints_b = robot_a.read(), robot_b.read()
      older than robot_timeout -> both arms stopped, device wrench zeroed, RobotLost raised
    sample = device.read()
      older than device_timeout -> u_m = 0, cue = 0, arm A stopped (dead man); arm B goes on
    objects = objects.read()
    u_m = 0 while the clutch is held, else sample.twist
    command = controller.step(Observation(q_a, q_b, objects...), u_m)             eqs 7-17
    wrench = command.master_force (0 while clutched or stale), through the energy tank if one is given
    robot_a.write_velocity(qdot_a); robot_b.write_velocity(qdot_b)
    device.set_axis_locks(command.locked_axes, none while clutched)
    device.write_wrench(wrench)
    robot_a.write_gripper(button)

Any exception inside a tick sends zero velocity to both arms and a zero wrench before it
propagates (:meth:`ClosedLoop.safe_stop`). :meth:`ClosedLoop.warm_up` runs the controller once on
the arms' home configuration before anything is connected, so the compiled kernels are loaded
and the first real tick meets its deadline. :meth:`ClosedLoop.run_realtime` ticks on a fixed
grid of the monotonic clock and counts overruns; given a :class:`Pacer` it leaves the wait between
ticks to it instead (over ROS 2: a tick triggered by the newest samples, the messages taken in
the loop's own thread between ticks, hsc.ros2.pacing and docs/ros2.md, "Timing").

``tank``: an :class:`hsc.tank.EnergyTank` run once per tick on the written cue with the sample's
twist (for devices whose driver has no energy tank of its own: a ROS 2 device, a Force Dimension
device); the simulated participant's device runs its own tank at 1 kHz, so ``run_trial`` passes
none. The guarantee at the loop rate is on the sampled port energy (docs/passivity.md).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hsc.control.controller import Command, Observation, SharedController
from hsc.devices.base import DeviceSample, HapticDevice, JointSample, ObjectSample, ObjectSource, Robot
from hsc.errors import DeviceLost, InvalidParameter
from hsc.tank import EnergyTank
from hsc.validation import require_positive

__all__ = ["ClosedLoop", "LoopConfig", "LoopReport", "Pacer", "RobotLost", "TickLog", "TickRecord"]

_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)
_NO_LOCKS = np.zeros(6, dtype=bool)
_NO_LOCKS.setflags(write=False)
_IDENTITY3 = np.eye(3)  # the warm-up's object orientation


class RobotLost(DeviceLost):
    """A robot's joint states are older than the loop's timeout: the loop stopped both arms."""


@dataclass(frozen=True)
class LoopConfig:
    """Rates and safety timeouts of the loop.

    ``control_hz``: controller rate (the paper's 100 Hz). ``device_timeout`` [s]: a master sample
    older than this counts as lost (zero twist, zero cue, arm A stopped) until fresh samples come.
    ``robot_timeout`` [s]: joint states older than this stop both arms and end the loop.
    ``stop_b_without_device``: also stop arm B while the master is lost (default: B stays
    autonomous, as its task does not need the operator).
    """

    control_hz: float = 100.0
    device_timeout: float = 0.05
    robot_timeout: float = 0.05
    stop_b_without_device: bool = False

    def __post_init__(self) -> None:
        require_positive("LoopConfig", "control_hz", self.control_hz)
        require_positive("LoopConfig", "device_timeout", self.device_timeout)
        require_positive("LoopConfig", "robot_timeout", self.robot_timeout)

    @property
    def period(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_hz


@dataclass(frozen=True)
class TickRecord:
    """What one tick read, decided and sent (world/master frames as in docs/frames-and-units.md).

    ``u_m`` is the twist given to the controller (zero when the device is lost or clutched);
    ``qdot_a``/``qdot_b`` [rad/s] and ``wrench`` [N, N m, master frame] what was sent.
    """

    tick: int
    t: float  # [s] loop clock
    joints_a: JointSample
    joints_b: JointSample
    device: DeviceSample
    objects: ObjectSample
    u_m: np.ndarray
    command: Command
    qdot_a: np.ndarray
    qdot_b: np.ndarray
    wrench: np.ndarray
    device_lost: bool
    compute_time: float = 0.0  # [s] wall time of the tick


@dataclass
class LoopReport:
    """Outcome of :meth:`ClosedLoop.run_realtime`."""

    ticks: int = 0
    overruns: int = 0  # ticks that started more than one period late
    resyncs: int = 0  # times the schedule restarted after falling MAX_BEHIND periods behind
    max_compute_time: float = 0.0  # [s]
    reason: str = ""
    error: BaseException | None = None
    lateness: list[float] = field(default_factory=list)  # [s] start time minus scheduled time, per tick
    missed: int = 0  # paced runs: ticks whose commands went out after their period had ended
    triggered: int = 0  # paced runs: ticks started by a new sample (the others by the pacer's timer)

    @property
    def exit_code(self) -> int:
        """0 for a requested stop, 1 when the loop ended on an error (a lost robot, a fault)."""
        return 0 if self.error is None else 1


MAX_BEHIND = 5  # [periods] of lateness after which run_realtime restarts its grid from now


class Pacer(Protocol):
    """What a paced :meth:`ClosedLoop.run_realtime` waits with between ticks (hsc.ros2.pacing).

    ``wait(slot, stop_event)`` blocks until the next tick is due, ``slot`` being its time on the
    grid of the period (the loop's clock), and returns the slot the tick takes: ``slot`` itself for
    a tick on the timer, or the arrival time of the sample that triggered it (the grid then
    follows the samples). It returns early, at any time, once ``stop_event`` is set.
    ``triggered`` says whether the last wait ended on a sample; ``close()`` ends the pacing.
    """

    triggered: bool

    def wait(self, slot: float, stop_event: threading.Event) -> float: ...

    def close(self) -> None: ...


class ClosedLoop:
    """``ClosedLoop(controller, robot_a, robot_b, device, objects, config=LoopConfig())``.

    The backends implement the protocols of :mod:`hsc.devices.base`; joint vectors are in the
    order of the controller's arm models. ``on_tick(record)`` is called after every tick.
    """

    def __init__(self, controller: SharedController, robot_a: Robot, robot_b: Robot, device: HapticDevice,
                 objects: ObjectSource, config: LoopConfig | None = None,
                 on_tick: Callable[[TickRecord], Any] | None = None, tank: EnergyTank | None = None) -> None:
        self.controller = controller
        self.robot_a, self.robot_b, self.device, self.objects = robot_a, robot_b, device, objects
        self.config = config or LoopConfig()
        if not isinstance(self.config, LoopConfig):
            raise InvalidParameter(f"config must be a LoopConfig, got {config!r}")
        period = getattr(controller, "control_period", self.config.period)
        if abs(period - self.config.period) > 1e-9 * self.config.period:
            # the controller's joint-rate limits and stiffness bound are computed for its own period
            raise InvalidParameter(f"the controller runs at {1.0 / period:g} Hz but LoopConfig.control_hz is "
                                   f"{self.config.control_hz:g} Hz; give both the same rate")
        self.on_tick = on_tick
        if tank is not None and not isinstance(tank, EnergyTank):
            raise InvalidParameter(f"tank must be an hsc.tank.EnergyTank or None, got {tank!r}")
        self.tank = tank
        self.ticks = 0
        self.device_losses = 0  # ticks with a lost master
        self.last: TickRecord | None = None
        system = controller.system
        self._zero_a = np.zeros(system.arm_a.dof)
        self._zero_b = np.zeros(system.arm_b.dof)

    # ------------------------------------------------------------------ set-up and safety
    def warm_up(self) -> None:
        """One controller step on the home configuration (or the joint-range centre), then a reset,
        so every compiled kernel is loaded before the hardware is connected."""
        system = self.controller.system
        try:
            q_a, q_b = system.configuration("home")
        except Exception:  # a layout without a home: the centre of the joint ranges
            q_a = system.arm_a.mid_configuration()
            q_b = system.arm_b.mid_configuration()
        T_tool = system.arm_a.tool_pose(q_a)
        target = (system.arm_b.tool_pose(q_b) @ np.array([0.0, 0.0, 0.5, 1.0]))[:3]  # ahead of B's camera
        twist = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.01])
        # the object far (far phase), near (near phase) and at the gripper (hold), so that every
        # mode's kernels run; twice each, so the rate limiters' second-tick paths run too
        for offset in (0.5, 0.05, 0.0005):
            obj = T_tool[:3, 3] + offset * T_tool[:3, 2]
            for u_m in (np.zeros(6), twist):
                self.controller.step(Observation(q_a, q_b, obj, target, object_held=offset < 0.001,
                                                 object_a_rotation=_IDENTITY3), u_m)
            self.controller.reset()

    def reset(self) -> None:
        """Start afresh: the controller's phase and rate-limit state, the tank's level."""
        self.controller.reset()
        if self.tank is not None:
            self.tank.reset()

    def safe_stop(self) -> None:
        """Zero velocity to both arms and zero wrench to the device; every call is tried even if
        another one fails (the first failure is re-raised at the end)."""
        first: BaseException | None = None
        for action in (self.robot_a.stop, self.robot_b.stop, lambda: self.device.write_wrench(np.zeros(6))):
            try:
                action()
            except BaseException as exc:  # keep stopping the others
                first = first or exc
        if first is not None:
            raise first

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> TickRecord:
        """One control period at loop time ``now`` [s] (module docstring)."""
        start = time.perf_counter()
        try:
            record = self._tick(float(now))
        except BaseException:
            self.safe_stop()
            raise
        record = _with_time(record, time.perf_counter() - start)
        self.last = record
        self.ticks += 1
        if self.on_tick is not None:
            self.on_tick(record)
        return record

    def _tick(self, now: float) -> TickRecord:
        cfg = self.config
        joints_a = self.robot_a.read()
        joints_b = self.robot_b.read()
        for robot, label in ((self.robot_a, "A"), (self.robot_b, "B")):
            age = robot.sample_age(now)
            if not age <= cfg.robot_timeout:  # also catches NaN; tick() stops both arms
                raise RobotLost(f"arm {label} ({robot.name}): joint states are {_ms(age)} old "
                                f"(timeout {_ms(cfg.robot_timeout)}); both arms stopped")
        sample = self.device.read()
        lost = not self.device.sample_age(now) <= cfg.device_timeout
        objects = self.objects.read()
        live = not (lost or sample.clutch)
        u_m = sample.twist if live else _ZERO6
        observation = Observation(joints_a.position, joints_b.position, objects.object_a, objects.target_b,
                                  objects.feature_b, objects.object_held,  # type: ignore[arg-type]
                                  objects.object_a_rotation)
        command = self.controller.step(observation, u_m)
        wrench = command.master_force if live else _ZERO6
        if self.tank is not None:
            # the cue's work on the port is booked at the sample's twist; with no live sample nothing is drawn
            wrench = self.tank.render(wrench, sample.twist if live else _ZERO6, cfg.period)
        qdot_a = self._zero_a if lost else command.qdot_a
        qdot_b = self._zero_b if (lost and cfg.stop_b_without_device) else command.qdot_b
        # the arms' commands first: over ROS 2 each write is a publish (0.1-0.3 ms here), and the
        # arms' are the ones whose period and delay count (docs/ros2.md, "Timing")
        self.robot_a.write_velocity(qdot_a)
        self.robot_b.write_velocity(qdot_b)
        self.device.set_axis_locks(_NO_LOCKS if (lost or sample.clutch) else command.locked_axes)
        self.device.write_wrench(wrench)
        self.robot_a.write_gripper(sample.gripper)
        if lost:
            self.device_losses += 1
        return TickRecord(self.ticks, now, joints_a, joints_b, sample, objects, u_m, command, qdot_a, qdot_b, wrench,
                          lost)

    # ------------------------------------------------------------------ real time
    def run_realtime(self, duration: float | None = None, stop_event: threading.Event | None = None,
                     after_tick: Callable[[TickRecord], Any] | None = None,
                     clock: Callable[[], float] = time.monotonic, pacer: Pacer | None = None) -> LoopReport:
        """Tick every control period on a fixed grid of ``clock`` until ``duration`` [s] has passed,
        ``stop_event`` is set, or a tick raises. ``after_tick(record)`` runs after each tick (a
        simulated cell advances its plant there). Exceptions other than KeyboardInterrupt are caught
        into the report (the arms are already stopped); KeyboardInterrupt stops the arms and
        propagates. With a ``pacer`` (:class:`Pacer`, on ``clock``) the waits between ticks are
        its own; it is closed when the run ends."""
        if pacer is not None:
            try:
                return self._run_paced(duration, stop_event or threading.Event(), after_tick, clock, pacer)
            finally:
                pacer.close()
        T = self.config.period
        report = LoopReport()
        stop_event = stop_event or threading.Event()
        t0 = next_t = clock()
        try:
            while not stop_event.is_set():
                now = clock()
                if duration is not None and now - t0 >= duration:
                    report.reason = f"ran {duration:g} s"
                    break
                late = now - next_t
                report.lateness.append(late)
                if late > T:
                    report.overruns += 1
                if late > MAX_BEHIND * T:
                    report.resyncs += 1
                    next_t = now
                record = self.tick(now)
                if after_tick is not None:
                    try:
                        after_tick(record)
                    except BaseException:
                        self.safe_stop()
                        raise
                report.max_compute_time = max(report.max_compute_time, record.compute_time)
                report.ticks += 1
                next_t += T
                delay = next_t - clock()
                if delay > 0:
                    stop_event.wait(delay)
            else:
                report.reason = "stop requested"
        except KeyboardInterrupt:
            self.safe_stop()
            raise
        except Exception as exc:
            report.error = exc
            report.reason = str(exc) or type(exc).__name__
        return report


    def _run_paced(self, duration: float | None, stop_event: threading.Event,
                   after_tick: Callable[[TickRecord], Any] | None, clock: Callable[[], float],
                   pacer: Pacer) -> LoopReport:
        """run_realtime with a pacer: the same ticks, reports and stops; the pacer decides when."""
        T = self.config.period
        report = LoopReport()
        t0 = slot = pacer.wait(clock(), stop_event)  # what came before the start is taken first
        try:
            while not stop_event.is_set():
                now = clock()
                if duration is not None and now - t0 >= duration:
                    report.reason = f"ran {duration:g} s"
                    break
                late = now - slot
                report.lateness.append(late)
                if late > T:
                    report.overruns += 1
                if late > MAX_BEHIND * T:
                    report.resyncs += 1
                    slot = now
                record = self.tick(now)
                if after_tick is not None:
                    try:
                        after_tick(record)
                    except BaseException:
                        self.safe_stop()
                        raise
                report.max_compute_time = max(report.max_compute_time, record.compute_time)
                report.ticks += 1
                if now + record.compute_time > slot + T:
                    report.missed += 1
                slot = pacer.wait(slot + T, stop_event)
                report.triggered += bool(pacer.triggered)
            else:
                report.reason = "stop requested"
        except KeyboardInterrupt:
            self.safe_stop()
            raise
        except Exception as exc:
            report.error = exc
            report.reason = str(exc) or type(exc).__name__
        return report


def _with_time(record: TickRecord, seconds: float) -> TickRecord:
    object.__setattr__(record, "compute_time", seconds)  # set once, right after construction
    return record


def _ms(seconds: float) -> str:
    return "never received" if math.isinf(seconds) else f"{seconds * 1e3:.0f} ms"


class TickLog:
    """Per-tick columns of a run (lists, turned into arrays by :meth:`arrays`).

    Columns from the record: t [s], q_a, q_b [rad], u_m (twist given to the controller, master
    frame), f_cmd (wrench written to the device), qdot_a_cmd, qdot_b_cmd [rad/s] (sent), H [J],
    H_<term>, d_min [m], mode, status (ControlStatus bits), device_lost. A run adds its own
    columns with :meth:`add` (``extra``) and declares their kind in ``kinds``.
    """

    BASE = ("t", "q_a", "q_b", "u_m", "f_cmd", "qdot_a_cmd", "qdot_b_cmd", "H", "d_min", "mode", "status",
            "device_lost")

    def __init__(self, term_names: tuple[str, ...], extra: dict[str, str] | None = None) -> None:
        self.kinds: dict[str, str] = {"mode": "str", "status": "int", "device_lost": "bool"}
        self.kinds.update(extra or {})
        self.rows: dict[str, list[Any]] = {k: [] for k in (*self.BASE, *(extra or {}))}
        self._terms = [(f"H_{name}", name) for name in term_names]
        self._widths = {"u_m": 6, "f_cmd": 6}
        for key, _ in self._terms:
            self.rows[key] = []
        # the columns' append methods, looked up once (add runs every tick)
        self._base_appends = tuple(self.rows[key].append for key in self.BASE)
        self._term_appends = tuple((self.rows[key].append, name) for key, name in self._terms)

    def add(self, record: TickRecord, **extra: Any) -> None:
        command = record.command
        cost = command.cost
        assert cost is not None
        t, q_a, q_b, u_m, f_cmd, qdot_a, qdot_b, H, d_min, mode, status, device_lost = self._base_appends
        t(record.t)
        q_a(record.joints_a.position)
        q_b(record.joints_b.position)
        u_m(record.u_m)
        f_cmd(record.wrench)
        qdot_a(record.qdot_a)
        qdot_b(record.qdot_b)
        H(cost.value)
        d_min(cost.margins.get("collision_ab", math.inf))  # inf: no h_C term
        mode(command.mode.value)
        status(int(command.status))
        device_lost(record.device_lost)
        terms = cost.terms
        for append, name in self._term_appends:
            append(terms[name])
        rows = self.rows
        for key, value in extra.items():
            rows[key].append(value)

    def __len__(self) -> int:
        return len(self.rows["t"])

    def arrays(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for key, values in self.rows.items():
            kind = self.kinds.get(key, "float")
            dtype: Any = {"str": str, "bool": bool, "int": int}.get(kind, float)
            out[key] = np.array(values, dtype=dtype)
            if not values and key in self._widths:
                out[key] = out[key].reshape(0, self._widths[key])
        return out
