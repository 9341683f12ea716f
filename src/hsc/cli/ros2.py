"""``hsc run``, ``hsc sim-robot`` and ``hsc sim-device``: robots and devices driven by the shared
controller, and the ROS 2 stand-ins (docs/ros2.md)."""

from __future__ import annotations

import argparse

from hsc.cli.common import PARAMS_HELP
from hsc.param_sets import resolve_params
from hsc.system import paper_system

EXAMPLES: dict[str, tuple[str, ...]] = {
    "run": ("hsc run --robot sim --device sim --condition SHR --duration 30",
            "hsc run --robot ros2 --device forcedimension --condition SHR"),
    "sim-robot": ("hsc sim-robot --duration 60",),
    "sim-device": ("hsc sim-device --condition SHR --duration 60",),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc run``, ``hsc sim-robot``, ``hsc sim-device`` (docs/ros2.md)."""
    from hsc.ros2.run import ROBOTS, device_names

    run = sub.add_parser("run", help="drive robots and a haptic device (ROS 2, Force Dimension, SpaceMouse or "
                         "simulated) with the shared controller (docs/ros2.md)")
    run.add_argument("--robot", choices=ROBOTS, default="sim", help="the arms: the MuJoCo plant or ROS 2 topics")
    run.add_argument("--device", choices=device_names(), default="sim", help="the haptic master (sim: the simulated "
                     "participant, needs --robot sim)")
    run.add_argument("--condition", default="SHR", help="SHR, SH, SR, S, THR, TH, TR or T (default SHR)")
    run.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
    run.add_argument("--params", metavar="SET|FILE", help=PARAMS_HELP)
    run.add_argument("--ros2-config", help="TOML of backend options: [arm_a], [arm_b], [device], [objects] "
                     "(topics, joint names, buttons; docs/ros2.md)")
    run.add_argument("--device-option", action="append", default=[], metavar="KEY=VALUE",
                     help="an option of the --device backend, as a key of --ros2-config [device] (which it "
                     "overrides); VALUE is TOML or text: device_index=0, clutch_button=1, profile=sigma.7, "
                     "R_M_device=[[1,0,0],[0,1,0],[0,0,1]] (repeatable; docs/devices.md)")
    run.add_argument("--vision", choices=("truth", "tag", "blob", "tag+a"), default="truth",
                     help="B's target: a point (truth, default: /hsc/target_b or the plant) or B's camera with the "
                     "AprilTag or colour-blob detector (tag, blob; ROS 2: /arm_b/camera/image_raw + camera_info); "
                     "tag+a: A's cube too, from its tag seen by the layout's scene camera (/scene_camera/...)")
    run.add_argument("--objects", choices=("topics", "layout"), default="topics",
                     help="with --robot ros2: where A's object and B's target come from: PointStamped topics (a "
                     "live system, default) or the layout's fixed positions (a fixed cell, no grasp sensor)")
    run.add_argument("--no-tank", action="store_true",
                     help="render the cue without the energy tank (default: a real device's cue passes through "
                     "the tank at the control rate, docs/passivity.md; the simulated participant's device has its own)")
    run.add_argument("--control-hz", type=float, default=100.0, help="control rate [Hz] (default 100)")
    run.add_argument("--tick", choices=("device", "robot", "timer"), default=None,
                     help="what starts a tick over ROS 2: a new twist of the device (default with --device ros2), a "
                     "new joint state of arm A (default otherwise with --robot ros2) or the timer (docs/ros2.md, "
                     "Timing)")
    run.add_argument("--rt-priority", type=int, default=0, metavar="N",
                     help="run the loop at SCHED_FIFO priority N (1-99) where the system permits it (default 0: "
                     "normal scheduling; docs/ros2.md, Timing)")
    run.add_argument("--view-yaw", type=float, default=None, metavar="DEG",
                     help="the operator's view: the device's axes turned this much about the world's z (default 0: "
                     "device x, y, z = world x, y, z); [operator] R_world_master in --ros2-config gives any rotation")
    run.add_argument("--command-out", choices=("velocity", "trajectory"), default=None,
                     help="with --robot ros2: what the arms are sent: short trajectories ending at rest to a "
                     "joint_trajectory_controller (the default: the arm stops by itself within the horizon if hsc "
                     "dies) or joint velocities to a forward velocity controller (which keeps the last one); "
                     "[arm_a]/[arm_b] command_out in --ros2-config wins (docs/ros2.md)")
    run.add_argument("--trajectory-horizon", type=float, default=0.1,
                     help="with --command-out trajectory: the last point's time ahead [s], at most 0.2 (default 0.1)")
    run.add_argument("--device-timeout", type=float, default=0.05,
                     help="device samples older than this [s] zero the twist, the cue and arm A (default 0.05)")
    run.add_argument("--robot-timeout", type=float, default=0.05,
                     help="joint states older than this [s] stop both arms and end the run (default 0.05)")
    run.add_argument("--connect-timeout", type=float, default=10.0,
                     help="how long to wait for each ROS 2 stream (joint states, twist, points) at start [s] "
                     "(default 10; a --ros2-config open_timeout wins)")
    run.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    run.add_argument("--subject", type=int, default=0, help="simulated participant of --device sim (default 0)")
    run.add_argument("--seed", type=int, default=0, help="population seed of --device sim (default 0)")
    run.set_defaults(func=run_robots)
    for name, helptext in (("sim-robot", "serve the MuJoCo plant behind ros2_control-style ROS 2 topics"),
                           ("sim-device", "a stand-in haptic device node held by the simulated participant")):
        p = sub.add_parser(name, help=helptext + " (docs/ros2.md)")
        p.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
        p.add_argument("--params", metavar="SET|FILE", help=PARAMS_HELP)
        p.add_argument("--control-hz", type=float, default=100.0, help="period rate [Hz] (default 100)")
        p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
        if name == "sim-robot":
            p.add_argument("--exit-on-success", action="store_true", help="exit once the cube is lifted")
            p.add_argument("--command-timeout", type=float, default=None,
                           help="stop an arm after this many seconds without a command (default: hold the last "
                           "command, as a forward controller does)")
            p.add_argument("--camera-hz", type=float, default=0.0,
                           help="publish B's rendered camera image at this rate [Hz] (default 0: no images)")
            p.add_argument("--camera-size", default="320x240", help="camera image size WxH [px] (default 320x240)")
            p.add_argument("--scene-camera-hz", type=float, default=0.0,
                           help="publish the layout's [camera.scene] on /scene_camera/... at this rate [Hz] "
                           "(default 0: none)")
            p.set_defaults(func=run_sim_robot)
        else:
            p.add_argument("--condition", default="SHR", help="the condition the participant is told (default SHR)")
            p.add_argument("--subject", type=int, default=0, help="simulated participant number (default 0)")
            p.add_argument("--seed", type=int, default=0, help="population seed (default 0)")
            p.set_defaults(func=run_sim_device)


def run_robots(args: argparse.Namespace) -> int:
    from hsc.ros2.run import run

    return run(args)


def _sim_system(args: argparse.Namespace) -> tuple[object, object]:
    from hsc.sim.config import SimRates

    params, param_set = resolve_params(args.params)
    print(f"hsc {args.command}: parameters {param_set}", flush=True)
    return paper_system(params, layout=args.layout), SimRates(control_hz=args.control_hz)


def run_sim_robot(args: argparse.Namespace) -> int:
    from hsc.ros2.sim_robot import main as sim_robot

    system, rates = _sim_system(args)
    size = _camera_size(args.camera_size)
    return sim_robot(system, rates, duration=args.duration, exit_on_success=args.exit_on_success,  # type: ignore[arg-type]
                     command_timeout=args.command_timeout, camera_hz=args.camera_hz, camera_size=size,
                     scene_camera_hz=args.scene_camera_hz)


def _camera_size(text: str) -> tuple[int, int]:
    """``WxH`` [px] -> (W, H)."""
    from hsc.errors import InvalidParameter

    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InvalidParameter(f"--camera-size must be WIDTHxHEIGHT in pixels, got {text!r}") from None
    if not (16 <= width <= 1920 and 16 <= height <= 1080):
        raise InvalidParameter(f"--camera-size must be within 16x16 and 1920x1080 px, got {text!r}")
    return width, height


def run_sim_device(args: argparse.Namespace) -> int:
    from hsc.conditions import Condition
    from hsc.ros2.standin_device import main as sim_device

    Condition.parse(args.condition)
    system, rates = _sim_system(args)
    return sim_device(system, args.condition, args.subject, args.seed, rates, duration=args.duration)  # type: ignore[arg-type]
