"""``hsc run``: the controller on real (or stand-in) hardware through the one closed loop.

``hsc run --robot {sim,ros2} --device {sim,ros2,forcedimension,spacemouse} --condition SHR``
(the device backends of :data:`hsc.devices.backends.DEVICE_BACKENDS`, plus the simulated participant)
builds the system (``--layout``, ``--params``; default parameters: the study's,
the set "study", as every subcommand; hsc.param_sets), a :class:`hsc.SharedController`, two Robot
backends, a device backend and an object source, warms the compiled kernels up *before*
connecting, opens the backends and hands them to :class:`hsc.loop.ClosedLoop` on the monotonic
clock. With a ROS 2 backend it is one ROS 2 node named ``hsc`` that also publishes its state
(:mod:`hsc.ros2.status`).

Stopping: Ctrl-C (SIGINT) or SIGTERM ends the loop within one period; both arms are then sent
zero velocity and the device a zero wrench before the backends close (exit 0). A lost robot
(joint states older than ``--robot-timeout``) or a fault in a tick stops both arms, prints one
line ``hsc run: error: ...`` and exits 1. Backend options (topics, joint names, buttons) come
from ``--ros2-config FILE`` (TOML, docs/ros2.md).
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from typing import Any

import numpy as np

from hsc.devices import backends
from hsc.devices.backends import DeviceContext, build_backend
from hsc.devices.backends import keyword_options as _backend  # the backends' --ros2-config tables
from hsc.devices.options import device_options
from hsc.errors import HscError, InvalidParameter
from hsc.toml_io import read_toml

__all__ = ["ROBOTS", "camera_objects", "device_names", "run"]

ROBOTS = ("sim", "ros2")


def device_names() -> tuple[str, ...]:
    """The names ``--device`` takes: "sim" (the simulated participant, the simulated cell's own
    device) and every backend of :data:`hsc.devices.backends.DEVICE_BACKENDS`."""
    return ("sim", *backends.DEVICE_BACKENDS)


_SECTIONS = {"arm_a": "Ros2Robot", "arm_b": "Ros2Robot", "device": "Ros2Device", "objects": "Ros2Objects",
             "camera": "Ros2Camera", "scene_camera": "Ros2SceneCamera", "operator": "the operator's view"}


def load_ros2_config(path: str | None) -> dict[str, dict[str, Any]]:
    """The ``--ros2-config`` TOML: sections arm_a, arm_b, device, objects, each holding keyword
    arguments of the backend (e.g. ``state_topic``, ``joint_names``, ``clutch_button``)."""
    if path is None:
        return {}
    data = read_toml(path, "--ros2-config", InvalidParameter)
    unknown = [k for k in data if k not in _SECTIONS]
    if unknown or not all(isinstance(v, dict) for v in data.values()):
        raise InvalidParameter(f"--ros2-config {path}: sections must be tables among {', '.join(_SECTIONS)}; "
                               f"got {', '.join(unknown) or 'a non-table entry'}")
    return data


def run(args: Any) -> int:
    """The body of ``hsc run`` (the CLI parses ``args``). Ctrl-C while the backends are still
    connecting closes what is open (each robot is sent zero velocity) and exits 130."""
    try:
        return _run(args)
    except KeyboardInterrupt:
        print("hsc run: interrupted while connecting; the arms that were open were sent zero velocity",
              file=sys.stderr, flush=True)
        return 130


def _run(args: Any) -> int:
    from hsc.conditions import Condition
    from hsc.control.controller import SharedController
    from hsc.loop import ClosedLoop, LoopConfig
    from hsc.param_sets import resolve_params
    from hsc.sim.config import SimRates
    from hsc.system import paper_system

    cond = Condition.parse(args.condition)
    if args.device == "sim" and args.robot != "sim":
        raise InvalidParameter("--device sim (the simulated participant) needs --robot sim: it sees the scene "
                               "through the simulator; with --robot ros2 use --device ros2 and `hsc sim-device`")
    config = LoopConfig(control_hz=args.control_hz, device_timeout=args.device_timeout,
                        robot_timeout=args.robot_timeout)
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout >= 0):
        raise InvalidParameter(f"--connect-timeout must be a number >= 0 [s], got {args.connect_timeout!r}")
    if args.duration is not None and not args.duration > 0:
        raise InvalidParameter(f"--duration must be > 0 [s], got {args.duration!r}")
    ros_options = load_ros2_config(args.ros2_config)
    from hsc.realtime import check_priority, loop_settings
    from hsc.ros2.pacing import resolve_tick, run_pacer

    tick = resolve_tick(getattr(args, "tick", None), args.robot, args.device)  # docs/ros2.md, "Timing"
    rt_priority = check_priority(getattr(args, "rt_priority", 0))
    device_opts = {**ros_options.get("device", {}), **device_options(getattr(args, "device_option", None), args.device)}
    params, param_set = resolve_params(args.params)
    system = paper_system(params, layout=args.layout)
    rates = SimRates(control_hz=args.control_hz)
    backend = backends.DEVICE_BACKENDS.get(args.device)
    use_ros = args.robot == "ros2" or (backend is not None and backend.needs_ros)
    ros_args = list(getattr(args, "ros_args", None) or [])
    if ros_args and not use_ros:
        raise InvalidParameter("--ros-args needs a ROS 2 backend (--robot ros2 or --device ros2): no ROS 2 node runs")

    device: Any = None
    profile = system.params.device_profile()
    node: Any = None
    status: Any = None
    cell: Any = None
    after_tick: Any = None
    with contextlib.ExitStack() as stack:
        if use_ros:
            from hsc.ros2.node import RosNode
            from hsc.ros2.parameters import merge_parameters

            node = RosNode("hsc", ros_args=ros_args)
            stack.callback(node.shutdown)
            # the --ros2-config options are the node's parameters too; -p and --params-file win (docs/ros2.md)
            ros_options = merge_parameters(node.node, ros_options, tuple(_SECTIONS))
        arm_outputs = _command_outputs(system, args, ros_options, config.period)
        if backend is not None:  # built now (its profile sets the cue's limits), opened with the others
            device = build_backend(args.device, DeviceContext(profile, device_opts, args.connect_timeout, node))
            profile = device.profile
        R_world_master = operator_view(args, ros_options.get("operator", {}))
        controller = SharedController(system, cond, device=profile, control_period=config.period,
                                      R_world_master=R_world_master)
        if args.robot == "sim":
            from hsc.sim.cell import SimulatedCell

            participant = _participant(system, cond, controller, rates, args) if args.device == "sim" else None
            cell = SimulatedCell(system, rates, profile, participant, realtime=True)
            robot_a, robot_b, objects = cell.robot_a, cell.robot_b, cell.objects
            if getattr(args, "vision", "truth") != "truth":  # B's rendered camera (docs/perception.md)
                from hsc.perception.sim import SimVision

                mode, _, also_a = args.vision.partition("+")
                objects = SimVision(mode, perceive_a=also_a == "a").source(cell)
            if args.device == "sim":
                device = cell.device
                after_tick = cell.advance
            else:
                def after_tick(record: Any) -> None:
                    cell.hub.step()
        else:
            from hsc.devices.ros2_objects import Ros2Objects
            from hsc.devices.ros2_robot import Ros2Robot

            wait = {"open_timeout": args.connect_timeout}
            robot_a = _backend(Ros2Robot, "arm_a", {**wait, **arm_outputs["arm_a"], **ros_options.get("arm_a", {})},
                               system.arm_a, name="arm_a", node=node)
            robot_b = _backend(Ros2Robot, "arm_b", {**wait, "gripper_topic": None, **arm_outputs["arm_b"],
                                                    **ros_options.get("arm_b", {})},
                               system.arm_b, name="arm_b", node=node)
            if getattr(args, "objects", "topics") == "layout":
                from hsc.devices.fixed_objects import LayoutObjects

                if system.layout is None:
                    raise InvalidParameter("--objects layout needs a scene layout (--layout)")
                objects = LayoutObjects(system.layout, system.layout.grasp_object, system.layout.target_object)
            elif getattr(args, "vision", "truth") in ("tag", "blob", "tag+a"):
                objects = camera_objects(system, robot_b, node, wait, ros_options, args.vision)
            elif getattr(args, "vision", "truth") != "truth":
                raise InvalidParameter(f"--vision {args.vision} with --robot ros2: use tag, blob, tag+a (a real "
                                       "camera's images) or truth (points on /hsc/target_b)")
            else:
                objects = _backend(Ros2Objects, "objects", {**wait, **ros_options.get("objects", {})}, node=node)
        if node is not None:
            from hsc.ros2.status import StatusPublisher

            status = StatusPublisher(node, (system.arm_a.joint_names, system.arm_b.joint_names), device=device)

        from hsc.tank import EnergyTank

        # the simulated participant's device runs its own tank at 1 kHz; any other device's cue passes
        # through one at the control rate (docs/passivity.md)
        tank = None if (args.device == "sim" or getattr(args, "no_tank", False)) else EnergyTank()
        loop = ClosedLoop(controller, robot_a, robot_b, device, objects, config,
                          on_tick=status.publish if status is not None else None, tank=tank)
        loop.warm_up()  # compiled kernels loaded before anything is connected
        if cell is not None:
            # one tick and period of the simulated cell loads the plant's and the participant's compiled
            # code too; then the cell starts afresh, its samples stamped now
            cell.reset()
            if args.device == "sim":  # all simulated: one whole tick
                after_tick(loop.tick(time.monotonic()))
            else:  # a real device is not open yet: the plant's period only
                cell.hub.step()
            cell.reset()
            loop.reset()
        for backend in (robot_a, robot_b, device, objects):
            if hasattr(backend, "open"):
                backend.open()
                if hasattr(backend, "close"):
                    stack.callback(backend.close)
        if cell is not None:
            cell.reset()  # opening may have waited for a device: the cell's samples stamped now

        stop = threading.Event()
        previous = {sig: signal.signal(sig, lambda signum, frame: stop.set())
                    for sig in (signal.SIGINT, signal.SIGTERM)}
        stack.callback(lambda: [signal.signal(s, h) for s, h in previous.items()])
        outputs = ", ".join(f"{name} {robot.command_out}" + (f" (horizon {robot.trajectory.horizon:g} s)"
                                                              if robot.trajectory is not None else "")
                            for name, robot in (("A", robot_a), ("B", robot_b)) if hasattr(robot, "command_out"))
        print(f"hsc run: condition {cond.name}, parameters {param_set}, robot {args.robot}, device {args.device}, "
              + (f"commands to {outputs}, " if outputs else "") + f"{config.control_hz:g} Hz "
              f"(device timeout {config.device_timeout * 1e3:.0f} ms, robot timeout {config.robot_timeout * 1e3:.0f} "
              "ms); Ctrl-C stops both arms", flush=True)
        pacer = run_pacer(tick, node, config.period, robot_a, device)
        with loop_settings(rt_priority) as refused:  # the collector frozen; SCHED_FIFO where permitted
            for line in refused:
                print(f"hsc run: warning: {line}", file=sys.stderr, flush=True)
            report = loop.run_realtime(args.duration, stop, after_tick=after_tick, pacer=pacer)
        try:
            loop.safe_stop()
        except HscError as exc:
            print(f"hsc run: warning: stopping the arms: {exc}", file=sys.stderr, flush=True)
        late = f"{report.overruns} late" + (f", {report.resyncs} resyncs" if report.resyncs else "")
        if pacer is not None:
            late += f", {report.missed} past their period" + (f", {report.triggered} locked to the {tick}'s samples"
                                                              if tick != "timer" else "")
        if report.error is not None:
            reason = " ".join(report.reason.split())
            extra = [r for r in (getattr(b, "rejection", None) for b in (robot_a, robot_b, device, objects)) if r]
            print(f"hsc run: error: {reason}" + (f" (last dropped message: {extra[0]})" if extra else "")
                  + f"; after {report.ticks} ticks ({late})", file=sys.stderr, flush=True)
            return report.exit_code
        print(f"hsc run: stopped ({report.reason}) after {report.ticks} ticks ({late}, {loop.device_losses} ticks "
              "without the device); both arms sent zero velocity", flush=True)
        return 0


def operator_view(args: Any, options: dict[str, Any]) -> np.ndarray | None:
    """R_world_master (3, 3): the device's master frame M in world axes, as the operator sees the arms
    (docs/frames-and-units.md). From ``[operator] R_world_master`` (a rotation matrix) or ``view_yaw``
    [deg] in --ros2-config, or ``--view-yaw DEG``: M turned about the world's z by that angle (an operator
    facing the cell from the side); None (M = W) when none is given. The simulated participant
    (``--device sim``) has its own view, so it takes none."""
    from hsc.validation import finite_number, rotation_matrix

    unknown = sorted(set(options) - {"R_world_master", "view_yaw"})
    if unknown:
        raise InvalidParameter(f"--ros2-config [operator]: unknown key(s) {', '.join(unknown)}; valid: R_world_master, "
                               "view_yaw")
    yaw = options.get("view_yaw", getattr(args, "view_yaw", None))
    if "R_world_master" in options and yaw is not None:
        raise InvalidParameter("give the operator's view once: [operator] R_world_master or view_yaw (--view-yaw)")
    if "R_world_master" in options:
        R = rotation_matrix(options["R_world_master"], "[operator] R_world_master", InvalidParameter)
    elif yaw is not None:
        angle = math.radians(finite_number(yaw, "view yaw [deg]", InvalidParameter))
        c, s = math.cos(angle), math.sin(angle)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    else:
        return None
    if args.device == "sim":
        raise InvalidParameter("--device sim: the simulated participant's view comes from its population; the "
                               "operator's view (--view-yaw, [operator]) is for a real device")
    return R


def _command_outputs(system: Any, args: Any, ros_options: dict[str, Any], period: float) -> dict[str, dict[str, Any]]:
    """Each arm's command output (``--command-out``, ``--trajectory-horizon``, or its --ros2-config
    section's ``command_out``/``horizon``), as keyword options of its Ros2Robot. An arm driven by
    trajectories gets the controller's rate limits and period, and its joint speed limits capped
    where the trajectories' braking tail still stops within the horizon (hsc.control.command_horizon):
    the controller is built afterwards, on these limits."""
    from hsc.control.command_horizon import HorizonTrajectory
    from hsc.control.limits import arm_rate_limits
    from hsc.devices.ros2_robot import COMMAND_OUTS

    outputs: dict[str, dict[str, Any]] = {"arm_a": {}, "arm_b": {}}
    for section, which, arm in (("arm_a", "a", system.arm_a), ("arm_b", "b", system.arm_b)):
        options = ros_options.get(section, {})
        # trajectories by default on real (ROS 2) arms: they stop by themselves when hsc does (docs/ros2.md)
        default = getattr(args, "command_out", None) or ("trajectory" if args.robot == "ros2" else "velocity")
        mode = options.get("command_out", default)
        if mode not in COMMAND_OUTS:
            raise InvalidParameter(f"[{section}] command_out must be one of {', '.join(COMMAND_OUTS)}, got {mode!r}")
        if mode == "velocity":
            continue
        if args.robot != "ros2":
            raise InvalidParameter("--command-out trajectory needs --robot ros2 (a joint_trajectory_controller); the "
                                   "simulated cell takes velocities")
        horizon = options.get("horizon", getattr(args, "trajectory_horizon", 0.1))
        acc, jerk = arm_rate_limits(arm, system.params.control, which)
        caps = HorizonTrajectory(acc, jerk, arm.qdot_max, period, horizon).speed_caps()
        arm.qdot_max = np.minimum(arm.qdot_max, caps)
        outputs[section] = {"command_out": "trajectory", "horizon": horizon, "rate_limits": (acc, jerk),
                            "period": period}
    return outputs


def camera_objects(system: Any, robot_b: Any, node: Any, wait: dict[str, Any], ros_options: dict[str, Any],
                   vision: str = "tag") -> Any:
    """B's camera over ROS 2 (hsc.devices.ros2_camera) for ``--vision tag``, ``blob`` or ``tag+a``.

    B's detector: ``tag`` (and ``tag+a``) the layout's tag on B's target unless the [camera] section
    of --ros2-config gives tag_id, tag_size [m], point_in_tag [m] and family; ``blob`` the
    colour-blob detector with the simulated parallelepiped's apparent area and green unless [camera]
    gives blob_area [m^2], hsv_low and hsv_high. A calibration file there (``calibration =
    "camera.yaml"``) wins over the camera_info topic; ``hand_eye_xyz``/``hand_eye_rpy`` give
    T_flange_camera (default: the URDF's). ``tag+a``: arm A's object from the cube's tag seen by the
    layout's fixed ``[camera.scene]`` (hsc.devices.ros2_scene_camera; options in [scene_camera]);
    otherwise from /hsc/object_a (hsc.devices.ros2_objects)."""
    from hsc.devices.ros2_camera import Ros2Camera
    from hsc.devices.ros2_objects import Ros2Objects
    from hsc.perception.calibration import load_camera_info, pose_from_xyz_rpy
    from hsc.perception.detectors import BlobDetector, TagDetector
    from hsc.perception.handeye import CameraMount
    from hsc.perception.sim import BLOB_AREA, scene_tag_detector

    options = dict(ros_options.get("camera", {}))
    tag_keys = ("tag_id", "tag_size", "point_in_tag", "family")
    blob_keys = ("blob_area", "hsv_low", "hsv_high")
    wrong = [k for k in (tag_keys if vision == "blob" else blob_keys) if k in options]
    if wrong:
        raise InvalidParameter(f"--ros2-config [camera] {', '.join(wrong)} do not apply to --vision {vision}")
    detector: Any
    if vision == "blob":
        colours = {k: options.pop(k) for k in ("hsv_low", "hsv_high") if k in options}
        detector = BlobDetector(options.pop("blob_area", BLOB_AREA), **colours)
    elif any(k in options for k in tag_keys):
        missing = [k for k in ("tag_id", "tag_size") if k not in options]
        if missing:
            raise InvalidParameter(f"--ros2-config [camera] needs {' and '.join(missing)} with a tag of its own")
        detector = TagDetector(options.pop("tag_id"), options.pop("tag_size"), options.pop("point_in_tag", (0, 0, 0)),
                               family=options.pop("family", "apriltag_36h11"))
    else:
        detector = scene_tag_detector(system.layout)
    calibration = load_camera_info(options.pop("calibration")) if "calibration" in options else None
    T_flange_camera = None
    if "hand_eye_xyz" in options or "hand_eye_rpy" in options:
        T_flange_camera = pose_from_xyz_rpy(options.pop("hand_eye_xyz", [0, 0, 0]),
                                            options.pop("hand_eye_rpy", [0, 0, 0]), "hand-eye")
    mount = CameraMount(system.arm_b, T_flange_camera)
    inner: Any
    if vision == "tag+a":
        inner = _scene_camera(system, node, wait, dict(ros_options.get("scene_camera", {})))
    else:
        inner = _backend(Ros2Objects, "objects", {**wait, "target_topic": None, **ros_options.get("objects", {})},
                         node=node)

    def camera_pose() -> Any:
        return mount.camera_pose(robot_b.read().position)

    return _backend(Ros2Camera, "camera", {**wait, **options}, detector, inner, node=node, calibration=calibration,
                    camera_pose=camera_pose)


def _scene_camera(system: Any, node: Any, wait: dict[str, Any], options: dict[str, Any]) -> Any:
    """A's object from the cube's tag seen by the layout's [camera.scene] (its pose); a
    ``calibration`` file in [scene_camera] wins over its camera_info topic."""
    from hsc.devices.ros2_scene_camera import Ros2SceneCamera
    from hsc.perception.calibration import load_camera_info
    from hsc.perception.sim import SCENE_CAMERA, scene_tag_detector
    from hsc.sim.scene_cameras import scene_cameras

    if system.layout is None:
        raise InvalidParameter("--vision tag+a needs a scene layout with a [camera.scene] (--layout)")
    cam = scene_cameras(system.layout.raw).get(SCENE_CAMERA)
    if cam is None:
        raise InvalidParameter(f"--vision tag+a needs a [camera.{SCENE_CAMERA}] in the layout (its pose)")
    calibration = load_camera_info(options.pop("calibration")) if "calibration" in options else None
    return _backend(Ros2SceneCamera, "scene_camera", {**wait, **options}, scene_tag_detector(system.layout, "grasp"),
                    cam.T_world_camera, node=node, calibration=calibration)


def _participant(system: Any, cond: Any, controller: Any, rates: Any, args: Any) -> Any:
    from hsc.trial import make_participant

    return make_participant(system, cond, args.subject, args.seed, rates, controller.device)
