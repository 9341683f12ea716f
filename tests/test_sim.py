"""The MuJoCo plant (hsc.sim, paper sec. IV-A): scene generation, kinematic agreement with
Pinocchio, velocity servos, ground-truth A-B contacts, a scripted grasp, rendering."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import hsc
from hsc.errors import HscError, InvalidConfiguration, InvalidParameter, ModelError
from hsc.ik import solve_tool_pose
from hsc.layout import load_layout
from hsc.sim import CAMERA_NAME, Plant, PlantState, ServoGains, SimRates, build_scene, render, renderer_available
from hsc.vision import CameraIntrinsics, world_to_camera

DOWN = np.diag([1.0, -1.0, -1.0])  # gripper z pointing down


@pytest.fixture(scope="module")
def plant(system: hsc.DualArmSystem) -> Plant:
    return Plant(system)


def _pose(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = xmat.reshape(3, 3)
    T[:3, 3] = xpos
    return T


# --- the scene ---------------------------------------------------------------------------------

def test_scene_builds_from_layout() -> None:
    layout = load_layout()
    scene = build_scene(layout)
    m = scene.model
    assert m.nu == 2 * 6 + 2 * 6 + 2  # target + feed-forward per arm joint, one per finger
    assert len(scene.arm_a.spec.gripper) == 2 and len(scene.arm_b.spec.gripper) == 0
    for kind, name in [(mujoco.mjtObj.mjOBJ_SITE, "A/gripper_tcp"), (mujoco.mjtObj.mjOBJ_SITE, "B/camera_optical"),
                       (mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME), (mujoco.mjtObj.mjOBJ_GEOM, "env/floor"),
                       (mujoco.mjtObj.mjOBJ_GEOM, "env/belt"), (mujoco.mjtObj.mjOBJ_BODY, "obj/cube"),
                       (mujoco.mjtObj.mjOBJ_BODY, "obj/parallelepiped"),
                       (mujoco.mjtObj.mjOBJ_JOINT, "A/finger_left_joint")]:
        assert mujoco.mj_name2id(m, kind, name) >= 0, name
    # every geom of an arm is tagged with its arm, and only those
    for g in range(m.ngeom):
        name = m.geom(g).name
        assert scene.geom_owner[g] == (1 if name.startswith("A/") else 2 if name.startswith("B/") else 0)
    # objects carry the layout's size, mass and friction
    for name, obj in layout.objects.items():
        index = scene.objects[name]
        assert m.body_mass[index.body] == pytest.approx(obj.mass)
        assert m.geom_size[index.geom] == pytest.approx(obj.size / 2)
        assert m.geom_friction[index.geom][0] == pytest.approx(obj.friction)
    # belt box from the layout obstacle
    belt = scene.conveyor_geom
    assert m.geom_size[belt] == pytest.approx([1.0, 0.2, 0.1])
    assert m.geom_pos[belt] == pytest.approx([0.0, 0.0, 0.1])
    # finger slides come from the URDF prismatic joints
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "A/finger_left_joint")
    assert m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
    assert m.jnt_range[j] == pytest.approx([0.0, 0.0425])
    # gains: kp = M_ii w^2, positive for every arm joint
    assert all(v > 0 for v in scene.kp.values()) and len(scene.kp) == 12
    assert isinstance(scene.xml, str) and scene.xml.startswith("<mujoco")
    assert mujoco.MjModel.from_xml_string(scene.xml).nq == m.nq  # the XML alone is the whole plant


@pytest.mark.parametrize("which", ["a", "b"])
def test_tool_frames_match_pinocchio(plant: Plant, system: hsc.DualArmSystem, which: str) -> None:
    arm = system.arm_a if which == "a" else system.arm_b
    index = plant.scene.arm_a if which == "a" else plant.scene.arm_b
    rng = np.random.default_rng(7)
    d = mujoco.MjData(plant.model)
    for _ in range(50):
        q = arm.random_configuration(rng)
        d.qpos[index.qpos] = q
        mujoco.mj_kinematics(plant.model, d)
        T_mj = _pose(d.site_xpos[index.tool_site], d.site_xmat[index.tool_site])
        T_pin = arm.tool_pose(q)
        np.testing.assert_allclose(T_mj[:3, 3], T_pin[:3, 3], atol=1e-6)
        np.testing.assert_allclose(T_mj[:3, :3], T_pin[:3, :3], atol=1e-6)


def test_camera_is_optical_frame_turned_about_x(plant: Plant, system: hsc.DualArmSystem) -> None:
    q_a, q_b = system.configuration("home")
    plant.reset(q_a, q_b)
    cam = plant.scene.camera
    R_mj = plant.data.cam_xmat[cam].reshape(3, 3)
    T_opt = system.arm_b.tool_pose(q_b)
    np.testing.assert_allclose(R_mj, T_opt[:3, :3] @ np.diag([1.0, -1.0, -1.0]), atol=1e-9)
    np.testing.assert_allclose(plant.data.cam_xpos[cam], T_opt[:3, 3], atol=1e-9)
    np.testing.assert_allclose(plant.camera_pose(), T_opt, atol=1e-9)
    fy = CameraIntrinsics().fy
    assert plant.model.cam_fovy[cam] == pytest.approx(np.degrees(2 * np.arctan(240 / fy)))


def test_plant_refuses_arms_that_differ_from_the_layout(system: hsc.DualArmSystem) -> None:
    moved = load_layout(overrides={"arm_a.base_xyz": [-0.25, -0.60, 0.0]})
    with pytest.raises(ModelError, match="disagree"):
        Plant(hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, system.params, moved))


# --- rates, servos, tracking -----------------------------------------------------------------

def test_sim_rates() -> None:
    rates = SimRates()
    assert (rates.control_hz, rates.master_hz, rates.physics_hz) == (100.0, 1000.0, 1000.0)
    assert rates.substeps == 10 and rates.master_ticks == 10
    assert rates.control_dt == pytest.approx(0.01) and rates.physics_dt == pytest.approx(1e-3)
    assert SimRates(physics_hz=1000.0).substeps == 10
    for bad in [{"physics_hz": 500.0}, {"physics_hz": 2050.0}, {"control_hz": 0.0}, {"control_hz": float("nan")},
                {"master_hz": 1050.0}, {"master_hz": 50.0}, {"physics_hz": True}, {"control_hz": -100.0}]:
        with pytest.raises(InvalidParameter):
            SimRates(**bad)
    with pytest.raises(InvalidParameter):
        ServoGains(bandwidth_hz=-1.0)


def test_holding_still_does_not_sag(plant: Plant, system: hsc.DualArmSystem) -> None:
    q_a = np.array([0.3, -0.4, 1.2, 0.5, -0.8, 0.2])  # forearm stretched out: large gravity torques
    q_b = np.array([-0.5, -0.6, 1.5, 0.0, 1.0, 0.0])
    plant.reset(q_a, q_b)
    for _ in range(100):
        state = plant.step(np.zeros(6), np.zeros(6))
    assert state.t == pytest.approx(1.0)
    assert np.abs(state.q_a - q_a).max() < 1e-6
    assert np.abs(state.q_b - q_b).max() < 1e-6


def test_velocity_commands_are_tracked(plant: Plant) -> None:
    q_a = np.array([0.0, -1.2, 2.4, 0.0, 1.0, 0.0])
    q_b = np.array([-0.8, -1.0, 2.4, 0.6, 1.2, -0.8])
    v_a = np.array([0.3, -0.2, 0.25, 0.5, -0.4, 0.6])  # rad/s; 1.5 s stays inside the limits
    v_b = np.array([-0.2, 0.15, -0.2, -0.4, 0.3, -0.5])
    state = plant.reset(q_a, q_b)
    for k in range(150):
        state = plant.step(v_a, v_b)
        if k >= 50:  # after 0.5 s: steady state
            assert np.abs(state.qdot_a - v_a).max() < 1e-3
            assert np.abs(state.qdot_b - v_b).max() < 1e-3
            assert np.abs(state.q_ref_a - state.q_a).max() < 1e-3
            assert np.abs(state.q_ref_b - state.q_b).max() < 1e-3
    # the target integrates the command, ramped in over the first period (first-order hold from rest)
    np.testing.assert_allclose(state.q_ref_a, q_a + 1.5 * v_a - 0.005 * v_a, atol=1e-9)
    np.testing.assert_allclose(state.q_a, q_a + 1.5 * v_a - 0.005 * v_a, atol=1e-4)


def test_commands_are_clipped_to_velocity_and_joint_limits(plant: Plant, system: hsc.DualArmSystem) -> None:
    arm = system.arm_a
    q_a, q_b = system.configuration("home")
    plant.reset(q_a, q_b)
    fast = np.zeros(6)
    fast[0] = 100.0  # far above qdot_max
    state = plant.step(fast, np.zeros(6))
    # the interpolator ramps the (clipped) command in from rest over the period: half a period at full speed
    assert state.q_ref_a[0] == pytest.approx(q_a[0] + arm.qdot_max[0] * 0.005, abs=1e-9)
    # drive joint 5 into its upper limit and keep pushing
    push = np.zeros(6)
    push[4] = 2.0
    for _ in range(150):
        state = plant.step(push, np.zeros(6))
    assert state.q_ref_a[4] == pytest.approx(arm.q_max[4], abs=1e-9)
    assert state.q_a[4] <= arm.q_max[4] + 1e-3
    assert np.all(state.q_ref_a <= arm.q_max + 1e-12) and np.all(state.q_ref_a >= arm.q_min - 1e-12)


# --- contacts ----------------------------------------------------------------------------------

def _toward_b(system: hsc.DualArmSystem, state: PlantState, speed: float) -> np.ndarray:
    """Joint velocities moving A's gripper body straight at B's camera body at ``speed`` [m/s]."""
    arm = system.arm_a
    target = system.arm_b.frame_pose(state.q_b, "camera_body")[:3, 3]
    start = arm.frame_pose(state.q_a, "gripper_body")[:3, 3]
    direction = (target - start) / np.linalg.norm(target - start)
    return np.linalg.pinv(arm.kinematics(state.q_a).J_tool) @ np.concatenate([speed * direction, np.zeros(3)])


# a servo that keeps up to 0.1 rad of following error (the default keeps 0.02): it presses harder on B, so
# _touch_twice's contact and separation stay clear of each other (with the default window the arm pressed
# against B leaves and retouches it within milliseconds, so sensor edges and merged events differ)
PRESSING = ServoGains(max_following_error=0.1)


def _touch_twice(k: int) -> float:
    """Speed [m/s] of A's gripper toward B at tick k: touch B, pull back 6 cm (B, pushed, recovers
    for ~0.25 s and the contact ends 1.5 s before the next), touch again."""
    return 0.05 if k < 100 else (-0.1 if k < 160 else 0.08)


def test_ab_contacts_are_counted_as_events(plant: Plant, system: hsc.DualArmSystem) -> None:
    state = plant.reset(*system.configuration("pregrasp"))
    assert not state.ab_in_contact and state.ab_contact_events == 0
    hit_at = None
    for k in range(200):
        state = plant.step(_toward_b(system, state, 0.05), np.zeros(6))
        if state.ab_in_contact and hit_at is None:
            hit_at = k
            assert state.new_ab_contacts == 1
        if hit_at is not None and k > hit_at + 20:
            break
    assert hit_at is not None, "A never touched B"
    assert state.ab_in_contact and state.ab_contact_events == 1  # pushing on: still one event
    assert ("A/gripper_body", "B/camera_body") in state.ab_contact_bodies
    for _ in range(50):  # held pressed together: persistent contact, no new event
        state = plant.step(np.zeros(6), np.zeros(6))
        assert state.new_ab_contacts == 0
    assert state.ab_in_contact and state.ab_contact_events == 1
    for _ in range(60):  # separate
        state = plant.step(_toward_b(system, state, -0.05), np.zeros(6))
    assert not state.ab_in_contact and state.ab_contact_bodies == ()
    for _ in range(150):  # and touch again: a second event
        state = plant.step(_toward_b(system, state, 0.05), np.zeros(6))
    assert state.ab_in_contact and state.ab_contact_events == 2


def test_no_contacts_at_the_named_configurations(plant: Plant, system: hsc.DualArmSystem) -> None:
    for name in ("home", "pregrasp", "grasp"):
        plant.reset(*system.configuration(name))
        for _ in range(10):
            state = plant.step(np.zeros(6), np.zeros(6))
        assert state.ab_contact_events == 0, name
        assert abs(state.cube_lifted_height) < 1e-3 and not state.cube_grasped_and_lifted()


# --- the task --------------------------------------------------------------------------------

def _drive(plant: Plant, q_goal: np.ndarray, q_b: np.ndarray, closed: bool, gain: float = 3.0,
           v_max: float = 0.5, tol: float = 1e-3, t_max: float = 5.0) -> PlantState:
    """Joint-space P control of A toward q_goal (saturated), B held at q_b."""
    state = plant.state()
    for _ in range(int(t_max * plant.rates.control_hz)):
        error = q_goal - state.q_a
        if np.abs(error).max() < tol:
            break
        state = plant.step(np.clip(gain * error, -v_max, v_max), gain * (q_b - state.q_b), closed)
    return state


def test_scripted_grasp_and_lift(system: hsc.DualArmSystem) -> None:
    plant = Plant(system)
    arm = system.arm_a
    q_home, q_b = system.configuration("home")
    plant.reset(q_home, q_b)
    cube = plant.state().T_world_cube[:3, 3]
    T_grasp = np.eye(4)
    T_grasp[:3, :3] = DOWN
    T_grasp[:3, 3] = cube
    q_pre, _ = system.configuration("pregrasp")
    T_pre = T_grasp.copy()
    T_pre[2, 3] += 0.12
    np.testing.assert_allclose(solve_tool_pose(arm, T_pre, q_pre), q_pre, atol=1e-5)  # pregrasp is this pose
    state = _drive(plant, q_pre, q_b, False)
    assert not state.ab_in_contact
    q = q_pre
    for h in np.linspace(0.12, 0.0, 7)[1:]:  # straight vertical approach through IK waypoints
        T = T_grasp.copy()
        T[2, 3] += h
        q = solve_tool_pose(arm, T, q)
        state = _drive(plant, q, q_b, False)
    assert np.linalg.norm(arm.tool_pose(state.q_a)[:3, 3] - cube) < 3e-3
    assert not state.cube_in_gripper and state.gripper_opening == pytest.approx(0.085, abs=1e-4)
    for _ in range(60):
        state = plant.step(np.zeros(6), np.zeros(6), True)
    assert state.cube_in_gripper and state.gripper_closed
    assert state.gripper_opening == pytest.approx(0.05, abs=1e-3)  # the pads rest on the 5 cm cube
    for h in np.linspace(0.0, 0.10, 6)[1:]:
        T = T_grasp.copy()
        T[2, 3] += h
        q = solve_tool_pose(arm, T, q)
        state = _drive(plant, q, q_b, True)
    for _ in range(50):
        state = plant.step(np.zeros(6), np.zeros(6), True)
    assert state.cube_lifted_height > 0.09
    assert state.cube_grasped_and_lifted() and plant.cube_grasped_and_lifted(0.05)
    assert not state.cube_grasped_and_lifted(0.2)
    assert state.ab_contact_events == 0


def test_conveyor_carries_objects(system: hsc.DualArmSystem) -> None:
    plant = Plant(system)
    start = plant.state().T_world_cube[:3, 3].copy()
    for _ in range(50):
        state = plant.step(np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(state.T_world_cube[:3, 3], start, atol=1e-4)  # default: still
    plant.set_conveyor_speed(0.1)
    for _ in range(50):
        state = plant.step(np.zeros(6), np.zeros(6))
    moved = state.T_world_cube[:3, 3] - start
    assert 0.04 < moved[0] < 0.051 and abs(moved[1]) < 1e-3 and state.conveyor_speed == 0.1
    assert state.T_world_parallelepiped is not None and state.T_world_parallelepiped[0, 3] > 0.16
    with pytest.raises(InvalidParameter):
        plant.set_conveyor_speed(float("nan"))


# --- robustness --------------------------------------------------------------------------------

def test_bad_input_raises(plant: Plant, system: hsc.DualArmSystem) -> None:
    q_a, q_b = system.configuration("home")
    plant.reset(q_a, q_b)
    for qdot_a, qdot_b in [(np.zeros(5), np.zeros(6)), (np.zeros(6), np.zeros((6, 1))),
                           (np.full(6, np.nan), np.zeros(6)), (np.zeros(6), [0, 0, 0, np.inf, 0, 0])]:
        with pytest.raises(InvalidConfiguration):
            plant.step(qdot_a, qdot_b)
    with pytest.raises(InvalidConfiguration):
        plant.step(np.zeros(6), np.zeros(6), "yes")  # type: ignore[arg-type]
    with pytest.raises(InvalidConfiguration):
        plant.reset(np.full(6, np.nan), q_b)
    with pytest.raises(InvalidConfiguration):
        plant.reset(q_a, np.zeros(7))
    with pytest.raises(InvalidConfiguration):
        plant.reset(system.arm_a.q_max + 0.1, q_b)
    with pytest.raises(InvalidParameter):
        Plant(object())  # type: ignore[arg-type]
    state = plant.step(np.zeros(6), np.zeros(6))  # still usable
    assert np.all(np.isfinite(state.q_a))


def test_instability_raises_and_requires_reset(system: hsc.DualArmSystem) -> None:
    plant = Plant(system)
    plant.data.qvel[plant.scene.arm_a.dof[0]] = np.nan
    with pytest.raises(HscError, match="unstable"):
        plant.step(np.zeros(6), np.zeros(6))
    with pytest.raises(HscError, match="reset"):
        plant.step(np.zeros(6), np.zeros(6))
    state = plant.reset(*system.configuration("home"))
    state = plant.step(np.zeros(6), np.zeros(6))
    assert all(np.all(np.isfinite(x)) for x in (state.q_a, state.q_b, state.qdot_a, state.T_world_cube))


def test_state_is_read_only(plant: Plant) -> None:
    state = plant.state()
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.t = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        state.q_a[0] = 1.0
    assert state.T_world_cube.shape == (4, 4) and set(state.object_poses) == {"cube", "parallelepiped"}


def test_plant_from_layout_and_default() -> None:
    layout = load_layout()
    a = Plant(layout)
    b = Plant()
    np.testing.assert_array_equal(a.state().q_a, b.state().q_a)
    assert a.rates == SimRates()


# --- rendering ---------------------------------------------------------------------------------

def _require_renderer() -> None:
    ok, reason = renderer_available()
    if not ok:
        pytest.skip(reason)


def test_render_overview(plant: Plant, system: hsc.DualArmSystem) -> None:
    _require_renderer()
    plant.reset(*system.configuration("home"))
    image = render(plant, None, 320, 240)
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    assert image.std() > 10.0  # not blank
    with pytest.raises(InvalidParameter):
        render(plant, "no_such_camera", 320, 240)
    with pytest.raises(InvalidParameter):
        render(plant, None, 100000, 10)


def test_b_camera_image_follows_the_pinhole_model(plant: Plant, system: hsc.DualArmSystem) -> None:
    """The parallelepiped's silhouette in B's image spans the projections of its corners."""
    _require_renderer()
    state = plant.reset(*system.configuration("home"))
    intr = CameraIntrinsics()
    image = render(plant, CAMERA_NAME, intr.width, intr.height).astype(int)
    green = (image[..., 1] > 100) & (image[..., 0] < 90) & (image[..., 2] < 90)
    assert green.sum() > 500
    tag = np.all(image > 200, axis=-1) | np.all(image < 40, axis=-1)  # the AprilTag on its top (hsc.sim.markers)
    rows, cols = np.nonzero(green | tag)
    T_cam = system.arm_b.tool_pose(state.q_b)
    T_box = state.T_world_parallelepiped
    assert T_box is not None
    half = 0.5 * load_layout().objects["parallelepiped"].size
    corners = [T_box[:3, :3] @ (half * np.array(s)) + T_box[:3, 3]
               for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)]
    px = np.array([[intr.cx + intr.fx * p[0] / p[2], intr.cy + intr.fy * p[1] / p[2]]
                   for p in (world_to_camera(T_cam, c) for c in corners)])
    assert abs(cols.min() - px[:, 0].min()) < 3 and abs(cols.max() + 1 - px[:, 0].max()) < 3
    assert abs(rows.min() - px[:, 1].min()) < 3 and abs(rows.max() + 1 - px[:, 1].max()) < 3


# --- contact sensors and the fast state path ---------------------------------------------------

def test_contact_sensors_leave_the_physics_unchanged() -> None:
    scene = build_scene(load_layout())
    spec = scene.spec.copy()
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    bare = spec.compile()
    assert bare.nsensor == 0 and scene.model.nsensor == 1 + len(scene.arm_a.spec.gripper)
    datas = [mujoco.MjData(scene.model), mujoco.MjData(bare)]
    rng = np.random.default_rng(5)
    for _ in range(300):
        ctrl = rng.uniform(-0.3, 0.3, scene.model.nu)
        for model, d in zip((scene.model, bare), datas, strict=True):
            d.ctrl[:] = ctrl
            mujoco.mj_step(model, d)
    np.testing.assert_array_equal(datas[0].qpos, datas[1].qpos)
    np.testing.assert_array_equal(datas[0].qvel, datas[1].qvel)


def _contact_scan(plant: Plant) -> tuple[bool, list[bool]]:
    """A-B contact and cube-finger contacts by scanning mjData.contact (the reference)."""
    from hsc.sim.contacts import ab_touching, touches

    d, scene = plant.data, plant.scene
    cube = scene.objects["cube"].geom
    return ab_touching(d, scene.geom_owner), [touches(d, cube, f) for f in scene.arm_a.gripper_geoms]


def test_contact_sensors_agree_with_a_scan_of_the_contacts_every_physics_step(system: hsc.DualArmSystem) -> None:
    """Inside every mj_step (control callback: collision done, position-stage sensors filled), the
    sensors report exactly what a scan of mjData.contact finds; the events match a scan-based count."""
    plant = Plant(system, gains=PRESSING)  # the touches of _touch_twice are timed for this servo
    scene = plant.scene
    seen = {"ab": 0, "grip": 0, "steps": 0, "events": 0}
    previous = [False]

    def check(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        ab, grip = _contact_scan(plant)
        assert (data.sensordata[scene.ab_contact_adr] > 0) == ab
        assert [data.sensordata[a] > 0 for a in scene.grip_contact_adr] == grip
        seen["steps"] += 1
        seen["ab"] += ab
        seen["grip"] += all(grip)
        seen["events"] += ab and not previous[0]
        previous[0] = ab

    mujoco.set_mjcb_control(check)
    try:
        state = plant.reset(*system.configuration("pregrasp"))
        for k in range(260):  # touch B, separate, touch again
            state = plant.step(_toward_b(system, state, _touch_twice(k)), np.zeros(6))
        assert state.ab_contact_events == seen["events"] == 2
        plant.reset(*system.configuration("grasp"))
        for _ in range(40):
            state = plant.step(np.zeros(6), np.zeros(6), True)
        assert state.cube_in_gripper
    finally:
        mujoco.set_mjcb_control(None)
    assert seen["ab"] > 100 and seen["grip"] > 100
    # every physics step and the mj_forward of the two resets ran the check (waking a sleeping
    # object reruns the position stage once more, hence >=)
    assert 300 * plant.rates.substeps + 2 <= seen["steps"] <= 300 * plant.rates.substeps + 20


def test_state_matches_mjdata_and_owns_its_arrays(plant: Plant, system: hsc.DualArmSystem) -> None:
    state = plant.reset(*system.configuration("grasp"))
    for k in range(30):
        state = plant.step(np.full(6, 0.05), np.full(6, -0.05), k > 10)
    d, a, b = plant.data, plant.scene.arm_a, plant.scene.arm_b
    np.testing.assert_array_equal(state.q_a, d.qpos[a.qpos])
    np.testing.assert_array_equal(state.q_b, d.qpos[b.qpos])
    np.testing.assert_array_equal(state.qdot_a, d.qvel[a.dof])
    np.testing.assert_array_equal(state.qdot_b, d.qvel[b.dof])
    np.testing.assert_array_equal(state.q_ref_a, d.act[a.act])
    np.testing.assert_array_equal(state.q_ref_b, d.act[b.act])
    for name, obj in plant.scene.objects.items():
        T = state.object_poses[name]
        np.testing.assert_array_equal(T[:3, :3], d.xmat[obj.body].reshape(3, 3))
        np.testing.assert_array_equal(T[:3, 3], d.xpos[obj.body])
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    assert state.T_world_cube is state.object_poses["cube"]
    assert state.gripper_opening == pytest.approx(float(np.sum(d.qpos[a.gripper_qpos])), abs=1e-15)
    cube = plant.scene.objects["cube"]
    lowest = state.T_world_cube[2, 3] - float(np.abs(state.T_world_cube[2, :3]) @ (0.5 * cube.size))
    assert state.cube_clearance == pytest.approx(lowest - plant._belt_top, abs=1e-15)
    ab, grip = _contact_scan(plant)
    assert state.ab_in_contact == ab and state.cube_in_gripper == (len(grip) >= 2 and all(grip))
    arrays = [state.q_a, state.q_b, state.qdot_a, state.qdot_b, state.q_ref_a, state.q_ref_b,
              *state.object_poses.values()]
    for array in arrays:
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array.flags.writeable = True
    snapshot = [array.copy() for array in arrays]
    plant.step(np.full(6, 0.1), np.full(6, 0.1))
    for before, array in zip(snapshot, arrays, strict=True):
        np.testing.assert_array_equal(array, before)  # a later step does not change an earlier state


def test_replacing_the_data_is_picked_up(system: hsc.DualArmSystem) -> None:
    plant = Plant(system)
    plant.step(np.full(6, 0.1), np.zeros(6))
    plant.data = mujoco.MjData(plant.model)
    state = plant.reset(*system.configuration("home"))
    state = plant.step(np.full(6, 0.1), np.zeros(6))
    np.testing.assert_array_equal(state.q_a, plant.data.qpos[plant.scene.arm_a.qpos])
    assert state.t == pytest.approx(0.01) and plant.time == pytest.approx(0.01)


def test_short_separations_continue_a_collision_event(system: hsc.DualArmSystem) -> None:
    """Touch B, separate for about 0.75 s, touch again: two events with the default 0.1 s merge gap,
    one when the merge gap is longer than the separation; a negative merge gap is refused."""
    events = []
    for merge in (0.1, 1.0):
        # the touches of _touch_twice are timed for a servo that presses with a 0.1 rad following window
        plant = Plant(system, gains=PRESSING, contact_merge_time=merge)
        state = plant.reset(*system.configuration("pregrasp"))
        for k in range(260):
            state = plant.step(_toward_b(system, state, _touch_twice(k)), np.zeros(6))
        events.append(state.ab_contact_events)
    assert events == [2, 1]
    with pytest.raises(hsc.InvalidParameter):
        Plant(system, contact_merge_time=-0.1)


def _ramp_profile(plant: Plant, a_max: np.ndarray) -> np.ndarray:
    """Joint accelerations (second differences of q_a at the control rate) while the command ramps at
    a_max up, holds, ramps down past zero and back (the acceleration-limited command of the controller)."""
    q_a = np.array([0.0, -1.2, 2.4, 0.0, 1.0, 0.0])
    q_b = np.array([-0.8, -1.0, 2.4, 0.6, 1.2, -0.8])
    qs = [plant.reset(q_a, q_b).q_a.copy()]
    pattern = [1] * 10 + [0] * 10 + [-1] * 20 + [0] * 10 + [1] * 10
    v = np.zeros(6)
    for k in range(120):
        v = v + 0.01 * a_max * pattern[k % 60]
        qs.append(plant.step(v, np.zeros(6)).q_a.copy())
    q = np.array(qs)
    return (q[2:] - 2 * q[1:-1] + q[:-2]) / 0.01**2


def test_free_motion_follows_an_acceleration_limited_command_without_overshoot(system: hsc.DualArmSystem) -> None:
    """The servo interpolates the 100 Hz command over the period and feeds the torque of its acceleration
    forward: the logged joint accelerations stay within 2 % of the command's (the limit the controller
    enforces). A PD with velocity feed-forward only overshoots a ramp's acceleration by 13-24 %."""
    a_max = 0.5 * np.array([7.5, 7.5, 7.5, 15.0, 15.0, 15.0])
    acc = _ramp_profile(Plant(system), a_max)
    assert (np.abs(acc) / a_max).max() <= 1.02
    acc = _ramp_profile(Plant(system, gains=ServoGains(acceleration_feedforward=False)), a_max)
    assert (np.abs(acc) / a_max).max() > 1.1
    acc = _ramp_profile(Plant(system, gains=ServoGains(interpolate_commands=False, acceleration_feedforward=False)),
                        a_max)
    assert (np.abs(acc) / a_max).max() > 1.1
    with pytest.raises(InvalidParameter):
        ServoGains(interpolate_commands=1)  # type: ignore[arg-type]


def test_catch_up_after_a_contact_is_bounded_by_the_following_window(system: hsc.DualArmSystem) -> None:
    """A pressed against B until its servo's reference leads by the whole window, then B swings away: the
    reference never leads by more than the window, and the joint's snap once the contact lets go stays
    below 35 rad/s^2 (27 with the 20 mrad window; a 0.1 rad window stores five times the spring: 42)."""
    gains = ServoGains()
    plant = Plant(system, gains=gains)
    state = plant.reset(*system.configuration("pregrasp"))
    qs, worst = [state.q_a.copy()], 0.0
    swing = np.zeros(6)
    swing[0] = 1.0  # B's base turns its camera away from A's gripper
    for k in range(160):
        state = plant.step(_toward_b(system, state, 0.05), swing if k >= 120 else np.zeros(6))
        qs.append(state.q_a.copy())
        worst = max(worst, float(np.abs(state.q_ref_a - state.q_a).max()))
    assert state.ab_contact_events == 1
    assert worst == pytest.approx(gains.max_following_error, abs=1e-9)  # the contact held A back
    q = np.array(qs)
    acc = np.abs(q[2:] - 2 * q[1:-1] + q[:-2]) / 0.01**2
    assert acc[118:].max() <= 35.0


# --- the rollout of a control period --------------------------------------------------------------

def _mjdata_snapshot(plant: Plant) -> np.ndarray:
    """Everything the next physics step starts from (state, warm start, inputs, warning counters),
    the sensors, the sleep state and derived quantities of the last step, as one vector."""
    m, d = plant.model, plant.data
    spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    warnings = [d.warning[i].number for i in range(mujoco.mjtWarning.mjNWARNING)]
    return np.concatenate([state, d.sensordata, d.qacc, d.qfrc_actuator, d.xpos.ravel(), d.efc_force[:d.nefc],
                           [d.ncon], warnings, np.asarray(d.tree_asleep, float)])


@pytest.mark.parametrize("gains", [PRESSING, dataclasses.replace(PRESSING, interpolate_commands=False,
                                                                 acceleration_feedforward=False)],
                         ids=["interpolated", "held"])
def test_rollout_of_a_period_is_identical_to_stepping_one_by_one(system: hsc.DualArmSystem, gains: ServoGains,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """A touches B twice (A-B contacts start and end), then drives a joint into its upper limit and
    back, gripper closing and opening: the plant that runs a period as one rollout where it can and
    the one that always steps one by one give bit-identical mjData and states after every period."""
    rolled, stepped = Plant(system, gains=gains), Plant(system, gains=gains, rollout=False)
    runs = {"rollout": 0}
    rollout_substeps = rolled._rollout_substeps

    def counted(v_prev: np.ndarray, v: np.ndarray, held: bool) -> int:
        runs["rollout"] += 1
        return rollout_substeps(v_prev, v, held)

    monkeypatch.setattr(rolled, "_rollout_substeps", counted)
    monkeypatch.setattr(stepped, "_rollout_substeps", None)  # never called
    push = np.zeros(6)
    push[4] = 2.0  # A's joint 5 into its upper limit
    q_max = system.arm_a.q_max[4]
    states = [plant.reset(*system.configuration("pregrasp")) for plant in (rolled, stepped)]
    for plant in (rolled, stepped):  # a warning the plant tolerates stays counted (a rollout restarts the counters)
        plant.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number = 1
    at_limit, touching, periods = 0, [], 300 + 60
    for k in range(periods):
        qdot_a = _toward_b(system, states[0], _touch_twice(k)) if k < 260 else (push if k < 330 else -push)
        qdot_b = np.full(6, 0.02 * np.sin(0.1 * k))
        states = [plant.step(qdot_a, qdot_b, 100 <= k < 200) for plant in (rolled, stepped)]
        np.testing.assert_array_equal(_mjdata_snapshot(rolled), _mjdata_snapshot(stepped), err_msg=f"period {k}")
        a, b = (dataclasses.asdict(s) for s in states)
        for field, value in a.items():
            for key in value if isinstance(value, dict) else [None]:  # object_poses: per object
                np.testing.assert_array_equal(value if key is None else value[key],
                                              b[field] if key is None else b[field][key],
                                              err_msg=f"{field} {key or ''} in period {k}")
        touching.append(states[0].ab_in_contact)
        at_limit += states[0].q_ref_a[4] == q_max
    edges = np.diff(np.array(touching, dtype=int))
    assert (edges == 1).sum() >= 2 and (edges == -1).sum() >= 2  # contacts started and ended, twice
    if gains.interpolate_commands:
        assert at_limit > 20  # the limit stop acted over many periods, those step one by one
        assert 200 < runs["rollout"] < periods - at_limit
    else:
        assert at_limit > 20 and runs["rollout"] == periods  # a held command needs no per-step stop


def test_a_period_rolls_out_only_when_no_limit_stop_can_act() -> None:
    """The rollout's condition (hsc.sim.servo_ramp.clear_of_limits) against the ramp itself, for targets near
    a limit moving at up to 2 rad/s either way: when it lets a period roll out, every substep's target
    and the end of the ramp stay inside the limits, so neither the landing of the ramp nor the
    per-substep stop would change a command; it refuses only periods that come within the bound."""
    from hsc.sim.servo_ramp import LIMIT_MARGIN
    from hsc.sim.servo_ramp import clear_of_limits as _clear_of_limits

    rng = np.random.default_rng(3)
    T, n_sub = 0.01, 10
    lo, hi = -1.0, 1.0
    ramp = (np.arange(n_sub) + 0.5) / n_sub
    rolled = 0
    for _ in range(4000):
        q_ref = rng.choice([lo, hi]) + rng.uniform(-0.03, 0.03)
        q_ref = min(max(q_ref, lo), hi)
        v_prev, v = rng.uniform(-2.0, 2.0, 2)
        if not _clear_of_limits(np.array([q_ref]), np.array([v_prev]), np.array([v]), T,
                                np.array([lo + LIMIT_MARGIN]), np.array([hi - LIMIT_MARGIN])):
            assert max(q_ref + T * max(v_prev, v, 0.0) - hi, lo - q_ref - T * min(v_prev, v, 0.0)) > -2 * LIMIT_MARGIN
            continue
        rolled += 1
        targets = q_ref + T / n_sub * np.cumsum(v_prev + (v - v_prev) * ramp)
        assert lo < q_ref < hi and np.all((targets > lo + LIMIT_MARGIN) & (targets < hi - LIMIT_MARGIN))
        landed = min(v, max(0.0, 2.0 * (hi - q_ref) / T - v_prev))
        assert max(landed, min(0.0, 2.0 * (lo - q_ref) / T - v_prev)) == v
    assert 1000 < rolled < 3000
