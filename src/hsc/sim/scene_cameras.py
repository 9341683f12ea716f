"""Fixed cameras of the scene layout (``[camera.<name>]`` tables), e.g. a camera over the belt that
sees the cube's tag, so arm A's shared control can run on a perceived object position.

A table gives the camera's eye ``position`` [m, world], the point it looks at ``look_at`` [m,
world], its horizontal field of view ``hfov`` [rad] and its image ``width``/``height`` [px]::

    [camera.scene]
    position = [-0.45, 0.25, 0.62]
    look_at = [-0.05, 0.0, 0.225]
    hfov = 0.7
    width = 640
    height = 480

The optical frame (z forward, x right, y down) has z along ``look_at - position`` and x
horizontal (``z x world_z``, normalised); the MuJoCo camera ``"<name>"`` is that frame turned by
pi about x, as B's camera is (:mod:`hsc.sim.mjcf`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from hsc.errors import LayoutError
from hsc.validation import POSITION_BOUND, finite_vector

__all__ = ["SceneCamera", "add_scene_cameras", "scene_cameras"]


@dataclass(frozen=True)
class SceneCamera:
    name: str
    position: np.ndarray  # (3,) [m] world
    look_at: np.ndarray  # (3,) [m] world
    hfov: float  # [rad]
    width: int  # [px]
    height: int  # [px]

    @property
    def T_world_camera(self) -> np.ndarray:
        """(4, 4) the optical frame in the world."""
        z = self.look_at - self.position
        z = z / np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x = x / np.linalg.norm(x)
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, z])
        T[:3, 3] = self.position
        return T

    @property
    def fovy_deg(self) -> float:
        f = 0.5 * self.width / math.tan(0.5 * self.hfov)
        return math.degrees(2.0 * math.atan(0.5 * self.height / f))


def scene_cameras(raw: dict[str, Any]) -> dict[str, SceneCamera]:
    """The fixed cameras of a raw layout dict (module docstring); LayoutError when malformed."""
    tables = raw.get("camera", {})
    if not isinstance(tables, dict):
        raise LayoutError("layout: [camera.<name>] must be tables")
    out = {}
    for name, t in tables.items():
        where = f"layout camera.{name}"
        if not isinstance(t, dict):
            raise LayoutError(f"{where} must be a table")
        unknown = sorted(set(t) - {"position", "look_at", "hfov", "width", "height"})
        if unknown:
            raise LayoutError(f"{where}: unknown key(s) {', '.join(unknown)}")
        position = finite_vector(t.get("position"), 3, f"{where}.position [m]", LayoutError, bound=POSITION_BOUND)
        look_at = finite_vector(t.get("look_at"), 3, f"{where}.look_at [m]", LayoutError, bound=POSITION_BOUND)
        direction = look_at - position
        if np.linalg.norm(direction) < 1e-6 or np.linalg.norm(direction[:2]) < 1e-6 * np.linalg.norm(direction):
            raise LayoutError(f"{where}: look_at must differ from position and not be straight below or above it")
        hfov = t.get("hfov", 1.0)
        if isinstance(hfov, bool) or not isinstance(hfov, int | float) or not 0.05 < hfov < 3.0:
            raise LayoutError(f"{where}.hfov must be in (0.05, 3) [rad], got {hfov!r}")
        size = []
        for key, default in (("width", 640), ("height", 480)):
            v = t.get(key, default)
            if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 1920:
                raise LayoutError(f"{where}.{key} must be an integer in [16, 1920] [px], got {v!r}")
            size.append(v)
        out[str(name)] = SceneCamera(str(name), position, look_at, float(hfov), size[0], size[1])
    return out


def add_scene_cameras(world: ET.Element, raw: dict[str, Any]) -> None:
    """MuJoCo cameras of the layout's fixed cameras, in the MJCF ``worldbody``."""
    for cam in scene_cameras(raw).values():
        T = cam.T_world_camera
        # MuJoCo camera axes: x = optical x, y = -optical y (the camera looks along its -z)
        xyaxes = np.concatenate([T[:3, 0], -T[:3, 1]])
        ET.SubElement(world, "camera", attrib={"name": cam.name, "pos": " ".join(repr(float(v)) for v in cam.position),
                                               "xyaxes": " ".join(repr(float(v)) for v in xyaxes),
                                               "fovy": repr(cam.fovy_deg)})
