"""One URDF, read once: MuJoCo's own URDF import for geometry and the plant, Pinocchio for kinematics.

:class:`UrdfModel` is the single place a URDF file is read. It holds

* the text and the folder (for mesh paths),
* a MuJoCo :class:`mujoco.MjSpec` from MuJoCo's URDF import (``spec()``, a fresh copy each call),
  with every mesh path resolved (``package://NAME/...`` from the URDF's ancestors or
  ``ROS_PACKAGE_PATH``, ``file://``, relative to the URDF's folder), ``fusestatic`` off (so every
  URDF link stays a body, a frame of its own) and visual geometry discarded (collision only),
* the collision geometry of every link in the link's own frame (:meth:`link_shapes`; meshes as
  vertices and triangles as MuJoCo loaded and scaled them),
* the child-joint origins of every link (the segment rule of :mod:`hsc.spheres`),
* the joints with their URDF type, parent and child links and ``<limit>`` values (:meth:`joints`),
* the parsed XML (:meth:`element_tree`, a fresh copy each call) for the modules that derive a new
  URDF from this one (:mod:`hsc.tool_mount`, the continuous-joint rewrite of :mod:`hsc.arm`).

The text is parsed here once: the arm (Pinocchio's model, :mod:`hsc.arm`), the sphere generator
(:mod:`hsc.spheres`, :mod:`hsc.sphere_fit`) and the plant (:mod:`hsc.sim.mjcf`) all take this object
(``Arm.urdf``), never the file. Units: metres; poses are 4x4 transforms ``T_link_geom``.
"""

from __future__ import annotations

import copy
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hsc.errors import ModelError
from hsc.extras import require
from hsc.file_input import MAX_MESH_BYTES, MAX_TEXT_BYTES, check_input, read_text_input
from hsc.meshes import compile_hint, mesh_links, mujoco_mesh
from hsc.validation import ANGLE_BOUND, JOINT_BOUND, POSITION_BOUND, finite_vector

if TYPE_CHECKING:
    import mujoco


def _mujoco() -> Any:
    """MuJoCo, imported on first use: the geometry reader belongs to the [sim] extra."""
    require("sim", "reading a URDF's collision geometry (sphere models, their coverage check)")
    import mujoco

    return mujoco

# for compiling the geometry model only: a moving link without mass would stop MuJoCo's compiler,
# and masses do not matter for geometry
_GEOMETRY_BOUND_MASS = 1e-6  # [kg]
_GEOMETRY_BOUND_INERTIA = 1e-9  # [kg m^2]


@dataclass(frozen=True)
class Shape:
    """One collision element of a link, in the link frame.

    ``kind``: "box" (``size`` = full edges, 3), "cylinder" (radius, length; axis = geom z),
    "capsule" (radius, segment length), "sphere" (radius,) or "mesh" (``vertices`` (V, 3) [m] in
    the link frame, ``faces`` (F, 3) vertex indices; ``size`` empty).
    """

    link: str
    kind: str
    size: tuple[float, ...]
    T_link_geom: np.ndarray  # (4, 4)
    vertices: np.ndarray | None = None  # (V, 3), link frame, meshes only
    faces: np.ndarray | None = None  # (F, 3)


@dataclass(frozen=True)
class JointInfo:
    """A URDF joint: type ("revolute", "continuous", "prismatic", "fixed", ...), links and
    ``<limit>`` values [rad or m; rad/s or m/s; N m or N] (missing ones are +/- inf)."""

    name: str
    type: str
    parent: str
    child: str
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf

    @property
    def moving(self) -> bool:
        return self.type in ("revolute", "continuous", "prismatic")

    @property
    def bounded(self) -> bool:
        """False for a continuous joint (an unbounded revolute: no position limits)."""
        return self.type != "continuous"


# The bounds of a URDF's quantities (docs/frames-and-units.md, "Input limits"): positions and sizes within
# POSITION_BOUND [m], angles within ANGLE_BOUND [rad], joint limits within JOINT_BOUND [rad or m], and
_SPEED_BOUND = 1000.0  # [rad/s or m/s] a <limit velocity>
_EFFORT_BOUND = 1.0e6  # [N m or N] a <limit effort>
_MASS_BOUND = 1.0e4  # [kg] a link's mass
_INERTIA_BOUND = 1.0e4  # [kg m^2] an entry of a link's inertia
_SCALE_BOUND = 1000.0  # [-] a mesh's scale factor
# element -> its attributes with (count of numbers, bound, unit, at least zero)
_BOUNDED = {"origin": {"xyz": (3, POSITION_BOUND, "m", False), "rpy": (3, ANGLE_BOUND, "rad", False)},
            "axis": {"xyz": (3, POSITION_BOUND, "", False)},
            "mass": {"value": (1, _MASS_BOUND, "kg", True)},
            "inertia": {k: (1, _INERTIA_BOUND, "kg m^2", False) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
            # the signs of sizes are checked where the shapes are read (hsc.arm)
            "box": {"size": (3, POSITION_BOUND, "m", False)},
            "cylinder": {"radius": (1, POSITION_BOUND, "m", False), "length": (1, POSITION_BOUND, "m", False)},
            "capsule": {"radius": (1, POSITION_BOUND, "m", False), "length": (1, POSITION_BOUND, "m", False)},
            "sphere": {"radius": (1, POSITION_BOUND, "m", False)},
            "mesh": {"scale": (3, _SCALE_BOUND, "", False)}}


def _check_quantities(root: ET.Element, where: str) -> None:
    """ModelError naming the link or joint, the element and the attribute for a number outside its bound
    (:data:`_BOUNDED`): a finite but absurd origin (1e308 m) would reach the kinematics as nonsense."""
    for kind in ("link", "joint"):
        for owner in root.findall(kind):
            name = owner.get("name", "?")
            for element in owner.iter():
                for attribute, (n, bound, unit, nonnegative) in _BOUNDED.get(element.tag, {}).items():
                    text = element.get(attribute)
                    if text is None:
                        continue
                    what = f"{where} {kind} {name!r} {element.tag} {attribute}"
                    try:
                        values = [float(v) for v in text.split()]
                    except ValueError:
                        values = None
                    if values is None or len(values) != n:
                        raise ModelError(f"{what} must be {n} number{'s' if n > 1 else ''}, got {text!r}")
                    finite_vector(values, n, what, ModelError, bound=bound, unit=unit)
                    if nonnegative and min(values) < 0:
                        raise ModelError(f"{what} must be >= 0{f' [{unit}]' if unit else ''}, got {text!r}")


def _limit(element: ET.Element | None, key: str, default: float, where: str) -> float:
    text = None if element is None else element.get(key)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError as exc:
        raise ModelError(f"{where}: limit {key} must be a number, got {text!r}") from exc
    if math.isnan(value):
        raise ModelError(f"{where}: limit {key} is not a number")
    if key in ("velocity", "effort"):
        bound = _SPEED_BOUND if key == "velocity" else _EFFORT_BOUND
        if not 0.0 <= value <= bound:
            raise ModelError(f"{where}: limit {key} must be in [0, {bound:g}], got {text!r}")
    elif not abs(value) <= JOINT_BOUND:
        raise ModelError(f"{where}: limit {key} must be of magnitude <= {JOINT_BOUND:g} [rad or m], got {text!r}")
    return value


def resolve_uri(uri: str, folder: Path) -> Path:
    """File of a URDF mesh reference: ``package://NAME/rest``, ``file://path``, absolute or relative."""
    if uri.startswith("file://"):
        path = Path(uri[len("file://"):])
        return path if path.is_absolute() else folder / path
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        roots = [folder, *folder.parents]
        roots += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
        for root in roots:
            for candidate in (root / rest, root / package / rest) if root.name == package else (root / package / rest,):
                if candidate.is_file():
                    return candidate
        raise ModelError(f"mesh {uri!r}: package {package!r} not found above {folder} nor in ROS_PACKAGE_PATH")
    path = Path(uri)
    return path if path.is_absolute() else folder / path


def _one_line(exc: BaseException) -> str:
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())


def _pose(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    mat = np.zeros(9)
    _mujoco().mju_quat2Mat(mat, np.asarray(quat, float))
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = pos
    return T


class UrdfModel:
    """A URDF file (or text with a folder for relative meshes) and what hsc reads from it."""

    def __init__(self, text: str, folder: Path, where: str) -> None:
        self.text = text
        self.folder = folder
        self.where = where
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise ModelError(f"malformed URDF {where}: {exc}") from exc
        if root.tag != "robot":
            raise ModelError(f"{where}: root element is <{root.tag}>, expected <robot>")
        _check_quantities(root, where)
        self._root = root
        self.name = root.get("name") or Path(where).stem
        self.links = tuple(str(link.get("name")) for link in root.findall("link"))
        self._joints = tuple(self._joint(j) for j in root.findall("joint"))

    def _joint(self, element: ET.Element) -> JointInfo:
        name = str(element.get("name", "?"))
        where = f"{self.where} joint {name!r}"
        parent, child = element.find("parent"), element.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise ModelError(f"{where}: needs <parent link=...> and <child link=...>")
        kind = str(element.get("type", ""))
        limit = element.find("limit")
        bounded = kind in ("revolute", "prismatic")
        return JointInfo(name, kind, str(parent.get("link")), str(child.get("link")),
                         _limit(limit, "lower", 0.0, where) if bounded else -math.inf,
                         _limit(limit, "upper", 0.0, where) if bounded else math.inf,
                         _limit(limit, "velocity", math.inf, where), _limit(limit, "effort", math.inf, where))

    def joints(self) -> tuple[JointInfo, ...]:
        """The URDF's joints in file order."""
        return self._joints

    def element_tree(self) -> ET.Element:
        """A fresh copy of the parsed ``<robot>`` element, to edit into a new URDF text."""
        return copy.deepcopy(self._root)

    def chain_to(self, link: str) -> tuple[JointInfo, ...]:
        """Joints from the root link to ``link``, root first."""
        if link not in self.links:
            raise ModelError(f"URDF {self.where} has no link {link!r}; links: {', '.join(sorted(self.links))}")
        parent_of = {j.child: j for j in self._joints}
        chain: list[JointInfo] = []
        while link in parent_of:
            chain.append(parent_of[link])
            link = parent_of[link].parent
        return tuple(reversed(chain))

    @property
    def root(self) -> str:
        """The link no joint has as child."""
        children = {j.child for j in self._joints}
        roots = [link for link in self.links if link not in children]
        if len(roots) != 1:
            raise ModelError(f"URDF {self.where}: expected one root link, found {roots}")
        return roots[0]

    @classmethod
    def load(cls, path: str | Path) -> UrdfModel:
        path = Path(path)
        text = read_text_input(path, "URDF", ModelError, MAX_TEXT_BYTES)
        return cls(text, path.resolve().parent, str(path))

    @cached_property
    def _spec(self) -> mujoco.MjSpec:
        mujoco = _mujoco()
        try:
            spec = mujoco.MjSpec.from_string(self.text)
        except Exception as exc:  # MuJoCo raises ValueError with its own message
            raise ModelError(f"MuJoCo cannot import URDF {self.where}: {_one_line(exc)}") from exc
        links = mesh_links(spec)  # the link of each mesh, for the error lines (hsc.meshes)
        for mesh in spec.meshes:
            where = f"{self.where}: link {links.get(mesh.name, '?')!r}"
            path = resolve_uri(mesh.file, self.folder)
            if not path.exists():
                raise ModelError(f"{where}: mesh file {mesh.file!r} not found (looked at {path})")
            check_input(path, f"{where}: mesh file", ModelError, MAX_MESH_BYTES)
            mesh.file = str(mujoco_mesh(path, where))  # STL/OBJ as they are, other formats converted once
        spec.compiler.fusestatic = False
        spec.compiler.discardvisual = True
        return spec

    @cached_property
    def link_shapes_cached(self) -> dict[str, list[Shape]]:
        return self.link_shapes()

    def spec(self) -> mujoco.MjSpec:
        """A fresh copy of the MuJoCo spec of this URDF (meshes resolved, every link a body)."""
        return self._spec.copy()

    @cached_property
    def geometry_model(self) -> mujoco.MjModel:
        """The compiled spec, for geometry only (moving links without mass get a negligible one)."""
        spec = self.spec()
        spec.compiler.boundmass = _GEOMETRY_BOUND_MASS
        spec.compiler.boundinertia = _GEOMETRY_BOUND_INERTIA
        spec.compiler.balanceinertia = True
        try:
            return spec.compile()
        except Exception as exc:
            hint = compile_hint(spec, str(exc))  # the mesh's file and link when MuJoCo names a mesh
            raise ModelError(f"MuJoCo cannot compile URDF {self.where}: {_one_line(exc)}{hint}") from exc

    def link_shapes(self) -> dict[str, list[Shape]]:
        """Collision shapes of every link (link frame), links in body order, empty lists included."""
        mujoco = _mujoco()
        m = self.geometry_model
        shapes: dict[str, list[Shape]] = {}
        for b in range(1, m.nbody):
            shapes[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"] = []
        kinds = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
                 int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
                 int(mujoco.mjtGeom.mjGEOM_MESH): "mesh"}
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            if b == 0:
                continue
            link = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
            kind = kinds.get(int(m.geom_type[g]))
            if kind is None:
                raise ModelError(f"{self.where}: link {link!r} has a collision geometry hsc cannot use")
            T = _pose(m.geom_pos[g], m.geom_quat[g])
            size = m.geom_size[g]
            if kind == "box":
                shapes[link].append(Shape(link, kind, tuple(2.0 * float(v) for v in size), T))
            elif kind in ("cylinder", "capsule"):
                shapes[link].append(Shape(link, kind, (float(size[0]), 2.0 * float(size[1])), T))
            elif kind == "sphere":
                shapes[link].append(Shape(link, kind, (float(size[0]),), T))
            else:
                k = int(m.geom_dataid[g])
                v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
                f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
                vertices = m.mesh_vert[v0:v0 + nv].astype(float) @ T[:3, :3].T + T[:3, 3]
                shapes[link].append(Shape(link, kind, (), T, vertices, m.mesh_face[f0:f0 + nf].astype(int)))
        return shapes

    def child_origins(self) -> dict[str, list[np.ndarray]]:
        """Per link, the origins (3,) [m] of its child links in its frame (URDF joint origins)."""
        mujoco = _mujoco()
        m = self.geometry_model
        out: dict[str, list[np.ndarray]] = {}
        for b in range(1, m.nbody):
            parent = int(m.body_parentid[b])
            if parent == 0:
                continue
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, parent) or f"body{parent}"
            out.setdefault(name, []).append(np.array(m.body_pos[b], float))
        return out

    def has_collision_geometry(self) -> bool:
        return any(self.link_shapes().values())

    def link_poses(self, qpos: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """T_root_link (4x4) of every link at MuJoCo joint positions ``qpos`` (default: qpos0)."""
        mujoco = _mujoco()
        m = self.geometry_model
        d = mujoco.MjData(m)
        if qpos is not None:
            d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        poses = {}
        for b in range(1, m.nbody):
            T = np.eye(4)
            T[:3, :3] = d.xmat[b].reshape(3, 3)
            T[:3, 3] = d.xpos[b]
            poses[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"] = T
        return poses


def load_urdf_model(urdf: str | Path | UrdfModel) -> UrdfModel:
    """A :class:`UrdfModel` from a path, URDF text (relative meshes: current folder) or a model."""
    if isinstance(urdf, UrdfModel):
        return urdf
    if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
        return UrdfModel(urdf, Path.cwd(), "URDF text")
    return UrdfModel.load(urdf)
