"""Sphere models of robot links (paper II-B3, Fig. 2e).

Each link is covered by spheres, so that distances between arms are sums over sphere pairs with a
smooth gradient. The URDF's collision geometry comes from MuJoCo's URDF import
(:mod:`hsc.urdf_model`); the rules (documented in docs/sphere-models.md):

* a primitive is turned into a capsule (a line-swept sphere) and the capsule is discretised:
  radius r, segment length L: ``n = max(1, ceil(L / (spacing * r)))`` intervals, ``n + 1`` sphere
  centres equally spaced on the segment (end points included) and sphere radius
  ``R = sqrt(r**2 + (L / (2 n))**2)``. The union of the spheres then encloses the capsule, and
  the worst gap between the sphere envelope and the capsule is ``R - r`` (outward, at the
  centres); the envelope never cuts into the capsule. Cylinder: the capsule with the same axis
  segment and radius; box: a capsule along the box's longest axis with the half-diagonal of the
  cross-section as radius; sphere: itself;
* a mesh: spheres fitted to its triangles (:mod:`hsc.sphere_fit`) whose union contains the whole
  mesh surface, split until no sphere reaches more than ``resolution`` [m] beyond the surface;
* a robot with no collision geometry at all: a capsule of ``default_radius`` from each link origin
  to each child joint origin. Links without any collision element in a robot that has collision
  geometry elsewhere get no spheres (they are frames, like a TCP).

Models are stored as TOML (centres in each link's own frame, metres) and reloaded as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hsc.errors import ModelError
from hsc.sphere_fit import fit_mesh
from hsc.toml_io import read_toml
from hsc.urdf_model import UrdfModel, load_urdf_model


@dataclass(frozen=True)
class Capsule:
    """Segment from ``start`` to ``end`` [m] swept by a sphere of ``radius`` [m], in a link frame."""

    link: str
    start: np.ndarray  # (3,)
    end: np.ndarray  # (3,)
    radius: float


@dataclass(frozen=True)
class LinkSpheres:
    """Spheres of one link, in that link's frame."""

    link: str
    centres: np.ndarray  # (k, 3) [m]
    radii: np.ndarray  # (k,) [m]


@dataclass(frozen=True)
class SphereModel:
    """All spheres of one robot, grouped by link (link frames, metres)."""

    links: tuple[LinkSpheres, ...]
    spacing: float = 1.0  # capsule rule parameter the model was made with [-]
    resolution: float = 0.03  # mesh fit parameter the model was made with [m]

    @property
    def count(self) -> int:
        return sum(len(ls.radii) for ls in self.links)

    def to_toml(self) -> str:
        lines = [
            "# hsc sphere model. Units: metres. Centres are in each link's own frame.",
            f"spacing = {self.spacing!r}",
            f"resolution = {self.resolution!r}",
            "",
        ]
        for ls in self.links:
            for centre, radius in zip(ls.centres, ls.radii, strict=True):
                lines += [
                    "[[sphere]]",
                    f'link = "{ls.link}"',
                    "centre = [" + ", ".join(f"{float(v):.9g}" for v in centre) + "]",
                    f"radius = {float(radius):.9g}",
                    "",
                ]
        return "\n".join(lines)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml())

    @staticmethod
    def load(path: str | Path) -> SphereModel:
        path = Path(path)
        data = read_toml(path, "sphere model", ModelError)
        spacing = data.get("spacing", 1.0)
        resolution = data.get("resolution", 0.03)
        grouped: dict[str, tuple[list[list[float]], list[float]]] = {}
        for k, entry in enumerate(data.get("sphere", [])):
            try:
                link = str(entry["link"])
                centre = [float(v) for v in entry["centre"]]
                radius = float(entry["radius"])
            except (KeyError, TypeError, ValueError) as exc:
                raise ModelError(f"{path}: sphere #{k + 1} needs link, centre [x, y, z] and radius") from exc
            if len(centre) != 3 or not all(math.isfinite(v) for v in centre):
                raise ModelError(f"{path}: sphere #{k + 1} centre must be 3 finite numbers")
            if not (math.isfinite(radius) and radius > 0):
                raise ModelError(f"{path}: sphere #{k + 1} radius must be > 0, got {radius}")
            grouped.setdefault(link, ([], []))
            grouped[link][0].append(centre)
            grouped[link][1].append(radius)
        if not grouped:
            raise ModelError(f"{path}: no [[sphere]] entries")
        links = tuple(LinkSpheres(link, np.array(c, float), np.array(r, float))
                      for link, (c, r) in grouped.items())
        return SphereModel(links, float(spacing), float(resolution))


def discretise_capsule(capsule: Capsule, spacing: float = 1.0) -> LinkSpheres:
    """Spheres enclosing a capsule by the rule in the module docstring."""
    if spacing <= 0:
        raise ModelError(f"sphere spacing factor must be > 0, got {spacing}")
    length = float(np.linalg.norm(capsule.end - capsule.start))
    r = capsule.radius
    n = max(1, math.ceil(length / (spacing * r) - 1e-9))
    if length < 1e-12:
        return LinkSpheres(capsule.link, capsule.start[None, :].copy(), np.array([r]))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    centres = capsule.start[None, :] * (1 - t) + capsule.end[None, :] * t
    R = math.sqrt(r * r + (length / (2 * n)) ** 2)
    return LinkSpheres(capsule.link, centres, np.full(n + 1, R))


def capsule_gap(capsule: Capsule, spheres: LinkSpheres) -> float:
    """Worst distance between the sphere envelope's surface and the capsule's surface [m].

    Measured by sampling the capsule's axis densely: at each axis point the envelope's radial
    extent is the largest ``sqrt(R_k^2 - dist_k^2)`` over the spheres (the capsule's is ``r``);
    the result is the largest absolute difference.
    """
    a, b = capsule.start, capsule.end
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    axis_points = a[None, :] * (1 - t) + b[None, :] * t
    d2 = ((axis_points[:, None, :] - spheres.centres[None, :, :]) ** 2).sum(-1)
    reach2 = spheres.radii[None, :] ** 2 - d2
    envelope = np.sqrt(np.clip(reach2.max(axis=1), 0.0, None))
    return float(np.abs(envelope - capsule.radius).max())


# --- URDF collision geometry -> spheres -------------------------------------------------------


def capsules_from_shapes(urdf: UrdfModel, default_radius: float = 0.05,
                         resolution: float = 0.03) -> list[Capsule | LinkSpheres]:
    """Capsules of the primitives, fitted spheres of the meshes, exact spheres, per link frame."""
    shapes = urdf.link_shapes()
    child_origins = urdf.child_origins()
    any_collision = any(shapes.values())
    out: list[Capsule | LinkSpheres] = []
    for name, link_shapes in shapes.items():
        if not any_collision:  # no collision geometry anywhere: the segment rule for every link
            for end in child_origins.get(name, []):
                if np.linalg.norm(end) > 1e-9:
                    out.append(Capsule(name, np.zeros(3), end, default_radius))
            continue
        for shape in link_shapes:
            R, p = shape.T_link_geom[:3, :3], shape.T_link_geom[:3, 3]
            if shape.kind in ("cylinder", "capsule"):
                radius, length = shape.size
                half = R @ np.array([0.0, 0.0, length / 2])
                out.append(Capsule(name, p - half, p + half, radius))
            elif shape.kind == "box":
                size = np.asarray(shape.size)
                axis = int(np.argmax(size))
                others = [k for k in range(3) if k != axis]
                radius = float(np.hypot(size[others[0]] / 2, size[others[1]] / 2))
                half = R[:, axis] * size[axis] / 2
                out.append(Capsule(name, p - half, p + half, radius))
            elif shape.kind == "sphere":
                out.append(LinkSpheres(name, p[None, :], np.array([shape.size[0]])))
            else:
                assert shape.vertices is not None and shape.faces is not None
                fitted = fit_mesh(shape.vertices, shape.faces, resolution)
                out.append(_Fitted(name, fitted.centres, fitted.radii, fitted.reach))
    return out


@dataclass(frozen=True)
class _Fitted(LinkSpheres):
    reach: float = 0.0  # [m] largest R - d of the fitted spheres (hsc.sphere_fit)


@dataclass(frozen=True)
class GeneratedSpheres:
    """A generated sphere model with the approximation report per link.

    ``worst_gap_per_link`` [m]: for capsules the envelope's worst outward gap (``R - r``), for
    mesh links the fitted spheres' largest reach beyond the surface (``R - d``), 0 for spheres.
    """

    model: SphereModel
    worst_gap_per_link: dict[str, float]  # [m]


def spheres_from_urdf(urdf: str | Path | UrdfModel, spacing: float = 1.0, default_radius: float = 0.05,
                      resolution: float = 0.03) -> GeneratedSpheres:
    """Generate the sphere model of a URDF (file, text or :class:`~hsc.urdf_model.UrdfModel`).

    ``spacing`` and ``default_radius`` are the capsule and segment rules' parameters,
    ``resolution`` [m] the mesh fit's (module docstring, docs/sphere-models.md).
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise ModelError(f"sphere resolution must be > 0 [m], got {resolution}")
    model = load_urdf_model(urdf)
    grouped: dict[str, list[LinkSpheres]] = {}
    gaps: dict[str, float] = {}
    for shape in capsules_from_shapes(model, default_radius, resolution):
        if isinstance(shape, Capsule):
            spheres = discretise_capsule(shape, spacing)
            gap = capsule_gap(shape, spheres)
        elif isinstance(shape, _Fitted):
            spheres, gap = LinkSpheres(shape.link, shape.centres, shape.radii), shape.reach
        else:
            spheres, gap = shape, 0.0
        grouped.setdefault(shape.link, []).append(spheres)
        gaps[shape.link] = max(gaps.get(shape.link, 0.0), gap)
    links = tuple(
        LinkSpheres(link, np.vstack([s.centres for s in parts]), np.concatenate([s.radii for s in parts]))
        for link, parts in grouped.items()
    )
    if not links:
        raise ModelError("the URDF gives no geometry to build spheres from")
    return GeneratedSpheres(SphereModel(links, spacing, resolution), gaps)
