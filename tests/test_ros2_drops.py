"""Incoming ROS 2 samples are checked against the controller's own bounds: a bad twist, point or
joint state is dropped and counted (the ``dropping`` flag, a log line at most once a second), never
fatal; a stream of only bad messages ages out and counts as lost."""

from __future__ import annotations

import logging
import math
import threading
from typing import Any

import pytest
from ros2_support import new_domain_id, rclpy_or_skip, ros_env

import hsc
from hsc.control.guard import INPUT_BOUND
from hsc.devices.drops import Drops
from hsc.devices.profiles import DeviceProfile


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture()
def messages() -> Any:
    rclpy_or_skip()
    from geometry_msgs.msg import PointStamped, TwistStamped
    from sensor_msgs.msg import JointState

    return TwistStamped, PointStamped, JointState


def twist(cls: Any, *values: float) -> Any:
    msg = cls()
    msg.header.frame_id = "master"
    (msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z,
     msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z) = values
    return msg


def test_drops_count_flag_and_log_at_a_bounded_rate(caplog) -> None:
    clock = Clock()
    drops = Drops(logging.getLogger("hsc.test.drops"), clock)
    with caplog.at_level(logging.WARNING, logger="hsc.test.drops"):
        for k in range(1000):
            clock.t += 0.001  # 1000 drops in one second
            drops.drop(f"bad {k}")
        assert drops.count == 1000 and drops.dropping and drops.last == "bad 999"
        assert len(caplog.records) == 1  # the first; the next line is due a second after it
        clock.t += 0.5
        drops.drop("bad again")
        assert len(caplog.records) == 2
        assert "1000 messages dropped since the last such line, 1001 in all" in caplog.records[-1].getMessage()
    drops.accept()
    assert not drops.dropping and drops.count == 1001


@pytest.mark.parametrize("value", [2e6, -1.0001e6, 1e308, math.inf, math.nan])
def test_an_absurd_twist_is_dropped_not_fatal(messages, value: float) -> None:
    from hsc.devices.ros2_device import Ros2Device

    TwistStamped = messages[0]
    clock = Clock()
    device = Ros2Device(DeviceProfile("test", max_force=4.0, max_torque=0.5), open_timeout=0.0, clock=clock)
    device._on_twist(twist(TwistStamped, 0.05, 0, 0, 0, 0, 0))
    clock.t += 0.01
    device._on_twist(twist(TwistStamped, value, 0, 0, 0, 0, 0))
    assert device.rejected_count == 1 and device.dropping
    assert "dropped" in str(device.rejection)
    sample = device.read()
    assert sample.twist.tolist() == [0.05, 0, 0, 0, 0, 0] and sample.stamp == 100.0
    device._on_twist(twist(TwistStamped, INPUT_BOUND, 0, 0, 0, 0, 0))  # at the bound: accepted
    assert not device.dropping and device.read().twist[0] == INPUT_BOUND


def test_only_bad_twists_count_as_a_lost_device(messages) -> None:
    """The loop's test: the sample ages past device_timeout while only bad twists arrive."""
    from hsc.devices.ros2_device import Ros2Device

    TwistStamped = messages[0]
    clock = Clock()
    device = Ros2Device(DeviceProfile("test", max_force=4.0, max_torque=0.5), open_timeout=0.0, clock=clock)
    device._on_twist(twist(TwistStamped, 0.01, 0, 0, 0, 0, 0))
    for _ in range(20):
        clock.t += 0.01
        device._on_twist(twist(TwistStamped, 2e6, 0, 0, 0, 0, 0))
    assert device.sample_age(clock()) == pytest.approx(0.2)
    from hsc.loop import LoopConfig

    assert not device.sample_age(clock()) <= LoopConfig().device_timeout  # ClosedLoop's test: device lost


@pytest.mark.parametrize("value", [2e6, 1e308, math.nan])
def test_an_absurd_object_point_is_dropped(messages, value: float) -> None:
    from hsc.devices.ros2_objects import Ros2Objects

    PointStamped = messages[1]
    clock = Clock()
    objects = Ros2Objects(open_timeout=0.0, clock=clock, target_topic=None)
    good = PointStamped()
    good.header.frame_id = "world"
    good.point.x = 0.3
    objects._on_object(good)
    bad = PointStamped()
    bad.header.frame_id = "world"
    bad.point.z = value
    for _ in range(10):
        clock.t += 0.01
        objects._on_object(bad)
    assert objects.rejected_count == 10 and objects.dropping
    assert objects.read().object_a.tolist() == [0.3, 0.0, 0.0]
    assert objects.sample_age(clock()) == pytest.approx(0.1)  # only bad points: the stream ages out


@pytest.mark.parametrize("value", [2e3, -1e308, math.nan])
def test_an_absurd_joint_state_is_dropped(messages, value: float) -> None:
    from hsc.devices.ros2_robot import Ros2Robot

    JointState = messages[2]
    clock = Clock()
    system = hsc.paper_system()
    robot = Ros2Robot(system.arm_a, name="arm_a", open_timeout=0.0, clock=clock)
    msg = JointState()
    msg.name = list(robot.wire_names)
    msg.position = [0.1] * robot.dof
    robot._on_state(msg)
    msg.position = [value] + [0.1] * (robot.dof - 1)
    clock.t += 0.01
    robot._on_state(msg)
    assert robot.rejected_count == 1 and robot.dropping and "(dropped)" in str(robot.rejection)
    assert robot.read().position.tolist() == [0.1] * robot.dof  # the last good one, ageing
    system.arm_a.kinematics(robot.read().position)  # what reaches the controller is within its bounds
    msg.position = [0.1] * robot.dof
    msg.velocity = [1e300] * robot.dof  # absurd velocities: positions used, velocities not reported
    robot._on_state(msg)
    assert not robot.dropping and robot.read().velocity is None


def test_hsc_run_survives_absurd_twists(tmp_path) -> None:
    """The red-team case: linear.x = 2e6 on /master/twist ended hsc run with exit 1 (the controller's
    bound raised). Now every such twist is dropped and counted, one line a second, no numpy warning."""
    rclpy_or_skip()
    import subprocess
    import sys

    from geometry_msgs.msg import TwistStamped

    from hsc.ros2.node import RosNode

    domain = new_domain_id()
    node = RosNode("test_flood", domain_id=domain)
    pub = node.node.create_publisher(TwistStamped, "/master/twist", 10)
    stop = threading.Event()

    def driver() -> None:
        k = 0
        while not stop.is_set():
            values = (0.01 if k % 2 else 2e6, 0, 0, 0, 0, 1e308 if k % 4 == 0 else 0.0)
            pub.publish(twist(TwistStamped, *values))
            k += 1
            stop.wait(0.005)

    thread = threading.Thread(target=driver, daemon=True)
    thread.start()
    try:
        out = subprocess.run([sys.executable, "-m", "hsc.cli", "run", "--robot", "sim", "--device", "ros2",
                              "--duration", "1.5", "--robot-timeout", "1.0", "--device-timeout", "0.2"],
                             capture_output=True, text=True, timeout=120, env=ros_env(domain, tmp_path))
    finally:
        stop.set()
        thread.join(2.0)
        node.shutdown()
    assert out.returncode == 0, out.stderr
    assert "hsc run: stopped (ran 1.5 s)" in out.stdout, out.stdout
    drops = [line for line in out.stderr.splitlines() if "(dropped)" in line]
    assert 1 <= len(drops) <= 4, out.stderr  # rate-limited: one line a second at most (start-up and 1.5 s)
    assert "beyond the controller's bound" in out.stderr or "non-finite" in out.stderr
    assert "RuntimeWarning" not in out.stderr and "Traceback" not in out.stderr, out.stderr
