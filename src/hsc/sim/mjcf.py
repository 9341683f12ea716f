"""The MuJoCo scene of a :class:`~hsc.layout.SceneLayout`, built as a :class:`mujoco.MjSpec`.

Paper sec. IV-A: two velocity-controlled arms (A: Viper 850 + 2-finger gripper, B: Viper 650 +
vision sensor) and a cube and a parallelepiped on a conveyor belt. Everything is read from the
layout and the URDF files Pinocchio reads too (nothing about the Vipers is written here), so the
kinematics of plant and controller agree:

- **Arms.** Each URDF is imported by MuJoCo's own URDF reader (:class:`hsc.urdf_model.UrdfModel`,
  the one URDF reader of hsc: meshes resolved, every link a body) and attached to the world
  with the prefix ``"<P>/"`` (P = ``A`` or ``B``): bodies ``"<P>/<link>"``, joints
  ``"<P>/<joint>"`` (hinges for revolute joints, unlimited hinges for continuous ones, slides for
  prismatic), fixed joints welded. The root body sits at the layout's ``T_world_base``. Each
  collision geom (primitive or mesh, as MuJoCo loads it) is named ``"<P>/<link>/<k>"``. Every
  link frame carries a site ``"<P>/<link>"`` (so ``"A/gripper_tcp"`` and ``"B/camera_optical"``
  are the tool frames of ``Arm.tool_pose``). Links without ``<inertial>`` get mass and inertia
  from their geoms at MuJoCo's default density (1000 kg/m^3; about 25 kg for the Viper 850);
  links with an ``<inertial>`` keep it; mass-0 links that a fixed joint welds to their parent
  are kept as massless frames (MuJoCo accepts them). A joint's actuator torque (servo plus
  feed-forwards, not gravity compensation) is limited to its URDF effort limit (MuJoCo's
  ``actuatorfrcrange``) or the layout's ``joint_limits``.
- **Servos.** Joints on the root-to-tool chain get an integrated-velocity actuator (the velocity
  command integrated into a position target clamped to the joint range, stiffness kp) and a
  velocity actuator (feed-forward damping kv on the velocity error); see
  :mod:`hsc.sim.config`. Moving joints off the chain (A's fingers, from the URDF prismatic
  joints) get one integrated-velocity actuator whose command is +/- their velocity limit
  (open / close). Arm bodies have ``gravcomp = 1``: gravity compensation. A URDF mimic joint
  (the Panda's second finger) stays the equality constraint MuJoCo's import makes of it.
- **Camera.** B's vision sensor is the MuJoCo camera ``"B_camera"`` at B's tool frame
  (``camera_optical``: z forward, x right, y down), whether or not the URDF models a camera. A
  MuJoCo camera looks along its -z with y up, so it is the optical frame turned by pi about its
  x axis (quat ``0 1 0 0``): the MuJoCo camera's x = optical x, y = -optical y, z = -optical z.
  ``fovy`` comes from the pinhole intrinsics (``hsc.vision.CameraIntrinsics``), so a rendered
  image matches the camera model of the visual servo.
- **Environment.** Layout planes and boxes become static geoms ``"env/<name>"``. The
  conveyor is the belt box itself: MuJoCo's ``geom_surfacevel`` gives its surface a velocity
  along the belt's x axis, so friction carries the objects like a moving belt (no moving
  bodies; the speed is set at run time, default still).
- **Objects.** Each layout object is a free body ``"obj/<name>"`` with one box geom of the
  layout's size, mass and friction (geom ``priority`` 1, so its friction is the one used in
  its contacts; ``condim`` 4 adds torsional friction for stable grasps).

Contacts: bit masks make A touch B, the environment and the objects; B touch A, the
environment and the objects; no arm touches itself (self-collision is left to the cost H).

Sensors: MuJoCo ``contact`` sensors (``found``: the number of matching contacts, computed
by the engine in every step from the same contact list as ``mjData.contact``) report A-B
contacts (``"contact/A-B"``: any geom of A's subtree against any geom of B's) and the object A
grasps (the layout's ``grasp`` role, ``cube`` in the paper) against each gripper link
(``"contact/cube-<joint>"``). They change nothing in the physics; they let the plant read contact
facts without scanning the contact list in Python after every physics step.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hsc.environment import Box, Plane
from hsc.errors import ModelError
from hsc.layout import ArmLayout, SceneLayout
from hsc.sim.config import ServoGains, SimRates
from hsc.sim.markers import add_markers
from hsc.sim.scene_cameras import add_scene_cameras
from hsc.tool_mount import layout_urdf
from hsc.urdf_model import JointInfo, UrdfModel
from hsc.vision import CameraIntrinsics

if TYPE_CHECKING:
    from hsc.arm import Arm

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
ARM_FRICTION = (1.0, 0.005, 0.0001)
# stiff contacts of the objects (priority 1 makes them apply to every contact of an object): the
# default solref (0.02 s) lets 20 N finger pads sink ~3 mm into the cube; 0.002 s (>= 2 physics
# steps at 1 kHz) keeps the penetration below 0.1 mm.
OBJECT_SOLREF = (0.002, 1.0)
OBJECT_SOLIMP = (0.95, 0.99, 0.001)
OVERVIEW_EYE = (1.7, -1.9, 1.5)  # [m] world
OVERVIEW_TARGET = (0.0, 0.0, 0.35)  # [m] world
_GEOM = {"box": mujoco.mjtGeom.mjGEOM_BOX, "plane": mujoco.mjtGeom.mjGEOM_PLANE}


@dataclass(frozen=True)
class ArmSpec:
    """One arm as the scene sees it: its URDF, placement and which joints do what."""

    prefix: str
    urdf: UrdfModel
    root: str  # the link MuJoCo's import makes the arm's root body
    T_world_base: np.ndarray  # (4, 4)
    tool_frame: str
    chain: tuple[JointInfo, ...]  # moving joints root -> tool: the arm's dof, in Pinocchio's order
    gripper: tuple[JointInfo, ...]  # moving joints off the chain (fingers)
    initial: dict[str, float]  # start values of the gripper joints [rad or m]


def arm_spec(layout: ArmLayout, prefix: str, arm: Arm | None = None) -> ArmSpec:
    """Split an arm's URDF joints into the tool chain and the gripper joints.

    ``arm``: the model built from this layout table; the plant then takes its URDF model and tool
    frame (``Arm.urdf``, ``Arm.tool_frame``: one URDF read for the arm, its spheres and the plant).
    Without it the layout's file is read. The layout's ``joint_limits`` replace the URDF's
    velocity and effort limits."""
    urdf, tool_frame = (arm.urdf, arm.tool_frame) if arm is not None and arm.urdf is not None else (None, "")
    if urdf is None and layout.mounts:  # the gripper or camera of hsc.tool_mount
        urdf, tool_frame = layout_urdf(layout.urdf, layout.tool_frame, layout.gripper, layout.camera,
                                       layout.locked_joints)
    elif urdf is None:
        urdf, tool_frame = UrdfModel.load(layout.urdf), layout.tool_frame
    if tool_frame not in urdf.links:
        raise ModelError(f"{layout.urdf}: tool frame {tool_frame!r} must be a link for the MuJoCo scene")
    overrides = getattr(layout, "joint_limits", {}) or {}
    torque_limits = getattr(layout, "torque_limits", True)
    joints = tuple(_with_limits(j, overrides.get(j.name, {}), torque_limits) for j in urdf.joints())
    by_name = {j.name: j for j in joints}
    chain = tuple(by_name[j.name] for j in urdf.chain_to(tool_frame) if j.moving)
    on_chain = {j.name for j in chain}
    gripper = tuple(j for j in joints if j.moving and j.name not in on_chain)
    initial = {}
    for j in gripper:
        value = layout.locked_joints.get(j.name, 0.0)
        initial[j.name] = float(min(max(value, j.lower), j.upper))
    spec = urdf.spec()
    roots = [b.name for b in spec.worldbody.bodies]
    if len(roots) != 1:
        raise ModelError(f"{layout.urdf}: MuJoCo's import gives {len(roots)} root bodies {roots}, expected one")
    return ArmSpec(prefix, urdf, roots[0], np.array(layout.T_world_base, float), tool_frame, chain,
                   gripper, initial)


def _with_limits(joint: JointInfo, limits: Mapping[str, float], torque_limits: bool = True) -> JointInfo:
    """The joint with the layout's velocity and effort; without ``torque_limits`` the URDF's effort is
    no torque limit (infinite), an effort the layout gives still is."""
    effort = float(limits.get("effort", joint.effort if torque_limits else math.inf))
    if not limits and effort == joint.effort:
        return joint
    return JointInfo(joint.name, joint.type, joint.parent, joint.child, joint.lower, joint.upper,
                     float(limits.get("velocity", joint.velocity)), effort)


# --- small helpers ---------------------------------------------------------------------------

def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _look_at(eye: Sequence[float], target: Sequence[float]) -> np.ndarray:
    """``xyaxes`` (6,) of a MuJoCo camera at ``eye`` looking at ``target`` (world z up)."""
    forward = np.asarray(target, float) - np.asarray(eye, float)
    forward /= np.linalg.norm(forward)
    x = np.cross(forward, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(-forward, x)  # camera z = -forward
    return np.concatenate([x, y])


def _contacts(geom: mujoco.MjsGeom, group: str) -> None:
    geom.contype = CONTYPE[group]
    geom.conaffinity = CONAFFINITY[group]


def _box(parent: mujoco.MjsBody, name: str, size: Sequence[float] | np.ndarray, T: np.ndarray, group: str,
         rgba: Sequence[float]) -> mujoco.MjsGeom:
    """A box geom of full edges ``size`` [m] posed by ``T`` (4x4) in ``parent``."""
    geom = parent.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=np.asarray(size, float) / 2.0,
                           pos=T[:3, 3], quat=_quat(T[:3, :3]), rgba=rgba)
    _contacts(geom, group)
    return geom


# --- arms ------------------------------------------------------------------------------------

def _attach_arm(scene: mujoco.MjSpec, arm: ArmSpec, armature: float, fovy: float) -> None:
    """Attach the arm's imported URDF under the world with prefix ``"<P>/"`` and dress it."""
    p = arm.prefix
    child = arm.urdf.spec()
    frame = scene.worldbody.add_frame()
    frame.attach_body(child.body(arm.root), f"{p}/", "")
    root = scene.body(f"{p}/{arm.root}")
    root.pos = arm.T_world_base[:3, 3]
    root.quat = _quat(arm.T_world_base[:3, :3])
    chain = {j.name for j in arm.chain}
    gripper = {j.name for j in arm.gripper}
    effort = {j.name: j.effort for j in (*arm.chain, *arm.gripper)}
    via = {j.child: j for j in arm.urdf.joints()}
    for link in _subtree(root):
        name = link.name.removeprefix(f"{p}/")
        link.gravcomp = 1.0
        joint = via.get(name)
        for mj_joint in link.joints:
            jname = mj_joint.name.removeprefix(f"{p}/")
            if jname in chain:
                mj_joint.armature = armature
            if math.isfinite(effort.get(jname, math.inf)):  # the URDF's effort (or the layout's), [N m or N]
                mj_joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
                mj_joint.actfrcrange = [-effort[jname], effort[jname]]
            elif jname in effort:  # torque_limits = false: no limit, although MuJoCo's import sets one
                mj_joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
            if joint is not None and joint.type == "continuous":
                mj_joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        if joint is not None and joint.name in gripper:
            rgba = COLOURS["finger"]
        elif joint is not None and joint.type == "fixed":
            rgba = COLOURS["tool"]
        else:
            rgba = COLOURS[p]
        for k, geom in enumerate(link.geoms):
            geom.name = f"{p}/{name}/{k}"
            _contacts(geom, p)
            geom.rgba = rgba
            geom.friction = ARM_FRICTION
        link.add_site(name=f"{p}/{name}", size=[0.005, 0.005, 0.005], group=5, rgba=[1.0, 1.0, 1.0, 0.5])
        if p == ARM_PREFIXES[1] and name == arm.tool_frame:
            # MuJoCo cameras look along -z with y up; the optical frame has z forward, y down.
            link.add_camera(name=CAMERA_NAME, pos=[0.0, 0.0, 0.0], quat=[0.0, 1.0, 0.0, 0.0], fovy=fovy)


def _subtree(body: mujoco.MjsBody) -> list[mujoco.MjsBody]:
    """``body`` and its descendants, depth first, parents before children."""
    out = [body]
    for child in body.bodies:
        out += _subtree(child)
    return out


def _integrated_target(scene: mujoco.MjSpec, name: str, joint: str, kp: float, kv: float, lower: float,
                       upper: float, velocity: float, force: float = math.inf) -> None:
    """An actuator equal to MuJoCo's intvelocity: the activation is the position target,
    integrated from the velocity command (ctrl) and clamped to [lower, upper];
    force = kp (act - q) - kv qdot. The force uses the activation at the start of the physics
    step (no ``actearly``), so target and position advance together and the steady tracking
    error is not offset by one physics step."""
    act = scene.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                             dyntype=mujoco.mjtDyn.mjDYN_INTEGRATOR, gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                             biastype=mujoco.mjtBias.mjBIAS_AFFINE)
    act.gainprm[0] = kp
    act.biasprm[:3] = [0.0, -kp, -kv]
    if math.isfinite(lower) and math.isfinite(upper):
        act.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.actrange = [lower, upper]
    _ctrl_range(act, velocity)
    if math.isfinite(force):
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-force, force]


def _ctrl_range(act: mujoco.MjsActuator, velocity: float) -> None:
    if math.isfinite(velocity):
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-velocity, velocity]
    else:
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def _actuators(scene: mujoco.MjSpec, arm: ArmSpec, gains: ServoGains,
               joint_gains: Mapping[str, tuple[float, float]]) -> None:
    for j in arm.chain:
        name = f"{arm.prefix}/{j.name}"
        kp, kv = joint_gains.get(name, (1.0, 1.0))
        _integrated_target(scene, f"{name}/target", name, kp, 0.0, j.lower, j.upper, j.velocity)
        # MuJoCo's velocity actuator: force = kv (ctrl - qdot)
        ff = scene.add_actuator(name=f"{name}/feedforward", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                gaintype=mujoco.mjtGain.mjGAIN_FIXED, biastype=mujoco.mjtBias.mjBIAS_AFFINE)
        ff.gainprm[0] = kv
        ff.biasprm[:3] = [0.0, 0.0, -kv]
        ff.ctrlspec = int(mujoco.mjtCtrlInput.mjINPUT_VEL)  # as MJCF's <velocity> declares it
        _ctrl_range(ff, j.velocity)
    for j in arm.gripper:
        name = f"{arm.prefix}/{j.name}"
        if not (math.isfinite(j.lower) and math.isfinite(j.upper) and math.isfinite(j.velocity)):
            raise ModelError(f"gripper joint {name!r} needs finite limits and a velocity limit")
        _integrated_target(scene, f"{name}/target", name, gains.finger_kp, gains.finger_kv, j.lower, j.upper,
                           j.velocity, gains.finger_force)


# --- environment and objects -----------------------------------------------------------------

def _environment(scene: mujoco.MjSpec, layout: SceneLayout) -> None:
    world = scene.worldbody
    for obstacle in layout.environment.obstacles:
        name = f"{ENV_PREFIX}/{obstacle.name}"
        if isinstance(obstacle, Plane):
            q = np.zeros(4)
            mujoco.mju_quatZ2Vec(q, np.asarray(obstacle.normal, float))
            geom = world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.05],
                                  pos=np.asarray(obstacle.point, float), quat=q, material="floor")
            _contacts(geom, "world")
        elif isinstance(obstacle, Box):
            T = np.eye(4)
            T[:3, :3] = obstacle.rotation
            T[:3, 3] = obstacle.centre
            _box(world, name, 2.0 * np.asarray(obstacle.half_extents), T, "world", COLOURS["box"])
        else:  # pragma: no cover - the layout only produces planes and boxes
            raise ModelError(f"obstacle {obstacle!r} has no MuJoCo counterpart")


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split()]


def _markers(body: mujoco.MjsBody, role: str | None, size: tuple[float, float, float], prefix: str) -> None:
    """The visual-only tag of the object with ``role`` (:mod:`hsc.sim.markers`, written as MJCF elements
    there) as spec geoms."""
    holder = ET.Element("body")
    add_markers(holder, role, size, prefix)
    for el in holder.iter("geom"):
        a = el.attrib
        geom = body.add_geom(name=a["name"], type=_GEOM[a.get("type", "box")], size=_floats(a["size"]),
                             pos=_floats(a.get("pos", "0 0 0")), rgba=_floats(a["rgba"]))
        geom.contype = int(a.get("contype", "1"))
        geom.conaffinity = int(a.get("conaffinity", "1"))
        geom.group = int(a.get("group", "0"))
        if "density" in a:
            geom.density = float(a["density"])


def _scene_cameras(scene: mujoco.MjSpec, layout: SceneLayout) -> None:
    """The layout's fixed cameras (:mod:`hsc.sim.scene_cameras`, written as MJCF elements there)."""
    holder = ET.Element("worldbody")
    add_scene_cameras(holder, layout.raw)
    for el in holder.iter("camera"):
        camera = scene.worldbody.add_camera(name=el.attrib["name"], pos=_floats(el.attrib["pos"]),
                                            fovy=float(el.attrib["fovy"]))
        camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        camera.alt.xyaxes = _floats(el.attrib["xyaxes"])


def _objects(scene: mujoco.MjSpec, layout: SceneLayout, grasped: str) -> None:
    for name, obj in layout.objects.items():
        body = scene.worldbody.add_body(name=f"{OBJECT_PREFIX}/{name}", pos=np.asarray(obj.position, float),
                                        quat=[1.0, 0.0, 0.0, 0.0])
        body.add_freejoint(name=f"{OBJECT_PREFIX}/{name}")
        rgba = COLOURS["cube"] if name == grasped else COLOURS["object"]
        geom = _box(body, f"{OBJECT_PREFIX}/{name}", obj.size, np.eye(4), "world", rgba)
        geom.mass = obj.mass
        geom.friction = [obj.friction, 0.005, 0.0001]
        geom.priority = 1
        geom.condim = 4
        geom.solref = OBJECT_SOLREF
        geom.solimp[:3] = OBJECT_SOLIMP
        sx, sy, sz = (float(v) for v in obj.size)
        role = "grasp" if name == grasped else "target" if name == layout.target_object else None
        _markers(body, role, (sx, sy, sz), f"{OBJECT_PREFIX}/{name}")


def _contact_sensor(scene: mujoco.MjSpec, name: str, obj: tuple[mujoco.mjtObj, str],
                    ref: tuple[mujoco.mjtObj, str]) -> None:
    sensor = scene.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=obj[0], objname=obj[1],
                              reftype=ref[0], refname=ref[1])
    sensor.intprm[:3] = [1, 0, 1]  # data "found" (bit 0), reduce none, one contact slot


def _sensors(scene: mujoco.MjSpec, layout: SceneLayout, arms: tuple[ArmSpec, ArmSpec], grasped: str) -> None:
    """Contact sensors (module docstring). ``found`` is the count of matching contacts."""
    a, b = arms
    xbody = mujoco.mjtObj.mjOBJ_XBODY  # a body's subtree
    _contact_sensor(scene, AB_CONTACT_SENSOR, (xbody, f"{a.prefix}/{a.root}"), (xbody, f"{b.prefix}/{b.root}"))
    if grasped in layout.objects:
        for j in a.gripper:
            _contact_sensor(scene, GRIP_CONTACT_SENSOR.format(joint=f"{a.prefix}/{j.name}"),
                            (mujoco.mjtObj.mjOBJ_GEOM, f"{OBJECT_PREFIX}/{grasped}"),
                            (xbody, f"{a.prefix}/{j.child}"))


# --- the whole scene -------------------------------------------------------------------------

def scene_spec(layout: SceneLayout, arms: tuple[ArmSpec, ArmSpec], *, rates: SimRates, gains: ServoGains,
               intrinsics: CameraIntrinsics, joint_gains: Mapping[str, tuple[float, float]] | None = None,
               grasped: str = "cube") -> mujoco.MjSpec:
    """The MjSpec of the scene (``grasped``: the layout object A grasps).

    ``joint_gains`` maps arm joint names (``"A/joint1"``) to (kp, kv) [N m/rad, N m s/rad];
    missing joints get (1, 1) (placeholders for the first pass of ``hsc.sim.scene.build_scene``).
    """
    fovy = math.degrees(2.0 * math.atan(0.5 * intrinsics.height / intrinsics.fy))  # vertical [deg]
    scene = mujoco.MjSpec()
    scene.modelname = f"hsc_{layout.name}"
    scene.compiler.degree = False
    scene.compiler.autolimits = True
    scene.option.timestep = rates.physics_dt
    scene.option.gravity = [0.0, 0.0, -9.81]
    scene.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    scene.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    scene.option.impratio = 10.0
    scene.visual.global_.offwidth = max(1920, intrinsics.width)
    scene.visual.global_.offheight = max(1080, intrinsics.height)
    scene.visual.headlight.ambient = [0.35, 0.35, 0.35]
    scene.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    scene.visual.headlight.specular = [0.1, 0.1, 0.1]
    scene.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                      width=256, height=256, rgb1=COLOURS["floor"][:3], rgb2=[0.45, 0.47, 0.5])
    material = scene.add_material(name="floor", texrepeat=[6.0, 6.0])
    material.textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = "grid"
    world = scene.worldbody
    world.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[0.0, 0.0, 3.0],
                    dir=[0.0, 0.0, -1.0], diffuse=[0.6, 0.6, 0.6], castshadow=False)
    camera = world.add_camera(name=OVERVIEW_CAMERA, pos=OVERVIEW_EYE, fovy=45.0)
    camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    camera.alt.xyaxes = _look_at(OVERVIEW_EYE, OVERVIEW_TARGET)
    _scene_cameras(scene, layout)
    _environment(scene, layout)
    for arm in arms:
        _attach_arm(scene, arm, gains.armature, fovy)
    _objects(scene, layout, grasped)
    for arm in arms:
        _actuators(scene, arm, gains, joint_gains or {})
    _sensors(scene, layout, arms, grasped)
    return scene
