"""Scene layout files: where the arms stand, the static obstacles, the objects, named poses.

A layout is a TOML file (format in docs/scene-layout.md). Units: metres and radians; all poses
in the world frame (z up, floor at z = 0). Paths to URDF and sphere files are relative to the
layout file's folder, else to the package's robots folder.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hsc.environment import Box, Environment, Obstacle, Plane
from hsc.errors import LayoutError
from hsc.geometry import pose_matrix, rpy_to_matrix
from hsc.robots import ROBOTS_DIR
from hsc.toml_io import read_toml
from hsc.validation import ANGLE_BOUND, JOINT_BOUND, POSITION_BOUND, finite_vector, show

PAPER_LAYOUT = Path(__file__).resolve().parent / "data" / "paper_scene.toml"


@dataclass(frozen=True)
class ArmLayout:
    urdf: Path
    spheres: Path | None
    tool_frame: str
    flange_frame: str | None
    T_world_base: np.ndarray  # (4, 4)
    environment_exclude_links: tuple[str, ...]
    locked_joints: dict[str, float]
    # per joint {"velocity": [rad/s or m/s], "effort": [N m or N]}, replacing or supplying the URDF's, and
    # {"acceleration": [rad/s^2], "jerk": [rad/s^3]} of the command (replacing ControlParams' lists when
    # every chain joint has them)
    joint_limits: dict[str, dict[str, float]] = field(default_factory=dict)
    gripper: str = "urdf"  # [arm_a] only: "urdf" | "auto" | "none" (hsc.tool_mount)
    camera: str = "urdf"  # [arm_b] only: "urdf" | "auto" (hsc.tool_mount)
    torque_limits: bool = True  # the plant limits joint torques to the URDF's (or joint_limits') effort

    @property
    def mounts(self) -> bool:
        """Whether the gripper or camera option changes the URDF (hsc.tool_mount)."""
        return self.gripper != "urdf" or self.camera != "urdf"


@dataclass(frozen=True)
class SceneObject:
    """A free object on the belt: box of ``size`` [m] centred at ``position`` [m], mass [kg]."""

    name: str
    size: np.ndarray  # (3,) [m]
    position: np.ndarray  # (3,) [m], world
    mass: float  # [kg]
    friction: float  # [-]


@dataclass(frozen=True)
class SceneLayout:
    name: str
    source: Path | None
    arm_a: ArmLayout
    arm_b: ArmLayout
    environment: Environment
    objects: dict[str, SceneObject]
    configurations: dict[str, tuple[np.ndarray, np.ndarray]]
    raw: dict[str, Any]
    grasp_object: str = "cube"  # [roles] grasp: the object arm A grasps
    target_object: str = "parallelepiped"  # [roles] target: the object arm B keeps in view


# The keys each table may hold: anything else is a typo (``base_rpi``) and refused, as in parameter files.
TOP_KEYS = frozenset({"name", "arm_a", "arm_b", "obstacle", "object", "configuration", "roles",
                      "camera"})  # [camera.<name>]: fixed cameras (hsc.sim.scene_cameras)
ARM_KEYS = frozenset({"urdf", "spheres", "tool_frame", "flange_frame", "base_xyz", "base_rpy",
                      "environment_exclude_links", "locked_joints", "joint_limits", "gripper", "camera",
                      "torque_limits"})
GRIPPER_OPTIONS = ("urdf", "auto", "none")  # [arm_a] gripper (hsc.tool_mount)
CAMERA_OPTIONS = ("urdf", "auto")  # [arm_b] camera (hsc.tool_mount)
ROLE_KEYS = frozenset({"grasp", "target"})
JOINT_LIMIT_KEYS = frozenset({"velocity", "effort", "acceleration", "jerk"})
OBSTACLE_KEYS = {"plane": frozenset({"type", "name", "point", "normal"}),
                 "box": frozenset({"type", "name", "centre", "half_extents", "rpy"})}
OBJECT_KEYS = frozenset({"size", "position", "mass", "friction"})
CONFIGURATION_KEYS = frozenset({"q_a", "q_b"})

# The bounds of every quantity of a layout (docs/scene-layout.md and docs/frames-and-units.md, "Input
# limits"): positions, sizes and offsets within POSITION_BOUND [m], angles within ANGLE_BOUND [rad], joint
# values within JOINT_BOUND [rad or m], and these per key of a joint's joint_limits (the upper bounds of the
# accelerations and jerks are ControlParams' own)
# [rad/s or m/s, N m or N, rad/s^2, rad/s^3]: closed ranges
JOINT_LIMIT_BOUNDS = {"velocity": (1e-4, 100.0), "effort": (1e-4, 1.0e5), "acceleration": (0.01, 1000.0),
                      "jerk": (0.1, 1.0e5)}
MASS_BOUNDS = (1e-4, 1000.0)  # [kg] an object's mass
FRICTION_BOUNDS = (1e-3, 10.0)  # [-] an object's friction coefficient
NORMAL_MIN = 1e-6  # [-] smallest |normal| of a plane

# What a trial (hsc trial, hsc study, hsc teleop) needs of a layout besides the arms
TRIAL_OBJECTS = ("cube", "parallelepiped")  # default roles: A's object to grasp, B's target to keep in view
TRIAL_CONFIGURATION = "home"  # the start of every trial


def _check_keys(data: dict[str, Any], allowed: frozenset[str], where: str) -> None:
    unknown = sorted(str(k) for k in data if k not in allowed)
    if unknown:
        raise LayoutError(f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                          f"valid: {', '.join(sorted(allowed))}")


def _vector(data: dict[str, Any], key: str, n: int, where: str, default: list[float] | None = None, *,
            bound: float = POSITION_BOUND, unit: str = "m", positive: bool = False) -> np.ndarray:
    """``data[key]``: ``n`` finite numbers of magnitude <= ``bound`` (> 0 with ``positive``)."""
    value = data.get(key, default)
    if value is None:
        raise LayoutError(f"{where}: missing {key} (list of {n} numbers)")
    return finite_vector(value, n, f"{where}.{key}", LayoutError, bound=bound, unit=unit, positive=positive)


def _angles(data: dict[str, Any], key: str, where: str) -> np.ndarray:
    """Roll, pitch, yaw [rad] (default 0), each within ANGLE_BOUND."""
    return _vector(data, key, 3, where, [0.0, 0.0, 0.0], bound=ANGLE_BOUND, unit="rad")


def _number_in(value: object, where: str, bounds: tuple[float, float], unit: str = "") -> float:
    """A real number in the closed range ``bounds`` (not a bool), else a LayoutError naming ``where``."""
    lo, hi = bounds
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if not (number and lo <= value <= hi):  # type: ignore[operator]  # NaN fails the comparison
        raise LayoutError(f"{where} must be a number in [{lo:g}, {hi:g}]{f' [{unit}]' if unit else ''}, "
                          f"got {show(value)}")
    return float(value)  # type: ignore[arg-type]


def _string(data: dict[str, Any], key: str, where: str, required: bool = True) -> str | None:
    value = data.get(key)
    if value is None and not required:
        return None
    if not isinstance(value, str) or not value:
        raise LayoutError(f"{where}: {key} must be a non-empty string, got {value!r}")
    return value


def _resolve(name: str, folder: Path, where: str) -> Path:
    for candidate in (folder / name, ROBOTS_DIR / name):
        if candidate.exists():  # then read_input refuses what is not a regular file of bounded size
            return candidate
    raise LayoutError(f"{where}: file {name!r} not found next to the layout nor in the robots folder")


def _arm(data: Any, where: str, folder: Path) -> ArmLayout:
    if not isinstance(data, dict):
        raise LayoutError(f"missing table [{where}]")
    _check_keys(data, ARM_KEYS, f"[{where}]")
    spheres = _string(data, "spheres", where, required=False)
    exclude = data.get("environment_exclude_links", [])
    if not isinstance(exclude, list) or not all(isinstance(x, str) for x in exclude):
        raise LayoutError(f"{where}.environment_exclude_links must be a list of link names")
    locked = data.get("locked_joints", {})
    if not isinstance(locked, dict) or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                               for v in locked.values()):
        raise LayoutError(f"{where}.locked_joints must map joint names to numbers")
    for joint, value in locked.items():
        if not abs(value) <= JOINT_BOUND:  # NaN fails too
            raise LayoutError(f"{where}.locked_joints.{joint} must be a number of magnitude <= {JOINT_BOUND:g} "
                              f"[rad or m], got {show(value)}")
    mounts = {}
    for key, options, arm in (("gripper", GRIPPER_OPTIONS, "arm_a"), ("camera", CAMERA_OPTIONS, "arm_b")):
        if key not in data:
            continue
        if where != arm:
            raise LayoutError(f"[{where}] {key}: only [{arm}] has a {key} option")
        if data[key] not in options:
            raise LayoutError(f"{where}.{key} must be one of {', '.join(options)}, got {data[key]!r}")
        mounts[key] = str(data[key])
    torque_limits = data.get("torque_limits", True)
    if not isinstance(torque_limits, bool):
        raise LayoutError(f"{where}.torque_limits must be true or false, got {torque_limits!r}")
    return ArmLayout(
        torque_limits=torque_limits,
        **mounts,
        urdf=_resolve(str(_string(data, "urdf", where)), folder, where),
        joint_limits=_joint_limits(data.get("joint_limits", {}), f"{where}.joint_limits"),
        spheres=_resolve(spheres, folder, where) if spheres else None,
        tool_frame=str(_string(data, "tool_frame", where)),
        flange_frame=_string(data, "flange_frame", where, required=False),
        T_world_base=pose_matrix(_vector(data, "base_xyz", 3, where), _angles(data, "base_rpy", where)),
        environment_exclude_links=tuple(exclude),
        locked_joints={str(k): float(v) for k, v in locked.items()},
    )


def _joint_limits(data: Any, where: str) -> dict[str, dict[str, float]]:
    """``{joint = {velocity = .., effort = ..}}``: numbers in JOINT_LIMIT_BOUNDS[key] per joint
    (docs/scene-layout.md)."""
    if not isinstance(data, dict):
        raise LayoutError(f"{where} must map joint names to tables {{velocity = .., effort = ..}}")
    out = {}
    for joint, limits in data.items():
        if not isinstance(limits, dict):
            raise LayoutError(f"{where}.{joint} must be a table {{velocity = .., effort = ..}}")
        _check_keys(limits, JOINT_LIMIT_KEYS, f"{where}.{joint}")
        out[str(joint)] = {str(key): _number_in(value, f"{where}.{joint}.{key}", JOINT_LIMIT_BOUNDS[key])
                           for key, value in limits.items()}
    return out


def _roles(data: Any, objects: dict[str, SceneObject]) -> tuple[str, str]:
    """The objects of ``[roles]`` (grasp, target); the paper's names when absent."""
    if not isinstance(data, dict):
        raise LayoutError("roles must be a table: [roles] grasp = \"NAME\", target = \"NAME\"")
    _check_keys(data, ROLE_KEYS, "[roles]")
    names = []
    for key, default in zip(("grasp", "target"), TRIAL_OBJECTS, strict=True):
        name = data.get(key, default)
        if not isinstance(name, str) or not name:
            raise LayoutError(f"roles.{key} must be an object name, got {name!r}")
        if key in data and name not in objects:
            raise LayoutError(f"roles.{key} = {name!r} names no [object.{name}]; objects: "
                              f"{', '.join(objects) or 'none'}")
        names.append(name)
    if names[0] == names[1]:
        raise LayoutError(f"roles: grasp and target must be different objects, both are {names[0]!r}")
    return names[0], names[1]


def _obstacle(data: Any, k: int) -> Obstacle:
    where = f"obstacle #{k + 1}"
    if not isinstance(data, dict):
        raise LayoutError(f"{where} must be a table")
    name = str(_string(data, "name", where))
    kind = data.get("type")
    if kind in OBSTACLE_KEYS:
        _check_keys(data, OBSTACLE_KEYS[kind], f"{where} ({name})")
    if kind == "plane":
        normal = _vector(data, "normal", 3, where, unit="")
        if not float(np.linalg.norm(normal)) >= NORMAL_MIN:
            raise LayoutError(f"{where}.normal must not be (near) zero, got {show(normal.tolist())}")
        return Plane(name, _vector(data, "point", 3, where), normal)
    if kind == "box":
        R = rpy_to_matrix(_angles(data, "rpy", where))
        return Box(name, _vector(data, "centre", 3, where), _vector(data, "half_extents", 3, where, positive=True), R)
    raise LayoutError(f"{where} ({name}): type must be 'plane' or 'box', got {kind!r}")


def _object(name: str, data: Any) -> SceneObject:
    where = f"object.{name}"
    if not isinstance(data, dict):
        raise LayoutError(f"{where} must be a table")
    _check_keys(data, OBJECT_KEYS, where)
    size = _vector(data, "size", 3, where, positive=True)
    mass = _number_in(data.get("mass", 0.1), f"{where}.mass", MASS_BOUNDS, "kg")
    friction = _number_in(data.get("friction", 0.8), f"{where}.friction", FRICTION_BOUNDS)
    return SceneObject(name, size, _vector(data, "position", 3, where), mass, friction)


# keys a layout may omit, so an override may add them
_OPTIONAL_KEYS = {"base_rpy", "spheres", "flange_frame", "environment_exclude_links", "locked_joints",
                  "rpy", "mass", "friction", "name", "joint_limits", "roles", "grasp", "target",
                  "gripper", "camera", "torque_limits"}


def apply_overrides(raw: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Copy of a raw layout dict with dotted-path overrides (``"arm_b.base_xyz": [...]``).

    The tables on the path must exist and the key must exist or be an optional one, so a typo
    is an error instead of a silent no-op.
    """
    data = copy.deepcopy(raw)
    for dotted, value in overrides.items():
        node: Any = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            if not isinstance(node, dict) or not isinstance(node.get(part), dict):
                raise LayoutError(f"override {dotted!r}: no table {part!r} in the layout")
            node = node[part]
        leaf = parts[-1]
        if leaf not in node and leaf not in _OPTIONAL_KEYS:
            raise LayoutError(f"override {dotted!r}: unknown key {leaf!r}; keys here: {', '.join(node)}")
        node[leaf] = value
    return data


def parse_layout(raw: dict[str, Any], folder: Path, source: Path | None = None) -> SceneLayout:
    """Validate a raw layout dict (as read from TOML) into a :class:`SceneLayout`."""
    _check_keys(raw, TOP_KEYS, "layout")
    obstacles = raw.get("obstacle", [])
    if not isinstance(obstacles, list):
        raise LayoutError("obstacle must be an array of tables ([[obstacle]])")
    objects_raw = raw.get("object", {})
    if not isinstance(objects_raw, dict):
        raise LayoutError("object must be a table of tables ([object.NAME])")
    configurations = {}
    named = raw.get("configuration", {})
    if not isinstance(named, dict):
        raise LayoutError("configuration must be a table of tables ([configuration.NAME])")
    for name, entry in named.items():
        where = f"configuration.{name}"
        if not (isinstance(entry, dict) and isinstance(entry.get("q_a"), list) and isinstance(entry.get("q_b"), list)):
            raise LayoutError(f"{where} needs q_a and q_b as lists of joint values")
        _check_keys(entry, CONFIGURATION_KEYS, where)
        configurations[name] = (_vector(entry, "q_a", len(entry["q_a"]), where, bound=JOINT_BOUND, unit="rad or m"),
                                _vector(entry, "q_b", len(entry["q_b"]), where, bound=JOINT_BOUND, unit="rad or m"))
    objects = {name: _object(name, o) for name, o in objects_raw.items()}
    grasp, target = _roles(raw.get("roles", {}), objects)
    return SceneLayout(
        grasp_object=grasp,
        target_object=target,
        name=str(raw.get("name", "scene")),
        source=source,
        arm_a=_arm(raw.get("arm_a"), "arm_a", folder),
        arm_b=_arm(raw.get("arm_b"), "arm_b", folder),
        environment=Environment(tuple(_obstacle(o, k) for k, o in enumerate(obstacles))),
        objects=objects,
        configurations=configurations,
        raw=raw,
    )


def check_trial_layout(layout: SceneLayout, dof_a: int, dof_b: int) -> None:
    """LayoutError unless ``layout`` has what a trial needs: the objects of its roles (``[roles]``
    grasp and target, by default those of :data:`TRIAL_OBJECTS`), the configuration
    :data:`TRIAL_CONFIGURATION`, and every configuration sized to the arms (``dof_a``, ``dof_b``
    joints). Run at start-up so a study does not fail every trial."""
    roles = ((layout.grasp_object, "grasped", "grasp"), (layout.target_object, "target", "target"))
    problems = [f"no [object.{name}] (the {role} object; name another in [roles] {key})"
                for name, role, key in roles if name not in layout.objects]
    if TRIAL_CONFIGURATION not in layout.configurations:
        problems.append(f"no [configuration.{TRIAL_CONFIGURATION}]")
    for name, (q_a, q_b) in layout.configurations.items():
        for arm, q, dof in (("q_a", q_a, dof_a), ("q_b", q_b, dof_b)):
            if len(q) != dof:
                problems.append(f"configuration.{name}.{arm} has {len(q)} entries, the arm has {dof} joints")
    if problems:
        where = layout.source if layout.source is not None else layout.name
        raise LayoutError(f"layout {where} cannot run a trial: {'; '.join(problems)}")


def load_layout(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> SceneLayout:
    """Read a layout TOML (the paper scene by default), with optional dotted overrides."""
    path = Path(path) if path is not None else PAPER_LAYOUT
    raw = read_toml(path, "layout", LayoutError)
    if overrides:
        raw = apply_overrides(raw, overrides)
    return parse_layout(raw, path.parent, path)
