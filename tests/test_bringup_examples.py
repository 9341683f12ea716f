"""The bring-up examples (examples/ros2, docs/bringup.md) use only options hsc knows: every section and
key of the TOML files is accepted by the backend it configures, and the parameters file is ROS 2's
YAML with <section>.<key> names."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from hsc.devices.ros2_robot import Ros2Robot
from hsc.ros2.run import load_ros2_config, operator_view

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "ros2"


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_every_key_of_an_example_is_an_option(name):
    options = load_ros2_config(str(EXAMPLES / name))
    robot_keys = set(inspect.signature(Ros2Robot).parameters)
    for section in ("arm_a", "arm_b"):
        assert set(options[section]) <= robot_keys, (section, set(options[section]) - robot_keys)
        assert options[section]["command_out"] == "trajectory"  # the bring-up default for real arms
        assert len(options[section]["joint_names"]) in (6, 7)
    operator_view(type("Args", (), {"device": "forcedimension", "view_yaw": None})(), options.get("operator", {}))


def test_the_parameters_file_is_ros_yaml_with_known_sections():
    yaml = pytest.importorskip("yaml")
    data = yaml.safe_load((EXAMPLES / "hsc_params.yaml").read_text())
    sections = data["hsc"]["ros__parameters"]
    assert set(sections) <= {"operator", "arm_a", "arm_b", "device", "objects", "camera", "scene_camera"}
    assert set(sections["arm_a"]) <= set(inspect.signature(Ros2Robot).parameters)
