"""The MuJoCo plant from vendor URDFs unchanged (MuJoCo's own URDF import): meshes, mass-0 links,
a mimic joint, base poses and per-arm prefixes (Panda as A with its hand, UR5 as B)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from vendor_robots import vendor_urdf

from hsc.layout import load_layout

CELL = """
name = "vendor"
[arm_a]
urdf = "{panda}"
tool_frame = "panda_hand_tcp"
base_xyz = [-0.25, -0.55, 0.0]
base_rpy = [0.0, 0.0, 1.5707963267948966]
locked_joints = {{ panda_finger_joint1 = 0.04, panda_finger_joint2 = 0.04 }}
[arm_b]
urdf = "{ur5}"
tool_frame = "tool0"
base_xyz = [0.2, 0.55, 0.0]
base_rpy = [0.0, 0.0, -1.5707963267948966]
[[obstacle]]
type = "plane"
name = "floor"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[object.cube]
size = [0.05, 0.05, 0.05]
position = [0.0, 0.0, 0.025]
[object.parallelepiped]
size = [0.04, 0.04, 0.12]
position = [0.12, 0.03, 0.06]
"""


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    from hsc.sim import Plant

    path = tmp_path_factory.mktemp("cell") / "cell.toml"
    path.write_text(CELL.format(panda=vendor_urdf("panda"), ur5=vendor_urdf("ur5")))
    return Plant(load_layout(path))


def test_vendor_plant_keeps_meshes_inertials_and_massless_frames(plant):
    m = plant.model
    geoms = np.concatenate([plant.scene.arm_a.geoms, plant.scene.arm_b.geoms])
    geom_types = {int(m.geom_type[g]) for g in geoms}
    assert int(mujoco.mjtGeom.mjGEOM_MESH) in geom_types  # the collision meshes, not capsules
    body = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for name in
            ("A/panda_link1", "A/panda_link8", "B/tool0", "B/upper_arm_link")}
    assert min(body.values()) >= 0  # every link a body, with the arm's prefix
    assert m.body_mass[body["A/panda_link1"]] == pytest.approx(4.970684)  # the URDF's <inertial>
    assert m.body_mass[body["B/upper_arm_link"]] == pytest.approx(8.393)
    assert m.body_mass[body["A/panda_link8"]] == 0.0 and m.body_mass[body["B/tool0"]] == 0.0  # mass-0 frames
    assert [j.name for j in plant.scene.arm_a.spec.gripper] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert m.neq == 1  # the Panda's mimic finger joint
    # joint torques limited to the URDF efforts (87 N m on the Panda's joint 1, 150 on the UR5's)
    j1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "A/panda_joint1")
    jb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "B/shoulder_pan_joint")
    assert tuple(m.jnt_actfrcrange[j1]) == (-87.0, 87.0) and tuple(m.jnt_actfrcrange[jb]) == (-150.0, 150.0)


def test_vendor_plant_places_the_bases_and_follows_pinocchio(plant):
    d = mujoco.MjData(plant.model)
    root = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, "B/base_link")
    mujoco.mj_kinematics(plant.model, d)
    np.testing.assert_allclose(d.xpos[root], [0.2, 0.55, 0.0], atol=1e-12)
    np.testing.assert_allclose(d.xmat[root].reshape(3, 3)[:, 0], [0.0, -1.0, 0.0], atol=1e-12)
    # the camera of B sits in B's tool frame; tool sites match Pinocchio (checked at build, and here
    # after motion)
    assert mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_CAMERA, "B_camera") >= 0
    plant.reset(plant.arm_a.mid_configuration(), plant.arm_b.mid_configuration())
    for _ in range(20):
        state = plant.step(np.full(7, 0.2), np.full(6, 0.2), True)
    mujoco.mj_kinematics(plant.model, plant.data)  # mj_step leaves the sites one step behind qpos
    np.testing.assert_allclose(plant.data.site_xpos[plant.scene.arm_a.tool_site],
                               plant.arm_a.tool_pose(state.q_a)[:3, 3], atol=1e-9)
    assert state.q_a[0] > plant.arm_a.mid_configuration()[0] + 0.2 * 0.15  # the arm follows the command
    assert state.gripper_opening < 0.08  # the Panda's fingers close
