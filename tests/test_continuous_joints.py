"""Continuous URDF joints (revolute without position limits): one angle per joint in the cost, the
controller and the plant; h_J has no term for them and the rate limiter never brakes them.

The PR2 of example-robot-data (its right arm: forearm and wrist roll are continuous) is the vendor
URDF for the cost and the controller; the UR5 with its wrist 3 made continuous (written here from the
vendor file) is arm B of a MuJoCo plant driven past +pi.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from test_vendor_plant import CELL
from vendor_robots import robots_dir, vendor_urdf

import hsc
from hsc.control.limits import JointRateLimiter
from hsc.costs import JointLimitCost, barrier
from hsc.layout import load_layout

CONTINUOUS = ("r_forearm_roll_joint", "r_wrist_roll_joint")


def _pr2() -> hsc.Arm:
    root = robots_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed (pip install -e '.[dev]')")
    base = np.eye(4)
    base[:3, 3] = [-0.9, -0.7, 0.0]
    arm = hsc.Arm.from_urdf(root / "pr2_description" / "urdf" / "pr2.urdf", tool_frame="r_gripper_tool_frame",
                            base_pose=base, name="A")
    arm.acceleration_max, arm.jerk_max = np.full(8, 7.5), np.full(8, 375.0)  # command limits (a layout's)
    return arm


@pytest.fixture(scope="module")
def system() -> hsc.DualArmSystem:
    paper = hsc.paper_system()
    return hsc.DualArmSystem(_pr2(), paper.arm_b, paper.environment, paper.params)


def _q_a(system: hsc.DualArmSystem) -> np.ndarray:
    arm = system.arm_a
    q = arm.mid_configuration()
    for name, value in zip(CONTINUOUS, (3.6, -4.1), strict=True):  # past +-pi: no wrap, no limit
        q[arm.joint_names.index(name)] = value
    k = arm.joint_names.index("r_elbow_flex_joint")
    q[k] = arm.q_min[k] + 0.2 * arm.joint_range()[k]  # off the centre: its h_J gradient is not 0
    return q


def test_continuous_joints_have_one_angle_and_no_position_limits(system) -> None:
    arm = system.arm_a
    assert arm.dof == 8 and arm.model.nq == arm.model.nv == 8  # torso + 7 arm joints, nq = nv
    unbounded = {name for name, b in zip(arm.joint_names, arm.bounded, strict=True) if not b}
    assert unbounded == set(CONTINUOUS)
    k = arm.joint_names.index("r_wrist_roll_joint")
    assert arm.q_min[k] == -math.inf and arm.q_max[k] == math.inf
    assert arm.qdot_max[k] == pytest.approx(3.6)  # the URDF's velocity limit kept
    lo, hi = arm.sampling_bounds()
    assert (lo[k], hi[k]) == (-math.pi, math.pi) and arm.mid_configuration()[k] == 0.0
    q = _q_a(system)
    turn = q.copy()
    turn[k] += 2.0 * math.pi  # one more turn: the same pose
    np.testing.assert_allclose(arm.tool_pose(turn), arm.tool_pose(q), atol=1e-12)


def test_cost_gradient_matches_finite_differences_and_h_j_skips_continuous_joints(system) -> None:
    arm_a, q_a = system.arm_a, _q_a(system)
    q_b = system.arm_b.mid_configuration()
    value, grad_a, grad_b = system.cost.value_and_grad(q_a, q_b)
    assert math.isfinite(value) and np.all(np.isfinite(grad_a))
    h = 1e-6
    numeric = np.array([(system.cost.value_and_grad(q_a + h * e, q_b)[0] - system.cost.value_and_grad(
        q_a - h * e, q_b)[0]) / (2 * h) for e in np.eye(arm_a.dof)])
    np.testing.assert_allclose(grad_a, numeric, rtol=1e-5, atol=1e-7 * max(1.0, abs(value)))
    h_j = JointLimitCost(0, arm_a, system.arm_b, system.params.cost.joint_limits)
    kin = arm_a.kinematics(q_a)
    term = h_j.evaluate(kin, system.arm_b.kinematics(q_b))
    assert math.isfinite(term.value) and term.value > 0.0 and not term.violated
    for name in CONTINUOUS:
        assert term.grad_a[arm_a.joint_names.index(name)] == 0.0
    far = q_a.copy()
    for name in CONTINUOUS:
        far[arm_a.joint_names.index(name)] = 1e3  # any angle: h_J does not change
    assert h_j.evaluate(arm_a.kinematics(far), system.arm_b.kinematics(q_b)).value == term.value
    # h_J is eq 3 summed over the bounded joints alone
    p = system.params.cost.joint_limits
    b = arm_a.bounded
    span = arm_a.joint_range()[b]
    up, _ = barrier((arm_a.q_max[b] - q_a[b]) / span, p)
    down, _ = barrier((q_a[b] - arm_a.q_min[b]) / span, p)
    assert term.value == pytest.approx(float(up.sum() + down.sum()), rel=1e-12)
    # a bounded joint still has its barrier
    assert term.grad_a[arm_a.joint_names.index("r_elbow_flex_joint")] < 0.0


def test_controller_steps_and_the_limiter_never_brakes_a_continuous_joint(system) -> None:
    arm_a, q_a = system.arm_a, _q_a(system)
    q_b = system.arm_b.mid_configuration()
    controller = hsc.SharedController(system, hsc.Condition.parse("SHR"))
    T_tool = arm_a.tool_pose(q_a)
    obj = T_tool[:3, 3] + 0.4 * T_tool[:3, 2]
    target = system.arm_b.tool_pose(q_b)[:3, 3] + np.array([0.0, 0.0, -0.5])
    roll = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    for _ in range(5):
        cmd = controller.step(hsc.Observation(q_a, q_b, obj, target), roll)
        assert cmd.qdot_a.shape == (8,) and np.all(np.isfinite(cmd.qdot_a)) and np.all(np.isfinite(cmd.qdot_b))
        q_a = q_a + 0.01 * cmd.qdot_a
    assert np.abs(cmd.qdot_a).max() > 1e-3  # the arm moves
    # the limiter: a bounded joint 1 mm from its limit is braked, a continuous one far past pi is not
    limiter = JointRateLimiter([10.0, 10.0], [500.0, 500.0], [1.0, 1.0], 0.01,
                               [-1.0, -math.inf], [1.0, math.inf])
    limiter.reset(np.array([0.9, 0.9]))
    result = limiter.step(np.array([1.0, 1.0]), np.array([0.999, 1e4]))
    assert result.position_braked and result.qdot[0] < 0.9 and result.qdot[1] == pytest.approx(0.9, abs=0.11)
    limiter.reset(np.array([0.9, 0.9]))
    free = limiter.step(np.array([0.0, 1.0]), np.array([0.0, 1e4]))
    assert not free.position_braked
    with pytest.raises(hsc.InvalidParameter, match="pairs"):
        JointRateLimiter([10.0], [500.0], [1.0], 0.01, [-math.inf], [1.0])  # half-bounded is refused


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    from hsc.sim import Plant

    folder = tmp_path_factory.mktemp("continuous")
    ur5 = vendor_urdf("ur5")
    text = ur5.read_text()
    assert '<joint name="wrist_3_joint" type="revolute">' in text
    urdf = folder / "ur5_continuous_wrist.urdf"
    text = text.replace('<joint name="wrist_3_joint" type="revolute">',
                        '<joint name="wrist_3_joint" type="continuous">')
    text = text.replace("package://example-robot-data/robots/", f"file://{robots_dir()}/")
    urdf.write_text(text)
    path = folder / "cell.toml"
    path.write_text(CELL.format(panda=vendor_urdf("panda"), ur5=urdf))
    return Plant(load_layout(path))


def test_plant_hinge_is_unlimited_and_follows_pinocchio_past_pi(plant) -> None:
    arm_b = plant.arm_b
    k = arm_b.joint_names.index("wrist_3_joint")
    assert not arm_b.bounded[k] and arm_b.bounded.sum() == 5
    j = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_JOINT, "B/wrist_3_joint")
    assert j >= 0 and not plant.model.jnt_limited[j]
    q_b = arm_b.mid_configuration()
    q_b[k] = 2.9
    plant.reset(plant.arm_a.mid_configuration(), q_b)
    qdot_b = np.zeros(6)
    qdot_b[k] = 2.0  # [rad/s]
    for _ in range(60):  # 0.6 s: through +pi (the angle keeps growing, no wrap)
        state = plant.step(np.zeros(7), qdot_b, False)
    assert state.q_b[k] > math.pi + 0.5
    mujoco.mj_kinematics(plant.model, plant.data)
    T = arm_b.tool_pose(state.q_b)
    np.testing.assert_allclose(plant.data.site_xpos[plant.scene.arm_b.tool_site], T[:3, 3], atol=1e-9)
    np.testing.assert_allclose(plant.data.site_xmat[plant.scene.arm_b.tool_site].reshape(3, 3), T[:3, :3],
                               atol=1e-9)
