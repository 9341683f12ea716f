"""One trial of the user study (paper sec. IV-A): a simulated operator grasps the cube in the MuJoCo scene.

Loop (docs/human-model.md, "The trial loop"), ``rates = SimRates()`` by default. The tick is the
one closed loop of :mod:`hsc.loop` on a :class:`hsc.sim.cell.SimulatedCell` (the same code that
drives real robots); the trial adds the participant, the metrics and the monitor:

    every control tick (control_hz, paper: 100 Hz), time t_k:
      ClosedLoop.tick(t_k): plant arms, master and objects read (ground truth: cube centre,
        parallelepiped centre, cube held); u_m = device twist (zero while the operator clutches);
        Command = SharedController.step(observation, u_m)                       eqs 7-17;
        wrench, axis locks (none while clutched), joint velocities and gripper written
      passivity monitors: V = KE_master + PE_device + H (eq 18) and, at the master port,
        V_port = KE_master + PE_device + E_tank                                   eq 20
      stop if the cube is grasped and lifted (success) or t_k >= timeout
      SimulatedCell.advance: operator perceives (delayed) and plans (phase, wanted handle twist,
        clutch); master_ticks x (master_hz): f_h = hand wrench; device.step(f_m or 0, f_h)  eq 2;
        plant.step(qdot_a, qdot_b, gripper command)                             (physics_hz inside)
      log row k

Row k of :attr:`TrialResult.series` holds the state at t_k and the inputs held over [t_k, t_k+1).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hsc._version import __version__
from hsc.conditions import ALL_CONDITIONS, Condition
from hsc.control.controller import SharedController
from hsc.devices.base import ObjectSource
from hsc.devices.profiles import DeviceProfile
from hsc.errors import HscError, InvalidParameter, LayoutError
from hsc.layout import check_trial_layout
from hsc.loop import ClosedLoop, LoopConfig, TickLog
from hsc.operator.population import POPULATIONS, crosstalk_axes, population_skill, view_angle
from hsc.operator.simulated_operator import SimulatedOperator
from hsc.operator.subject import SubjectProfile, sample_subject
from hsc.param_sets import DEFAULT_SET, load_parameter_set, parameter_set_label
from hsc.params import SystemParams
from hsc.passivity import PassivityMonitor, master_port_energy
from hsc.sim.cell import SimulatedCell
from hsc.sim.config import SimRates
from hsc.sim.plant import Plant
from hsc.system import DualArmSystem, paper_system, system_from_layout
from hsc.validation import positive_number

__all__ = ["FIRST_MOTION_THRESHOLD", "LIFT_SUCCESS_HEIGHT", "METRIC_KEYS", "STUDY_PARAMS", "TrialResult",
           "make_participant", "novice_trial", "paper_trial", "param_hash", "run_trial", "study_position"]

# [rad/s] the task clock starts at the first tick with |qdot_a| (2-norm, commanded) above this: above the
# ~0.02 rad/s that hand tremor alone causes, below the ~0.3 rad/s of a deliberate motion
FIRST_MOTION_THRESHOLD = 0.05
LIFT_SUCCESS_HEIGHT = 0.05  # [m] cube bottom above the belt top, in both fingers (PlantState.cube_grasped_and_lifted)
PASSIVITY_TOLERANCE = 0.05  # [J] energy surplus accepted by the monitor (discretisation, servo lag)

# The study's parameters: the shipped set "study" (hsc/data/params/study.toml, whose comments give the
# reasons: a steeper, weaker collision barrier, gains 1.0, orbit_distance 0.1 m; docs/parameters.md,
# "Parameter sets"), the default of every subcommand.
STUDY_PARAMS = load_parameter_set(DEFAULT_SET)

# the trial's own columns beside the loop's (hsc.loop.TickLog): f_m is the wrench the device rendered
# (mean over the period, zero while clutched, faded in after a release, through the tank), f_h the hand's;
# the cue's energy tank (hsc.tank) per tick: cue_work [J] of the period, level, cumulative credit from the
# master's damping and cue work withheld [J], the period's smallest scale [-]
_TRIAL_COLUMNS = {"f_m": "float", "f_h": "float", "speed_b": "float", "phase": "str", "gripper_closed": "bool",
                  "clutch": "bool", "collisions": "int", "cue_work": "float", "tank_energy": "float",
                  "tank_dissipated": "float", "tank_withheld": "float", "tank_scale": "float"}
_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)

METRIC_KEYS = ("success", "reason", "completion_time", "completion_time_arm", "first_command",
               "first_motion", "population", "collisions", "path_length", "min_distance", "peak_force",
               "mean_force", "mean_speed_b", "passive_port", "passive_with_h", "passivity_violation_time",
               "passivity_surplus", "port_surplus", "tank_energy",
               "tank_dissipated", "tank_drawn", "tank_withheld", "tank_spilled", "tank_scaled_samples", "condition",
               "subject", "seed", "version", "param_set", "param_hash", "duration", "wall_time")


@dataclass(frozen=True)
class TrialResult:
    """Outcome of :func:`run_trial`.

    ``metrics`` (keys :data:`METRIC_KEYS`): success (bool), reason (str: "lifted", "timeout in phase
    X after T s" or "plant failure ..."), completion_time [s] first motion of A to the lift (None
    unless success), collisions (distinct MuJoCo A-B contact events), path_length [m] of A's TCP,
    min_distance [m] smallest A-B sphere distance (``margins["collision_ab"]``), peak_force and
    mean_force [N] of the translational |f_m| sent to the device, mean_speed_b [m/s] B's camera,
    passive_port (bool: eq 20 held at the master port, the device plus the cue's tank, within the
    monitor's tolerance), passive_with_h (bool: the same with the storage of eq 18, H included),
    passivity_violation_time [s] (first violation of the latter, None without one), passivity_surplus
    [J] (largest surplus of eq 20 with the storage of eq 18, H included), port_surplus [J] (eq 20 at
    the master port: device energy plus the cue's tank, hsc.tank), the tank's totals tank_energy, tank_dissipated,
    tank_drawn, tank_withheld, tank_spilled [J] and tank_scaled_samples, condition, subject, seed, version (hsc),
    param_set (the parameters' name: a shipped set, a file's path, or "custom"; hsc.param_sets),
    param_hash (16 hex), duration [s] simulated, wall_time [s].

    ``series``: arrays with one row per control tick (see the module docstring), keys t, q_a,
    q_b, u_m (twist given to the controller, W), f_cmd (wrench the loop wrote to the device),
    f_m (wrench the device rendered, mean over the period, zero while clutched), f_h (human
    wrench, mean over the period), qdot_a_cmd, qdot_b_cmd (joint velocities sent [rad/s]), H,
    H_<term>, d_min, speed_b, mode, status (ControlStatus bits), device_lost, phase,
    gripper_closed, clutch, collisions (cumulative).
    """

    metrics: dict[str, Any]
    series: dict[str, np.ndarray]
    profile: SubjectProfile
    phase_times: dict[str, float] = field(default_factory=dict)  # [s] when the operator first entered each phase
    phase_log: tuple[tuple[float, str], ...] = ()  # [s] every phase change (retries start over at APPROACH)
    first_motion: float | None = None  # [s] start of the task clock (FIRST_MOTION_THRESHOLD)
    joint_names: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())  # arms A and B, in q order
    control_period: float | None = None  # [s]

    def file_metadata(self) -> dict[str, Any]:
        """The trial's identity for its files' headers (hsc.series_schema.trial_metadata)."""
        from hsc.series_schema import trial_metadata

        return trial_metadata(self.metrics, *self.joint_names, control_period=self.control_period)


def param_hash(params: SystemParams, system: DualArmSystem, rates: SimRates) -> str:
    """First 16 hex digits of sha256(params TOML + layout (JSON of the raw layout) + rates)."""
    layout = json.dumps(system.layout.raw if system.layout is not None else None, sort_keys=True, default=str)
    text = "\n".join([params.to_toml(), layout, repr(rates)])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _cube_size(system: DualArmSystem) -> float:
    """Smallest edge [m] of the layout's cube (0.05 m in the paper scene)."""
    objects = system.layout.objects if system.layout is not None else {}
    cube = objects.get(system.layout.grasp_object) if system.layout is not None else None
    return float(np.min(cube.size)) if cube is not None else 0.05


def _line_of_sight(system: DualArmSystem, p_cube: np.ndarray) -> np.ndarray:
    """The operator stands behind arm A: the view axis is the horizontal direction from A's base to
    the cube (docs/human-model.md, "Perception")."""
    axis = np.array(p_cube, dtype=float) - system.arm_a.T_world_base[:3, 3]
    axis[2] = 0.0
    return axis


def study_position(subject: int, condition: str) -> int:
    """Place 1..8 of ``condition`` in subject ``subject``'s order (the study's Williams square)."""
    from hsc.study.design import condition_order  # late: hsc.study imports the trial

    return condition_order(subject).index(condition) + 1


def make_participant(system: DualArmSystem, condition: Condition, subject: int, seed: int, rates: SimRates,
                     profile: DeviceProfile, cube_position: np.ndarray | None = None, *, population: str = "expert",
                     position: int | None = None) -> SimulatedOperator:
    """The simulated participant of a trial (and of ``hsc teleop``'s ghost, ``hsc run --device sim``,
    ``hsc sim-device``): subject ``subject`` of population ``seed``, noise seeded with (seed, subject,
    condition index), looking along the line from arm A's base to the cube at ``cube_position``
    [m, W] (default: the layout's cube). ``population`` (hsc.operator.population: expert, novice, paper) sets
    its skill at study ``position`` (1..8; default the condition's place in the subject's Williams
    order); a novice's interface map uses the master frame it believes in (the true one turned
    toward its line of sight by the part of the view angle it does not compensate)."""
    if cube_position is None:
        if system.layout is None or system.layout.grasp_object not in system.layout.objects:
            raise LayoutError("the simulated participant needs a layout with the object A grasps ([roles] grasp)")
        cube_position = system.layout.objects[system.layout.grasp_object].position
    line_of_sight = _line_of_sight(system, cube_position)
    if position is None:
        position = 1 if population == "expert" else study_position(subject, condition.name)
    skill = population_skill(population, subject, position)
    extra: dict[str, Any] = {}
    if not skill.is_expert:
        # the controller's master frame is the world's (R_world_master = identity, docs/human-model.md)
        missed = (1.0 - skill.view_compensation) * view_angle(line_of_sight)  # [rad] about world z
        c, s = math.cos(missed), math.sin(missed)
        extra = {"R_world_master": np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
                 "crosstalk": crosstalk_axes(skill, seed, subject),
                 "movement_pause": abs(missed) / skill.mental_rotation_rate}
    return SimulatedOperator(sample_subject(subject, seed), condition, device=profile, control_dt=rates.control_dt,
                             noise_seed=(int(seed), int(subject), 1 + ALL_CONDITIONS.index(condition)),
                             object_size=_cube_size(system), line_of_sight=line_of_sight, skill=skill, **extra)


def run_trial(condition: str | Condition, subject: int = 0, seed: int = 0, *, system: DualArmSystem | None = None,
              params: SystemParams | None = None, rates: SimRates | None = None, timeout: float = 120.0,
              frame_callback: Callable[[Plant, float], None] | None = None,
              objects: Callable[[SimulatedCell], ObjectSource] | None = None, population: str = "expert",
              position: int | None = None, param_set: str | None = None) -> TrialResult:
    """Run one trial of ``condition`` for virtual subject ``subject`` of population ``seed``.

    Args:
        condition: a paper name ("SHR", "T", ...) or a Condition.
        subject, seed: the participant is ``sample_subject(subject, seed)``; the operator's tremor
            and motor noise are seeded with (seed, subject, condition index), so repeated calls give
            identical results (except wall_time).
        system: the scene (default ``paper_system(params or STUDY_PARAMS)``); with ``params`` too,
            the system is rebuilt from its layout with these parameters.
        params: SystemParams (gains, cost, device); default the system's, or :data:`STUDY_PARAMS`
            when no system is given either.
        rates: loop rates (default SimRates(): 100 Hz control, 1 kHz master, physics at its default rate).
        timeout: simulated time limit [s]; reaching it ends the trial as a failure.
        frame_callback: called as ``frame_callback(plant, t)`` at every control tick (video).
        population: "expert" (default, the original participant), "novice" or "paper" (4 experts
            of every 15 subjects), hsc.operator.population; position: the trial's place 1..8 in the study
            (default: the condition's place in the subject's order), which sets a novice's learning.
        param_set: the parameters' label for metrics.json (e.g. the ``--params`` file's path);
            default the name of the shipped set they equal, else "custom" (hsc.param_sets).
    """
    wall_start = time.perf_counter()
    cond = Condition.parse(condition) if isinstance(condition, str) else condition
    if not isinstance(cond, Condition):
        raise InvalidParameter(f"condition must be a name or a Condition, got {condition!r}")
    if population not in POPULATIONS:
        raise InvalidParameter(f"unknown population {population!r}; valid: {', '.join(POPULATIONS)}")
    positive_number(timeout, "timeout", unit="s")
    if system is None:
        system = paper_system(params or STUDY_PARAMS)
    elif params is not None and params != system.params:
        if system.layout is None:
            raise InvalidParameter("system has no layout; cannot rebuild it with new params")
        system = system_from_layout(system.layout, params)
    if system.layout is not None:
        check_trial_layout(system.layout, system.arm_a.dof, system.arm_b.dof)
    params = system.params
    rates = rates or SimRates()
    profile = sample_subject(subject, seed)

    controller = SharedController(system, cond, control_period=rates.control_dt)
    probe = Plant(system, rates)
    if probe.state().T_world_parallelepiped is None:
        raise LayoutError("run_trial needs the layout's objects of [roles]: grasp (A's object) and target (B's)")
    operator = make_participant(system, cond, subject, seed, rates, controller.device,
                                probe.state().T_world_cube[:3, 3], population=population, position=position)
    cell = SimulatedCell(system, rates, controller.device, operator, plant=probe)
    # objects: the plant's ground truth, or another source built on the cell (e.g. B's camera,
    # hsc.perception.sim.SimVision.source); a source with summary() adds "perception_<key>" metrics
    source = cell.objects if objects is None else objects(cell)
    loop = ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, source,
                      LoopConfig(control_hz=rates.control_hz))
    monitor = PassivityMonitor(tolerance=PASSIVITY_TOLERANCE)  # eq 20 with the storage of eq 18 (H included)
    port = PassivityMonitor(tolerance=PASSIVITY_TOLERANCE)  # eq 20 at the master port (device + cue's tank)
    device = cell.master
    controller.reset()
    log = TickLog(system.cost.names, _TRIAL_COLUMNS)

    first_motion: float | None = None
    first_command: float | None = None  # [s] first tick the operator commands a handle motion
    success, reason = False, ""
    path_length, min_distance = 0.0, math.inf
    state = cell.state
    p_tcp_prev = system.arm_a.tool_pose(state.q_a)[:3, 3]
    p_cam_prev = cell.plant.camera_pose()[:3, 3]
    while True:
        state = cell.state
        t = state.t
        record = loop.tick(t)
        command = record.command
        assert command.cost is not None and command.T_world_tool_a is not None and command.T_world_tool_b is not None
        # TCP and camera from the tick's kinematics (the plant's sites agree to ~1e-15, Plant checks)
        T_tcp = command.T_world_tool_a
        p_cam = command.T_world_tool_b[:3, 3]
        step = T_tcp[:3, 3] - p_tcp_prev
        path_length += math.sqrt(float(step.dot(step)))  # ndarray.dot: @ without the ufunc dispatch
        moved = p_cam - p_cam_prev
        speed_b = math.sqrt(float(moved.dot(moved))) / rates.control_dt if len(log) else 0.0
        p_tcp_prev, p_cam_prev = T_tcp[:3, 3], p_cam
        min_distance = min(min_distance, command.cost.margins["collision_ab"])
        if first_motion is None and math.sqrt(float(command.qdot_a.dot(command.qdot_a))) > FIRST_MOTION_THRESHOLD:
            first_motion = t
        kinetic, potential = device.kinetic_energy(), device.potential_energy()
        monitor.update(t, kinetic + potential + command.cost.value)
        port.update(t, master_port_energy(kinetic, potential, operator.tank.energy))
        if frame_callback is not None:
            frame_callback(cell.plant, t)

        done = False
        if state.cube_grasped_and_lifted(LIFT_SUCCESS_HEIGHT):
            success, reason, done = True, "lifted", True
        elif t >= timeout - 1e-9:
            reason, done = f"timeout in phase {operator.phase.value} after {timeout:g} s", True
        if done:
            tank = operator.tank
            log.add(record, f_m=_ZERO6, f_h=_ZERO6, speed_b=speed_b, phase=operator.phase.value,
                    gripper_closed=operator.gripper_closed, clutch=operator.clutched,
                    collisions=state.ab_contact_events, cue_work=0.0, tank_energy=tank.energy,
                    tank_dissipated=tank.dissipated, tank_withheld=tank.withheld, tank_scale=1.0)
            break

        failure: HscError | None = None
        try:
            # participant perceives and plans, locks, master ticks (hand, cue faded in after a clutch
            # release, eq 2, one compiled call), then the plant's period
            cell.advance(record)
        except HscError as exc:
            failure = exc
        if first_command is None and operator.wanted_handle_twist.any():
            first_command = t
        held = cell.device.last_drive
        assert held is not None
        monitor.add_work(held.human_work)
        port.add_work(held.human_work)
        log.add(record, f_m=held.f_m_mean, f_h=held.f_h_mean, speed_b=speed_b, phase=operator.phase.value,
                gripper_closed=operator.gripper_closed, clutch=operator.clutched, collisions=state.ab_contact_events,
                cue_work=held.cue_work, tank_energy=held.tank_energy, tank_dissipated=held.tank_dissipated,
                tank_withheld=held.tank_withheld, tank_scale=held.tank_scale)
        if failure is not None:
            reason = f"plant failure in phase {operator.phase.value}: {failure}"
            break
    state = cell.state

    series = log.arrays()
    force = np.linalg.norm(series["f_m"][:, :3], axis=1)
    completion = completion_arm = None
    if success:  # the task clock: from the operator's first commanded motion (both clocks are kept)
        completion = float(state.t - (first_command if first_command is not None else 0.0))
        completion_arm = float(state.t - (first_motion if first_motion is not None else 0.0))
    metrics: dict[str, Any] = {
        "success": success,
        "reason": reason,
        "completion_time": completion,
        "completion_time_arm": completion_arm,
        "first_command": first_command,
        "first_motion": first_motion,
        "population": population,
        "collisions": int(state.ab_contact_events),
        "path_length": path_length,
        "min_distance": float(min_distance),
        "peak_force": float(force.max()) if force.size else 0.0,
        "mean_force": float(force.mean()) if force.size else 0.0,
        "mean_speed_b": float(series["speed_b"].mean()) if series["speed_b"].size else 0.0,
        # eq 20 as booleans, times and numbers [J] (docs/passivity.md, "Two energy balances")
        "passive_port": not port.violated,
        "passive_with_h": not monitor.violated,
        "passivity_violation_time": monitor.summary()["violation_time"] if monitor.violated else None,
        # eq 20 as numbers [J]: largest surplus of the storage of eq 18 (H included: contacts, B and the
        # primary tasks change it outside the master port) and at the master port with the cue's tank
        "passivity_surplus": monitor.summary()["max_surplus"],
        "port_surplus": port.summary()["max_surplus"],
        **{key: float(value) for key, value in operator.tank.summary().items()},
        "condition": cond.name,
        "subject": int(subject),
        "seed": int(seed),
        "version": __version__,
        "param_set": param_set if param_set is not None else parameter_set_label(params),
        "param_hash": param_hash(params, system, rates),
        "duration": float(state.t),
        "wall_time": time.perf_counter() - wall_start,
    }
    summary = getattr(source, "summary", None)
    if callable(summary):
        metrics.update({f"perception_{key}": (float(value) if math.isfinite(value) else None)
                        for key, value in summary().items()})
        metrics["wall_time"] = time.perf_counter() - wall_start
    return TrialResult(metrics, series, profile, dict(operator.phase_times), tuple(operator.phase_log), first_motion,
                       (system.arm_a.joint_names, system.arm_b.joint_names), rates.control_dt)


# the study's trial functions of the populations (hsc.operator.population.POPULATION_TRIAL_FN names them)
def novice_trial(condition: Any, **kwargs: Any) -> TrialResult:
    """:func:`run_trial` with the novice population (the study's trial function for
    ``hsc study --population novice``)."""
    return run_trial(condition, population="novice", **kwargs)


def paper_trial(condition: Any, **kwargs: Any) -> TrialResult:
    """:func:`run_trial` with the paper's mix (4 experts of 15, the others novices)."""
    return run_trial(condition, population="paper", **kwargs)
