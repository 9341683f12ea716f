"""Shared fixtures: the paper system and a 7-DoF arm of our own (no collision geometry, so its
spheres come from the link-segment rule)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import hsc
from hsc.geometry import matrix_to_rpy
from hsc.robots.dh import DHRow, joint_origins_from_dh, last_fixed_part

SEVEN_DOF_DH = [
    DHRow(a=0.0, d=0.34, alpha=-math.pi / 2),
    DHRow(a=0.0, d=0.0, alpha=math.pi / 2),
    DHRow(a=0.0, d=0.40, alpha=math.pi / 2),
    DHRow(a=0.0, d=0.0, alpha=-math.pi / 2),
    DHRow(a=0.0, d=0.40, alpha=-math.pi / 2),
    DHRow(a=0.0, d=0.0, alpha=math.pi / 2),
    DHRow(a=0.0, d=0.126, alpha=0.0),
]
SEVEN_DOF_LIMIT = math.radians(165.0)


def seven_dof_urdf() -> str:
    """A 7-DoF anthropomorphic arm (spherical shoulder and wrist) written from a DH table."""
    parts = ['<?xml version="1.0"?>', '<robot name="seven">', '  <link name="base"/>']
    parts += [f'  <link name="l{i}"/>' for i in range(1, 8)]
    links = ["base"] + [f"l{i}" for i in range(1, 8)]
    for i, T in enumerate(joint_origins_from_dh(SEVEN_DOF_DH)):
        rpy = " ".join(f"{v:.12g}" for v in matrix_to_rpy(T[:3, :3]))
        xyz = " ".join(f"{v:.12g}" for v in T[:3, 3])
        parts += [
            f'  <joint name="j{i + 1}" type="revolute">',
            f'    <origin xyz="{xyz}" rpy="{rpy}"/>',
            f'    <parent link="{links[i]}"/><child link="{links[i + 1]}"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{-SEVEN_DOF_LIMIT}" upper="{SEVEN_DOF_LIMIT}" effort="50" velocity="1.7"/>',
            "  </joint>",
        ]
    T = last_fixed_part(SEVEN_DOF_DH)
    xyz = " ".join(f"{v:.12g}" for v in T[:3, 3])
    rpy = " ".join(f"{v:.12g}" for v in matrix_to_rpy(T[:3, :3]))
    parts += ['  <link name="tool"/>', '  <joint name="tool_joint" type="fixed">',
              f'    <origin xyz="{xyz}" rpy="{rpy}"/>', '    <parent link="l7"/><child link="tool"/>',
              "  </joint>", "</robot>"]
    return "\n".join(parts) + "\n"


@pytest.fixture(scope="session")
def system() -> hsc.DualArmSystem:
    return hsc.paper_system()


@pytest.fixture(scope="session")
def seven_dof_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("robots") / "seven.urdf"
    path.write_text(seven_dof_urdf())
    return path


@pytest.fixture(scope="session")
def seven_dof_system(seven_dof_path: Path, system: hsc.DualArmSystem) -> hsc.DualArmSystem:
    """7-DoF arm as A, standing where the paper's arm A stands, against the paper's arm B."""
    T = system.arm_a.T_world_base
    arm7 = hsc.Arm.from_urdf(seven_dof_path, tool_frame="tool", base_pose=T, name="seven")
    return hsc.DualArmSystem(arm7, system.arm_b, system.environment, system.params)


def near(q: np.ndarray, arm: hsc.Arm, rng: np.random.Generator, scale: float) -> np.ndarray:
    """q perturbed by up to ``scale`` rad, kept inside the limits."""
    return np.clip(q + rng.uniform(-scale, scale, q.shape), arm.q_min + 1e-3, arm.q_max - 1e-3)
