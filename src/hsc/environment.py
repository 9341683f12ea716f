"""Static obstacles (boxes and planes, world frame) and signed distances of spheres to them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hsc import _environment_kernels
from hsc.errors import LayoutError


@dataclass(frozen=True)
class Plane:
    """Half-space below a plane: ``normal`` points to the free side. World frame, metres."""

    name: str
    point: np.ndarray  # (3,) [m]
    normal: np.ndarray  # (3,) unit

    def __post_init__(self) -> None:
        point = np.asarray(self.point, float)
        normal = np.asarray(self.normal, float)
        if point.shape != (3,) or normal.shape != (3,) or not np.all(np.isfinite([*point, *normal])):
            raise LayoutError(f"plane {self.name!r}: point and normal must be 3 finite numbers")
        norm = float(np.linalg.norm(normal))
        if norm < 1e-9:
            raise LayoutError(f"plane {self.name!r}: normal must not be zero")
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "normal", normal / norm)

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (S,) [m] of points (S, 3) and their gradients (S, 3)."""
        d = (points - self.point) @ self.normal
        return d, np.broadcast_to(self.normal, points.shape)


@dataclass(frozen=True)
class Box:
    """Solid box: centre and half extents [m], axes given by ``rotation`` (world <- box)."""

    name: str
    centre: np.ndarray  # (3,) [m]
    half_extents: np.ndarray  # (3,) [m]
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))  # (3, 3)

    def __post_init__(self) -> None:
        centre = np.asarray(self.centre, float)
        half = np.asarray(self.half_extents, float)
        R = np.ascontiguousarray(self.rotation, dtype=float)
        if centre.shape != (3,) or half.shape != (3,) or R.shape != (3, 3):
            raise LayoutError(f"box {self.name!r}: centre (3,), half_extents (3,), rotation (3, 3)")
        if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(half)) and np.all(half > 0)):
            raise LayoutError(f"box {self.name!r}: finite centre and half extents > 0 needed")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise LayoutError(f"box {self.name!r}: rotation must be a proper rotation matrix")
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "half_extents", half)
        object.__setattr__(self, "rotation", R)

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact signed distance (S,) [m] to the box surface (negative inside) and its gradient.

        Inside, the gradient is the normal of the nearest face (ties broken by axis order).
        """
        return _environment_kernels.box_distances(np.ascontiguousarray(points, float), self.centre,
                                      self.half_extents, self.rotation)


Obstacle = Plane | Box


@dataclass(frozen=True)
class Environment:
    """The static obstacles of a scene."""

    obstacles: tuple[Obstacle, ...] = ()

    def signed_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances (O, S) [m] of points (S, 3) to each obstacle and gradients (O, S, 3)."""
        if not self.obstacles:
            return np.zeros((0, len(points))), np.zeros((0, len(points), 3))
        pairs = [o.signed_distance(points) for o in self.obstacles]
        return np.stack([d for d, _ in pairs]), np.stack([g for _, g in pairs])

    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.obstacles)
