"""URDF generator for the paper's arms: Adept Viper s850 (+ gripper) and s650 (+ camera).

Kinematics from the standard DH tables of ViSP's vpViper850 / vpViper650 (see
docs/frames-and-units.md), joint position limits from ViSP, joint speed limits from the reference table.
Collision geometry is made of primitives (cylinders along the link segments, boxes for the
gripper and camera) sized to the real arms' housings; the sphere models are generated from it.
The shipped files ``viper850.urdf`` and ``viper650.urdf`` are the output of :func:`write_all`,
and a test checks that they are up to date.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hsc.geometry import matrix_to_rpy
from hsc.robots.dh import DHRow, homogeneous, joint_origins_from_dh, last_fixed_part

DEG = math.pi / 180.0

# ViSP software limits, identical for both models [deg].
VIPER_Q_MIN_DEG = (-170.0, -190.0, -29.0, -190.0, -120.0, -360.0)
VIPER_Q_MAX_DEG = (170.0, 45.0, 256.0, 190.0, 120.0, 360.0)
VIPER_D6 = 0.080 + 0.1016  # flange incl. tool changer [m]


def viper_dh(a1: float, a2: float, a3: float, d1: float, d4: float) -> list[DHRow]:
    """The six revolute rows of ViSP's Viper model (standard DH)."""
    return [
        DHRow(a=a1, d=d1, alpha=-math.pi / 2),
        DHRow(a=a2, d=0.0, alpha=0.0),
        DHRow(a=a3, d=0.0, alpha=-math.pi / 2, theta_offset=-math.pi),
        DHRow(a=0.0, d=d4, alpha=math.pi / 2),
        DHRow(a=0.0, d=0.0, alpha=-math.pi / 2),
        DHRow(a=0.0, d=0.0, alpha=0.0, theta_offset=-math.pi),
    ]


@dataclass(frozen=True)
class Cylinder:
    """Collision cylinder between two points of a link frame [m]."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Box:
    """Collision box [m]: centre and full size in the link frame, axes aligned with it."""

    centre: tuple[float, float, float]
    size: tuple[float, float, float]


@dataclass(frozen=True)
class ViperSpec:
    name: str
    a1: float
    a2: float
    a3: float
    d1: float
    d4: float
    velocity_limits_deg: tuple[float, ...]
    link_radii: dict[str, float] = field(default_factory=dict)

    @property
    def dh(self) -> list[DHRow]:
        return viper_dh(self.a1, self.a2, self.a3, self.d1, self.d4)


VIPER_850 = ViperSpec(
    name="viper850",
    a1=0.075, a2=0.365, a3=0.090, d1=0.335, d4=0.405,
    velocity_limits_deg=(250.0, 250.0, 250.0, 375.0, 375.0, 600.0),
    link_radii={"base": 0.10, "link1": 0.09, "link2": 0.075, "link3": 0.07,
                "link4": 0.055, "link5": 0.05, "link6": 0.04},
)
VIPER_650 = ViperSpec(
    name="viper650",
    a1=0.075, a2=0.270, a3=0.090, d1=0.335, d4=0.295,
    velocity_limits_deg=(328.0, 300.0, 375.0, 375.0, 375.0, 600.0),
    link_radii={"base": 0.10, "link1": 0.09, "link2": 0.07, "link3": 0.065,
                "link4": 0.05, "link5": 0.05, "link6": 0.04},
)


def _collision_geometry(spec: ViperSpec) -> dict[str, list[Cylinder | Box]]:
    """Primitives per link, in URDF link frames (link i = DH frame i-1 turned by theta_i)."""
    r = spec.link_radii
    return {
        "base_link": [Cylinder((0, 0, 0.0), (0, 0, 0.20), r["base"])],
        # turret: column up to the shoulder, then along x to the J2 axis
        "link1": [Cylinder((0, 0, 0.20), (0, 0, spec.d1), r["link1"]),
                  Cylinder((0, 0, spec.d1), (spec.a1, 0, spec.d1), r["link1"])],
        "link2": [Cylinder((0, 0, 0), (spec.a2, 0, 0), r["link2"])],
        "link3": [Cylinder((0, 0, 0), (spec.a3, 0, 0), r["link3"])],
        "link4": [Cylinder((0, 0, 0), (0, 0, spec.d4 - 0.06), r["link4"])],
        "link5": [Cylinder((0, 0, -0.03), (0, 0, 0.03), r["link5"])],
        "link6": [Cylinder((0, 0, 0.0), (0, 0, VIPER_D6), r["link6"])],
    }


def _fmt(values: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(T[:3, 3]), rpy=_fmt(matrix_to_rpy(T[:3, :3])))


def _add_collision(link: ET.Element, shape: Cylinder | Box) -> None:
    collision = ET.SubElement(link, "collision")
    if isinstance(shape, Box):
        ET.SubElement(collision, "origin", xyz=_fmt(shape.centre), rpy="0 0 0")
        geometry = ET.SubElement(collision, "geometry")
        ET.SubElement(geometry, "box", size=_fmt(shape.size))
        return
    start, end = np.array(shape.start, float), np.array(shape.end, float)
    axis = end - start
    length = float(np.linalg.norm(axis))
    z = axis / length
    # rotation taking the cylinder's z axis onto the segment direction
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    ET.SubElement(collision, "origin", xyz=_fmt((start + end) / 2), rpy=_fmt(matrix_to_rpy(R)))
    geometry = ET.SubElement(collision, "geometry")
    ET.SubElement(geometry, "cylinder", radius=f"{shape.radius:.12g}", length=f"{length:.12g}")


def _fixed_joint(robot: ET.Element, name: str, parent: str, child: str, T: np.ndarray) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type="fixed")
    _origin(joint, T)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)


def _gripper(robot: ET.Element, parent: str = "flange") -> None:
    """A 2-finger parallel gripper about the size of a Robotiq 2F-85, on the flange (or link ``parent``;
    :mod:`hsc.tool_mount` puts it on a vendor arm's tool frame).

    Body 0.085 m long, fingers 0.055 m long with a 0.085 m stroke; TCP between the finger pads,
    0.135 m from the flange. The finger joints are prismatic (opening per finger, 0..0.0425 m);
    the arm model locks them, the simulator actuates them.
    """
    body = ET.SubElement(robot, "link", name="gripper_body")
    _add_collision(body, Cylinder((0, 0, 0.0), (0, 0, 0.085), 0.045))
    _fixed_joint(robot, f"{parent}_to_gripper", parent, "gripper_body", np.eye(4))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        finger = ET.SubElement(robot, "link", name=f"finger_{side}")
        _add_collision(finger, Box((0.0, 0.0, 0.0275), (0.012, 0.022, 0.055)))
        joint = ET.SubElement(robot, "joint", name=f"finger_{side}_joint", type="prismatic")
        _origin(joint, homogeneous(np.eye(3), np.array([sign * 0.006, 0.0, 0.085])))
        ET.SubElement(joint, "parent", link="gripper_body")
        ET.SubElement(joint, "child", link=f"finger_{side}")
        ET.SubElement(joint, "axis", xyz=_fmt((sign, 0.0, 0.0)))
        ET.SubElement(joint, "limit", lower="0", upper="0.0425", effort="235", velocity="0.15")
    ET.SubElement(robot, "link", name="gripper_tcp")
    _fixed_joint(robot, "gripper_to_tcp", "gripper_body", "gripper_tcp",
                 homogeneous(np.eye(3), np.array([0.0, 0.0, 0.135])))


def _camera(robot: ET.Element, parent: str = "flange") -> None:
    """A camera body on the flange (or link ``parent``), optical frame at its front face (z = optical axis)."""
    body = ET.SubElement(robot, "link", name="camera_body")
    _add_collision(body, Box((0.0, 0.0, 0.04), (0.07, 0.06, 0.08)))
    _fixed_joint(robot, f"{parent}_to_camera", parent, "camera_body", np.eye(4))
    ET.SubElement(robot, "link", name="camera_optical")
    _fixed_joint(robot, "camera_to_optical", "camera_body", "camera_optical",
                 homogeneous(np.eye(3), np.array([0.0, 0.0, 0.08])))


def viper_urdf(spec: ViperSpec, tool: str) -> str:
    """URDF text of a Viper arm with ``tool`` = ``"gripper"`` or ``"camera"``."""
    robot = ET.Element("robot", name=f"{spec.name}_{tool}")
    geometry = _collision_geometry(spec)
    links = ["base_link"] + [f"link{i}" for i in range(1, 7)]
    for name in links:
        link = ET.SubElement(robot, "link", name=name)
        for shape in geometry[name]:
            _add_collision(link, shape)
    origins = joint_origins_from_dh(spec.dh)
    for i, T in enumerate(origins):
        joint = ET.SubElement(robot, "joint", name=f"joint{i + 1}", type="revolute")
        _origin(joint, T)
        ET.SubElement(joint, "parent", link=links[i])
        ET.SubElement(joint, "child", link=links[i + 1])
        ET.SubElement(joint, "axis", xyz="0 0 1")
        ET.SubElement(joint, "limit",
                      lower=f"{VIPER_Q_MIN_DEG[i] * DEG:.12g}", upper=f"{VIPER_Q_MAX_DEG[i] * DEG:.12g}",
                      effort="100", velocity=f"{spec.velocity_limits_deg[i] * DEG:.12g}")
    ET.SubElement(robot, "link", name="flange")
    T_flange = last_fixed_part(spec.dh) @ homogeneous(np.eye(3), np.array([0.0, 0.0, VIPER_D6]))
    _fixed_joint(robot, "link6_to_flange", "link6", "flange", T_flange)
    if tool == "gripper":
        _gripper(robot)
    elif tool == "camera":
        _camera(robot)
    else:
        raise ValueError(f"unknown tool {tool!r}: expected 'gripper' or 'camera'")
    ET.indent(robot)
    header = ("<?xml version=\"1.0\"?>\n"
              f"<!-- Generated by hsc.robots.viper from ViSP's DH table of the {spec.name}. -->\n")
    return header + ET.tostring(robot, encoding="unicode") + "\n"


PAPER_ROBOT_FILES = {"viper850.urdf": (VIPER_850, "gripper"), "viper650.urdf": (VIPER_650, "camera")}


def write_all(directory: Path) -> list[Path]:
    """Write the paper's two URDFs into ``directory``."""
    written = []
    for filename, (spec, tool) in PAPER_ROBOT_FILES.items():
        path = Path(directory) / filename
        path.write_text(viper_urdf(spec, tool))
        written.append(path)
    return written
