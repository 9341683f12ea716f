"""``hsc trial``: one simulated trial, headless, and its output folder."""

from __future__ import annotations

import argparse
import sys

from hsc.cli.common import AUTONOMY_HELP, PARAMS_HELP, autonomy_level, layout_system, with_autonomy
from hsc.operator.population import POPULATIONS
from hsc.param_sets import resolve_params

EXAMPLES: dict[str, tuple[str, ...]] = {
    "trial": ("hsc trial --condition SHR --subject 0 --seed 0 --out out/trial",
              "hsc trial --condition TH --subject 3 --timeout 60 --mcap --out out/th3",
              "hsc trial --layout cell.toml --condition SHR --out out/cell"),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc trial``."""
    trial = sub.add_parser("trial", help="run one simulated trial headless and write its outputs")
    trial.add_argument("--condition", default="SHR", help="SHR, SH, SR, S, THR, TH, TR or T (default SHR)")
    trial.add_argument("--subject", type=int, default=0, help="simulated participant number (default 0)")
    trial.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    trial.add_argument("--out", default="out/trial", help="output folder (default out/trial)")
    trial.add_argument("--timeout", type=float, default=120.0, help="simulated seconds before giving up")
    trial.add_argument("--params", metavar="SET|FILE", help=PARAMS_HELP)
    trial.add_argument("--autonomy", type=autonomy_level, metavar="LEVEL", help=AUTONOMY_HELP)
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
    trial.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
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
    params, param_set = with_autonomy(*resolve_params(args.params), args.autonomy)
    system = layout_system(args.layout, params) if args.layout else None  # a bad cell is refused here
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"hsc trial: error: --out {out} exists and is not a folder", file=sys.stderr)
        return 2
    from hsc.outputs import check_out_folder

    check_out_folder(out)  # a file among its parents: one line naming it (mkdir said "File exists")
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
