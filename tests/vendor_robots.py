"""Third-party URDFs for the tests: UR5 and Panda from the example-robot-data package (a test
dependency, in the dev extra), located among the installed package data, and every serial arm the
package ships (:func:`serial_arms`)."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest


def robots_dir() -> Path | None:
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    return None


def vendor_urdf(name: str) -> Path:
    """``"ur5"`` or ``"panda"``: the URDF file, or skip with the reason when the package is absent."""
    root = robots_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed (pip install -e '.[dev]')")
    return {"ur5": root / "ur_description" / "urdf" / "ur5_robot.urdf",
            "panda": root / "panda_description" / "urdf" / "panda.urdf"}[name]


TOOLS = {"ur5": "tool0", "panda": "panda_hand_tcp"}


# --- every serial arm of the package, listed from its URDFs ------------------------------------

MOVING = ("revolute", "continuous", "prismatic")
GRIPPER_WORDS = ("gripper", "jaw", "finger")  # the last joint of a serial chain that moves one of these is its gripper
TOOL_WORDS = ("tcp", "tool", "end_effector")  # among several fixed children, the tool frame's name has one of these


@dataclass(frozen=True)
class SerialArm:
    """A URDF of the package whose moving joints form one chain from the root (its gripper aside)."""

    urdf: Path
    tool: str  # the tool frame chosen by the rule of serial_arms
    joints: int  # moving joints on the chain to the tool frame (the gripper's are not)

    @property
    def name(self) -> str:
        return self.urdf.stem


def _serial_arm(path: Path) -> SerialArm | None:
    """The rule of :func:`serial_arms` for one URDF (None: not a fixed-base serial chain)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return None
    children: dict[str, list[tuple[str, str, str]]] = {}
    parents = set()
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            return None
        children.setdefault(str(parent.get("link")), []).append(
            (str(joint.get("name")), str(joint.get("type")), str(child.get("link"))))
        parents.add(str(child.get("link")))
    if any(j.get("type") in ("floating", "planar") for j in root.findall("joint")):
        return None
    roots = [str(link.get("name")) for link in root.findall("link") if link.get("name") not in parents]
    if len(roots) != 1:
        return None

    def moving_below(link: str) -> int:
        return sum((kind in MOVING) + moving_below(child) for _, kind, child in children.get(link, []))

    link, chain = roots[0], []  # chain: (joint, child link) of the moving joints from the root
    while True:
        branches = [b for b in children.get(link, []) if b[1] in MOVING or moving_below(b[2])]
        if len(branches) != 1:
            break
        name, kind, link = branches[0]
        if kind in MOVING:
            chain.append((name, link))
    # past the chain's end only parallel fingers: one moving joint in each branch
    if any((kind in MOVING) + moving_below(child) != 1 for _, kind, child in children.get(link, [])
           if kind in MOVING or moving_below(child)):
        return None
    if len(chain) < 2:
        return None
    end = link
    last, last_link = chain[-1]
    def gripper_like(joint: str, child: str) -> bool:
        return any(word in f"{joint} {child}".lower() for word in GRIPPER_WORDS)

    # a jaw at the chain's end, unless every joint is named so (a finger robot)
    if gripper_like(last, last_link) and not all(gripper_like(*joint) for joint in chain):
        chain = chain[:-1]
        end = next(parent for parent, kids in children.items() if any(k[0] == last for k in kids))
    while True:  # along fixed joints to the tool frame
        fixed = [child for _, kind, child in children.get(end, []) if kind == "fixed"]
        if len(fixed) > 1:
            fixed = [child for child in fixed if any(word in child.lower() for word in TOOL_WORDS)]
        if len(fixed) != 1:
            break
        end = fixed[0]
    return SerialArm(path, end, len(chain))


def serial_arms() -> list[SerialArm]:
    """Every URDF of example-robot-data whose moving joints form one chain from its root.

    Past the chain's end only parallel fingers (one moving joint per branch: the Panda's hand); a
    last joint named (or moving a link named) like a gripper, jaw or finger is the gripper unless
    all of them are (the SO-100's jaw, the Z1's gripper; not the three joints of a finger robot);
    at least 2 joints on the chain. The tool frame: the chain's last link (the gripper's parent
    when it has one), then along fixed joints while there is one child, or one named like a
    tool frame (tcp, tool, end_effector) among several. Legged robots, humanoids, hands and mobile
    manipulators branch before or inside their chains and are not listed; nor is a URDF without
    links (ur3.urdf, a xacro macro file)."""
    root = robots_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed (pip install -e '.[dev]')")
    arms = (_serial_arm(path) for path in sorted(root.rglob("*.urdf")))
    return [arm for arm in arms if arm is not None]
