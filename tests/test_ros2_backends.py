"""The ROS 2 backends against real topics (in-process nodes on a private domain, loopback only):
joint matching by name, bad messages, command checks, saturation, locks, frames; the transport
across processes; and the core without rclpy."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from typing import Any

import numpy as np
import pytest
from ros2_support import new_domain_id, rclpy_or_skip, ros_env, wait_until

import hsc
from hsc.devices.profiles import DeviceProfile
from hsc.errors import DeviceError, DeviceUnavailable, InvalidConfiguration, InvalidParameter


@pytest.fixture()
def domain(monkeypatch, tmp_path):
    rclpy_or_skip()
    d = new_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path))
    return d


@pytest.fixture()
def peer(domain):
    """The other side of the topics: a node that publishes and records."""
    from hsc.ros2.node import RosNode

    node = RosNode("test_peer", domain_id=domain)
    yield Peer(node)
    node.shutdown()


class Peer:
    def __init__(self, ros: Any) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.ros = ros
        self.qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.received: dict[str, list[Any]] = {}
        self._pubs: dict[str, Any] = {}

    def listen(self, msg_type: Any, topic: str, qos: Any = None) -> list[Any]:
        box = self.received.setdefault(topic, [])
        self.ros.node.create_subscription(msg_type, topic, box.append, qos or self.qos)
        return box

    def publisher(self, msg_type: Any, topic: str) -> Any:
        pub = self.ros.node.create_publisher(msg_type, topic, self.qos)
        self._pubs[topic] = pub
        return pub

    def publish_until(self, pub: Any, msg: Any, done: Any, timeout: float = 5.0) -> bool:
        """Publish ``msg`` every 20 ms until ``done()`` (discovery takes a moment)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            pub.publish(msg)
            if wait_until(done, 0.02):
                return True
        return False


def joint_state(names: list[str], position: list[float], velocity: list[float] | None = None) -> Any:
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 500_000_000
    msg.name = names
    msg.position = position
    msg.velocity = velocity or []
    return msg


@pytest.fixture(scope="module")
def system():
    return hsc.paper_system()


def test_joint_state_matched_by_name_extra_ignored_and_commands_in_chain_order(domain, peer, system):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64MultiArray

    from hsc.devices.ros2_robot import Ros2Robot

    arm = system.arm_a
    commands = peer.listen(Float64MultiArray, "/arm_a/forward_velocity_controller/commands")
    grip = peer.listen(Bool, "/arm_a/gripper/command")
    pub = peer.publisher(JointState, "/arm_a/joint_states")
    robot = Ros2Robot(arm, "arm_a", open_timeout=0.0)
    robot.open()
    try:
        # reversed order, with two joints the arm does not have
        names = ["finger_left", *reversed(arm.joint_names), "finger_right"]
        q = [0.01, *[0.1 * (6 - i) for i in range(6)], 0.02]
        qdot = [9.0, *[-0.5 * (6 - i) for i in range(6)], 9.0]
        assert peer.publish_until(pub, joint_state(names, q, qdot), lambda: robot.sample_age(time.monotonic()) < 1)
        sample = robot.read()
        np.testing.assert_allclose(sample.position, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
        np.testing.assert_allclose(sample.velocity, [-0.5, -1.0, -1.5, -2.0, -2.5, -3.0])
        assert sample.header_stamp == pytest.approx(12.5)
        assert robot.sample_age(sample.stamp + 0.25) == pytest.approx(0.25)

        assert wait_until(lambda: robot._node.count_subscribers(robot.command_topic) >= 1, 5.0)
        qdot_cmd = np.array([0.1, -0.2, 0.3, -0.4, 0.5, 100.0])  # the last above qdot_max: clipped
        robot.write_velocity(qdot_cmd)
        robot.write_gripper(True)
        assert wait_until(lambda: len(commands) >= 1 and len(grip) >= 1, 5.0)
        expected = np.minimum(qdot_cmd, arm.qdot_max)
        np.testing.assert_allclose(commands[-1].data, expected)
        assert grip[-1].data is True

        with pytest.raises(InvalidConfiguration, match="sent zeros instead"):
            robot.write_velocity(np.array([0.1, math.nan, 0, 0, 0, 0]))
        with pytest.raises(InvalidConfiguration, match="6 finite numbers"):
            robot.write_velocity(np.zeros(5))
        assert wait_until(lambda: len(commands) >= 3, 5.0)
        assert all(np.all(np.array(m.data) == 0.0) for m in commands[1:3])
        robot.write_velocity(qdot_cmd)
    finally:
        robot.close()  # stop first: the forward controller holds the last command
    assert wait_until(lambda: len(commands) >= 5, 5.0)
    assert np.all(np.array(commands[-1].data) == 0.0)


def test_missing_joint_nan_and_bad_lengths(domain, peer, system):
    from sensor_msgs.msg import JointState

    from hsc.devices.ros2_robot import Ros2Robot

    arm = system.arm_b
    pub = peer.publisher(JointState, "/robot_b/states")
    robot = Ros2Robot(arm, "arm_b", state_topic="/robot_b/states", gripper_topic=None, open_timeout=0.0)
    robot.open()
    try:
        names = list(arm.joint_names)
        good = joint_state(names, [0.0] * 6)
        assert peer.publish_until(pub, good, lambda: robot.sample_age(time.monotonic()) < 1)
        first = robot.read()

        # NaN: dropped, the last good sample stays (and ages), the reason is kept
        peer.publish_until(pub, joint_state(names, [0.0, math.nan, 0, 0, 0, 0]), lambda: robot.rejected_count > 0)
        assert robot.read() is first
        assert "non-finite positions" in str(robot.rejection)

        # none of the arm's joints (a gripper's broadcaster on the same topic): ignored
        peer.publish_until(pub, joint_state(["finger"], [0.01]), lambda: robot.foreign_count > 0)
        assert robot.read() is first and robot._fatal is None

        # a joint missing: a clear error naming it, until a fitting message comes
        peer.publish_until(pub, joint_state(names[:5], [0.0] * 5), lambda: robot.rejection is not None
                           and "lacks" in robot.rejection)
        with pytest.raises(DeviceError, match=r"arm_b: joint state on /robot_b/states lacks joint\(s\) joint6"):
            robot.read()
        peer.publish_until(pub, joint_state(names, [0.0] * 5), lambda: "5 positions" in str(robot.rejection))
        with pytest.raises(DeviceError, match="5 positions for 6 names"):
            robot.read()
        peer.publish_until(pub, good, lambda: robot._fatal is None)
        assert robot.read().stamp > first.stamp
    finally:
        robot.close()


def test_renamed_joints_and_open_errors(domain, system):
    from hsc.devices.ros2_robot import Ros2Robot

    with pytest.raises(InvalidParameter, match="6 distinct names"):
        Ros2Robot(system.arm_a, joint_names=["a", "b"])
    robot = Ros2Robot(system.arm_a, "arm_x", open_timeout=0.3)
    t = time.monotonic()
    with pytest.raises(DeviceUnavailable, match="no joint states on /arm_x/joint_states within 0.3 s"):
        robot.open()
    assert time.monotonic() - t < 3.0


def test_device_twist_buttons_wrench_saturation_and_locks(domain, peer):
    from geometry_msgs.msg import TwistStamped, WrenchStamped
    from sensor_msgs.msg import Joy
    from std_msgs.msg import UInt8MultiArray

    from hsc.devices.ros2_device import Ros2Device

    profile = DeviceProfile("test", max_force=4.0, max_torque=0.5)
    wrenches = peer.listen(WrenchStamped, "/master/wrench")
    locks = peer.listen(UInt8MultiArray, "/master/axis_locks")
    twist_pub = peer.publisher(TwistStamped, "/master/twist")
    joy_pub = peer.publisher(Joy, "/master/buttons")
    device = Ros2Device(profile, open_timeout=0.0, clutch_button=2, gripper_button=0)
    device.open()
    try:
        joy = Joy()
        joy.buttons = [1, 0, 1]  # gripper (index 0) and clutch (index 2) pressed
        assert peer.publish_until(joy_pub, joy, lambda: device._buttons == (True, True))
        msg = TwistStamped()
        msg.header.frame_id = "master"
        msg.twist.linear.x, msg.twist.angular.z = 0.05, -0.3
        assert peer.publish_until(twist_pub, msg, lambda: device.sample_age(time.monotonic()) < 1)
        sample = device.read()
        np.testing.assert_allclose(sample.twist, [0.05, 0, 0, 0, 0, -0.3])
        assert sample.clutch and sample.gripper

        bad = TwistStamped()
        bad.twist.linear.y = math.nan
        peer.publish_until(twist_pub, bad, lambda: device.rejected_count > 0)
        np.testing.assert_allclose(device.read().twist, [0.05, 0, 0, 0, 0, -0.3])
        assert "non-finite" in str(device.rejection)
        other = TwistStamped()
        other.header.frame_id = "world"
        peer.publish_until(twist_pub, other, lambda: "frame 'world'" in str(device.rejection))

        assert wait_until(lambda: device._node.count_subscribers("/master/wrench") >= 1, 5.0)
        device.write_wrench(np.array([10.0, -1.0, -7.0, 2.0, 0.1, -3.0]))
        assert wait_until(lambda: len(wrenches) >= 1, 5.0)
        w = wrenches[-1]
        assert w.header.frame_id == "master"
        got = [w.wrench.force.x, w.wrench.force.y, w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y,
               w.wrench.torque.z]
        np.testing.assert_allclose(got, [4.0, -1.0, -4.0, 0.5, 0.1, -0.5])
        with pytest.raises(InvalidConfiguration):
            device.write_wrench(np.array([math.nan, 0, 0, 0, 0, 0]))
        assert wait_until(lambda: len(wrenches) >= 2, 5.0)
        assert wrenches[-1].wrench.force.x == 0.0

        mask = np.array([0, 0, 0, 1, 1, 0], dtype=bool)
        device.set_axis_locks(mask)
        device.set_axis_locks(mask)  # unchanged: not published again
        assert wait_until(lambda: len(locks) >= 1, 5.0)
        time.sleep(0.1)
        assert len(locks) == 1 and list(locks[0].data) == [0, 0, 0, 1, 1, 0]
        with pytest.raises(InvalidConfiguration):
            device.set_axis_locks(np.zeros(5))
    finally:
        device.close()
    assert wait_until(lambda: len(wrenches) >= 3, 5.0)  # close() releases the handle: zero wrench
    assert wrenches[-1].wrench.force.x == 0.0 and wrenches[-1].wrench.torque.x == 0.0


def test_device_short_joy_and_no_driver(domain, peer):
    from sensor_msgs.msg import Joy

    from hsc.devices.ros2_device import Ros2Device

    device = Ros2Device(DeviceProfile(), open_timeout=0.0, gripper_button=3)
    device.open()
    try:
        joy = Joy()
        joy.buttons = [1, 1]
        peer.publish_until(peer.publisher(Joy, "/master/buttons"), joy, lambda: device.rejected_count > 0)
        assert device._buttons == (False, False) and "has 2 buttons" in str(device.rejection)
        with pytest.raises(DeviceError, match="no twist received on /master/twist"):
            device.read()
    finally:
        device.close()
    with pytest.raises(DeviceUnavailable, match="no twist on /master/twist within 0.2 s"):
        Ros2Device(DeviceProfile(), open_timeout=0.2).open()


def test_objects_world_frame_and_bad_points(domain, peer):
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Bool

    from hsc.devices.ros2_objects import Ros2Objects

    objects = Ros2Objects(open_timeout=0.0)
    objects.open()
    try:
        assert objects.sample_age(time.monotonic()) == math.inf
        obj_pub = peer.publisher(PointStamped, "/hsc/object_a")
        tgt_pub = peer.publisher(PointStamped, "/hsc/target_b")
        held_pub = peer.publisher(Bool, "/hsc/object_held")
        p = PointStamped()
        p.header.frame_id = "world"
        p.point.x, p.point.y, p.point.z = 0.5, -0.2, 0.3
        assert peer.publish_until(obj_pub, p, lambda: objects._object is not None)
        with pytest.raises(DeviceError, match="nothing received yet on /hsc/target_b"):
            objects.read()
        p2 = PointStamped()
        p2.point.x = 1.0  # empty frame_id: accepted as world
        assert peer.publish_until(tgt_pub, p2, lambda: objects._target is not None)
        held = Bool()
        held.data = True
        assert peer.publish_until(held_pub, held, lambda: objects._held)
        sample = objects.read()
        np.testing.assert_allclose(sample.object_a, [0.5, -0.2, 0.3])
        np.testing.assert_allclose(sample.target_b, [1.0, 0.0, 0.0])
        assert sample.object_held is True
        camera = PointStamped()
        camera.header.frame_id = "camera"
        peer.publish_until(obj_pub, camera, lambda: objects.rejected_count > 0)
        assert "frame 'camera', expected 'world'" in str(objects.rejection)
        nan = PointStamped()
        nan.point.z = math.inf
        peer.publish_until(obj_pub, nan, lambda: "non-finite" in str(objects.rejection))
        np.testing.assert_allclose(objects.read().object_a, [0.5, -0.2, 0.3])
        assert objects.read().object_a_rotation is None  # no orientation topic configured
    finally:
        objects.close()


def test_objects_orientation_from_a_pose_topic(domain, peer):
    """The autonomy levels with roll need the object's orientation: a PoseStamped's quaternion
    (x, y, z, w), normalised; zero or non-finite ones and other frames are dropped; the sample's age
    includes the pose stream."""
    from geometry_msgs.msg import PointStamped, PoseStamped

    from hsc.devices.ros2_objects import Ros2Objects

    objects = Ros2Objects(open_timeout=0.0, target_topic=None, held_topic=None, orientation_topic="/sim/cube_pose")
    objects.open()
    try:
        obj_pub = peer.publisher(PointStamped, "/hsc/object_a")
        pose_pub = peer.publisher(PoseStamped, "/sim/cube_pose")
        p = PointStamped()
        p.point.x = 0.4
        assert peer.publish_until(obj_pub, p, lambda: objects._object is not None)
        assert objects.sample_age(time.monotonic()) == math.inf
        with pytest.raises(DeviceError, match="nothing received yet on /sim/cube_pose"):
            objects.read()
        pose = PoseStamped()
        pose.header.frame_id = "world"
        half = math.pi / 8  # 45 deg about z, given unnormalised (x2)
        pose.pose.orientation.z, pose.pose.orientation.w = 2 * math.sin(half), 2 * math.cos(half)
        assert peer.publish_until(pose_pub, pose, lambda: objects._orientation is not None)
        c = math.cos(math.pi / 4)
        np.testing.assert_allclose(objects.read().object_a_rotation, [[c, -c, 0.0], [c, c, 0.0], [0.0, 0.0, 1.0]],
                                   atol=1e-12)
        zero = PoseStamped()
        zero.pose.orientation.w = 0.0
        peer.publish_until(pose_pub, zero, lambda: "zero or non-finite quaternion" in str(objects.rejection))
        other = PoseStamped()
        other.header.frame_id = "camera"
        other.pose.orientation.w = 1.0
        peer.publish_until(pose_pub, other,
                           lambda: "pose on /sim/cube_pose in frame 'camera'" in str(objects.rejection))
        np.testing.assert_allclose(objects.read().object_a_rotation[0, 1], -c, atol=1e-12)  # the good one kept
    finally:
        objects.close()


CHILD_PUBLISHER = """
import sys, time
from hsc.ros2.node import RosNode
from sensor_msgs.msg import JointState
node = RosNode("child_publisher")
pub = node.node.create_publisher(JointState, "/arm_a/joint_states", 10)
end = time.monotonic() + float(sys.argv[1])
k = 0
while time.monotonic() < end:
    msg = JointState()
    msg.name = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]
    msg.position = [0.001 * k] * 6
    pub.publish(msg)
    k += 1
    time.sleep(0.01)
node.shutdown()
"""


def test_cross_process_publish_subscribe(domain, tmp_path, system):
    """Another process publishes joint states; this one receives them (loopback discovery, own domain)."""
    from hsc.devices.ros2_robot import Ros2Robot

    child = subprocess.Popen([sys.executable, "-c", CHILD_PUBLISHER, "20"], env=ros_env(domain, tmp_path),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        robot = Ros2Robot(system.arm_a, "arm_a", open_timeout=15.0)
        robot.open()  # waits for the first message from the child
        try:
            first = robot.read().position[0]
            assert wait_until(lambda: robot.read().position[0] > first + 0.02, 5.0)
        finally:
            robot.close()
    finally:
        child.kill()
        child.wait(5)


def test_wrong_domain_sees_nothing(domain, tmp_path, system):
    """Isolation: a robot on another domain id does not hear this domain's publisher."""
    from sensor_msgs.msg import JointState

    from hsc.devices.ros2_robot import Ros2Robot
    from hsc.ros2.node import RosNode

    with RosNode("talker", domain_id=domain) as talker:
        pub = talker.node.create_publisher(JointState, "/arm_a/joint_states", 10)
        robot = Ros2Robot(system.arm_a, "arm_a", open_timeout=0.0,
                          node=RosNode("listener", domain_id=(domain + 45) % 90 + 10))
        robot.open()
        try:
            for _ in range(50):
                pub.publish(joint_state(list(system.arm_a.joint_names), [0.0] * 6))
                time.sleep(0.01)
            assert robot.sample_age(time.monotonic()) == math.inf
        finally:
            robot.close()
            robot._node.shutdown()


NO_RCLPY = """
import sys
sys.modules["rclpy"] = None  # import rclpy now raises ImportError
import hsc, hsc.cli, hsc.loop, hsc.devices, hsc.ros2, hsc.ros2.run
from hsc.errors import DeviceUnavailable
system = hsc.paper_system()
try:
    from hsc.ros2.node import RosNode
    RosNode("x")
except DeviceUnavailable as exc:
    print("UNAVAILABLE", exc)
sys.exit(hsc.cli.main(["run", "--robot", "ros2", "--device", "ros2", "--duration", "1"]))
"""


def test_core_runs_without_rclpy(tmp_path):
    """The core imports without rclpy; ROS commands then fail with one line saying what to install."""
    out = subprocess.run([sys.executable, "-c", NO_RCLPY], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path)
    assert "UNAVAILABLE ROS 2 is not available" in out.stdout, out.stderr
    assert "pip install 'haptic-shared-control[ros2]'" in out.stdout
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("hsc: error: ROS 2 is not available"), out.stderr


def test_status_json_is_valid(domain, peer, system):
    """The status publisher's three messages for a real tick record."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from test_ros2_status import WRIST_AT_LIMIT, limit_record

    from hsc.control.controller import Observation, SharedController
    from hsc.devices.base import DeviceSample, JointSample, ObjectSample
    from hsc.loop import TickRecord
    from hsc.ros2.node import RosNode
    from hsc.ros2.status import StatusPublisher

    status = peer.listen(String, "/hsc/status")
    commands = peer.listen(JointState, "/hsc/commands")
    cue = peer.listen(WrenchStamped, "/hsc/cue")
    controller = SharedController(system, hsc.Condition.parse("SHR"))
    q_a, q_b = system.configuration("home")
    cube = system.layout.objects["cube"].position
    box = system.layout.objects["parallelepiped"].position
    u = np.array([0.02, 0, 0, 0, 0, 0])
    command = controller.step(Observation(q_a, q_b, cube, box), u)
    record = TickRecord(7, 1.5, JointSample(1.5, q_a, None, 100.25), JointSample(1.5, q_b), DeviceSample(1.5, u),
                        ObjectSample(1.5, cube, box), u, command, command.qdot_a, command.qdot_b,
                        command.master_force, False)
    with RosNode("hsc", domain_id=domain) as node:
        publisher = StatusPublisher(node, (system.arm_a.joint_names, system.arm_b.joint_names))
        assert wait_until(lambda: node.count_subscribers("/hsc/status") >= 1 and node.count_subscribers(
            "/hsc/cue") >= 1 and node.count_subscribers("/hsc/commands") >= 1, 5.0)
        publisher.publish(record)
        assert wait_until(lambda: status and commands and cue, 5.0)
        # a tick with the wrist at its upper limit: the status names it and what it blocks
        at_limit = limit_record(system, "T", *WRIST_AT_LIMIT)
        publisher.publish(at_limit)
        assert wait_until(lambda: len(status) >= 2, 5.0)
    assert json.loads(status[-1].data)["blocks"] == [
        {"joint": 4, "name": "joint5", "limit": "upper", "directions": ["v_z"], "autonomy_yielded": False,
         "text": "arm A joint 5 (joint5) at its upper limit blocks the commanded v_z"}]
    data = json.loads(status[0].data)
    assert data["blocks"] == []  # no joint at a limit at home
    assert data["tick"] == 7 and data["mode"] == command.mode.value
    assert data["H"] == pytest.approx(command.cost.value)
    assert data["d_min"] == pytest.approx(command.cost.margins["collision_ab"])
    assert data["status"] == int(command.status)
    np.testing.assert_allclose(data["qdot_a"], command.qdot_a, atol=1e-6)
    js = commands[0]  # of the first record
    assert js.name[0] == "arm_a/joint1" and js.name[6] == "arm_b/joint1"
    np.testing.assert_allclose(js.velocity, np.concatenate([command.qdot_a, command.qdot_b]))
    assert js.header.stamp.sec == 100 and js.header.stamp.nanosec == 250_000_000
    assert cue[0].header.frame_id == "master"


def _hsc(*args: str, timeout: float = 120.0, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hsc.cli", *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def test_run_with_the_simulated_cell():
    """``hsc run --robot sim --device sim`` (no ROS 2) runs the loop in real time and stops cleanly."""
    out = _hsc("run", "--robot", "sim", "--device", "sim", "--duration", "1.0", "--robot-timeout", "0.5")
    assert out.returncode == 0, out.stderr
    assert "hsc run: stopped (ran 1 s)" in out.stdout and "both arms sent zero velocity" in out.stdout


def test_run_user_errors_are_one_line(domain, tmp_path, capsys):
    """Wrong combinations and configuration files: one line on stderr, exit 2."""
    from hsc.cli import main

    def one_line(*argv: str) -> str:
        assert main(list(argv)) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("hsc: error: "), err
        return err

    assert "--device sim" in one_line("run", "--robot", "ros2", "--device", "sim")
    config = tmp_path / "ros2.toml"
    config.write_text('[arm_a]\nstate_topic = "/left/joint_states"\nspeed = 3\n')
    assert "[arm_a]: unknown key(s) speed" in one_line("run", "--robot", "ros2", "--device", "ros2",
                                                       "--ros2-config", str(config))
    config.write_text('[arms]\nx = 1\n')
    assert "sections must be tables among arm_a, arm_b, device, objects" in one_line(
        "run", "--robot", "ros2", "--device", "ros2", "--ros2-config", str(config))
    assert "device_timeout must be a finite number > 0" in one_line("run", "--device-timeout", "-1")


def test_run_without_a_robot_names_the_topic(domain, tmp_path):
    """No robot driver in the domain: hsc run says which topic it waited on, one line, exit 2."""
    config = tmp_path / "ros2.toml"
    config.write_text('[arm_a]\nstate_topic = "/left/joint_states"\nopen_timeout = 1.0\n')
    out = _hsc("run", "--robot", "ros2", "--device", "ros2", "--ros2-config", str(config),
               env=ros_env(domain, tmp_path))
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "arm_a: no joint states on /left/joint_states within 1 s" in lines[0], out.stderr


def test_sim_robot_holds_commands_and_rejects_bad_ones(domain, peer):
    """``hsc sim-robot``'s node, stepped by hand: joint states sorted by name with the finger gap as an
    extra joint, the last command held, a wrong-length command ignored, a NaN command stopping the arm,
    and --command-timeout."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    from hsc.ros2.sim_robot import SimRobotNode
    from hsc.trial import STUDY_PARAMS

    system = hsc.paper_system(STUDY_PARAMS)
    states = peer.listen(JointState, "/arm_a/joint_states")
    status = peer.listen(String, "/sim/status")
    pub = peer.publisher(Float64MultiArray, "/arm_a/forward_velocity_controller/commands")
    node = SimRobotNode(system, node_name="test_sim_robot", command_timeout=None)
    try:
        port = node.ports["a"]

        def send(values: list[float], received: int) -> None:
            msg = Float64MultiArray()
            msg.data = values
            assert peer.publish_until(pub, msg, lambda: port.received + port.rejected >= received)

        assert wait_until(lambda: node.ros.count_subscribers("/arm_a/joint_states") >= 1
                          and node.ros.count_subscribers("/sim/status") >= 1, 5.0)
        node.step_once()
        assert wait_until(lambda: len(states) >= 1, 5.0)
        assert list(states[-1].name) == ["gripper_opening", *system.arm_a.joint_names]
        send([0.2, 0, 0, 0, 0, 0], 1)
        q0 = node.state.q_a[0]
        for _ in range(10):
            node.step_once()
        assert node.state.q_a[0] - q0 == pytest.approx(0.2 * 0.1, rel=0.2)  # held over 10 periods
        send([0.5] * 5, 2)  # wrong length: ignored, the 0.2 rad/s is held
        assert port.rejected >= 1 and port.command[0] == 0.2
        send([math.nan, 0, 0, 0, 0, 0], port.received + port.rejected + 1)  # NaN: stop this arm
        assert np.all(port.command == 0.0)
        node.publish_status(force=True)
        assert wait_until(lambda: status and json.loads(status[-1].data)["rejected"]["a"] >= 2, 5.0)
        node.command_timeout = 0.05
        port.command, port.stamp = np.full(6, 0.1), time.monotonic() - 1.0
        assert np.all(node._held_command("a", time.monotonic()) == 0.0)
    finally:
        node.shutdown()


def test_run_simulated_arms_from_a_ros2_device(domain, peer, tmp_path):
    """``hsc run --robot sim --device ros2``: a device driver on ROS 2 drives the simulated arms;
    the cue comes back on /master/wrench and the run ends cleanly."""
    import threading

    from geometry_msgs.msg import TwistStamped, WrenchStamped

    wrenches = peer.listen(WrenchStamped, "/master/wrench")
    pub = peer.publisher(TwistStamped, "/master/twist")
    stop = threading.Event()

    def driver() -> None:
        while not stop.is_set():
            msg = TwistStamped()
            msg.header.frame_id = "master"
            msg.twist.linear.x = 0.01
            pub.publish(msg)
            stop.wait(0.01)

    thread = threading.Thread(target=driver, daemon=True)
    thread.start()
    try:
        out = _hsc("run", "--robot", "sim", "--device", "ros2", "--duration", "1.0", "--robot-timeout", "0.5",
                   "--device-timeout", "0.2", env=ros_env(domain, tmp_path))
    finally:
        stop.set()
        thread.join(2.0)
    assert out.returncode == 0, out.stderr
    assert "hsc run: stopped (ran 1 s)" in out.stdout, out.stdout
    assert len(wrenches) > 20 and wrenches[-1].header.frame_id == "master"
    last = wrenches[-1].wrench
    assert (last.force.x, last.force.y, last.force.z) == (0.0, 0.0, 0.0)  # released at the end
