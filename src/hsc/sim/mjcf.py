"""MJCF generation: one MuJoCo XML string for the whole scene of a :class:`~hsc.layout.SceneLayout`.

Paper sec. IV-A: two velocity-controlled arms (A: Viper 850 + 2-finger gripper, B: Viper 650 +
vision sensor) and a cube and a parallelepiped on a conveyor belt. Everything is read from the
layout and the URDF files Pinocchio reads too (nothing about the Vipers is written here), so the
kinematics of plant and controller agree:

- **Arms.** Every URDF link becomes a body ``"<P>/<link>"`` (P = ``A`` or ``B``) posed by its
  joint origin; the root link sits at the layout's ``T_world_base``. Revolute / continuous
  joints become hinges, prismatic joints slides (``"<P>/<joint>"``, URDF axis and limits),
  fixed joints weld. Each URDF collision primitive becomes a geom ``"<P>/<link>/<k>"``
  (cylinder -> cylinder, box -> box, sphere -> sphere, exact sizes), which is also what is drawn.
  Every link frame carries a site ``"<P>/<link>"`` (so ``"A/gripper_tcp"`` and
  ``"B/camera_optical"`` are the tool frames of ``Arm.tool_pose``). Links without
  ``<inertial>`` get mass and inertia from their geoms at MuJoCo's default density
  (1000 kg/m^3; about 25 kg for the Viper 850).
- **Servos.** Joints on the root-to-tool chain get an ``intvelocity`` actuator (the velocity
  command integrated into a position target clamped to the joint range, stiffness kp) and a
  ``velocity`` actuator (feed-forward damping kv on the velocity error); see
  :mod:`hsc.sim.config`. Moving joints off the chain (A's fingers, from the URDF prismatic
  joints) get one ``intvelocity`` actuator whose command is +/- their URDF velocity limit
  (open / close). Arm bodies have ``gravcomp="1"``: gravity compensation.
- **Camera.** B's vision sensor is the MuJoCo camera ``"B_camera"`` at B's tool frame
  (``camera_optical``: z forward, x right, y down). A MuJoCo camera looks along its -z with
  y up, so it is the optical frame turned by pi about its x axis (quat ``0 1 0 0``): the
  MuJoCo camera's x = optical x, y = -optical y, z = -optical z. ``fovy`` comes from the
  pinhole intrinsics (``hsc.vision.CameraIntrinsics``), so a rendered image matches the
  camera model of the visual servo.
- **Environment.** Layout planes and boxes become static geoms ``"env/<name>"``. The
  conveyor is the belt box itself: MuJoCo's ``geom_surfacevel`` gives its surface a velocity
  along the belt's x axis, so friction carries the objects like a moving belt (no moving
  bodies; the speed is set at run time, default still).
- **Objects.** Each layout object is a free body ``"obj/<name>"`` with one box geom of the
  layout's size, mass and friction (geom ``priority`` 1, so its friction is the one used in
  its contacts; ``condim`` 4 adds torsional friction for stable grasps).

Contacts: bit masks make A touch B, the environment and the objects; B touch A, the
environment and the objects; no arm touches itself (self-collision is left to the cost H).

Sensors: MuJoCo ``contact`` sensors (``data="found"``: the number of matching contacts, computed
by the engine in every step from the same contact list as ``mjData.contact``) report A-B
contacts (``"contact/A-B"``: any geom of A's subtree against any geom of B's) and, when the
layout has a cube, the cube against each gripper link (``"contact/cube-<joint>"``). They change
nothing in the physics; they let the plant read contact facts without scanning the contact list
in Python after every physics step.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from hsc.environment import Box, Plane
from hsc.errors import ModelError
from hsc.layout import ArmLayout, SceneLayout
from hsc.sim.config import ServoGains, SimRates
from hsc.sim.markers import add_markers
from hsc.sim.scene_cameras import add_scene_cameras
from hsc.sim.urdf import Joint, Robot, load_urdf
from hsc.vision import CameraIntrinsics

ARM_PREFIXES = ("A", "B")
ENV_PREFIX = "env"
OBJECT_PREFIX = "obj"
CAMERA_NAME = "B_camera"
OVERVIEW_CAMERA = "overview"
CONVEYOR_OBSTACLE = "belt"
AB_CONTACT_SENSOR = "contact/A-B"
GRIP_CONTACT_SENSOR = "contact/cube-{joint}"  # per gripper joint of arm A, e.g. "contact/cube-A/finger_left_joint"
# contact bit masks: geoms touch when (contype1 & conaffinity2) or (contype2 & conaffinity1)
CONTYPE = {"A": 1, "B": 2, "world": 4}
CONAFFINITY = {"A": 2 | 4, "B": 1 | 4, "world": 1 | 2 | 4}
COLOURS = {"A": (0.93, 0.55, 0.16, 1.0), "B": (0.24, 0.45, 0.85, 1.0), "tool": (0.35, 0.35, 0.38, 1.0),
           "finger": (0.12, 0.12, 0.12, 1.0), "floor": (0.55, 0.57, 0.6, 1.0), "box": (0.3, 0.3, 0.32, 1.0),
           "cube": (0.85, 0.12, 0.1, 1.0), "object": (0.1, 0.75, 0.2, 1.0)}
# stiff contacts of the objects (priority 1 makes them apply to every contact of an object): the
# default solref (0.02 s) lets 20 N finger pads sink ~3 mm into the cube; 0.002 s (>= 2 physics
# steps at 1 kHz) keeps the penetration below 0.1 mm.
OBJECT_SOLREF = "0.002 1"
OBJECT_SOLIMP = "0.95 0.99 0.001"
OVERVIEW_EYE = (1.7, -1.9, 1.5)  # [m] world
OVERVIEW_TARGET = (0.0, 0.0, 0.35)  # [m] world


@dataclass(frozen=True)
class ArmSpec:
    """One arm as the scene sees it: URDF tree, placement and which joints do what."""

    prefix: str
    robot: Robot
    T_world_base: np.ndarray  # (4, 4)
    tool_frame: str
    chain: tuple[Joint, ...]  # moving joints root -> tool: the arm's dof, in Pinocchio's order
    gripper: tuple[Joint, ...]  # moving joints off the chain (fingers)
    initial: dict[str, float]  # start values of the gripper joints [rad or m]


def arm_spec(layout: ArmLayout, prefix: str) -> ArmSpec:
    """Read an arm's URDF and split its joints into the tool chain and the gripper joints."""
    robot = load_urdf(layout.urdf)
    if layout.tool_frame not in robot.links:
        raise ModelError(f"{layout.urdf}: tool frame {layout.tool_frame!r} must be a link for the MuJoCo scene")
    chain = tuple(j for j in robot.chain_to(layout.tool_frame) if j.moving)
    on_chain = {j.name for j in chain}
    gripper = tuple(j for j in robot.joints if j.moving and j.name not in on_chain)
    initial = {}
    for j in gripper:
        value = layout.locked_joints.get(j.name, 0.0)
        initial[j.name] = float(min(max(value, j.lower), j.upper))
    return ArmSpec(prefix, robot, np.array(layout.T_world_base, float), layout.tool_frame, chain, gripper, initial)


# --- formatting ------------------------------------------------------------------------------

def _el(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    """Append a child element with string attributes."""
    return ET.SubElement(parent, tag, attrib=attrs)


def _num(values: Sequence[float] | np.ndarray | float) -> str:
    """Exact text of floats (shortest round-trip repr), space separated."""
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    return " ".join(repr(float(v) + 0.0) for v in arr)


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _pose_attrs(T: np.ndarray) -> dict[str, str]:
    return {"pos": _num(T[:3, 3]), "quat": _num(_quat(T[:3, :3]))}


def _look_at(eye: Sequence[float], target: Sequence[float]) -> str:
    """``xyaxes`` of a MuJoCo camera at ``eye`` looking at ``target`` (world z up)."""
    forward = np.asarray(target, float) - np.asarray(eye, float)
    forward /= np.linalg.norm(forward)
    x = np.cross(forward, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(-forward, x)  # camera z = -forward
    return _num(np.concatenate([x, y]))


# --- arms ------------------------------------------------------------------------------------

def _geom(parent: ET.Element, name: str, kind: str, size: tuple[float, ...], T: np.ndarray,
          group: str, rgba: tuple[float, ...], **extra: str) -> ET.Element:
    if kind == "box":
        mj_size = _num(np.asarray(size) / 2.0)
    elif kind == "cylinder":
        mj_size = _num([size[0], size[1] / 2.0])
    else:
        mj_size = _num(size)
    return _el(parent, "geom", name=name, type=kind, size=mj_size, **_pose_attrs(T),
                         contype=str(CONTYPE[group]), conaffinity=str(CONAFFINITY[group]), rgba=_num(rgba),
                         **extra)


def _joint_element(body: ET.Element, spec: ArmSpec, joint: Joint, armature: float) -> None:
    attrs = {"name": f"{spec.prefix}/{joint.name}", "type": "slide" if joint.type == "prismatic" else "hinge",
             "axis": _num(joint.axis)}
    if math.isfinite(joint.lower) and math.isfinite(joint.upper):
        attrs["range"] = _num([joint.lower, joint.upper])
    if joint in spec.chain:
        attrs["armature"] = _num(armature)
    _el(body, "joint", **attrs)


def _link_body(parent: ET.Element, spec: ArmSpec, link: str, T: np.ndarray, via: Joint | None,
               gains: ServoGains, fovy: float) -> None:
    p = spec.prefix
    body = _el(parent, "body", name=f"{p}/{link}", **_pose_attrs(T), gravcomp="1")
    if via is not None and via.moving:
        _joint_element(body, spec, via, gains.armature)
    urdf_link = spec.robot.links[link]
    if urdf_link.inertial is not None:
        inertial = urdf_link.inertial
        R = inertial.T_link_com[:3, :3]
        I = R @ inertial.inertia @ R.T  # in the link frame, about the com
        _el(body, "inertial", pos=_num(inertial.T_link_com[:3, 3]), mass=_num(inertial.mass),
                      fullinertia=_num([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]))
    if via is not None and via.moving and via not in spec.chain:
        rgba = COLOURS["finger"]
    elif via is not None and via.type == "fixed":
        rgba = COLOURS["tool"]
    else:
        rgba = COLOURS[p]
    for k, c in enumerate(urdf_link.collisions):
        _geom(body, f"{p}/{link}/{k}", c.kind, c.size, c.T_link_geom, p, rgba, friction="1 0.005 0.0001")
    _el(body, "site", name=f"{p}/{link}", size="0.005", group="5", rgba="1 1 1 0.5")
    if p == ARM_PREFIXES[1] and link == spec.tool_frame:
        # MuJoCo cameras look along -z with y up; the optical frame has z forward, y down.
        _el(body, "camera", name=CAMERA_NAME, pos="0 0 0", quat="0 1 0 0", fovy=_num(fovy))
    for joint in spec.robot.children[link]:
        _link_body(body, spec, joint.child, joint.T_parent_child, joint, gains, fovy)


def _integrated_target(root: ET.Element, name: str, joint: str, kp: float, kv: float, lower: float, upper: float,
                       velocity: float, force: float = math.inf) -> None:
    """``general`` actuator equal to MuJoCo's intvelocity: the activation is the position target,
    integrated from the velocity command (ctrl) and clamped to [lower, upper];
    force = kp (act - q) - kv qdot. The force uses the activation at the start of the physics
    step (no ``actearly``), so target and position advance together and the steady tracking
    error is not offset by one physics step."""
    attrs = {"name": name, "joint": joint, "dyntype": "integrator", "gaintype": "fixed", "biastype": "affine",
             "gainprm": _num(kp), "biasprm": _num([0.0, -kp, -kv])}
    if math.isfinite(lower) and math.isfinite(upper):
        attrs.update(actlimited="true", actrange=_num([lower, upper]))
    if math.isfinite(velocity):
        attrs.update(ctrlrange=_num([-velocity, velocity]))
    if math.isfinite(force):
        attrs.update(forcerange=_num([-force, force]))
    _el(root, "general", **attrs)


def _actuators(root: ET.Element, spec: ArmSpec, gains: ServoGains,
               joint_gains: Mapping[str, tuple[float, float]]) -> None:
    for j in spec.chain:
        name = f"{spec.prefix}/{j.name}"
        kp, kv = joint_gains.get(name, (1.0, 1.0))
        _integrated_target(root, f"{name}/target", name, kp, 0.0, j.lower, j.upper, j.velocity)
        feedforward = {"name": f"{name}/feedforward", "joint": name, "kv": _num(kv)}
        if math.isfinite(j.velocity):
            feedforward["ctrlrange"] = _num([-j.velocity, j.velocity])
        _el(root, "velocity", **feedforward)
    for j in spec.gripper:
        name = f"{spec.prefix}/{j.name}"
        if not (math.isfinite(j.lower) and math.isfinite(j.upper) and math.isfinite(j.velocity)):
            raise ModelError(f"gripper joint {name!r} needs finite limits and a velocity limit")
        _integrated_target(root, f"{name}/target", name, gains.finger_kp, gains.finger_kv, j.lower, j.upper,
                           j.velocity, gains.finger_force)


# --- environment and objects -----------------------------------------------------------------

def _environment(world: ET.Element, layout: SceneLayout) -> None:
    for obstacle in layout.environment.obstacles:
        name = f"{ENV_PREFIX}/{obstacle.name}"
        if isinstance(obstacle, Plane):
            q = np.zeros(4)
            mujoco.mju_quatZ2Vec(q, np.asarray(obstacle.normal, float))
            _el(world, "geom", name=name, type="plane", size="3 3 0.05", pos=_num(obstacle.point),
                          quat=_num(q), material="floor", contype=str(CONTYPE["world"]),
                          conaffinity=str(CONAFFINITY["world"]))
        elif isinstance(obstacle, Box):
            T = np.eye(4)
            T[:3, :3] = obstacle.rotation
            T[:3, 3] = obstacle.centre
            _geom(world, name, "box", tuple(2.0 * obstacle.half_extents), T, "world", COLOURS["box"])
        else:  # pragma: no cover - the layout only produces planes and boxes
            raise ModelError(f"obstacle {obstacle!r} has no MuJoCo counterpart")


def _objects(world: ET.Element, layout: SceneLayout) -> None:
    for name, obj in layout.objects.items():
        T = np.eye(4)
        T[:3, 3] = obj.position
        body = _el(world, "body", name=f"{OBJECT_PREFIX}/{name}", **_pose_attrs(T))
        _el(body, "freejoint", name=f"{OBJECT_PREFIX}/{name}")
        rgba = COLOURS["cube"] if name == "cube" else COLOURS["object"]
        _geom(body, f"{OBJECT_PREFIX}/{name}", "box", tuple(obj.size), np.eye(4), "world", rgba,
              mass=_num(obj.mass), friction=_num([obj.friction, 0.005, 0.0001]), priority="1", condim="4",
              solref=OBJECT_SOLREF, solimp=OBJECT_SOLIMP)
        add_markers(body, name, tuple(obj.size), f"{OBJECT_PREFIX}/{name}")  # visual-only tags (hsc.sim.markers)


def _sensors(root: ET.Element, layout: SceneLayout, arms: tuple[ArmSpec, ArmSpec]) -> None:
    """Contact sensors (module docstring). ``found`` is the count of matching contacts."""
    a, b = arms
    sensor = _el(root, "sensor")
    _el(sensor, "contact", name=AB_CONTACT_SENSOR, subtree1=f"{a.prefix}/{a.robot.root}",
        subtree2=f"{b.prefix}/{b.robot.root}", data="found")
    if "cube" in layout.objects:
        for j in a.gripper:
            _el(sensor, "contact", name=GRIP_CONTACT_SENSOR.format(joint=f"{a.prefix}/{j.name}"),
                geom1=f"{OBJECT_PREFIX}/cube", subtree2=f"{a.prefix}/{j.child}", data="found")


# --- the whole scene -------------------------------------------------------------------------

def scene_xml(layout: SceneLayout, arms: tuple[ArmSpec, ArmSpec], *, rates: SimRates, gains: ServoGains,
              intrinsics: CameraIntrinsics, joint_gains: Mapping[str, tuple[float, float]] | None = None) -> str:
    """The MJCF text of the scene.

    ``joint_gains`` maps arm joint names (``"A/joint1"``) to (kp, kv) [N m/rad, N m s/rad];
    missing joints get (1, 1) (placeholders for the first pass of ``hsc.sim.scene.build_scene``).
    """
    fovy = math.degrees(2.0 * math.atan(0.5 * intrinsics.height / intrinsics.fy))  # vertical [deg]
    root = ET.Element("mujoco", model=f"hsc_{layout.name}")
    _el(root, "compiler", angle="radian", autolimits="true")
    _el(root, "option", timestep=_num(rates.physics_dt), gravity="0 0 -9.81",
                  integrator="implicitfast", cone="elliptic", impratio="10")
    visual = _el(root, "visual")
    _el(visual, "global", offwidth=str(max(1920, intrinsics.width)),
                  offheight=str(max(1080, intrinsics.height)))
    _el(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.5 0.5 0.5", specular="0.1 0.1 0.1")
    asset = _el(root, "asset")
    _el(asset, "texture", name="grid", type="2d", builtin="checker", width="256", height="256",
                  rgb1=_num(COLOURS["floor"][:3]), rgb2="0.45 0.47 0.5")
    _el(asset, "material", name="floor", texture="grid", texrepeat="6 6")
    world = _el(root, "worldbody")
    _el(world, "light", name="sun", directional="true", pos="0 0 3", dir="0 0 -1",
                  diffuse="0.6 0.6 0.6", castshadow="false")
    _el(world, "camera", name=OVERVIEW_CAMERA, pos=_num(OVERVIEW_EYE),
                  xyaxes=_look_at(OVERVIEW_EYE, OVERVIEW_TARGET), fovy="45")
    add_scene_cameras(world, layout.raw)  # the layout's fixed cameras (hsc.sim.scene_cameras)
    _environment(world, layout)
    for spec in arms:
        _link_body(world, spec, spec.robot.root, spec.T_world_base, None, gains, fovy)
    _objects(world, layout)
    actuator = _el(root, "actuator")
    for spec in arms:
        _actuators(actuator, spec, gains, joint_gains or {})
    _sensors(root, layout, arms)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
