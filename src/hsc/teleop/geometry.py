"""What the page draws, computed without the browser: scene primitives of the MuJoCo model, their
poses, the colours of the sphere models by proximity (A-B clearance of each sphere), and the
colours and text of arm A's joints at a limit (``Command.blocks``).

Poses are world poses (z up, metres); quaternions are ``(w, x, y, z)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from hsc.control.joint_limit_yield import JointBlock

__all__ = ["BLOCKED_RGB", "NO_BLOCKS", "YIELDED_RGB", "GeomSpec", "block_colours", "block_text", "geom_poses",
           "joint_link_geoms", "proximity_colours", "scene_geoms", "sphere_clearances"]

# arm A's links are orange (237, 140, 41): both colours stand apart from it (and from B's blue)
BLOCKED_RGB = (215, 0, 0)  # red: a joint at its limit blocks a commanded direction
YIELDED_RGB = (255, 230, 0)  # yellow: a joint at its limit, the autonomy yields and the command goes on
NO_BLOCKS = "arm A: no joint at a limit"


class GeomSpec(NamedTuple):
    """One drawable MuJoCo geom: kind "box" (size = half extents), "cylinder" (radius,
    half length, -) or "plane"; colour RGB [0, 255]; ``moving``: attached to a non-world body."""

    geom: int
    name: str
    kind: str
    size: np.ndarray  # (3,) [m]
    rgb: tuple[int, int, int]
    moving: bool


_KINDS = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
          int(mujoco.mjtGeom.mjGEOM_PLANE): "plane", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
          int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule"}


def scene_geoms(model: mujoco.MjModel) -> tuple[GeomSpec, ...]:
    """The geoms the page draws (boxes, cylinders, capsules, spheres, planes; meshes are skipped)."""
    out = []
    for g in range(model.ngeom):
        kind = _KINDS.get(int(model.geom_type[g]))
        if kind is None:
            continue
        rgba = model.geom_rgba[g]
        rgb = tuple(int(round(255 * float(c))) for c in rgba[:3])
        out.append(GeomSpec(g, model.geom(g).name or f"geom{g}", kind, np.array(model.geom_size[g], dtype=float),
                            (rgb[0], rgb[1], rgb[2]), int(model.geom_bodyid[g]) != 0))
    return tuple(out)


def geom_poses(data: mujoco.MjData, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (k, 3) and quaternions (k, 4) of the geoms with ids ``geoms`` (k,)."""
    positions = np.array(data.geom_xpos[geoms], dtype=float)
    mats = np.asarray(data.geom_xmat[geoms], dtype=float)
    quats = np.empty((len(geoms), 4))
    for i in range(len(geoms)):
        mujoco.mju_mat2Quat(quats[i], mats[i])
    return positions, quats


def sphere_clearances(centres_a: np.ndarray, radii_a: np.ndarray, centres_b: np.ndarray,
                      radii_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sphere, the smallest surface distance [m] to any sphere of the other arm (negative:
    overlap): (Sa,) for A's spheres and (Sb,) for B's."""
    gaps = (np.linalg.norm(centres_a[:, None, :] - centres_b[None, :, :], axis=2)
            - radii_a[:, None] - radii_b[None, :])  # (Sa, Sb)
    return gaps.min(axis=1), gaps.min(axis=0)


def proximity_colours(clearance: np.ndarray, near: float = 0.02, far: float = 0.25) -> np.ndarray:
    """RGB (N, 3) uint8: red at or below ``near`` [m], through yellow, to green at ``far`` [m]."""
    u = np.clip((np.asarray(clearance, dtype=float) - near) / (far - near), 0.0, 1.0)
    u = np.where(np.isfinite(u), u, 1.0)
    red = np.where(u < 0.5, 1.0, 2.0 * (1.0 - u))
    green = np.where(u < 0.5, 2.0 * u, 1.0)
    return (np.stack([red, green, np.full_like(u, 0.15)], axis=1) * 255).astype(np.uint8)


def joint_link_geoms(model: mujoco.MjModel, qpos_addresses: Sequence[int] | np.ndarray) -> tuple[np.ndarray, ...]:
    """Per joint of an arm (its chain order, given by the joints' qpos addresses), the ids of the
    geoms of the link that joint moves (the MuJoCo body the joint belongs to)."""
    out = []
    for address in qpos_addresses:
        joints = np.flatnonzero(model.jnt_qposadr == int(address))
        if joints.size == 0:
            out.append(np.zeros(0, dtype=np.intp))
            continue
        body = int(model.jnt_bodyid[int(joints[0])])
        out.append(np.flatnonzero(model.geom_bodyid == body).astype(np.intp))
    return tuple(out)


def block_colours(blocks: Sequence[JointBlock]) -> dict[int, tuple[int, int, int]]:
    """Joint index -> the colour of its link: :data:`BLOCKED_RGB` when the joint blocks a commanded
    direction, :data:`YIELDED_RGB` when the autonomy yields to it; joints not at a limit are absent."""
    out: dict[int, tuple[int, int, int]] = {}
    for block in blocks:
        if block.directions:
            out[block.joint] = BLOCKED_RGB
        else:
            out.setdefault(block.joint, YIELDED_RGB)
    return out


def block_text(blocks: Sequence[JointBlock]) -> str:
    """The page's line about the joints at a limit (markdown): one ``JointBlock.describe()`` per
    joint, bold when it blocks a commanded direction; :data:`NO_BLOCKS` when there is none."""
    if not blocks:
        return NO_BLOCKS
    return "\n\n".join(f"**{b.describe()}**" if b.directions else b.describe() for b in blocks)
