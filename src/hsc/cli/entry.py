"""The ``hsc`` command itself: the parser of every subcommand (in the order ``hsc --help`` lists them),
the logging handler and the one-line errors with their exit codes (2 for a user error)."""

from __future__ import annotations

import argparse
import sqlite3
import sys
from collections.abc import Sequence

from hsc.cli import compile_kernels, cost, layout, report, ros2, spheres, study, teleop, trial, tune
from hsc.cli.common import HelpFormatter, describe, epilog, join_negative_vectors
from hsc.errors import HscError

# the subcommands' modules, in the order hsc --help lists them; each adds its parsers and has its EXAMPLES
SUBCOMMANDS = (cost, spheres, layout, trial, study, tune, report, compile_kernels, teleop, ros2)
# one example (or a few) per subcommand, shown under its --help; None: under hsc --help
EXAMPLES: dict[str | None, tuple[str, ...]] = {
    None: ("hsc trial --condition SHR --subject 0 --out out/trial", "hsc study --subjects 15 --out out/study",
           "hsc analyze out/study"),
    **{name: lines for module in SUBCOMMANDS for name, lines in module.EXAMPLES.items()},
}


def build_parser() -> argparse.ArgumentParser:
    from hsc._version import __version__

    parser = argparse.ArgumentParser(prog="hsc", description="Haptic shared control of two arms sharing a workspace "
                                     "(the paper's method in simulation and on robots). `hsc COMMAND --help` for "
                                     "each command.", epilog=epilog(EXAMPLES[None]), formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=f"hsc {__version__}")
    parser.add_argument("--log-level", choices=("debug", "info", "warning", "error"), default="info",
                        help="how much the library logs on stderr")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS:
        module.add_parsers(sub)
    describe(sub, EXAMPLES)
    return parser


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
    from hsc.ros2.parameters import ROS_ARGS, split_ros_args

    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)  # ROS's from the first --ros-args on
    args = build_parser().parse_args(join_negative_vectors(own))
    args.ros_args = ros_args
    configure_logging(args.log_level)
    if ros_args and args.command != "run":
        print(f"hsc {args.command}: error: {ROS_ARGS} applies to hsc run (its ROS 2 node)", file=sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except HscError as exc:
        print(f"hsc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file or folder the command was given cannot be read or written (full disk, ...)
        where = f"{exc.filename}: " if exc.filename else "a file it reads or writes: "
        reason = exc.strerror or str(exc)
        if isinstance(exc, FileExistsError):  # a folder was to be made where a file is ("File exists" says little)
            reason = "a file is there, where a folder is needed"
        print(f"hsc {args.command}: error: {where}{reason}", file=sys.stderr)
        return 2
    except sqlite3.DatabaseError as exc:  # past StudyStore.open's integrity check: damaged while in use
        print(f"hsc: error: the study database is damaged or unusable ({' '.join(str(exc).split())})",
              file=sys.stderr)
        return 2
