"""ROS 2 conventions of ``hsc run``: ``--ros-args`` remaps, ``-p`` parameters and ``--params-file`` reach
its node (hsc.ros2.parameters); the --ros2-config options are the node's parameters of the same names,
and the command line wins over the file."""

from __future__ import annotations

import subprocess
import sys

import pytest
from ros2_support import children, new_domain_id, rclpy_or_skip, ros_env, wait_until

from hsc.errors import InvalidParameter

SECTIONS = ("arm_a", "arm_b", "device", "objects", "camera", "scene_camera")


@pytest.fixture()
def domain(tmp_path, monkeypatch):
    rclpy_or_skip()
    domain = new_domain_id()
    env = ros_env(domain, tmp_path)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    return domain, env


def test_parameters_mirror_the_file_and_the_command_line_wins(domain, tmp_path):
    from std_msgs.msg import Bool

    from hsc.ros2.node import RosNode, qos_command
    from hsc.ros2.parameters import merge_parameters

    params = tmp_path / "hsc.yaml"
    params.write_text("hsc:\n  ros__parameters:\n    device:\n      clutch_button: 3\n    arm_b:\n"
                      "      joint_names: [b1, b2, b3, b4, b5, b6]\n")
    args = ["--ros-args", "-p", "arm_a.state_topic:=/left/joint_states", "-r", "/arm_a/gripper/command:=/left/grip",
            "--params-file", str(params), "-p", "use_sim_time:=true"]
    with RosNode("hsc", domain_id=domain[0], ros_args=args) as ros:
        options = {"arm_a": {"state_topic": "/from/file", "open_timeout": 2.5, "gripper_topic": False},
                   "device": {"clutch_button": 0, "R_M_device": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}}
        merged = merge_parameters(ros.node, options, SECTIONS)
        assert merged["arm_a"] == {"state_topic": "/left/joint_states", "open_timeout": 2.5, "gripper_topic": False}
        assert merged["device"]["clutch_button"] == 3  # the parameters file wins over the TOML
        assert merged["device"]["R_M_device"] == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]  # no parameter holds a matrix
        assert merged["arm_b"] == {"joint_names": ["b1", "b2", "b3", "b4", "b5", "b6"]}
        # the file's options are declared: ros2 param list/get shows them
        assert ros.node.get_parameter("arm_a.open_timeout").value == 2.5
        assert ros.node.get_parameter("arm_a.state_topic").value == "/left/joint_states"
        assert ros.node.get_parameter("use_sim_time").value is True
        # the remap applies to the topics the node creates
        pub = ros.node.create_publisher(Bool, "/arm_a/gripper/command", qos_command())
        assert pub.topic_name == "/left/grip"
    with RosNode("hsc", domain_id=domain[0], ros_args=["--ros-args", "-p", "robot.speed:=1.0"]) as ros, \
            pytest.raises(InvalidParameter, match="'robot.speed' is not an option of hsc run"):
        merge_parameters(ros.node, {}, SECTIONS)


def test_hsc_run_takes_remaps_and_a_parameters_file_over_the_graph(domain, tmp_path):
    """Arm A's joint states come on /left/joint_states only (remapped on the command line), and arm B is
    switched to velocity commands by the parameters file over --command-out trajectory: hsc run opens both
    arms and stops at the device, which nobody serves, with its one line."""
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    import hsc
    from hsc.ros2.node import RosNode, qos_command, qos_state

    system = hsc.paper_system()
    params = tmp_path / "hsc.yaml"
    params.write_text("hsc:\n  ros__parameters:\n    arm_b:\n      command_out: velocity\n")
    with RosNode("test_publisher", domain_id=domain[0]) as ros, children(domain[1]) as start:
        n = ros.node
        pubs = {"a": n.create_publisher(JointState, "/left/joint_states", qos_command()),
                "b": n.create_publisher(JointState, "/arm_b/joint_states", qos_command())}
        n.create_subscription(JointTrajectory, "/arm_a/joint_trajectory_controller/joint_trajectory", lambda m: None,
                              qos_state())  # a JTC stand-in for arm A (arm B gets velocities)

        def publish() -> None:
            for w, arm in (("a", system.arm_a), ("b", system.arm_b)):
                msg = JointState()
                msg.name = list(arm.joint_names)
                msg.position = arm.mid_configuration().tolist()
                pubs[w].publish(msg)

        timer = n.create_timer(0.01, publish)
        run = start("hsc run", "run", "--robot", "ros2", "--device", "ros2", "--command-out", "trajectory",
                    "--connect-timeout", "3", "--duration", "5", "--ros-args", "-r",
                    "/arm_a/joint_states:=/left/joint_states", "--params-file", str(params))
        assert wait_until(lambda: not run.alive(), 60.0)
        n.destroy_timer(timer)
    lines = [line for line in run.stderr if line.strip()]
    assert run.wait(5.0) == 2 and len(lines) == 1, run.output()
    assert lines[0].startswith("hsc: error: haptic device: no twist on /master/twist"), lines


@pytest.mark.parametrize("argv, words", [
    (["trial", "--ros-args", "-p", "x:=1"], "--ros-args applies to hsc run"),
    (["run", "--robot", "sim", "--device", "sim", "--duration", "1", "--ros-args", "-p", "arm_a.x:=1"],
     "--ros-args needs a ROS 2 backend"),
])
def test_ros_args_where_no_node_runs_get_one_line(argv, words):
    out = subprocess.run([sys.executable, "-m", "hsc.cli", *argv], capture_output=True, text=True, timeout=120)
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2 and len(lines) == 1 and words in lines[0], out.stderr


class _Built(Exception):
    """Raised by the recording controller: hsc run got as far as building its controller."""


@pytest.mark.parametrize("argv, config, expected_x", [
    (["--view-yaw", "90"], "", [0.0, 1.0, 0.0]),  # the device's x axis along the world's y
    ([], "[operator]\nR_world_master = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]\n", [0.0, 0.0, -1.0]),
    ([], "[operator]\nview_yaw = 180.0\n", [-1.0, 0.0, 0.0]),
    ([], "", None),
])
def test_the_operators_view_reaches_the_controller(domain, tmp_path, monkeypatch, argv, config, expected_x):
    import numpy as np

    import hsc.control.controller as controller_module
    from hsc.cli.entry import build_parser
    from hsc.ros2.run import _run

    seen = {}

    def recording(*args, **kwargs):
        seen["R"] = kwargs.get("R_world_master")
        raise _Built

    monkeypatch.setattr(controller_module, "SharedController", recording)
    path = tmp_path / "cell.toml"
    path.write_text(config)
    args = build_parser().parse_args(["run", "--robot", "sim", "--device", "ros2", "--ros2-config", str(path), *argv])
    with pytest.raises(_Built):
        _run(args)
    if expected_x is None:
        assert seen["R"] is None
    else:
        np.testing.assert_allclose(seen["R"][:, 0], expected_x, atol=1e-12)


@pytest.mark.parametrize("argv, config, words", [
    (["--view-yaw", "nan"], "", "view yaw"),
    ([], "[operator]\nR_world_master = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\n", "rotation matrix"),
    ([], "[operator]\nyaw = 3\n", "unknown key(s) yaw"),
    (["--view-yaw", "10"], "[operator]\nR_world_master = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n", "once"),
])
def test_a_bad_view_gets_one_line(tmp_path, argv, config, words):
    path = tmp_path / "cell.toml"
    path.write_text(config)
    out = subprocess.run([sys.executable, "-m", "hsc.cli", "run", "--robot", "sim", "--device", "ros2", "--ros2-config",
                          str(path), "--duration", "1", *argv], capture_output=True, text=True, timeout=120)
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2 and len(lines) == 1 and words in lines[0], out.stderr
