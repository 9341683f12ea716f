"""``hsc layout init``: a starting scene layout for two arms."""

from __future__ import annotations

import argparse
import sys

from hsc.cli.common import epilog

EXAMPLES: dict[str, tuple[str, ...]] = {
    "layout": ("hsc layout init --arm-a panda.urdf --tool-a panda_hand_tcp --out cell.toml",),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc layout`` and its ``init``."""
    layout = sub.add_parser("layout", help="scene layout files (docs/scene-layout.md)")
    layout_sub = layout.add_subparsers(dest="layout_command", required=True)
    init = layout_sub.add_parser("init", help="write a starting cell for two arms: bases placed, home found by IK, "
                                 "objects in reach", epilog=epilog(EXAMPLES["layout"]))
    init.add_argument("--arm-a", required=True, metavar="URDF", help="arm A (teleoperated, grasps the cube)")
    init.add_argument("--tool-a", required=True, metavar="FRAME", help="A's tool frame (between the fingers)")
    init.add_argument("--arm-b", metavar="URDF", help="arm B (autonomous, carries the camera; default the "
                      "paper's Viper 650 with its camera)")
    init.add_argument("--tool-b", metavar="FRAME", help="B's tool frame (the camera: z forward)")
    init.add_argument("--out", required=True, metavar="FILE", help="layout TOML to write (not overwritten)")
    init.set_defaults(func=run_init)


def run_init(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hsc.layout_init import ArmChoice, write_cell

    if (args.arm_b is None) != (args.tool_b is None):
        print("hsc layout init: error: --arm-b and --tool-b go together", file=sys.stderr)
        return 2
    arm_b = ArmChoice(Path(args.arm_b), args.tool_b) if args.arm_b else None
    out = write_cell(ArmChoice(Path(args.arm_a), args.tool_a), Path(args.out), arm_b)
    print(f"wrote {out} (bases, home and objects placed; edit it, then: hsc trial --layout {out})")
    return 0
