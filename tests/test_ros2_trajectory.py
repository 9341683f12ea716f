"""``hsc run --command-out trajectory`` over a real ROS 2 graph on loopback: ``hsc sim-robot`` follows the
trajectories as a joint_trajectory_controller does (hsc.ros2.sim_robot.TrajectoryFollower) and ``hsc
sim-device`` holds the simulated participant's device. The arm moves as commanded, every message ends at
rest within the horizon, and after SIGKILL of ``hsc run`` arm A's TCP comes to rest by itself within
15 mm. A robot without a joint_trajectory_controller gets one line naming the topic."""

from __future__ import annotations

import json
import signal
import threading
import time
from typing import Any

import numpy as np
import pytest
from ros2_support import children, new_domain_id, rclpy_or_skip, ros_env, wait_until

HORIZON = 0.1  # [s] hsc run's default trajectory horizon
MAX_DRIFT = 0.015  # [m] the bound on the TCP's motion after the kill


class Monitor:
    """Arm A's joint states (by their header stamps: the robot's system clock), the trajectories (arrival),
    the stand-in's status; and, while ``twist`` is set, a steady master twist published at 100 Hz."""

    def __init__(self, domain_id: int) -> None:
        from geometry_msgs.msg import TwistStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        from hsc.ros2.node import RosNode, qos_command

        self.ros = RosNode("test_trajectory_monitor", domain_id=domain_id)
        self.lock = threading.Lock()
        self.states: list[tuple[float, dict[str, float]]] = []
        self.trajectories: list[tuple[float, Any]] = []
        self.sim_status: dict[str, Any] = {}
        self.twist: np.ndarray | None = None  # (6,) [m/s, rad/s] master frame
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        n = self.ros.node
        n.create_subscription(JointState, "/arm_a/joint_states", self._state, qos)
        n.create_subscription(JointTrajectory, "/arm_a/joint_trajectory_controller/joint_trajectory",
                              self._trajectory, qos)
        n.create_subscription(String, "/sim/status", lambda msg: setattr(self, "sim_status", json.loads(msg.data)),
                              qos)
        self._twist_cls = TwistStamped
        self._twist_pub = n.create_publisher(TwistStamped, "/master/twist", qos_command())
        n.create_timer(0.01, self._publish_twist)

    def _publish_twist(self) -> None:
        if self.twist is None:
            return
        msg = self._twist_cls()
        self.ros.header(msg.header, "master")
        t = msg.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (float(v) for v in self.twist)
        self._twist_pub.publish(msg)

    def _state(self, msg: Any) -> None:
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.lock:
            self.states.append((stamp, dict(zip(msg.name, msg.position, strict=True))))

    def _trajectory(self, msg: Any) -> None:
        with self.lock:
            self.trajectories.append((time.monotonic(), msg))

    def tcp(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (k,) [s, system clock], TCP positions (k, 3) [m, world]) of arm A's joint states so far."""
        with self.lock:
            states = list(self.states)
        t = np.array([s[0] for s in states])
        p = np.array([arm.tool_pose(np.array([s[1][j] for j in arm.joint_names]))[:3, 3] for s in states])
        return t, p

    def close(self) -> None:
        self.ros.shutdown()


@pytest.fixture()
def graph(tmp_path, monkeypatch):
    rclpy_or_skip()
    domain = new_domain_id()
    env = ros_env(domain, tmp_path)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    monitor = Monitor(domain)
    try:
        with children(env) as start:
            yield start, monitor
    finally:
        monitor.close()


def _speed(t: np.ndarray, p: np.ndarray, until: float, window: float = 0.1) -> float:
    """TCP speed [m/s] over the ``window`` of sender time before ``until``."""
    inside = (t >= until - window) & (t <= until)
    if inside.sum() < 3:
        return 0.0
    first, last = np.argmax(inside), len(t) - 1 - np.argmax(inside[::-1])
    return float(np.linalg.norm(p[last] - p[first]) / max(t[last] - t[first], 1e-6))


def test_trajectory_mode_moves_the_arm_and_it_stops_by_itself_after_sigkill(graph):
    """Condition T, a steady master twist (0.12 m/s along x, from the test's own node): arm A moves at its
    trajectory speed caps; SIGKILL of hsc run in the middle of it, and the TCP, seen through the
    robot's stamped joint states, moves at most 15 mm more and is at rest 0.5 s later."""
    import hsc

    start, monitor = graph
    arm = hsc.paper_system().arm_a
    robot = start("sim-robot", "sim-robot", "--duration", "60")
    run = start("hsc run", "run", "--robot", "ros2", "--device", "ros2", "--condition", "T", "--robot-timeout", "0.5",
                "--command-out", "trajectory", "--duration", "60")
    monitor.twist = np.array([0.12, 0.0, 0.0, 0.0, 0.0, 0.0])
    everyone = lambda: robot.alive() and run.alive()  # noqa: E731

    def moving() -> bool:
        t, p = monitor.tcp(arm)
        return len(monitor.trajectories) > 60 and len(t) > 10 and _speed(t, p, t[-1], 0.3) > 0.06

    assert wait_until(moving, 60.0, period=0.01, alive=everyone), f"{robot.output()}\n{run.output()}"
    assert any("commands to A trajectory (horizon 0.1 s)" in line for line in run.stdout), run.output()
    killed = time.time()  # the joint states' stamps are the robot node's system clock, on this machine
    run.signal(signal.SIGKILL)
    run.wait(10.0)
    time.sleep(1.5)
    monitor.twist = None
    t, p = monitor.tcp(arm)
    speed = _speed(t, p, killed, 0.3)
    before = np.searchsorted(t, killed) - 1
    at_kill = p[before]
    drift = np.linalg.norm(p[t >= killed] - at_kill, axis=1)
    print(f"TCP at {speed:.3f} m/s when killed; it moved {1e3 * drift.max():.1f} mm more")
    assert speed > 0.06, "the arm was not moving when hsc run was killed: the test shows nothing"
    assert drift.max() <= MAX_DRIFT, f"moved {1e3 * drift.max():.1f} mm after the kill at {speed:.3f} m/s"
    late = t >= killed + 1.0  # at rest by itself: a forward velocity controller would go on
    assert late.sum() > 10 and np.linalg.norm(p[late][-1] - p[late][0]) < 1e-3, "arm A still moves 1 s after the kill"
    assert robot.alive() and monitor.sim_status.get("driven_by", {}).get("a") == "trajectory"
    assert monitor.sim_status["rejected"] == {"a": 0, "b": 0}
    # every trajectory sent: the wire names, positions and velocities of 6 joints, the last point at rest
    # within the horizon, times increasing by the control period
    with monitor.lock:
        sent = [msg for _, msg in monitor.trajectories]
    assert len(sent) > 60
    for msg in sent:
        assert list(msg.joint_names) == list(arm.joint_names)
        assert msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0
        times = [pt.time_from_start.sec + 1e-9 * pt.time_from_start.nanosec for pt in msg.points]
        assert times[-1] <= HORIZON + 1e-9 and np.allclose(np.diff([0.0, *times]), 0.01, atol=1e-6)
        assert all(len(pt.positions) == 6 and len(pt.velocities) == 6 for pt in msg.points)
        assert list(msg.points[-1].velocities) == [0.0] * 6
        v = np.array([pt.velocities for pt in msg.points])
        assert np.all(np.isfinite(v)) and np.all(np.abs(v) <= arm.qdot_max + 1e-9)


def test_a_robot_without_a_trajectory_controller_gets_one_line(graph, tmp_path):
    """Joint states arrive, but no controller subscribes to the trajectory topic: hsc run ends (exit 2, a
    set-up error) with one line naming the topic, and nothing moves."""
    from sensor_msgs.msg import JointState

    import hsc
    from hsc.ros2.node import qos_command

    start, monitor = graph
    system = hsc.paper_system()
    n = monitor.ros.node
    pubs = {w: n.create_publisher(JointState, f"/arm_{w}/joint_states", qos_command()) for w in ("a", "b")}

    def publish() -> None:
        for w, arm in (("a", system.arm_a), ("b", system.arm_b)):
            msg = JointState()
            msg.name = list(arm.joint_names)
            msg.position = arm.mid_configuration().tolist()
            pubs[w].publish(msg)

    timer = n.create_timer(0.01, publish)
    try:
        run = start("hsc run", "run", "--robot", "ros2", "--device", "ros2", "--command-out", "trajectory",
                    "--connect-timeout", "10", "--duration", "5")
        code = run.wait(30.0)
    finally:
        n.destroy_timer(timer)
    lines = [line for line in run.stderr if line.strip()]
    # arm A's topic has a subscriber, this test's monitor; arm B's has none
    assert code == 2 and len(lines) == 1 and lines[0].startswith("hsc: error: arm_b:"), run.output()
    assert "/arm_b/joint_trajectory_controller/joint_trajectory" in lines[0], lines
    assert not any("Traceback" in line for line in run.stderr), run.output()
    # arm A, opened before arm B failed, was closed with a stop: a trajectory at rest where it stands
    assert all(not any(any(pt.velocities) for pt in msg.points) for _, msg in monitor.trajectories)


def test_command_out_options_are_checked(tmp_path):
    """A horizon above 0.2 s, an unknown mode in --ros2-config, and trajectories to the simulated cell get
    one line each (no ROS graph needed: refused before anything connects)."""
    import subprocess
    import sys

    config = tmp_path / "ros2.toml"
    config.write_text('[arm_b]\ncommand_out = "position"\n')
    cases = [
        (["--robot", "ros2", "--device", "ros2", "--command-out", "trajectory", "--trajectory-horizon", "0.5"],
         "horizon"),
        (["--robot", "ros2", "--device", "ros2", "--ros2-config", str(config)], "command_out"),
        (["--robot", "sim", "--device", "sim", "--command-out", "trajectory"], "needs --robot ros2"),
    ]
    for argv, words in cases:
        out = subprocess.run([sys.executable, "-m", "hsc.cli", "run", *argv, "--duration", "1"], capture_output=True,
                             text=True, timeout=120)
        lines = [line for line in out.stderr.splitlines() if line.strip()]
        assert out.returncode != 0 and len(lines) == 1 and words in lines[0], (argv, out.stderr)
