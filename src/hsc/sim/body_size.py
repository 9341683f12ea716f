"""MuJoCo's body sizes without the visual-only geoms (the objects' tags), so the tags leave physics alone.

MuJoCo's compiler gives every body a size: the largest distance from its centre of mass to a joint
of it or of a child, or to the far side of one of its geoms (``geom_rbound`` plus the distance to
the geom's centre), at least 1e-5 m, in qpos0. The size is the length scale of the body's rotational
dofs (``mjModel.dof_length``: 1 for translations), which MuJoCo's sleep test uses to compare
angular with linear speeds, and its mean over the bodies is ``mjModel.stat.meansize``. Geoms that
never collide and weigh nothing (the tags of :mod:`hsc.sim.markers`) still count, so a tagged cube
is 60 mm "large" instead of 43 mm and falls asleep on the belt a few physics steps later than an
untagged one. :func:`ignore_in_body_sizes` recomputes both figures without the given geoms, by
MuJoCo's rule operation for operation (checked bit for bit against the compiler by the tests).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import mujoco
import numpy as np

__all__ = ["body_sizes", "ignore_in_body_sizes"]

_MIN_SIZE = 1e-5  # [m] MuJoCo's smallest body size


def _dist(a: np.ndarray, b: np.ndarray) -> float:
    dx, dy, dz = float(a[0]) - float(b[0]), float(a[1]) - float(b[1]), float(a[2]) - float(b[2])
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def body_sizes(model: mujoco.MjModel, skip_geoms: Iterable[int] = ()) -> np.ndarray:
    """(nbody,) [m] MuJoCo's body sizes in qpos0 (world: 0), ``skip_geoms`` left out."""
    if model.nflex:
        raise ValueError("body sizes of a model with flexes are not computed here")
    skip = set(int(g) for g in skip_geoms)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    size = [0.0] * model.nbody
    for j in range(model.njnt):
        b = int(model.jnt_bodyid[j])
        for body in (b, int(model.body_parentid[b])):
            d = _dist(data.xipos[body], data.xanchor[j])
            size[body] = size[body] if size[body] > d else d
    size[0] = 0.0
    for b in range(1, model.nbody):
        start = int(model.body_geomadr[b])
        for g in range(start, start + int(model.body_geomnum[b])) if start >= 0 else ():
            rbound = float(model.geom_rbound[g])
            if rbound > 0 and g not in skip:
                d = rbound + _dist(data.xipos[b], data.geom_xpos[g])
                size[b] = size[b] if size[b] > d else d
    for b in range(1, model.nbody):
        size[b] = size[b] if size[b] > _MIN_SIZE else _MIN_SIZE
    return np.array(size)


def ignore_in_body_sizes(model: mujoco.MjModel, geoms: Iterable[int]) -> None:
    """Set ``dof_length`` and ``stat.meansize`` of ``model`` as if ``geoms`` were absent (in place)."""
    size = body_sizes(model, geoms)
    if model.nbody > 1:
        mean = 0.0
        for b in range(1, model.nbody):
            mean += size[b] / (model.nbody - 1)
        model.stat.meansize = mean
    rotational = (int(mujoco.mjtJoint.mjJNT_BALL), int(mujoco.mjtJoint.mjJNT_HINGE))
    for i in range(model.nv):
        j = int(model.dof_jntid[i])
        kind = int(model.jnt_type[j])
        if kind in rotational or (kind == int(mujoco.mjtJoint.mjJNT_FREE) and i - int(model.jnt_dofadr[j]) >= 3):
            model.dof_length[i] = size[int(model.dof_bodyid[i])]
        else:
            model.dof_length[i] = 1.0
