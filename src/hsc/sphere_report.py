"""``hsc spheres URDF``: generate a sphere model, report its coverage per link, draw it over the meshes.

The picture is the paper's Fig. 2e for any arm: the collision surface of every link (grey) with
the sphere model over it (translucent), at the arm's zero configuration clamped into its limits,
in the URDF root frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hsc.arm import COVERAGE_TOLERANCE, Arm
from hsc.arm_roles import roles_problem
from hsc.errors import LayoutError
from hsc.sphere_fit import LinkCoverage
from hsc.spheres import SphereModel


@dataclass(frozen=True)
class SphereReport:
    arm: Arm
    model: SphereModel
    coverage: dict[str, LinkCoverage]

    def lines(self, tolerance: float = COVERAGE_TOLERANCE) -> list[str]:
        counts = {ls.link: len(ls.radii) for ls in self.model.links}
        out = [f"{self.arm.name}: {self.model.count} spheres (resolution {self.model.resolution} m, "
               f"spacing {self.model.spacing})",
               f"  {'link':24s} {'spheres':>7s} {'points':>7s} {'outside [%]':>11s} {'worst [mm]':>10s}"]
        for link in dict.fromkeys([*counts, *self.coverage]):
            c = self.coverage.get(link)
            flag = "  <- above tolerance" if c is not None and c.worst_outside > tolerance else ""
            if c is None:
                out.append(f"  {link:24s} {counts.get(link, 0):7d} {'-':>7s} {'-':>11s} {'-':>10s}"
                           "  (no collision geometry)")
            else:
                out.append(f"  {link:24s} {counts.get(link, 0):7d} {c.points:7d} {100 * c.outside_share:11.2f} "
                           f"{1000 * c.worst_outside:10.2f}{flag}")
        return out


def sphere_report(urdf: str | Path, tool_frame: str, resolution: float = 0.03) -> SphereReport:
    """The sphere model of the arm from the URDF's root to ``tool_frame`` and its coverage; an arm
    that can be neither arm A nor arm B of the task (:mod:`hsc.arm_roles`) is refused in one line."""
    arm = Arm.from_urdf(urdf, tool_frame=tool_frame, sphere_resolution=resolution)
    why = roles_problem(arm)
    if why is not None:
        raise LayoutError(f"{urdf}: arm {arm.name!r} {why}")
    return SphereReport(arm, arm.sphere_model, arm.sphere_coverage)


def draw(report: SphereReport, path: str | Path) -> None:
    """Write the PNG picture of the module docstring."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    urdf = report.arm.urdf
    assert urdf is not None
    m = urdf.geometry_model
    qpos = np.zeros(m.nq)
    for j in range(m.njnt):
        if m.jnt_limited[j]:
            qpos[m.jnt_qposadr[j]] = np.clip(0.0, *m.jnt_range[j])
    poses = urdf.link_poses(qpos)
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(projection="3d")
    points = []
    for link, shapes in urdf.link_shapes().items():
        T = poses[link]
        for shape in shapes:
            if shape.vertices is not None and shape.faces is not None:
                tris = shape.vertices[shape.faces] @ T[:3, :3].T + T[:3, 3]
            else:
                from hsc.sphere_fit import sample_surface
                pts = sample_surface(shape, 400, np.random.default_rng(0)) @ T[:3, :3].T + T[:3, 3]
                ax.scatter(*pts.T, s=1, color="0.35")
                points.append(pts)
                continue
            ax.add_collection3d(Poly3DCollection(tris, facecolor="0.6", edgecolor="none", alpha=0.9))
            points.append(tris.reshape(-1, 3))
    u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:9j]
    unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    colours = plt.get_cmap("tab10")
    for k, ls in enumerate(report.model.links):
        if ls.link not in poses:
            continue
        T = poses[ls.link]
        for c, r in zip(ls.centres @ T[:3, :3].T + T[:3, 3], ls.radii, strict=True):
            ax.plot_surface(*(c[:, None, None] + r * unit), color=colours(k % 10), alpha=0.18, linewidth=0)
            points.append(c[None] + r)
            points.append(c[None] - r)
    allp = np.concatenate(points)
    mid, half = 0.5 * (allp.max(0) + allp.min(0)), 0.5 * float((allp.max(0) - allp.min(0)).max())
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{report.arm.name}: {report.model.count} spheres over the collision geometry")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
