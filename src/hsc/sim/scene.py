"""The compiled MuJoCo scene: MJCF text, ``MjModel`` and the index of names to MuJoCo ids.

:func:`build_scene` compiles the MJCF of :mod:`hsc.sim.mjcf` twice: the first model gives the
joint-space inertia M at the zero configuration (arm joints at 0 clamped into their limits,
gripper joints at their start values), from which the servo gains are set,
``kp_i = M_ii w^2`` and ``kv_i = 2 zeta M_ii w`` (:class:`~hsc.sim.config.ServoGains`); the
second model carries these gains, so the returned XML is the complete plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hsc.errors import LayoutError, ModelError
from hsc.layout import SceneLayout
from hsc.sim.body_size import ignore_in_body_sizes
from hsc.sim.config import ServoGains, SimRates
from hsc.sim.markers import is_tag_geom
from hsc.sim.mjcf import (
    AB_CONTACT_SENSOR,
    ARM_PREFIXES,
    CAMERA_NAME,
    CONVEYOR_OBSTACLE,
    ENV_PREFIX,
    GRIP_CONTACT_SENSOR,
    OBJECT_PREFIX,
    ArmSpec,
    arm_spec,
    scene_spec,
)
from hsc.vision import CameraIntrinsics

if TYPE_CHECKING:
    from hsc.arm import Arm

OWNER_NONE, OWNER_A, OWNER_B = 0, 1, 2


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = int(mujoco.mj_name2id(model, kind, name))
    if i < 0:
        raise ModelError(f"MuJoCo scene has no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return i


@dataclass(frozen=True)
class ArmIndex:
    """MuJoCo addresses of one arm. Arrays of length n (arm dof) or g (gripper joints)."""

    spec: ArmSpec
    qpos: np.ndarray  # (n,) qpos addresses of the chain joints, in Pinocchio's joint order
    dof: np.ndarray  # (n,) dof addresses
    target: np.ndarray  # (n,) ids of the integrated-target actuators
    feedforward: np.ndarray  # (n,) ids of the velocity feed-forward actuators
    act: np.ndarray  # (n,) activation addresses of the targets (= q_ref)
    q_min: np.ndarray  # (n,) [rad or m]
    q_max: np.ndarray  # (n,)
    gripper_qpos: np.ndarray  # (g,)
    gripper_target: np.ndarray  # (g,) actuator ids
    gripper_act: np.ndarray  # (g,)
    gripper_speed: np.ndarray  # (g,) URDF velocity limits [m/s or rad/s]
    gripper_geoms: tuple[np.ndarray, ...]  # per gripper joint: geom ids of the link it moves
    tool_site: int
    geoms: np.ndarray  # all geom ids of the arm


@dataclass(frozen=True)
class ObjectIndex:
    name: str
    body: int
    geom: int
    qpos: int  # address of the free joint (x y z qw qx qy qz)
    size: np.ndarray  # (3,) [m] full edge lengths
    rest_position: np.ndarray  # (3,) [m] layout position


@dataclass(frozen=True)
class Scene:
    """Everything built from a layout: ``model``, ids and the servo gains; ``spec`` is the MjSpec it
    was compiled from (the exact plant) and ``xml`` MuJoCo's MJCF export of it (numbers rounded to 6
    significant digits by MuJoCo's writer: for reading and for tools, a recompiled copy is close to,
    not bit-equal with, ``model``)."""

    layout: SceneLayout
    xml: str
    model: mujoco.MjModel
    arm_a: ArmIndex
    arm_b: ArmIndex
    objects: dict[str, ObjectIndex]
    geom_owner: np.ndarray  # (ngeom,) OWNER_NONE / OWNER_A / OWNER_B
    conveyor_geom: int  # -1 when the layout has no box named "belt"
    camera: int
    kp: dict[str, float]  # [N m/rad] per arm joint ("A/joint1")
    kv: dict[str, float]  # [N m s/rad]
    # mjData.sensordata addresses of the contact sensors (hsc.sim.mjcf), -1 / () when absent:
    # number of A-B contacts, and of cube contacts per gripper joint of A (order of arm_a.gripper_geoms)
    ab_contact_adr: int = -1
    grip_contact_adr: tuple[int, ...] = ()
    spec: mujoco.MjSpec | None = None


def _subtree_geoms(model: mujoco.MjModel, body: int) -> np.ndarray:
    bodies = {body}
    for b in range(body + 1, model.nbody):
        if int(model.body_parentid[b]) in bodies:
            bodies.add(b)
    return np.array([g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies], dtype=int)


def _arm_index(model: mujoco.MjModel, spec: ArmSpec) -> ArmIndex:
    p = spec.prefix
    jids = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{p}/{j.name}") for j in spec.chain]
    targets = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{p}/{j.name}/target") for j in spec.chain]
    gripper_j = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{p}/{j.name}") for j in spec.gripper]
    gripper_t = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{p}/{j.name}/target") for j in spec.gripper]
    gripper_geoms = tuple(_subtree_geoms(model, int(model.jnt_bodyid[j])) for j in gripper_j)
    root = _id(model, mujoco.mjtObj.mjOBJ_BODY, f"{p}/{spec.root}")
    return ArmIndex(
        spec=spec,
        qpos=np.array([model.jnt_qposadr[j] for j in jids], dtype=int),
        dof=np.array([model.jnt_dofadr[j] for j in jids], dtype=int),
        target=np.array(targets, dtype=int),
        feedforward=np.array([_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{p}/{j.name}/feedforward")
                              for j in spec.chain], dtype=int),
        act=np.array([model.actuator_actadr[a] for a in targets], dtype=int),
        q_min=np.array([j.lower for j in spec.chain]),
        q_max=np.array([j.upper for j in spec.chain]),
        gripper_qpos=np.array([model.jnt_qposadr[j] for j in gripper_j], dtype=int),
        gripper_target=np.array(gripper_t, dtype=int),
        gripper_act=np.array([model.actuator_actadr[a] for a in gripper_t], dtype=int),
        gripper_speed=np.array([j.velocity for j in spec.gripper]),
        gripper_geoms=gripper_geoms,
        tool_site=_id(model, mujoco.mjtObj.mjOBJ_SITE, f"{p}/{spec.tool_frame}"),
        geoms=_subtree_geoms(model, root),
    )


def zero_configuration(index: ArmIndex) -> np.ndarray:
    """Arm joints at 0 clamped into their limits (n,)."""
    return np.clip(np.zeros(len(index.qpos)), index.q_min, index.q_max)


def set_arm_configuration(model: mujoco.MjModel, data: mujoco.MjData, index: ArmIndex, q: np.ndarray) -> None:
    """Write q (n,) into qpos and the servo targets; gripper joints to their start values."""
    data.qpos[index.qpos] = q
    data.act[index.act] = q
    data.qvel[index.dof] = 0.0
    for k, joint in enumerate(index.spec.gripper):
        value = index.spec.initial[joint.name]
        data.qpos[index.gripper_qpos[k]] = value
        data.act[index.gripper_act[k]] = value


def _compile(spec: mujoco.MjSpec) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as exc:
        raise ModelError(f"MuJoCo cannot compile the generated scene: {exc}") from exc


def _joint_inertia(model: mujoco.MjModel, arms: tuple[ArmIndex, ArmIndex]) -> dict[str, float]:
    data = mujoco.MjData(model)
    for index in arms:
        set_arm_configuration(model, data, index, zero_configuration(index))
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return {f"{index.spec.prefix}/{j.name}": float(M[dof, dof])
            for index in arms for j, dof in zip(index.spec.chain, index.dof, strict=True)}


def _set_gains(spec: mujoco.MjSpec, kp: dict[str, float], kv: dict[str, float]) -> None:
    """The servo gains of every arm joint (``"A/joint1"``) into the actuators of ``spec``."""
    for name in kp:
        target, feedforward = spec.actuator(f"{name}/target"), spec.actuator(f"{name}/feedforward")
        target.gainprm[0] = kp[name]
        target.biasprm[1] = -kp[name]
        feedforward.gainprm[0] = kv[name]
        feedforward.biasprm[2] = -kv[name]


def build_scene(layout: SceneLayout, *, rates: SimRates | None = None, gains: ServoGains | None = None,
                intrinsics: CameraIntrinsics | None = None,
                arms: tuple[Arm | None, Arm | None] = (None, None),
                grasped: str = "cube") -> Scene:
    """Generate, compile and index the MuJoCo scene of a layout (two passes, module docstring).

    ``arms``: the arms built from this layout (their URDF models and tool frames), else the
    layout's files are read;
    ``grasped``: the layout object arm A grasps."""
    rates = rates or SimRates()
    gains = gains or ServoGains()
    intrinsics = intrinsics or CameraIntrinsics()
    if grasped not in layout.objects:
        raise LayoutError(f"the MuJoCo plant needs the object arm A grasps ({grasped!r}) in the layout")
    specs = (arm_spec(layout.arm_a, ARM_PREFIXES[0], arms[0]), arm_spec(layout.arm_b, ARM_PREFIXES[1], arms[1]))
    spec = scene_spec(layout, specs, rates=rates, gains=gains, intrinsics=intrinsics, grasped=grasped)
    first = _compile(spec)
    inertia = _joint_inertia(first, (_arm_index(first, specs[0]), _arm_index(first, specs[1])))
    w, zeta = gains.omega, gains.damping_ratio
    kp = {name: m_ii * w * w for name, m_ii in inertia.items()}
    kv = {name: 2.0 * zeta * m_ii * w for name, m_ii in inertia.items()}
    _set_gains(spec, kp, kv)
    model = _compile(spec)
    # the objects' tags are visual only: MuJoCo's body sizes (the sleep test's length scale) without them
    ignore_in_body_sizes(model, [g for g in range(model.ngeom) if is_tag_geom(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "")])
    xml = spec.to_xml()
    arm_a, arm_b = _arm_index(model, specs[0]), _arm_index(model, specs[1])
    owner = np.full(model.ngeom, OWNER_NONE, dtype=np.int8)
    owner[arm_a.geoms] = OWNER_A
    owner[arm_b.geoms] = OWNER_B
    objects = {}
    for name, obj in layout.objects.items():
        body = _id(model, mujoco.mjtObj.mjOBJ_BODY, f"{OBJECT_PREFIX}/{name}")
        objects[name] = ObjectIndex(name, body, _id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{OBJECT_PREFIX}/{name}"),
                                    int(model.jnt_qposadr[model.body_jntadr[body]]), np.array(obj.size, float),
                                    np.array(obj.position, float))
    conveyor = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{ENV_PREFIX}/{CONVEYOR_OBSTACLE}"))
    if conveyor >= 0 and int(model.geom_type[conveyor]) != int(mujoco.mjtGeom.mjGEOM_BOX):
        conveyor = -1
    grip = tuple(_sensor_adr(model, GRIP_CONTACT_SENSOR.format(joint=f"{arm_a.spec.prefix}/{j.name}"))
                 for j in arm_a.spec.gripper)
    return Scene(layout, xml, model, arm_a, arm_b, objects, owner, conveyor,
                 _id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME), kp, kv,
                 _sensor_adr(model, AB_CONTACT_SENSOR), grip, spec)


def _sensor_adr(model: mujoco.MjModel, name: str) -> int:
    return int(model.sensor_adr[_id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)])
