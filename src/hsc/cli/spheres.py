"""``hsc spheres``: a URDF's sphere model, its coverage report and picture."""

from __future__ import annotations

import argparse

EXAMPLES: dict[str, tuple[str, ...]] = {"spheres": ("hsc spheres ur5_robot.urdf --tool tool0 --out ur5_spheres.toml",)}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc spheres``."""
    spheres = sub.add_parser("spheres", help="sphere model of a URDF: generate, report coverage per link, "
                             "write the model (TOML) and a picture over the meshes (PNG)")
    spheres.add_argument("urdf", help="URDF file")
    spheres.add_argument("--tool", required=True, metavar="FRAME", help="tool frame (the arm's chain ends there)")
    spheres.add_argument("--out", help="sphere TOML to write (default URDFNAME_spheres.toml); the PNG goes next to it")
    spheres.add_argument("--resolution", type=float, default=0.03,
                         help="mesh fit: largest reach of a sphere beyond the surface [m] (default 0.03)")
    spheres.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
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
