"""Scene layout files: the paper scene, overrides, malformed files."""

from __future__ import annotations

import numpy as np
import pytest

import hsc
from hsc.errors import LayoutError
from hsc.layout import PAPER_LAYOUT


def test_paper_scene(system):
    layout = system.layout
    assert set(layout.objects) == {"cube", "parallelepiped"}
    assert set(layout.environment.names()) == {"floor", "belt"}
    belt_top = 0.2
    for obj in layout.objects.values():  # objects rest on the belt
        assert obj.position[2] - obj.size[2] / 2 == pytest.approx(belt_top)
    cube, box = layout.objects["cube"].position, layout.objects["parallelepiped"].position
    assert np.linalg.norm(cube[:2] - box[:2]) < 0.25  # close enough that the arms meet
    # both arms reach the cube region: A's TCP at the cube in the grasp configuration
    qa, _ = system.configuration("grasp")
    assert np.linalg.norm(system.arm_a.tool_pose(qa)[:3, 3] - cube) < 1e-4
    # a straight approach to the cube comes within a few cm of B
    assert system.cost.evaluate_q(*system.configuration("pregrasp")).margins["collision_ab"] < 0.05
    assert system.cost.evaluate_q(*system.configuration("home")).margins["collision_ab"] > 0.2


def test_overrides_change_the_scene():
    moved = hsc.paper_system(overrides={"arm_b.base_xyz": [3.0, 3.0, 0.0]})
    assert np.allclose(moved.arm_b.T_world_base[:3, 3], [3, 3, 0])
    e = moved.cost.evaluate_q(*moved.configuration("pregrasp"))
    assert e.terms["collision_ab"] < 1e-12


def test_custom_layout_file(tmp_path):
    text = PAPER_LAYOUT.read_text().replace("half_extents = [1.0, 0.2, 0.1]", "half_extents = [1.0, 0.3, 0.1]")
    path = tmp_path / "scene.toml"
    path.write_text(text)
    layout = hsc.load_layout(path)  # robot files resolve to the package robots folder
    belt = [o for o in layout.environment.obstacles if o.name == "belt"][0]
    assert np.allclose(belt.half_extents, [1.0, 0.3, 0.1])


@pytest.mark.parametrize("change,message", [
    (("[arm_b]", "[arm_c]"), "arm_b"),
    (('type = "box"', 'type = "cone"'), "type must be"),
    (('urdf = "viper650.urdf"', 'urdf = "nope.urdf"'), "not found"),
    (("base_xyz = [0.2, 0.55, 0.0]", "base_xyz = [0.2, 0.55]"), "base_xyz"),
    (("mass = 0.1", "mass = -0.1"), "mass"),
    (("name = \"paper\"", "name = "), "malformed"),
])
def test_malformed_layouts_raise_layout_error(tmp_path, change, message):
    path = tmp_path / "scene.toml"
    path.write_text(PAPER_LAYOUT.read_text().replace(*change))
    with pytest.raises(hsc.LayoutError, match=message):
        hsc.load_layout(path)


def test_unknown_configuration(system):
    with pytest.raises(hsc.LayoutError, match="known: home"):
        system.configuration("nowhere")


def test_override_typos_are_errors():
    with pytest.raises(hsc.LayoutError, match="unknown key 'base_xzy'"):
        hsc.paper_system(overrides={"arm_b.base_xzy": [0.0, 0.0, 0.0]})
    with pytest.raises(hsc.LayoutError, match="no table 'arm_c'"):
        hsc.paper_system(overrides={"arm_c.base_xyz": [0.0, 0.0, 0.0]})


def test_bad_configuration_entries(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(PAPER_LAYOUT.read_text().replace("q_a = [0.0, -1.570796", "q_a = 3 #"))
    with pytest.raises(hsc.LayoutError, match="q_a and q_b"):
        hsc.load_layout(path)


@pytest.mark.parametrize("change,message", [
    (("base_rpy = [0.0, 0.0, -1.5707963267948966]", "base_rpi = [0.0, 0.0, -1.5707963267948966]"),
     r"\[arm_b\]: unknown key base_rpi"),
    (('name = "paper"', 'name = "paper"\nfriction = 3'), "layout: unknown key friction"),
    (("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 1.0]\nnormals = 1"),
     r"obstacle #1 \(floor\): unknown key normals"),
    (("friction = 0.9\n\n[object.parallelepiped]", "friction = 0.9\nmas = 1\n\n[object.parallelepiped]"),
     "object.cube: unknown key mas"),
    (("[configuration.grasp]\n", "[configuration.grasp]\nq_c = [1]\n"), "configuration.grasp: unknown key q_c"),
])
def test_unknown_layout_keys_are_refused(tmp_path, change, message):
    """A typo (base_rpi for base_rpy) is an error naming the key, not a silently ignored entry."""
    text = PAPER_LAYOUT.read_text()
    assert change[0] in text
    path = tmp_path / "scene.toml"
    path.write_text(text.replace(*change, 1))
    with pytest.raises(hsc.LayoutError, match=message):
        hsc.load_layout(path)


@pytest.mark.parametrize("change,message", [
    (("[object.cube]", "[object.ball]"), r"no \[object.cube\]"),
    (("[configuration.home]", "[configuration.start]"), r"no \[configuration.home\]"),
    (("q_a = [0.0, -1.570796, 3.141593, 0.0, 1.570796, 0.0]", "q_a = [0.0, -1.570796, 3.141593]"),
     "configuration.home.q_a has 3 entries, the arm has 6 joints"),
])
def test_trial_needs_are_checked_at_start_up(tmp_path, change, message):
    """Layouts that load but cannot run a trial are refused by run_trial and by run_study before
    any trial runs (no study folder), with what is missing."""
    from hsc.layout import check_trial_layout
    from hsc.study.runner import run_study
    from hsc.trial import run_trial

    path = tmp_path / "scene.toml"
    path.write_text(PAPER_LAYOUT.read_text().replace(*change, 1))
    system = hsc.paper_system(layout=path)
    with pytest.raises(hsc.LayoutError, match=message):
        check_trial_layout(system.layout, system.arm_a.dof, system.arm_b.dof)
    with pytest.raises(hsc.LayoutError, match=message):
        run_trial("SHR", system=system, timeout=0.05)
    with pytest.raises(hsc.LayoutError, match=message):
        run_study(tmp_path / "study", 1, layout=path, executor="serial", progress=False)
    assert not (tmp_path / "study").exists()


def test_paper_layout_is_trial_ready(system):
    from hsc.layout import check_trial_layout

    check_trial_layout(system.layout, 6, 6)
    with pytest.raises(hsc.LayoutError, match="q_b has 6 entries, the arm has 7"):
        check_trial_layout(system.layout, 6, 7)


# --- roles and joint limits (issue: any vendor robot end to end) ---------------------------------

def _paper_raw() -> dict:
    import tomllib

    from hsc.layout import PAPER_LAYOUT

    return tomllib.loads(PAPER_LAYOUT.read_text())


def test_roles_name_the_grasped_object_and_the_target() -> None:
    from hsc.layout import ROBOTS_DIR, check_trial_layout, parse_layout

    raw = _paper_raw()
    raw["object"] = {"block": raw["object"]["cube"], "post": raw["object"]["parallelepiped"]}
    with pytest.raises(LayoutError, match=r"no \[object.cube\] \(the grasped object"):
        check_trial_layout(parse_layout(raw, ROBOTS_DIR), 6, 6)
    raw["roles"] = {"grasp": "block", "target": "post"}
    layout = parse_layout(raw, ROBOTS_DIR)
    assert (layout.grasp_object, layout.target_object) == ("block", "post")
    check_trial_layout(layout, 6, 6)
    for bad, match in (({"grasp": "nothing"}, "names no"), ({"grasp": "block", "target": "block"}, "different"),
                       ({"hold": "block"}, "unknown key")):
        with pytest.raises(LayoutError, match=match):
            parse_layout({**raw, "roles": bad}, ROBOTS_DIR)


def test_plant_follows_the_roles() -> None:
    pytest.importorskip("mujoco")
    from hsc.layout import ROBOTS_DIR, parse_layout
    from hsc.sim import Plant

    raw = _paper_raw()
    raw["object"] = {"post": raw["object"]["parallelepiped"], "block": raw["object"]["cube"]}
    raw["roles"] = {"grasp": "block", "target": "post"}
    state = Plant(parse_layout(raw, ROBOTS_DIR)).state()
    np.testing.assert_allclose(state.T_world_cube[:3, 3], raw["object"]["block"]["position"], atol=2e-3)
    np.testing.assert_allclose(state.T_world_parallelepiped[:3, 3], raw["object"]["post"]["position"], atol=2e-3)


def test_joint_limits_replace_the_urdf_velocity_and_effort() -> None:
    from hsc.layout import ROBOTS_DIR, parse_layout
    from hsc.system import system_from_layout

    raw = _paper_raw()
    raw["arm_a"]["joint_limits"] = {"joint1": {"velocity": 0.5, "effort": 40.0}}
    layout = parse_layout(raw, ROBOTS_DIR)
    arm = system_from_layout(layout).arm_a
    assert arm.qdot_max[0] == 0.5 and arm.qdot_max[1] != 0.5
    assert arm.acceleration_max is None  # not every joint has one: ControlParams' lists apply
    for bad in ({"joint1": {"velocity": -1.0}}, {"joint1": {"speed": 1.0}}, {"joint1": 2.0}):
        raw["arm_a"]["joint_limits"] = bad
        with pytest.raises(LayoutError):
            parse_layout(raw, ROBOTS_DIR)
    pytest.importorskip("mujoco")
    import mujoco

    from hsc.sim.scene import build_scene

    model = build_scene(layout).model
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "A/joint1")
    a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "A/joint1/target")
    assert tuple(model.jnt_actfrcrange[j]) == (-40.0, 40.0) and tuple(model.actuator_ctrlrange[a]) == (-0.5, 0.5)


def test_torque_limits_follow_the_layout():
    """The paper scene's plant has no joint torque limits (the Viper URDFs' effort is a placeholder);
    the same scene with the layout's default limits each arm joint to its URDF effort."""
    import copy

    import mujoco

    from hsc.layout import load_layout, parse_layout
    from hsc.sim.scene import build_scene

    paper = load_layout()
    folder = PAPER_LAYOUT.parent
    assert paper.arm_a.torque_limits is False and paper.arm_b.torque_limits is False
    model = build_scene(paper).model
    arm_joints = [j for j in range(model.njnt) if model.joint(j).name.startswith(("A/", "B/"))]
    assert not any(model.jnt_actfrclimited[j] == mujoco.mjtLimited.mjLIMITED_TRUE for j in arm_joints)
    raw = copy.deepcopy(paper.raw)
    del raw["arm_a"]["torque_limits"]
    limited = build_scene(parse_layout(raw, folder)).model
    a_chain = [j for j in range(limited.njnt) if limited.joint(j).name.startswith("A/joint")]
    assert a_chain and all(limited.jnt_actfrclimited[j] == mujoco.mjtLimited.mjLIMITED_TRUE for j in a_chain)
    assert all(limited.jnt_actfrcrange[j][1] == 100.0 for j in a_chain)
    with pytest.raises(LayoutError, match="torque_limits must be true or false"):
        parse_layout({**raw, "arm_a": {**raw["arm_a"], "torque_limits": "no"}}, folder)
