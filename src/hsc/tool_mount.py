"""A gripper or a camera mounted on an arm whose URDF has none: one augmented URDF for every reader.

A vendor arm usually ends in a bare flange (the UR5's ``tool0``). The layout's ``[arm_a] gripper``
and ``[arm_b] camera`` options (docs/scene-layout.md) say what to do:

- ``gripper = "urdf"`` (default): the URDF as it is (its own fingers, if any: moving joints off
  the root-to-tool chain). ``"auto"``: when the URDF has no such joints, the paper's 2-finger
  parallel gripper (:func:`hsc.robots.viper._gripper`: body 0.085 m, fingers 0.055 m, stroke
  2 x 0.0425 m, prismatic finger joints ``finger_left_joint`` / ``finger_right_joint`` with
  velocity 0.15 m/s and effort 235 N) is attached to the tool frame, and the arm's tool frame
  becomes ``gripper_tcp`` between the finger pads, 0.135 m along the tool frame's z axis. With
  fingers in the URDF, ``"auto"`` keeps them. ``"none"``: no gripper; the URDF's finger joints,
  if any, are welded (made fixed) at their ``locked_joints`` value (else 0 clamped into their
  limits), so the plant does not actuate them.
- ``camera = "urdf"`` (default): B's camera is its tool frame, as the URDF has it. ``"auto"``:
  when the URDF has no link whose name contains ``camera``, the paper's camera body
  (:func:`hsc.robots.viper._camera`: a 0.07 x 0.06 x 0.08 m box) is attached to the tool frame and
  the tool frame becomes its optical frame ``camera_optical`` (z forward, 0.08 m along the tool
  frame's z axis).

:func:`mounted_urdf` returns the augmented :class:`~hsc.urdf_model.UrdfModel` (same folder, so
meshes resolve as before) and the tool frame. Pinocchio (:class:`hsc.arm.Arm`: kinematics, the
tool frame, the generated sphere model, which then has spheres for the gripper body and fingers
on the wrist joint) and MuJoCo's import (:mod:`hsc.sim.mjcf`: the finger slides with their
position servos, grasp sensors) both read that one text, so they agree.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import numpy as np

from hsc.errors import LayoutError, ModelError
from hsc.file_input import read_text_input
from hsc.geometry import matrix_to_rpy, pose_matrix
from hsc.layout import CAMERA_OPTIONS, GRIPPER_OPTIONS
from hsc.robots.dh import homogeneous
from hsc.robots.viper import _camera, _gripper
from hsc.urdf_model import JointInfo, UrdfModel

GRIPPER_TCP = "gripper_tcp"
CAMERA_OPTICAL = "camera_optical"
# the links and joints the generators add (a URDF that already has one of these names is refused)
_GRIPPER_NAMES = ("gripper_body", "finger_left", "finger_right", GRIPPER_TCP, "finger_left_joint",
                  "finger_right_joint", "gripper_to_tcp")
_CAMERA_NAMES = ("camera_body", CAMERA_OPTICAL, "camera_to_optical")


def finger_joints(urdf: UrdfModel, tool_frame: str) -> tuple[JointInfo, ...]:
    """Moving joints off the root-to-``tool_frame`` chain: the URDF's own gripper, if any."""
    chain = {j.name for j in urdf.chain_to(tool_frame)}
    return tuple(j for j in urdf.joints() if j.moving and j.name not in chain)


def has_camera(urdf: UrdfModel) -> bool:
    """Whether a link's name contains ``camera`` (the rule of ``camera = "auto"``)."""
    return any("camera" in link.lower() for link in urdf.links)


def mounted_urdf(urdf: UrdfModel, tool_frame: str, *, gripper: str = "urdf", camera: str = "urdf",
                 locked_joints: Mapping[str, float] | None = None) -> tuple[UrdfModel, str]:
    """(the URDF with what the options attach, the arm's tool frame) (module docstring).

    With nothing to attach or weld, ``urdf`` itself is returned (the same object, text unchanged)."""
    if gripper not in GRIPPER_OPTIONS:
        raise LayoutError(f"gripper must be one of {', '.join(GRIPPER_OPTIONS)}, got {gripper!r}")
    if camera not in CAMERA_OPTIONS:
        raise LayoutError(f"camera must be one of {', '.join(CAMERA_OPTIONS)}, got {camera!r}")
    if tool_frame not in urdf.links:
        raise ModelError(f"{urdf.where}: tool frame {tool_frame!r} must be a link to mount a gripper or camera on")
    fingers = finger_joints(urdf, tool_frame)
    add_gripper = gripper == "auto" and not fingers
    weld = fingers if gripper == "none" else ()
    add_camera = camera == "auto" and not has_camera(urdf)
    if not (add_gripper or weld or add_camera):
        return urdf, tool_frame
    robot = urdf.element_tree()
    tool, notes = tool_frame, []
    if weld:
        _weld(robot, {j.name: j for j in weld}, locked_joints or {})
        notes.append("fingers welded")
    if add_gripper:
        _refuse_clashes(urdf, _GRIPPER_NAMES, "gripper")
        _gripper(robot, parent=tool)
        tool = GRIPPER_TCP
        notes.append(f"gripper on {tool_frame}")
    if add_camera:
        _refuse_clashes(urdf, _CAMERA_NAMES, "camera")
        _camera(robot, parent=tool)
        tool = CAMERA_OPTICAL
        notes.append(f"camera on {tool_frame}")
    text = ET.tostring(robot, encoding="unicode")
    return UrdfModel(text, urdf.folder, f"{urdf.where} ({', '.join(notes)})"), tool


def _refuse_clashes(urdf: UrdfModel, names: tuple[str, ...], what: str) -> None:
    taken = set(urdf.links) | {j.name for j in urdf.joints()}
    clash = sorted(taken.intersection(names))
    if clash:
        raise ModelError(f"{urdf.where}: cannot attach a {what}: the URDF already has {', '.join(clash)}")


def _weld(robot: ET.Element, joints: Mapping[str, JointInfo], locked: Mapping[str, float]) -> None:
    """Each joint of ``joints`` fixed at its locked value: origin T_parent_child(value), type fixed."""
    for element in robot.findall("joint"):
        info = joints.get(str(element.get("name")))
        if info is None:
            continue
        value = float(locked.get(info.name, min(max(0.0, info.lower), info.upper)))
        if not math.isfinite(value):
            raise ModelError(f"locked value of {info.name!r} is not finite")
        origin = element.find("origin")
        xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
        rpy = np.array([float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()])
        axis_el = element.find("axis")
        axis = np.array([float(v) for v in (axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0").split()])
        axis = axis / np.linalg.norm(axis)
        T = pose_matrix(xyz, rpy)
        if info.type == "prismatic":
            motion = homogeneous(np.eye(3), axis * value)
        else:  # revolute or continuous: Rodrigues' rotation about the axis
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            R = np.eye(3) + math.sin(value) * K + (1 - math.cos(value)) * K @ K
            motion = homogeneous(R, np.zeros(3))
        T = T @ motion
        for tag in ("origin", "axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
            for child in element.findall(tag):
                element.remove(child)
        element.set("type", "fixed")
        fmt = lambda v: " ".join(f"{float(x):.12g}" for x in v)  # noqa: E731
        element.insert(0, ET.Element("origin", xyz=fmt(T[:3, 3]), rpy=fmt(matrix_to_rpy(T[:3, :3]))))


@lru_cache(maxsize=32)
def _mounted_cached(path: Path, text: str, tool_frame: str, gripper: str, camera: str,
                    locked: tuple[tuple[str, float], ...]) -> tuple[UrdfModel, str]:
    urdf = UrdfModel(text, path.resolve().parent, str(path))
    return mounted_urdf(urdf, tool_frame, gripper=gripper, camera=camera, locked_joints=dict(locked))


def layout_urdf(path: Path, tool_frame: str, gripper: str = "urdf", camera: str = "urdf",
                locked_joints: Mapping[str, float] | None = None) -> tuple[UrdfModel, str]:
    """:func:`mounted_urdf` of a layout arm's file: the file read once per call, the model built
    once per (file content, options)."""
    text = read_text_input(path, "URDF", ModelError)
    locked = tuple(sorted((locked_joints or {}).items()))
    return _mounted_cached(Path(path), text, tool_frame, gripper, camera, locked)


__all__ = ["CAMERA_OPTIONS", "GRIPPER_OPTIONS", "GRIPPER_TCP", "finger_joints", "has_camera", "layout_urdf",
           "mounted_urdf"]
