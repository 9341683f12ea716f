"""Regenerate the shipped robot data: the two Viper URDFs and their sphere models.

Run from the repository root: ``python tools/regenerate_robot_data.py``. Prints the sphere
count and the worst sphere-envelope gap of every link (quoted in docs/sphere-models.md).
"""

from __future__ import annotations

from hsc.robots import ROBOTS_DIR, viper
from hsc.spheres import spheres_from_urdf


def main() -> None:
    for path in viper.write_all(ROBOTS_DIR):
        generated = spheres_from_urdf(path)
        out = path.with_name(path.stem + "_spheres.toml")
        generated.model.save(out)
        print(f"{path.name}: {generated.model.count} spheres -> {out.name}")
        for ls in generated.model.links:
            gap = generated.worst_gap_per_link[ls.link]
            print(f"  {ls.link:14s} {len(ls.radii):2d} spheres  worst gap {gap * 1000:6.2f} mm")


if __name__ == "__main__":
    main()
