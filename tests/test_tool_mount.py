"""A gripper mounted on a fingerless vendor arm (the UR5's bare tool0) and a camera on B (hsc.tool_mount):
the augmented URDF, the arm's tool frame and spheres, the plant's fingers, the layout options, and a
UR5-as-A cell from ``hsc layout init`` that runs a full SHR trial."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from vendor_robots import vendor_urdf

from hsc.arm import Arm
from hsc.cli import main
from hsc.errors import LayoutError, ModelError
from hsc.layout import load_layout
from hsc.robots import ROBOTS_DIR
from hsc.tool_mount import finger_joints, mounted_urdf
from hsc.urdf_model import UrdfModel

FINGERS = ("finger_left_joint", "finger_right_joint")


def _shift_z(d: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = d
    return T


def test_auto_gripper_on_the_ur5_puts_the_tool_at_the_fingertips_with_spheres_that_follow_it() -> None:
    urdf = UrdfModel.load(vendor_urdf("ur5"))
    assert finger_joints(urdf, "tool0") == ()
    mounted, tool = mounted_urdf(urdf, "tool0", gripper="auto")
    assert tool == "gripper_tcp"
    assert tuple(j.name for j in finger_joints(mounted, tool)) == FINGERS
    bare = Arm.from_urdf(vendor_urdf("ur5"), tool_frame="tool0")
    arm = Arm.from_urdf(mounted, tool_frame=tool, locked_joints=dict.fromkeys(FINGERS, 0.0425))
    assert arm.joint_names == bare.joint_names  # the fingers are not arm dof
    rng = np.random.default_rng(1)
    q1, q2 = arm.random_configuration(rng), arm.random_configuration(rng)
    for q in (q1, q2):  # TCP 0.135 m along tool0's z (the paper gripper's length)
        np.testing.assert_allclose(arm.tool_pose(q), bare.tool_pose(q) @ _shift_z(0.135), atol=1e-12)
    gripper_links = {"gripper_body", "finger_left", "finger_right"}
    assert gripper_links <= set(arm.sphere_links)
    mask = np.array([link in gripper_links for link in arm.sphere_links])
    local = []
    for q in (q1, q2):  # the gripper's spheres, seen from the tool frame, do not move
        kin = arm.kinematics(q)
        T_inv = np.linalg.inv(kin.T_world_tool)
        local.append(kin.sphere_centres[mask] @ T_inv[:3, :3].T + T_inv[:3, 3])
    np.testing.assert_allclose(local[0], local[1], atol=1e-9)
    fingers = [arm.sphere_links.index("finger_left"), arm.sphere_links.index("finger_right")]
    gap = np.linalg.norm(local[0][np.isin(np.flatnonzero(mask), fingers)][:, :2], axis=1)
    assert gap.min() > 0.04  # fingers locked open: 6 mm + 42.5 mm from the centre line
    for link in gripper_links:  # the generated spheres contain the gripper's boxes and cylinder
        assert arm.sphere_coverage[link].worst_outside < 0.005


def test_the_options_leave_urdfs_that_have_a_gripper_or_camera_alone() -> None:
    viper = UrdfModel.load(ROBOTS_DIR / "viper850.urdf")
    assert mounted_urdf(viper, "gripper_tcp", gripper="auto") == (viper, "gripper_tcp")  # its own fingers
    assert mounted_urdf(viper, "gripper_tcp") == (viper, "gripper_tcp")
    camera = UrdfModel.load(ROBOTS_DIR / "viper650.urdf")
    assert mounted_urdf(camera, "camera_optical", camera="auto") == (camera, "camera_optical")
    ur5 = UrdfModel.load(vendor_urdf("ur5"))
    taken = ur5.text.replace("</robot>", '<link name="gripper_body"/><joint name="x" type="fixed">'
                             '<parent link="tool0"/><child link="gripper_body"/></joint></robot>')
    with pytest.raises(ModelError, match="already has gripper_body"):  # refused, not overwritten
        mounted_urdf(UrdfModel(taken, ur5.folder, "ur5+"), "tool0", gripper="auto")


def test_gripper_none_welds_the_panda_fingers_where_they_were_locked() -> None:
    panda = UrdfModel.load(vendor_urdf("panda"))
    locked = {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.03}
    welded, tool = mounted_urdf(panda, "panda_hand_tcp", gripper="none", locked_joints=locked)
    assert tool == "panda_hand_tcp" and finger_joints(welded, tool) == ()
    original = Arm.from_urdf(panda, tool_frame=tool, locked_joints=locked)
    fixed = Arm.from_urdf(welded, tool_frame=tool)
    q = original.mid_configuration()
    for frame in ("panda_leftfinger", "panda_rightfinger", "panda_hand_tcp"):
        np.testing.assert_allclose(fixed.frame_pose(q, frame), original.frame_pose(q, frame), atol=1e-12)


def test_auto_camera_on_the_ur5_as_b_is_the_plants_camera(tmp_path) -> None:
    from hsc.sim.mjcf import CAMERA_NAME
    from hsc.sim.scene import build_scene
    from hsc.system import system_from_layout

    urdf = UrdfModel.load(vendor_urdf("ur5"))
    mounted, tool = mounted_urdf(urdf, "tool0", camera="auto")
    bare = Arm.from_urdf(urdf, tool_frame="tool0")
    arm = Arm.from_urdf(mounted, tool_frame=tool)
    q = bare.mid_configuration()
    assert tool == "camera_optical" and "camera_body" in arm.sphere_links
    np.testing.assert_allclose(arm.tool_pose(q), bare.tool_pose(q) @ _shift_z(0.08), atol=1e-12)
    path = tmp_path / "cell.toml"
    paper = (ROBOTS_DIR.parent / "data" / "paper_scene.toml").read_text()
    path.write_text(paper.replace('urdf = "viper650.urdf"', f'urdf = "{vendor_urdf("ur5")}"')
                    .replace('spheres = "viper650_spheres.toml"\n', "")
                    .replace('tool_frame = "camera_optical"', 'tool_frame = "tool0"\ncamera = "auto"')
                    .replace('flange_frame = "flange"\nbase_xyz = [0.2', 'base_xyz = [0.2'))
    layout = load_layout(path)
    assert layout.arm_b.camera == "auto"
    system = system_from_layout(layout)
    assert system.arm_b.tool_frame == "camera_optical"
    scene = build_scene(layout, arms=(system.arm_a, system.arm_b))
    m = scene.model
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
    assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.cam_bodyid[cam])) == "B/camera_optical"


def test_layout_options_are_checked(tmp_path) -> None:
    paper = (ROBOTS_DIR.parent / "data" / "paper_scene.toml").read_text()
    assert load_layout().arm_a.gripper == "urdf" and load_layout().arm_b.camera == "urdf"  # the defaults
    for overrides, message in (({"arm_a.gripper": "yes"}, "gripper must be one of urdf, auto, none"),
                               ({"arm_b.gripper": "auto"}, "only \\[arm_a\\] has a gripper"),
                               ({"arm_a.camera": "auto"}, "only \\[arm_b\\] has a camera"),
                               ({"arm_b.camera": "none"}, "camera must be one of urdf, auto")):
        with pytest.raises(LayoutError, match=message):
            load_layout(overrides=overrides)
    bad = tmp_path / "bad.toml"
    bad.write_text(paper.replace('tool_frame = "gripper_tcp"', 'tool_frame = "gripper_tcp"\ngripper = 3'))
    assert main(["trial", "--layout", str(bad), "--condition", "SHR", "--out", str(tmp_path / "t")]) == 2


@pytest.fixture(scope="module")
def ur5_cell(tmp_path_factory):
    path = tmp_path_factory.mktemp("ur5cell") / "cell.toml"
    assert main(["layout", "init", "--arm-a", str(vendor_urdf("ur5")), "--tool-a", "tool0", "--out", str(path)]) == 0
    return path


def test_layout_init_mounts_a_gripper_on_the_ur5_and_the_plant_actuates_it(ur5_cell) -> None:
    from hsc.sim import Plant
    from hsc.system import system_from_layout

    layout = load_layout(ur5_cell)
    assert layout.arm_a.gripper == "auto" and layout.arm_a.tool_frame == "tool0"
    assert layout.arm_a.locked_joints == dict.fromkeys(FINGERS, 0.0425)  # open
    assert set(layout.arm_a.environment_exclude_links) == {"finger_left", "finger_right"}
    system = system_from_layout(layout)
    assert system.arm_a.tool_frame == "gripper_tcp" and system.arm_a.dof == 6
    # the cost sees the gripper: its spheres enter h_C (A-B) and the body's h_E, the fingers' not h_E
    links = np.array(system.arm_a.sphere_links)
    assert {"gripper_body", "finger_left", "finger_right"} <= set(links)
    assert system.arm_a.sphere_in_environment[links == "gripper_body"].all()
    assert not system.arm_a.sphere_in_environment[np.isin(links, ["finger_left", "finger_right"])].any()
    plant = Plant(system)
    assert tuple(j.name for j in plant.scene.arm_a.spec.gripper) == FINGERS
    assert len(plant.scene.arm_a.gripper_target) == 2  # one position servo per finger slide
    m = plant.model
    for name in FINGERS:
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"A/{name}")
        assert m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
    q_a, q_b = system.configuration("home")
    state = plant.reset(q_a, q_b)
    assert state.gripper_opening == pytest.approx(0.085)  # both fingers open
    mujoco.mj_kinematics(plant.model, plant.data)
    np.testing.assert_allclose(plant.data.site_xpos[plant.scene.arm_a.tool_site],
                               system.arm_a.tool_pose(q_a)[:3, 3], atol=1e-9)  # plant and Pinocchio agree
    for _ in range(50):
        state = plant.step(np.zeros(6), np.zeros(6), True)
    assert state.gripper_opening < 0.085 - 0.01  # the fingers close on command


def test_shr_trial_from_the_ur5_cell_grasps_the_cube(ur5_cell, tmp_path) -> None:
    out = tmp_path / "trial"
    code = main(["trial", "--layout", str(ur5_cell), "--condition", "SHR", "--out", str(out), "--timeout", "60"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert code == 0 and metrics["success"] and metrics["reason"] == "lifted", metrics  # measured: 11.0 s
    assert metrics["collisions"] == 0
