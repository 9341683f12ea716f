"""Spheres fitted to collision meshes, and the coverage check of any sphere model (docs/sphere-models.md).

Fitting (:func:`fit_mesh`), per link, in the link frame:

1. the mesh's triangles are bisected along their longest edge until no edge exceeds
   ``resolution`` [m] (a triangle soup; the surface is unchanged);
2. the body's inside is sampled on a grid (spacing ``resolution``, at most 16 points along the
   largest extent; inside = generalised winding number above 1/2);
3. for k = 1, 2, ... the inside points are split into k groups (k-means); each group's mean is a
   sphere centre and every triangle belongs to its nearest centre, so a sphere covers a slice of
   the body with the skin around it, not a patch of skin. k grows until every sphere's *reach*
   ``R - d`` is at most ``resolution`` (or ``max_spheres``; then the k with the smallest reach is
   kept). ``d`` is the centre's depth inside the body (distance to the nearest outside grid point
   less half a grid cell): no point of the sphere lies further than about ``R - d`` from the body;
4. each sphere's radius is the distance from its centre to the furthest vertex of its triangles,
   so it contains **every vertex of its triangles**. A sphere is convex, so it then contains those
   whole triangles, and the union of the spheres contains the whole mesh surface: no surface
   point is outside (up to rounding).

Coverage (:func:`coverage`): points sampled uniformly on each link's collision surface
(area-weighted on meshes and primitives, plus the mesh vertices); for each link the share of
points outside every sphere and the largest distance outside. Distances between two bodies are
bounded below by the distance between sphere envelopes that contain their surfaces, which is
what the cost's d_min uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsc.urdf_model import Shape


def _soup(vertices: np.ndarray, faces: np.ndarray, max_edge: float) -> np.ndarray:
    """Triangles (F, 3, 3), bisected along the longest edge until every edge is <= max_edge."""
    tris = np.asarray(vertices, float)[np.asarray(faces, int)]
    done = []
    for _ in range(64):
        edges = np.stack([np.linalg.norm(tris[:, (k + 1) % 3] - tris[:, k], axis=1) for k in range(3)], axis=1)
        longest = edges.argmax(axis=1)
        split = edges[np.arange(len(tris)), longest] > max_edge
        done.append(tris[~split])
        tris = tris[split]
        if not len(tris):
            break
        k = longest[split]
        rows = np.arange(len(tris))
        a, b, c = tris[rows, k], tris[rows, (k + 1) % 3], tris[rows, (k + 2) % 3]
        mid = 0.5 * (a + b)
        tris = np.concatenate([np.stack([a, mid, c], axis=1), np.stack([mid, b, c], axis=1)])
    done.append(tris)
    return np.concatenate(done)


def _interior_points(mesh: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Grid points inside (N, 3) and outside (O, 3) the triangle mesh (M, 3, 3), and the spacing.

    Inside = generalised winding number above 1/2 (meshes made of overlapping closed shells, as
    collision meshes often are, count once). If no grid point is inside (a thin or flat mesh), the
    mesh's vertices stand in."""
    lo, hi = mesh.reshape(-1, 3).min(axis=0), mesh.reshape(-1, 3).max(axis=0)
    spacing = max(spacing, float((hi - lo).max()) / 16.0)
    axes = [np.arange(lo[k] - spacing / 2, hi[k] + spacing, spacing) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    winding = np.zeros(len(grid))
    for start in range(0, len(grid), 512):
        x = grid[start:start + 512]
        a, b, c = (mesh[None, :, k, :] - x[:, None, :] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        det = (a * np.cross(b, c)).sum(-1)
        den = la * lb * lc + (a * b).sum(-1) * lc + (a * c).sum(-1) * lb + (b * c).sum(-1) * la
        winding[start:start + 512] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    inside = np.abs(winding) > 0.5
    if not inside.any():
        return mesh.reshape(-1, 3), grid, spacing
    return grid[inside], grid[~inside], spacing


MAX_INSIDE_FACES = 4000  # above: the inside test runs on the mesh clustered to resolution / 4 (fit_mesh)
MAX_INSIDE_POINTS = 4096  # above: the seeds are drawn from an evenly spread subset of the inside points


def _clustered(vertices: np.ndarray, faces: np.ndarray, cell: float) -> np.ndarray:
    """Triangles (M, 3, 3) of the mesh with its vertices merged per cubic cell of edge ``cell`` [m]
    (each cell's vertices replaced by their mean; triangles that collapse dropped): a copy at most
    ``cell * sqrt(3)`` from the surface, with far fewer triangles when the mesh is finer than a cell."""
    keys = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    _, index, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    index = index.reshape(-1)
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, index, vertices)
    merged /= counts[:, None]
    f = index[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return merged[f[keep]]


@dataclass(frozen=True)
class FittedSpheres:
    centres: np.ndarray  # (k, 3) [m], link frame
    radii: np.ndarray  # (k,) [m]
    reach: float  # [m] largest R - d (step 2 of the module docstring)


def _kmeans(points: np.ndarray, k: int, iterations: int = 12) -> np.ndarray:
    """k seeds (k, 3) of the points (N, 3): farthest-point start, then Lloyd iterations."""
    seeds = [points.mean(axis=0)]
    d2 = ((points - seeds[0]) ** 2).sum(axis=1)
    for _ in range(1, k):
        seeds.append(points[int(d2.argmax())])
        d2 = np.minimum(d2, ((points - seeds[-1]) ** 2).sum(axis=1))
    centres = np.array(seeds)
    for _ in range(iterations):
        owner = ((points[:, None, :] - centres[None]) ** 2).sum(-1).argmin(axis=1)
        for j in range(k):
            if (owner == j).any():
                centres[j] = points[owner == j].mean(axis=0)
    return centres


def fit_mesh(vertices: np.ndarray, faces: np.ndarray, resolution: float = 0.03,
             max_spheres: int = 8) -> FittedSpheres:
    """Spheres whose union contains the triangle mesh's surface (module docstring)."""
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be > 0 [m], got {resolution}")
    mesh = np.asarray(vertices, float)[np.asarray(faces, int)]
    tris = _soup(vertices, faces, 2.0 * resolution)
    centroids = tris.mean(axis=1)
    corners = tris.reshape(-1, 3)
    if len(mesh) > MAX_INSIDE_FACES:  # a fine mesh: the inside test on a coarser copy (step 2, docs)
        mesh = _clustered(np.asarray(vertices, float), np.asarray(faces, int), resolution / 4)
    interior, exterior, grid = _interior_points(mesh, resolution)
    if len(interior) > MAX_INSIDE_POINTS:  # the vertices standing in for a thin mesh's inside: a spread subset
        interior = interior[np.linspace(0, len(interior) - 1, MAX_INSIDE_POINTS).astype(int)]
    best: FittedSpheres | None = None
    for k in range(1, min(max_spheres, len(interior)) + 1):
        seeds = _kmeans(interior, k)
        # each triangle goes to its nearest seed; its sphere holds every vertex of its triangles
        owner = np.repeat(((centroids[:, None, :] - seeds[None]) ** 2).sum(-1).argmin(axis=1), 3)
        centres, radii, reach = [], [], 0.0
        for j in range(k):
            members = corners[owner == j]
            if not len(members):
                continue
            r = float(np.sqrt(((members - seeds[j]) ** 2).sum(axis=1).max()))
            # depth of the centre: distance to the nearest outside grid point, less half a cell
            depth = max(0.0, float(np.sqrt(((exterior - seeds[j]) ** 2).sum(axis=1).min())) - 0.5 * grid)
            centres.append(seeds[j])
            radii.append(r)
            reach = max(reach, r - depth)
        fitted = FittedSpheres(np.array(centres), np.array(radii), reach)
        if best is None or fitted.reach < best.reach - 1e-4:
            best = fitted
        if fitted.reach <= resolution:
            break
    assert best is not None
    return best


# --- surface sampling and coverage ------------------------------------------------------------


def _sample_triangles(tris: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    areas = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    if areas.sum() <= 0:
        return tris.reshape(-1, 3)
    pick = rng.choice(len(tris), size=count, p=areas / areas.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tris[pick]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def _unit(rng: np.random.Generator, count: int) -> np.ndarray:
    d = rng.normal(size=(count, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def sample_surface(shape: Shape, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points (about; meshes add their vertices) on a shape's surface, link frame [m]."""
    if shape.kind == "mesh":
        assert shape.vertices is not None and shape.faces is not None
        return np.concatenate([_sample_triangles(shape.vertices[shape.faces], count, rng), shape.vertices])
    if shape.kind == "sphere":
        local = shape.size[0] * _unit(rng, count)
    elif shape.kind == "box":
        half = np.asarray(shape.size) / 2
        areas = np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
        axis = rng.choice(3, size=count, p=areas / areas.sum())
        local = rng.uniform(-1, 1, (count, 3)) * half
        local[np.arange(count), axis] = np.sign(rng.uniform(-1, 1, count)) * half[axis]
    else:  # cylinder (flat caps) or capsule (hemispherical caps)
        r, length = shape.size
        side, cap = 2 * np.pi * r * length, (np.pi * r * r if shape.kind == "cylinder" else 2 * np.pi * r * r)
        on_side = rng.random(count) < side / (side + 2 * cap)
        phi = rng.uniform(0, 2 * np.pi, count)
        local = np.zeros((count, 3))
        local[:, 0], local[:, 1] = r * np.cos(phi), r * np.sin(phi)
        local[:, 2] = rng.uniform(-length / 2, length / 2, count)
        ends = ~on_side
        sign = np.sign(rng.uniform(-1, 1, int(ends.sum())))
        if shape.kind == "cylinder":
            rho = r * np.sqrt(rng.random(int(ends.sum())))
            local[ends, 0], local[ends, 1] = rho * np.cos(phi[ends]), rho * np.sin(phi[ends])
            local[ends, 2] = sign * length / 2
        else:
            d = _unit(rng, int(ends.sum()))
            d[:, 2] = np.abs(d[:, 2]) * sign
            local[ends] = d * r + np.outer(sign, [0, 0, length / 2])
    T = shape.T_link_geom
    return local @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class LinkCoverage:
    """How well one link's spheres contain its collision surface."""

    link: str
    points: int  # sampled surface points
    outside_share: float  # [-] share of points outside every sphere
    worst_outside: float  # [m] largest distance of a point outside every sphere (0: all inside)


def outside_distance(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Per point (P,), min_j |p - c_j| - R_j clipped at 0 [m]: how far outside the union it is."""
    if len(radii) == 0:
        return np.full(len(points), np.inf)
    out = np.full(len(points), np.inf)
    for start in range(0, len(points), 4096):
        p = points[start:start + 4096]
        d = np.sqrt(((p[:, None, :] - centres[None]) ** 2).sum(-1)) - radii[None]
        out[start:start + 4096] = d.min(axis=1)
    return np.maximum(out, 0.0)


def coverage(shapes: dict[str, list[Shape]], spheres: dict[str, tuple[np.ndarray, np.ndarray]],
             samples_per_link: int = 2000, seed: int = 0, tolerance: float = 1e-9) -> dict[str, LinkCoverage]:
    """Coverage of every link with collision shapes by its spheres ((centres, radii) per link).

    A point counts as outside when it is more than ``tolerance`` [m] outside every sphere (the
    rounding of the stored 9-digit model).
    """
    rng = np.random.default_rng(seed)
    report = {}
    for link, link_shapes in shapes.items():
        if not link_shapes:
            continue
        areas = [_area(s) for s in link_shapes]
        total = sum(areas) or 1.0
        points = np.concatenate([sample_surface(s, max(50, round(samples_per_link * a / total)), rng)
                                 for s, a in zip(link_shapes, areas, strict=True)])
        centres, radii = spheres.get(link, (np.zeros((0, 3)), np.zeros(0)))
        dist = outside_distance(points, centres, radii)
        outside = dist > tolerance
        report[link] = LinkCoverage(link, len(points), float(outside.mean()),
                                    float(dist.max()) if outside.any() else 0.0)
    return report


def _area(shape: Shape) -> float:
    if shape.kind == "mesh":
        assert shape.vertices is not None and shape.faces is not None
        t = shape.vertices[shape.faces]
        return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())
    if shape.kind == "sphere":
        return 4 * np.pi * shape.size[0] ** 2
    if shape.kind == "box":
        x, y, z = shape.size
        return 2 * (x * y + y * z + x * z)
    r, length = shape.size
    return 2 * np.pi * r * length + (2 if shape.kind == "cylinder" else 4) * np.pi * r * r
