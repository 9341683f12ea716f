"""Command line: ``hsc cost`` (breakdown of H), ``hsc spheres``, ``hsc trial``, ``hsc study``, ``hsc analyze``,
``hsc teleop``, ``hsc run``, ``hsc sim-robot`` and ``hsc sim-device``."""

from __future__ import annotations

import argparse
import json
import re
import sqlite3
import sys
from collections.abc import Sequence

import numpy as np

from hsc.errors import HscError
from hsc.outputs import check_out_folder
from hsc.param_sets import DEFAULT_SET, parameter_set_names, resolve_params
from hsc.params import SystemParams
from hsc.population import POPULATION_TRIAL_FN, POPULATIONS
from hsc.system import DualArmSystem, paper_system

# every subcommand's --params: a shipped set's name or a TOML file (hsc.param_sets, docs/parameters.md)
_PARAMS_HELP = (f"parameter set ({', '.join(parameter_set_names())}) or parameter TOML file; "
                f"default: the set {DEFAULT_SET}")


def _floats(text: str) -> np.ndarray:
    try:
        return np.array([float(v) for v in text.replace(",", " ").split()])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from exc


def _cmd_cost(args: argparse.Namespace) -> int:
    params, param_set = resolve_params(args.params)
    system = paper_system(params=params, layout=args.layout)
    q_a, q_b = system.configuration(args.config)
    if args.q_a is not None:
        q_a = system.arm_a.check_q(args.q_a, "--q-a")
    if args.q_b is not None:
        q_b = system.arm_b.check_q(args.q_b, "--q-b")
    e = system.cost.evaluate_q(q_a, q_b)
    if args.json:
        print(json.dumps({
            "configuration": args.config, "param_set": param_set, "q_a": q_a.tolist(), "q_b": q_b.tolist(),
            "H": e.value,
            "terms": e.terms, "margins": e.margins, "violated": e.violated,
            "grad_a": e.grad_a.tolist(), "grad_b": e.grad_b.tolist(),
        }, indent=2))
        return 0
    print(f"scene {system.layout.name if system.layout else '?'}, configuration {args.config!r}, "
          f"parameters {param_set}")
    print(f"  q_a [rad] = {np.array2string(q_a, precision=4)}")
    print(f"  q_b [rad] = {np.array2string(q_b, precision=4)}")
    print(f"  {'term':18s} {'value [J]':>12s} {'margin':>10s}  violated")
    for name, value in e.terms.items():
        print(f"  {name:18s} {value:12.6g} {e.margins[name]:10.4g}  {'YES' if e.violated[name] else 'no'}")
    print(f"  {'H':18s} {e.value:12.6g}")
    print(f"  |dH/dq_a| = {np.linalg.norm(e.grad_a):.4g}   |dH/dq_b| = {np.linalg.norm(e.grad_b):.4g}")
    print("  margins: joint limits as a fraction of the range, singularity as w, others in metres")
    return 0


def _cmd_spheres(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hsc.sphere_report import draw, sphere_report

    report = sphere_report(args.urdf, args.tool, args.resolution)
    stem = Path(args.out) if args.out else Path(Path(args.urdf).stem + "_spheres.toml")
    report.model.save(stem)
    picture = stem.with_suffix(".png")
    draw(report, picture)
    print("\n".join(report.lines()))
    print(f"wrote {stem} and {picture}")
    return 0


def _layout_system(layout: str, params: SystemParams | None) -> DualArmSystem:
    """The cell of ``--layout`` with ``params`` (default: the study's), checked for a trial."""
    from hsc.layout import check_trial_layout
    from hsc.trial import STUDY_PARAMS

    system = paper_system(params or STUDY_PARAMS, layout=layout)
    assert system.layout is not None
    check_trial_layout(system.layout, system.arm_a.dof, system.arm_b.dof)
    return system


def _cmd_layout_init(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hsc.layout_init import ArmChoice, write_cell

    if (args.arm_b is None) != (args.tool_b is None):
        print("hsc layout init: error: --arm-b and --tool-b go together", file=sys.stderr)
        return 2
    arm_b = ArmChoice(Path(args.arm_b), args.tool_b) if args.arm_b else None
    out = write_cell(ArmChoice(Path(args.arm_a), args.tool_a), Path(args.out), arm_b)
    print(f"wrote {out} (bases, home and objects placed; edit it, then: hsc trial --layout {out})")
    return 0


def _cmd_trial(args: argparse.Namespace) -> int:
    import math
    import shutil
    import tempfile
    from pathlib import Path

    from hsc.conditions import Condition
    from hsc.trial import run_trial
    from hsc.trial_io import (
        MCAP_FOLDER,
        METRICS_FILE,
        PLOT_FILE,
        SERIES_FILE,
        VIDEO_FILE,
        VideoRecorder,
        plot_trial,
        write_metrics,
        write_series,
    )

    # everything that can be refused is checked before any folder is made
    Condition.parse(args.condition)
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        print(f"hsc trial: error: --timeout must be a finite number of seconds > 0, got {args.timeout}",
              file=sys.stderr)
        return 2
    if args.perceive_a and args.vision == "truth":
        print("hsc trial: error: --perceive-a needs --vision ideal, tag or blob", file=sys.stderr)
        return 2
    params, param_set = resolve_params(args.params)
    system = _layout_system(args.layout, params) if args.layout else None  # a bad cell is refused here
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"hsc trial: error: --out {out} exists and is not a folder", file=sys.stderr)
        return 2
    try:  # the outputs go to a temporary folder beside --out, renamed into place once complete
        out.absolute().parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".incomplete", dir=out.absolute().parent))
    except OSError as exc:
        print(f"hsc trial: error: cannot write into {out.absolute().parent}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    try:
        recorder = None
        if args.video:
            recorder = VideoRecorder()
            if not recorder.available:
                print(f"hsc: no video: {recorder.reason}", file=sys.stderr)
                recorder = None
        objects = None
        if args.vision != "truth":  # B's camera in the loop (docs/perception.md)
            from hsc.devices.sim_camera import CameraTiming
            from hsc.perception.sim import SimVision

            objects = SimVision(args.vision, CameraTiming(args.camera_hz, args.camera_latency),
                                perceive_a=args.perceive_a).source
        result = run_trial(args.condition, subject=args.subject, seed=args.seed, system=system,
                           params=None if system is not None else params,
                           timeout=args.timeout, frame_callback=recorder, objects=objects,
                           population=args.population, param_set=param_set)
        write_series(result.series, work, result.file_metadata())
        m = result.metrics
        plot_trial(result.series, work / PLOT_FILE,
                   title=f"{m['condition']}  subject {m['subject']}  seed {m['seed']}")
        written = [METRICS_FILE, SERIES_FILE, PLOT_FILE]
        if recorder is not None and recorder.save(work / VIDEO_FILE) is not None:
            written.append(VIDEO_FILE)
        if args.mcap:
            from hsc.mcap_log import write_mcap

            write_mcap(result.series, work / MCAP_FOLDER, result.file_metadata())
            written.append(MCAP_FOLDER)
        write_metrics(m, work)  # last: its presence marks a complete output folder
        old = None
        if out.exists():  # a used folder: set aside, replaced whole, then removed
            old = out.absolute().parent / f".{out.name}.replaced-{work.name}"
            out.rename(old)
        work.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as exc:
        shutil.rmtree(work, ignore_errors=True)
        print(f"hsc trial: error: cannot write the outputs to {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    print(f"trial {m['condition']} subject {m['subject']} seed {m['seed']}, parameters {m['param_set']}: "
          f"{'SUCCESS' if m['success'] else 'FAILED (' + str(m['reason']) + ')'}")
    for key in ("completion_time", "collisions", "path_length", "min_distance", "peak_force", "mean_force",
                "mean_speed_b", "passive_port", "passive_with_h", "passivity_surplus", "port_surplus",
                "tank_withheld", "duration", "wall_time", *sorted(k for k in m if k.startswith("perception_"))):
        value = m.get(key)
        print(f"  {key:17s} {value:.4g}" if isinstance(value, float) else f"  {key:17s} {value}")
    print(f"  wrote {', '.join(written)} to {out}")
    return 0 if m["success"] else 1  # a failed or timed-out trial is a failure for scripts too


def _vision_trial_fn(vision: str, population: str) -> str | None:
    """The study's trial function for B's vision and the population (None: ground truth)."""
    if vision == "truth":
        return None
    from hsc.perception.study import trial_function

    return trial_function(vision, population)


def _cmd_study(args: argparse.Namespace) -> int:
    if args.study_command == "import":
        return _cmd_study_import(args)
    if args.study_command == "questionnaire":
        return _cmd_study_questionnaire(args)
    from hsc.study.runner import StudyInterrupted, run_study

    missing = [flag for flag, value in (("--subjects", args.subjects), ("--out", args.out)) if value is None]
    if missing:
        print(f"hsc study: error: {' and '.join(missing)} required (or use `hsc study import DIR CSV`)",
              file=sys.stderr)
        return 2
    if args.trial_fn and args.population != "expert":
        print("hsc study: error: --population and --trial-fn exclude each other", file=sys.stderr)
        return 2
    check_out_folder(args.out)
    params, param_set = resolve_params(args.params)
    print(f"hsc study: parameters {param_set}")
    try:
        summary = run_study(args.out, args.subjects, seed=args.seed, params=params, practice=args.practice,
                            executor=args.executor, workers=args.workers, address=args.address,
                            trial_fn=args.trial_fn or _vision_trial_fn(args.vision, args.population)
                            or POPULATION_TRIAL_FN[args.population],
                            timeout=args.timeout, layout=args.layout,
                            seed_scheme=args.seed_scheme, progress=not args.no_progress,
                            max_trials=args.max_trials)
    except StudyInterrupted as exc:
        print(f"hsc study: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("hsc study: interrupted; the finished trials are stored, run the same command again to resume",
              file=sys.stderr)
        return 130
    cleaned = {k: v for k, v in summary.recovered.items() if v}
    if cleaned:
        print(f"recovered the folder after an interruption: {cleaned}")
    print(f"study {summary.folder}: {summary.done}/{summary.total} trials done ({summary.ran} run now, "
          f"{summary.already_done} done before), {summary.failed} failed; {summary.wall_time:.1f} s with "
          f"{summary.workers} {summary.executor} worker{'s' if summary.workers != 1 else ''}")
    for line in summary.failures[:20]:
        print(f"  failed: {line}")
    if not summary.complete:
        print("  run the same command again to retry the trials that are not done")
        return 1
    print(f"  next: hsc analyze {summary.folder}")
    return 0


def _cmd_study_questionnaire(args: argparse.Namespace) -> int:
    from hsc.study.questionnaire import import_questionnaire

    summary = import_questionnaire(args.dir, args.csv)
    print(f"stored the questionnaire of {summary.subjects} subjects ({summary.rows} rows) in {summary.folder}")
    return 0


def _cmd_study_import(args: argparse.Namespace) -> int:
    from hsc.study.importer import import_csv

    check_out_folder(args.dir, "study folder")
    summary = import_csv(args.dir, args.csv, rating_range=tuple(args.rating_range))
    print(f"imported {summary.trials} trials and {summary.ratings} ratings into {summary.folder}"
          + (f" (new subjects: {', '.join(summary.new_subjects)})" if summary.new_subjects else ""))
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from hsc.study.report import analyze_folder

    if args.out is not None:
        check_out_folder(args.out)
    written = analyze_folder(args.dir, args.out, failed_time=args.failed_time)
    for kind, path in written.items():
        print(f"  {kind:6s} {path}")
    return 0


def _cmd_compile(args: argparse.Namespace) -> int:
    from hsc.precompile import compile_all

    for part, seconds in compile_all().items():
        print(f"  compiled the {part} kernels in {seconds:.1f} s")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from hsc.study.export import export_study

    if args.out is not None:
        check_out_folder(args.out)
    written = export_study(args.dir, args.out, fmt=args.format, ticks=args.ticks, include_practice=args.practice)
    for kind, path in written.items():
        print(f"  {kind:6s} {path}")
    return 0


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 1 to 65535, got {port}")
    return port


def _cmd_teleop(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from hsc.conditions import Condition
    from hsc.params import require_positive
    from hsc.sim.config import SimRates
    from hsc.teleop.access import LOOPBACK_HOSTS
    from hsc.teleop.session import TeleopConfig, TeleopSession

    Condition.parse(args.condition)  # a bad name fails before anything is built
    if args.duration is not None:
        require_positive("hsc teleop", "--duration", args.duration)
    try:
        from hsc.teleop.app import TeleopApp
    except ImportError as exc:
        print(f"hsc teleop: error: the web app needs the viser package ({exc}); pip install 'viser>=1.1,<1.2'",
              file=sys.stderr)
        return 2
    host = args.host or "127.0.0.1"
    if host not in LOOPBACK_HOSTS:
        if args.no_token:
            print(f"hsc teleop: error: --no-token only on loopback; {host} is reachable from other machines",
                  file=sys.stderr)
            return 2
        print(f"hsc teleop: WARNING: serving on {host}, not only this machine: whoever learns the URL with "
              "its token (sent unencrypted, plain HTTP) can drive the simulated arms and save parameter files",
              file=sys.stderr)
    params, param_set = resolve_params(args.params)
    params_dir = Path(args.params_dir) if args.params_dir else Path.cwd() / "params"
    config = TeleopConfig(condition=args.condition, params=params, rates=SimRates(control_hz=args.control_hz),
                          watchdog_timeout=args.watchdog_timeout, stop_b_on_loss=args.stop_b_on_loss,
                          subject=args.subject, seed=args.seed)
    session = TeleopSession(config, _layout_system(args.layout, params) if args.layout else None)
    app = TeleopApp(session, host=host, port=args.port, params_dir=params_dir, token=not args.no_token,
                    params_file=time.strftime("teleop-%Y%m%d-%H%M%S.toml"),
                    camera_image=False if args.no_camera else None, spacemouse=args.spacemouse)
    if args.ghost:
        session.set_ghost(True)
    app.start()
    layout_name = session.system.layout.name if session.system.layout is not None else "none"
    print(f"hsc teleop: condition {session.condition.name}, layout {layout_name}, parameters {param_set}, "
          f"open {app.url} in a browser "
          "(Ctrl-C stops)")
    try:
        end = None if args.duration is None else time.monotonic() + args.duration
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
            if app.loop.error:
                print(f"hsc teleop: control loop failed:\n{app.loop.error}", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    print(f"hsc teleop: stopped after {app.loop.ticks} control ticks ({app.loop.overruns} late)")
    return 0


def _sim_system(args: argparse.Namespace) -> tuple[object, object]:
    from hsc.sim.config import SimRates

    params, param_set = resolve_params(args.params)
    print(f"hsc {args.command}: parameters {param_set}", flush=True)
    return paper_system(params, layout=args.layout), SimRates(control_hz=args.control_hz)


def _cmd_sim_robot(args: argparse.Namespace) -> int:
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


def _cmd_sim_device(args: argparse.Namespace) -> int:
    from hsc.conditions import Condition
    from hsc.ros2.standin_device import main as sim_device

    Condition.parse(args.condition)
    system, rates = _sim_system(args)
    return sim_device(system, args.condition, args.subject, args.seed, rates, duration=args.duration)  # type: ignore[arg-type]


def _cmd_run(args: argparse.Namespace) -> int:
    from hsc.ros2.run import run

    return run(args)


def _add_ros_commands(sub: argparse._SubParsersAction) -> None:
    """``hsc run``, ``hsc sim-robot``, ``hsc sim-device`` (docs/ros2.md)."""
    from hsc.ros2.run import DEVICES, ROBOTS

    run = sub.add_parser("run", help="drive robots and a haptic device (ROS 2, Force Dimension, SpaceMouse or "
                         "simulated) with the shared controller (docs/ros2.md)")
    run.add_argument("--robot", choices=ROBOTS, default="sim", help="the arms: the MuJoCo plant or ROS 2 topics")
    run.add_argument("--device", choices=DEVICES, default="sim", help="the haptic master (sim: the simulated "
                     "participant, needs --robot sim)")
    run.add_argument("--condition", default="SHR", help="SHR, SH, SR, S, THR, TH, TR or T (default SHR)")
    run.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
    run.add_argument("--params", metavar="SET|FILE", help=_PARAMS_HELP)
    run.add_argument("--ros2-config", help="TOML of backend options: [arm_a], [arm_b], [device], [objects] "
                     "(topics, joint names, buttons; docs/ros2.md)")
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
    run.set_defaults(func=_cmd_run)
    for name, helptext in (("sim-robot", "serve the MuJoCo plant behind ros2_control-style ROS 2 topics"),
                           ("sim-device", "a stand-in haptic device node held by the simulated participant")):
        p = sub.add_parser(name, help=helptext + " (docs/ros2.md)")
        p.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
        p.add_argument("--params", metavar="SET|FILE", help=_PARAMS_HELP)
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
            p.set_defaults(func=_cmd_sim_robot)
        else:
            p.add_argument("--condition", default="SHR", help="the condition the participant is told (default SHR)")
            p.add_argument("--subject", type=int, default=0, help="simulated participant number (default 0)")
            p.add_argument("--seed", type=int, default=0, help="population seed (default 0)")
            p.set_defaults(func=_cmd_sim_device)


def build_parser() -> argparse.ArgumentParser:
    import hsc

    parser = argparse.ArgumentParser(prog="hsc", description="Haptic shared control of two arms sharing a workspace "
                                     "(the paper's method in simulation and on robots). `hsc COMMAND --help` for "
                                     "each command.", epilog=_examples(None), formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="version", version=f"hsc {hsc.__version__}")
    parser.add_argument("--log-level", choices=("debug", "info", "warning", "error"), default="info",
                        help="how much the library logs on stderr")
    sub = parser.add_subparsers(dest="command", required=True)
    cost = sub.add_parser("cost", help="cost breakdown of H at a configuration of the paper scene")
    cost.add_argument("--config", default="pregrasp", help="named configuration of the layout (default pregrasp)")
    cost.add_argument("--q-a", type=_floats, help="joint values of arm A [rad], comma separated")
    cost.add_argument("--q-b", type=_floats, help="joint values of arm B [rad], comma separated")
    cost.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
    cost.add_argument("--params", metavar="SET|FILE", help=_PARAMS_HELP)
    cost.add_argument("--json", action="store_true", help="print JSON instead of a table")
    cost.set_defaults(func=_cmd_cost)
    spheres = sub.add_parser("spheres", help="sphere model of a URDF: generate, report coverage per link, "
                             "write the model (TOML) and a picture over the meshes (PNG)")
    spheres.add_argument("urdf", help="URDF file")
    spheres.add_argument("--tool", required=True, metavar="FRAME", help="tool frame (the arm's chain ends there)")
    spheres.add_argument("--out", help="sphere TOML to write (default URDFNAME_spheres.toml); the PNG goes next to it")
    spheres.add_argument("--resolution", type=float, default=0.03,
                         help="mesh fit: largest reach of a sphere beyond the surface [m] (default 0.03)")
    spheres.set_defaults(func=_cmd_spheres)
    layout = sub.add_parser("layout", help="scene layout files (docs/scene-layout.md)")
    layout_sub = layout.add_subparsers(dest="layout_command", required=True)
    init = layout_sub.add_parser("init", help="write a starting cell for two arms: bases placed, home found by IK, "
                                 "objects in reach", epilog=_examples("layout"))
    init.add_argument("--arm-a", required=True, metavar="URDF", help="arm A (teleoperated, grasps the cube)")
    init.add_argument("--tool-a", required=True, metavar="FRAME", help="A's tool frame (between the fingers)")
    init.add_argument("--arm-b", metavar="URDF", help="arm B (autonomous, carries the camera; default the "
                      "paper's Viper 650 with its camera)")
    init.add_argument("--tool-b", metavar="FRAME", help="B's tool frame (the camera: z forward)")
    init.add_argument("--out", required=True, metavar="FILE", help="layout TOML to write (not overwritten)")
    init.set_defaults(func=_cmd_layout_init)
    trial = sub.add_parser("trial", help="run one simulated trial headless and write its outputs")
    trial.add_argument("--condition", default="SHR", help="SHR, SH, SR, S, THR, TH, TR or T (default SHR)")
    trial.add_argument("--subject", type=int, default=0, help="simulated participant number (default 0)")
    trial.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    trial.add_argument("--out", default="out/trial", help="output folder (default out/trial)")
    trial.add_argument("--timeout", type=float, default=120.0, help="simulated seconds before giving up")
    trial.add_argument("--params", metavar="SET|FILE", help=_PARAMS_HELP)
    trial.add_argument("--layout", help="scene layout TOML (default: the paper scene; hsc layout init writes one)")
    trial.add_argument("--video", action="store_true", help="also write an MP4 (needs an OpenGL backend)")
    trial.add_argument("--mcap", action="store_true",
                       help="also write the series as a rosbag2/MCAP log with ROS 2 message types (extra [mcap])")
    trial.add_argument("--vision", choices=("truth", "ideal", "tag", "blob"), default="truth",
                       help="B's target: the plant's truth (default), or B's rendered camera with the AprilTag or "
                            "colour-blob detector ('ideal': the camera source without images; docs/perception.md)")
    trial.add_argument("--perceive-a", action="store_true",
                       help="with --vision: A's object from the cube's tag seen by the layout's scene camera")
    trial.add_argument("--camera-hz", type=float, default=25.0, help="camera frame rate with --vision [Hz] (25)")
    trial.add_argument("--camera-latency", type=float, default=0.04,
                       help="camera latency with --vision, capture to usable result [s] (0.04)")
    trial.add_argument("--population", choices=POPULATIONS, default="expert",
                       help="skill of the simulated participant (docs/human-model.md, default expert)")
    trial.set_defaults(func=_cmd_trial)
    study = sub.add_parser("study", help="run or resume a virtual user study (sec. IV); `hsc study import DIR CSV` "
                           "adds real participants", description="Run N simulated subjects through the eight "
                           "conditions into a study folder; re-running the same command resumes it.")
    study.add_argument("--subjects", type=int, help="number of simulated participants")
    study.add_argument("--out", help="study folder (created, or resumed when it exists)")
    study.add_argument("--seed", type=int, default=0, help="study seed (default 0)")
    study.add_argument("--executor", choices=("local", "ray", "serial"), default="local",
                       help="local processes (default), Ray tasks, or serial in this process")
    study.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    study.add_argument("--workers", type=int, help="parallel trials (default: all cores)")
    study.add_argument("--practice", action="store_true", help="one practice trial per subject (not analysed)")
    study.add_argument("--seed-scheme", choices=("population", "per_trial"), default="population",
                       help="seed given to each trial: the study seed (default; run_trial derives the trial's "
                       "noise from seed, subject, condition) or a per-trial hash")
    study.add_argument("--timeout", type=float, default=120.0, help="simulated seconds per trial before giving up")
    study.add_argument("--params", metavar="SET|FILE", help=_PARAMS_HELP)
    study.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
    study.add_argument("--no-progress", action="store_true", help="no progress bar")
    study.add_argument("--max-trials", type=int, default=100_000,
                       help="refuse to plan more trials than this (default 100000)")
    study.add_argument("--population", choices=POPULATIONS, default="expert",
                       help="skill of the simulated participants: expert (default), novice, or paper (4 experts "
                       "in 15, the others novices); docs/human-model.md")
    study.add_argument("--vision", choices=("truth", "ideal", "tag", "blob", "tag+a"), default="truth",
                       help="B's target in every trial: truth (default) or B's camera (hsc trial --vision); "
                       "tag+a: A's object perceived too (hsc trial --vision tag --perceive-a)")
    study.add_argument("--trial-fn", default=None, help=argparse.SUPPRESS)  # module:function, for tests
    study_sub = study.add_subparsers(dest="study_command", metavar="{import,questionnaire}")
    study_q = study_sub.add_parser("questionnaire", help="store real participants' questionnaire (effectiveness, "
                                   "preference, NASA-TLX) in an imported study folder (format: docs/study.md)")
    study_q.add_argument("dir", help="study folder with the participants' imported trials")
    study_q.add_argument("csv", help="CSV file, one line per subject and condition")
    study_import = study_sub.add_parser("import", help="import real participants' trials and ratings from a CSV "
                                        "file (format: docs/study.md)")
    study_import.add_argument("dir", help="study folder (created when new)")
    study_import.add_argument("csv", help="CSV file, one line per trial")
    study_import.add_argument("--rating-range", type=float, nargs=2, default=(1.0, 22.0), metavar=("LOW", "HIGH"),
                              help="allowed range of the effectiveness rating (default 1 22)")
    study.set_defaults(func=_cmd_study)
    analyze = sub.add_parser("analyze", help="statistics, report.md, stats.json and Fig. 5 of a study folder")
    analyze.add_argument("dir", help="study folder")
    analyze.add_argument("--out", help="where to write the report (default: the study folder)")
    analyze.add_argument("--failed-time", choices=("duration", "exclude"), default="duration",
                         help="completion time of an unsuccessful trial: the time it lasted (default) or left out")
    analyze.set_defaults(func=_cmd_analyze)
    export = sub.add_parser("export", help="a study folder as tidy tables: one row per trial (and per tick)")
    export.add_argument("dir", help="study folder")
    export.add_argument("--format", choices=("csv", "parquet"), default="csv", help="file format (default csv)")
    export.add_argument("--out", help="folder to write trials.FORMAT (and ticks.FORMAT) into (default DIR/export)")
    export.add_argument("--ticks", action="store_true", help="also write every trial's time series, one row per tick")
    export.add_argument("--practice", action="store_true", help="include the practice trials")
    export.set_defaults(func=_cmd_export)
    compile_ = sub.add_parser("compile", help="compile the numerical kernels into their disk cache (once, after "
                              "installing; make does it)")
    compile_.set_defaults(func=_cmd_compile)
    teleop = sub.add_parser("teleop", help="drive arm A yourself in a browser (local web app, docs/teleop.md)")
    teleop.add_argument("--condition", default="SHR", help="SHR, SH, SR, S, THR, TH, TR or T (default SHR)")
    teleop.add_argument("--port", type=_port, default=8080,
                        help="HTTP port 1-65535 (default 8080; the next free one if taken)")
    teleop.add_argument("--host", default=None, metavar="ADDR",
                        help="serve on ADDR instead of 127.0.0.1 (prints a warning; the token is required)")
    teleop.add_argument("--no-token", action="store_true",
                        help="serve without the access token (loopback only; Origin and Host are still checked)")
    teleop.add_argument("--params", metavar="SET|FILE", help=_PARAMS_HELP + " to start from (only read)")
    teleop.add_argument("--layout", help="scene layout TOML (default: the paper scene; hsc layout init writes one)")
    teleop.add_argument("--params-dir", metavar="DIR",
                        help="folder the page saves parameter files into, new files only (default ./params)")
    teleop.add_argument("--ghost", action="store_true", help="start with the simulated operator driving")
    teleop.add_argument("--spacemouse", action="store_true", help="drive with a SpaceMouse (extra [spacemouse])")
    teleop.add_argument("--subject", type=int, default=0, help="simulated participant of --ghost (default 0)")
    teleop.add_argument("--seed", type=int, default=0, help="population seed of --ghost (default 0)")
    teleop.add_argument("--control-hz", type=float, default=100.0, help="control rate [Hz] (default 100)")
    teleop.add_argument("--watchdog-timeout", type=float, default=None,
                        help="longest silence of the browser holding the handle [s] (default 0.25, at most 2, never "
                        "below one control period)")  # hsc.teleop.session: DEFAULT_ and MAX_WATCHDOG_TIMEOUT
    teleop.add_argument("--stop-b-on-loss", action="store_true",
                        help="also stop arm B while nobody drives (default: B stays autonomous)")
    teleop.add_argument("--no-camera", action="store_true", help="no rendered camera image (drawn picture only)")
    teleop.add_argument("--duration", type=float, default=None, help="stop after this many seconds (scripts)")
    teleop.set_defaults(func=_cmd_teleop)
    _add_ros_commands(sub)
    _describe(sub)
    return parser


# one example (or a few) per subcommand, shown under its --help
EXAMPLES: dict[str | None, tuple[str, ...]] = {
    None: ("hsc trial --condition SHR --subject 0 --out out/trial", "hsc study --subjects 15 --out out/study",
           "hsc analyze out/study"),
    "cost": ("hsc cost --config pregrasp", "hsc cost --q-a 0,-0.5,0.3,0,0.6,0 --q-b -0.77,0.1,0.4,0,0.3,0 --json"),
    "spheres": ("hsc spheres ur5_robot.urdf --tool tool0 --out ur5_spheres.toml",),
    "layout": ("hsc layout init --arm-a panda.urdf --tool-a panda_hand_tcp --out cell.toml",),
    "trial": ("hsc trial --condition SHR --subject 0 --seed 0 --out out/trial",
              "hsc trial --condition TH --subject 3 --timeout 60 --mcap --out out/th3",
              "hsc trial --layout cell.toml --condition SHR --out out/cell"),
    "study": ("hsc study --subjects 15 --out out/study --workers 2", "hsc study import out/real trials.csv"),
    "analyze": ("hsc analyze out/study", "hsc analyze out/study --out out/report --failed-time exclude"),
    "export": ("hsc export out/study", "hsc export out/study --format parquet --ticks --out out/tables"),
    "teleop": ("hsc teleop", "hsc teleop --condition SH --ghost", "hsc teleop --layout cell.toml"),
    "run": ("hsc run --robot sim --device sim --condition SHR --duration 30",
            "hsc run --robot ros2 --device forcedimension --condition SHR"),
    "sim-robot": ("hsc sim-robot --duration 60",),
    "sim-device": ("hsc sim-device --condition SHR --duration 60",),
    "compile": ("hsc compile",),
}
# options that take a comma-separated vector, which may start with a minus sign
VECTOR_OPTIONS = ("--q-a", "--q-b")


def _examples(name: str | None) -> str:
    lines = EXAMPLES.get(name, ())
    return ("examples:\n" + "\n".join(f"  {line}" for line in lines)) if lines else ""


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the examples' line breaks and shows each option's default unless its help already does."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("default" not in text and action.default not in (None, False, argparse.SUPPRESS)
                and action.option_strings and action.nargs != 0):
            text += " (default: %(default)s)"
        return text


def _describe(sub: argparse._SubParsersAction) -> None:
    """Give every subcommand a description (its help line), its examples and the help formatter."""
    helps = {action.dest: action.help for action in sub._choices_actions}
    for name, parser in sub.choices.items():
        parser.formatter_class = _HelpFormatter
        if not parser.description:
            parser.description = helps.get(name)
        if not parser.epilog:
            parser.epilog = _examples(name)
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                _describe(action)


def _join_negative_vectors(argv: Sequence[str]) -> list[str]:
    """``--q-b -0.77,0.1`` as ``--q-b=-0.77,0.1``: argparse would read the value as an option."""
    out: list[str] = []
    args = list(argv)
    k = 0
    while k < len(args):
        if args[k] in VECTOR_OPTIONS and k + 1 < len(args) and re.match(r"-\.?\d", args[k + 1]):
            out.append(f"{args[k]}={args[k + 1]}")
            k += 2
            continue
        out.append(args[k])
        k += 1
    return out


def configure_logging(level: str) -> None:
    """The CLI's handler for the library's loggers ("hsc.*"): one line per record on stderr."""
    import logging

    logger = logging.getLogger("hsc")
    for handler in list(logger.handlers):
        if getattr(handler, "_hsc_cli", False):
            logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("hsc: %(levelname)s: %(message)s [%(name)s]"))
    handler._hsc_cli = True  # type: ignore[attr-defined]
    logger.addHandler(handler)
    logger.setLevel(level.upper())


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(_join_negative_vectors(sys.argv[1:] if argv is None else argv))
    configure_logging(args.log_level)
    try:
        return int(args.func(args))
    except HscError as exc:
        print(f"hsc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file or folder the command was given cannot be read or written (full disk, ...)
        where = f"{exc.filename}: " if exc.filename else "a file it reads or writes: "
        print(f"hsc {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except sqlite3.DatabaseError as exc:  # past StudyStore.open's integrity check: damaged while in use
        print(f"hsc: error: the study database is damaged or unusable ({' '.join(str(exc).split())})",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
