"""Arm models: flange poses against ViSP's closed form, generic URDF loading, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import hsc
import hsc.placement_rows
from hsc.robots import ROBOTS_DIR, viper
from hsc.robots.dh import dh_chain, homogeneous
from hsc.spheres import LinkSpheres, SphereModel


def visp_closed_form(q: np.ndarray, spec: viper.ViperSpec) -> tuple[np.ndarray, np.ndarray]:
    """Third column of the rotation and the translation of ViSP's fMe (reference formulas)."""
    a1, a2, a3, d1, d4, d6 = spec.a1, spec.a2, spec.a3, spec.d1, spec.d4, viper.VIPER_D6
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    c4, s4 = math.cos(q[3]), math.sin(q[3])
    c5, s5 = math.cos(q[4]), math.sin(q[4])
    r13 = c1 * (c23 * c4 * s5 + s23 * c5) - s1 * s4 * s5
    r23 = s1 * (c23 * c4 * s5 + s23 * c5) + c1 * s4 * s5
    r33 = -s23 * c4 * s5 + c23 * c5
    common = c23 * (c4 * s5 * d6 - a3) + s23 * (c5 * d6 + d4) + a1 + a2 * c2
    tx = c1 * common - s1 * s4 * s5 * d6
    ty = s1 * common + c1 * s4 * s5 * d6
    tz = s23 * (a3 - c4 * s5 * d6) + c23 * (c5 * d6 + d4) - a2 * s2 + d1
    return np.array([r13, r23, r33]), np.array([tx, ty, tz])


@pytest.mark.parametrize("filename", ["viper850.urdf", "viper650.urdf"])
def test_flange_pose_matches_visp(filename: str) -> None:
    spec, _tool = viper.PAPER_ROBOT_FILES[filename]
    base = homogeneous(np.eye(3), np.array([0.3, -0.2, 0.1]))  # flange_pose is in the base frame
    arm = hsc.Arm.from_urdf(ROBOTS_DIR / filename, tool_frame="flange", flange_frame="flange", base_pose=base)
    T_flange = homogeneous(np.eye(3), np.array([0.0, 0.0, viper.VIPER_D6]))
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = arm.random_configuration(rng)
        T = arm.flange_pose(q)
        z_axis, t = visp_closed_form(q, spec)
        assert np.abs(T[:3, 2] - z_axis).max() < 1e-9
        assert np.abs(T[:3, 3] - t).max() < 1e-9
        assert np.abs(T - dh_chain(spec.dh, q, T_flange)).max() < 1e-9  # the full matrix


def test_flange_at_zero_matches_reference() -> None:
    for filename, expected in (("viper850.urdf", (0.35, 0, 0.9216)), ("viper650.urdf", (0.255, 0, 0.8116))):
        arm = hsc.Arm.from_urdf(ROBOTS_DIR / filename, tool_frame="flange", flange_frame="flange")
        T = arm.flange_pose(np.zeros(6))
        assert np.allclose(T[:3, :3], np.eye(3), atol=1e-12)
        assert np.allclose(T[:3, 3], expected, atol=1e-12)


def test_shipped_urdfs_are_generated_from_the_dh_tables() -> None:
    for filename, (spec, tool) in viper.PAPER_ROBOT_FILES.items():
        assert (ROBOTS_DIR / filename).read_text() == viper.viper_urdf(spec, tool), filename


def test_paper_arms_limits(system: hsc.DualArmSystem) -> None:
    for arm in (system.arm_a, system.arm_b):
        assert arm.dof == 6
        assert np.allclose(np.degrees(arm.q_min), viper.VIPER_Q_MIN_DEG)
        assert np.allclose(np.degrees(arm.q_max), viper.VIPER_Q_MAX_DEG)
    assert np.allclose(np.degrees(system.arm_a.qdot_max), viper.VIPER_850.velocity_limits_deg)
    assert np.allclose(np.degrees(system.arm_b.qdot_max), viper.VIPER_650.velocity_limits_deg)
    # the gripper fingers are locked (open), not part of A's chain
    assert system.arm_a.joint_names == tuple(f"joint{i}" for i in range(1, 7))


def test_base_pose_moves_everything(system: hsc.DualArmSystem) -> None:
    q = system.arm_a.mid_configuration()
    local = hsc.Arm.from_urdf(ROBOTS_DIR / "viper850.urdf", tool_frame="gripper_tcp",
                              locked_joints=system.layout.arm_a.locked_joints)
    T = system.arm_a.T_world_base
    assert np.allclose(system.arm_a.tool_pose(q), T @ local.tool_pose(q), atol=1e-12)
    ka, kl = system.arm_a.kinematics(q), local.kinematics(q)
    assert np.allclose(ka.sphere_centres, kl.sphere_centres @ T[:3, :3].T + T[:3, 3], atol=1e-12)
    assert np.allclose(ka.J_tool[:3], T[:3, :3] @ kl.J_tool[:3], atol=1e-12)


def test_seven_dof_arm_end_to_end(seven_dof_system: hsc.DualArmSystem) -> None:
    arm = seven_dof_system.arm_a
    assert arm.dof == 7
    kin = arm.kinematics(arm.mid_configuration() + 0.3)
    assert kin.J_tool.shape == (6, 7) and kin.dJ_tool_dq.shape == (7, 6, 7)
    assert kin.sphere_jacobians.shape == (len(arm.sphere_radii), 3, 7)
    q_b = seven_dof_system.arm_b.mid_configuration()
    H, ga, gb = seven_dof_system.cost.value_and_grad(arm.mid_configuration() + 0.3, q_b)
    assert np.isfinite(H) and ga.shape == (7,) and gb.shape == (6,)


def test_kinematics_rejects_bad_q(system: hsc.DualArmSystem) -> None:
    arm = system.arm_a
    with pytest.raises(hsc.InvalidConfiguration, match="shape"):
        arm.kinematics(np.zeros(5))
    with pytest.raises(hsc.InvalidConfiguration, match="non-finite"):
        arm.kinematics(np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(hsc.InvalidConfiguration, match="non-finite"):
        arm.kinematics(np.array([0, 0, np.inf, 0, 0, 0]))


def test_kinematics_many_equals_the_snapshots(system: hsc.DualArmSystem, seven_dof_system: hsc.DualArmSystem) -> None:
    """Arm.kinematics_many (the stiffness bound's difference steps): every row bitwise the snapshot's,
    for more rows than its pose buffer first holds, then fewer (the buffer is reused)."""
    rng = np.random.default_rng(2)
    for arm in (system.arm_a, system.arm_b, seven_dof_system.arm_a):
        for m in (9, 1, 3):
            Q = np.array([arm.random_configuration(rng) for _ in range(m)])
            stacked = arm.kinematics_many(Q)
            for k in range(m):
                kin = arm.kinematics(Q[k])
                for got, want in zip(stacked, (kin.q, kin.J_tool, kin.dJ_tool_dq, kin.sphere_centres,
                                               kin.sphere_jacobians), strict=True):
                    assert got.shape[1:] == want.shape and np.array_equal(got[k], want)
    arm = system.arm_a
    with pytest.raises(hsc.InvalidConfiguration, match="shape"):
        arm.kinematics_many(np.zeros((2, 5)))
    with pytest.raises(hsc.InvalidConfiguration, match="non-finite"):
        arm.kinematics_many(np.array([np.zeros(6), [0, 0, np.nan, 0, 0, 0]]))



def test_kinematics_without_live_pinocchio_views(system: hsc.DualArmSystem, monkeypatch: pytest.MonkeyPatch) -> None:
    """On a Pinocchio build whose placements and Jacobian are not views of its memory the arm copies
    them after each pass: the same snapshots to the last bit, and the sphere centres are the joint
    placements applied to the spheres' local centres."""
    paper = system.arm_a
    rng = np.random.default_rng(5)
    # spheres off every axis of their joint frames (the paper arm's lie in their joints' x-z planes)
    spheres = SphereModel(tuple(LinkSpheres(ls.link, ls.centres + rng.normal(0.0, 0.05, ls.centres.shape), ls.radii)
                                for ls in paper.sphere_model.links))
    live = hsc.Arm(paper.model, paper.tool_frame, spheres, name="live", T_world_base=paper.T_world_base)
    monkeypatch.setattr(hsc.placement_rows, "_placement_view", lambda *args: None)
    arm = hsc.Arm(paper.model, paper.tool_frame, spheres, name="copying", T_world_base=paper.T_world_base)
    arm._J_live = None
    assert not arm._joint_rows.live and not arm._tool_rows.live
    Q = np.array([arm.random_configuration(rng) for _ in range(4)])
    stacked = arm.kinematics_many(Q)
    fields = ("q", "T_world_tool", "J_tool", "dJ_tool_dq", "sphere_centres", "sphere_jacobians")
    for k, q in enumerate(Q):
        got, want = arm.kinematics(q), live.kinematics(q)
        for field in fields:
            assert np.array_equal(getattr(got, field), getattr(want, field)), field
        assert np.array_equal(got.T_world_tool, arm.data.oMf[arm._tool_id].homogeneous)
        oMi = [M.homogeneous for M in arm.data.oMi]
        for s, j in enumerate(arm.sphere_joint):
            np.testing.assert_allclose(got.sphere_centres[s], oMi[j][:3, :3] @ arm.sphere_local[s] + oMi[j][:3, 3],
                                       rtol=0, atol=1e-12)
        for index, field in enumerate(("J_tool", "dJ_tool_dq", "sphere_centres", "sphere_jacobians"), start=1):
            assert np.array_equal(stacked[index][k], getattr(want, field)), field

def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return path


def test_malformed_urdfs_raise_model_error(tmp_path: Path) -> None:
    cases = {
        "<robot name='x'><link name='a'>": "malformed",
        "<notarobot/>": "expected <robot>",
        "<robot name='x'><link name='a'/></robot>": "tool frame",
    }
    for text, message in cases.items():
        with pytest.raises(hsc.ModelError, match=message):
            hsc.Arm.from_urdf(_write(tmp_path, text), tool_frame="tool")
    with pytest.raises(hsc.ModelError, match="cannot read"):
        hsc.Arm.from_urdf(tmp_path / "missing.urdf", tool_frame="tool")
    planar = (ROBOTS_DIR / "viper650.urdf").read_text().replace(
        '<joint name="joint6" type="revolute">', '<joint name="joint6" type="planar">')
    with pytest.raises(hsc.ModelError, match="only revolute, continuous and prismatic"):
        hsc.Arm.from_urdf(_write(tmp_path, planar), tool_frame="camera_optical")
    bad_box = (ROBOTS_DIR / "viper650.urdf").read_text().replace('size="0.07 0.06 0.08"', 'size="0.07 -1 0.08"')
    with pytest.raises(hsc.ModelError, match="size 1 must be positive"):
        hsc.Arm.from_urdf(_write(tmp_path, bad_box), tool_frame="camera_optical")


def test_unknown_frames_and_bad_base_pose() -> None:
    with pytest.raises(hsc.ModelError, match="frames"):
        hsc.Arm.from_urdf(ROBOTS_DIR / "viper650.urdf", tool_frame="nope")
    with pytest.raises(hsc.InvalidConfiguration, match="rigid"):
        hsc.Arm.from_urdf(ROBOTS_DIR / "viper650.urdf", tool_frame="camera_optical", base_pose=2 * np.eye(4))
    with pytest.raises(hsc.ModelError, match="does not exist"):
        hsc.Arm.from_urdf(ROBOTS_DIR / "viper650.urdf", tool_frame="camera_optical", locked_joints={"x": 0.0})


ONE_JOINT_URDF = """<robot name="one">
  <link name="base"/>
  <link name="l1"><collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.05 0.05"/></geometry></collision></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="jt" type="fixed"><parent link="l1"/><child link="tool"/><origin xyz="0.4 0 0"/></joint>
</robot>
"""


def test_one_joint_arm_is_supported(tmp_path: Path, system: hsc.DualArmSystem) -> None:
    """A 1-joint arm (Pinocchio hands its (6, 1) Jacobian back as (6,)) gives the same
    kinematics as finite differences, and its cost and gradient are finite."""
    arm = hsc.Arm.from_urdf(_write(tmp_path, ONE_JOINT_URDF), tool_frame="tool",
                            base_pose=system.arm_a.T_world_base)
    assert arm.dof == 1
    q, h = np.array([0.3]), 1e-6
    kin = arm.kinematics(q)
    assert kin.J_tool.shape == (6, 1) and kin.dJ_tool_dq.shape == (1, 6, 1)
    dp = (arm.tool_pose(q + h)[:3, 3] - arm.tool_pose(q - h)[:3, 3]) / (2 * h)
    assert np.allclose(kin.J_tool[:3, 0], dp, atol=1e-6)
    assert np.allclose(np.linalg.norm(kin.J_tool[:3, 0]), 0.4)  # tool 0.4 m from the axis
    dJ = (arm.kinematics(q + h).J_tool - arm.kinematics(q - h).J_tool) / (2 * h)
    assert np.allclose(kin.dJ_tool_dq[0], dJ, atol=1e-5)
    one = hsc.DualArmSystem(arm, system.arm_b, system.environment, system.params)
    H, ga, gb = one.cost.value_and_grad(q, system.arm_b.mid_configuration())
    assert np.isfinite(H) and ga.shape == (1,) and np.all(np.isfinite(ga)) and gb.shape == (6,)
