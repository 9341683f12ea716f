"""hsc over a real ROS 2 graph on loopback: ``hsc sim-robot`` (the MuJoCo plant behind
ros2_control-style topics) and ``hsc sim-device`` (the simulated participant at a stand-in device
driver), each in its own process, driven by ``hsc run --robot ros2 --device ros2``.

A monitor node in the test process listens to every command, twist and status message. Each
test has its own ROS_DOMAIN_ID; the children are killed however the test ends.
"""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import threading
import time
from typing import Any

import numpy as np
import pytest
from ros2_support import children, new_domain_id, rclpy_or_skip, ros_env, wait_until

DEVICE_TIMEOUT = 0.05  # [s] hsc run's default
PERIOD = 0.01  # [s] 100 Hz
# [s] the monitor stamps messages when *it* receives them: allowance for its own delivery and
# scheduling delay on a shared 2-core machine (both the twist and the command pass through it)
MONITOR_SLACK = 0.03
# [s] a generous robot timeout: these tests are about the task, the dead man and the exits, and the
# machine is shared, where a stall of a few hundred ms of one process happens (the device-loss test
# uses the default device timeout)
ROBOT_TIMEOUT = 0.5


class Monitor:
    """Records arrival time (monotonic) and content of the graph's messages, and for the twists and arm
    commands also their publishers' send times (DDS source timestamps, ns of the system clock): one
    executor thread processes the subscriptions one after the other, so after a stall of this process
    arrival times can put a command sent before the last twist after it; send times cannot."""

    def __init__(self, domain_id: int) -> None:
        from geometry_msgs.msg import TwistStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, String

        from hsc.ros2.node import RosNode

        self.ros = RosNode("test_monitor", domain_id=domain_id)
        self.lock = threading.Lock()
        self.commands: dict[str, list[tuple[float, np.ndarray]]] = {"a": [], "b": []}
        self.twists: list[float] = []
        self.twists_sent: list[int] = []  # [ns] source timestamps of the twists
        self.commands_sent: dict[str, list[int]] = {"a": [], "b": []}  # [ns] aligned with commands
        self.sim_status: dict[str, Any] = {}
        self.hsc_status: list[dict[str, Any]] = []
        n = self.ros.node
        # reliable with a deep history: the monitor must see every message the publishers send
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for which in ("a", "b"):
            n.create_subscription(Float64MultiArray, f"/arm_{which}/forward_velocity_controller/commands",
                                  lambda msg, info, which=which: self._command(which, msg, info), qos)
        n.create_subscription(TwistStamped, "/master/twist", self._twist, qos)
        n.create_subscription(String, "/sim/status", self._sim_status, qos)
        n.create_subscription(String, "/hsc/status", lambda msg: self.hsc_status.append(json.loads(msg.data)),
                              qos)

    def _command(self, which: str, msg: Any, info: Any) -> None:
        with self.lock:
            self.commands[which].append((time.monotonic(), np.array(msg.data, dtype=float)))
            self.commands_sent[which].append(int(info["source_timestamp"]))

    def _twist(self, msg: Any, info: Any) -> None:
        with self.lock:
            self.twists.append(time.monotonic())
            self.twists_sent.append(int(info["source_timestamp"]))

    def _sim_status(self, msg: Any) -> None:
        self.sim_status = json.loads(msg.data)

    def driven(self) -> int:
        """Ticks in which hsc run gave the controller a non-zero master twist."""
        return sum(1 for s in list(self.hsc_status) if any(s["u_m"]))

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


def _check_commands(monitor: Monitor) -> None:
    """Every command seen: 6 finite numbers within the model's joint speed limits."""
    import hsc

    system = hsc.paper_system()
    for which, arm in (("a", system.arm_a), ("b", system.arm_b)):
        commands = monitor.commands[which]
        assert commands, f"no command seen for arm {which}"
        data = np.array([v for _, v in commands])
        assert data.shape[1] == arm.dof
        assert np.all(np.isfinite(data))
        assert np.all(np.abs(data) <= arm.qdot_max + 1e-9), f"arm {which}: a command exceeds qdot_max"


def test_shr_trial_through_ros2_then_robot_lost(graph):
    """An SHR trial completes over ROS 2 (cube lifted, as hsc trial's success); every command is
    finite and within the speed limits; then the robot node is killed and hsc run stops
    commanding and exits non-zero with one clear line."""
    start, monitor = graph
    robot = start("sim-robot", "sim-robot", "--duration", "90")
    device = start("sim-device", "sim-device", "--condition", "SHR", "--duration", "90")
    run = start("hsc run", "run", "--robot", "ros2", "--device", "ros2", "--command-out", "velocity", "--condition",
                "SHR", "--robot-timeout",
                str(ROBOT_TIMEOUT), "--duration", "90")
    everyone = lambda: robot.alive() and device.alive() and run.alive()  # noqa: E731
    lifted = wait_until(lambda: bool(monitor.sim_status.get("success")), 60.0, alive=everyone)
    assert lifted, f"no lift: {monitor.sim_status}\n{robot.output()}\n{device.output()}\n{run.output()}"
    assert any("SUCCESS: cube lifted" in line for line in robot.stderr)  # the node logs it (hsc.ros2.sim_robot)
    assert monitor.sim_status["rejected"] == {"a": 0, "b": 0}

    killed = time.monotonic()
    robot.signal(signal.SIGKILL)
    code = run.wait(10.0)
    exited = time.monotonic() - killed
    assert code == 1, run.output()
    errors = [line for line in run.stderr if line.startswith("hsc run: error:")]
    # one robot node serves both arms, so either arm's joint states may be the first to pass the
    # timeout (whichever last message was older)
    assert len(errors) == 1 and re.search(r"arm [AB] \(arm_[ab]\): joint states are", errors[0]) \
        and "both arms stopped" in errors[0], run.output()
    assert not any("Traceback" in line for line in run.stderr), run.output()
    assert exited < ROBOT_TIMEOUT + 10.0, f"hsc run took {exited:.2f} s to exit after the robot was lost"
    time.sleep(0.2)
    with monitor.lock:
        last_a, last_b = monitor.commands["a"][-1][1], monitor.commands["b"][-1][1]
    assert np.all(last_a == 0.0) and np.all(last_b == 0.0), "the last commands must stop both arms"
    # the last tick that commanded (its status) ran while the newest joint state was at most the
    # timeout old, so before kill + delivery of the robot's last message + timeout (loop clock = this
    # clock: both monotonic, one machine; 0.1 s for the delivery on a loaded machine)
    last_tick = monitor.hsc_status[-1]["t"]
    assert last_tick <= killed + ROBOT_TIMEOUT + 0.1, f"hsc run commanded {last_tick - killed:.3f} s after the kill"
    _check_commands(monitor)
    assert monitor.hsc_status and {"mode", "H", "d_min", "status", "flags", "qdot_a", "wrench", "blocks"} <= set(
        monitor.hsc_status[-1])
    # every tick says which joints of arm A were at a limit (most: none), each with all its fields
    entries = [b for s in list(monitor.hsc_status) for b in s["blocks"]]
    assert all(set(b) == {"joint", "name", "limit", "directions", "autonomy_yielded", "text"} for b in entries)


def test_device_lost_stops_arm_a_then_ctrl_c_stops_both(graph):
    """Killing the device node zeroes arm A's commands within the device timeout plus one period
    (arm B stays autonomous); SIGINT then makes hsc run send zeros to both arms and exit 0."""
    start, monitor = graph
    robot = start("sim-robot", "sim-robot", "--duration", "60")
    device = start("sim-device", "sim-device", "--condition", "SHR", "--duration", "60")
    run = start("hsc run", "run", "--robot", "ros2", "--device", "ros2", "--command-out", "velocity", "--condition",
                "SHR", "--robot-timeout",
                str(ROBOT_TIMEOUT), "--duration", "60")
    everyone = lambda: robot.alive() and device.alive() and run.alive()  # noqa: E731
    # the monitor must see the twist stream too before the kill (its discovery can lag hsc's)
    assert wait_until(lambda: monitor.driven() > 50 and len(monitor.twists) > 10, 30.0, alive=everyone), \
        f"the participant never drove arm A\n{robot.output()}\n{device.output()}\n{run.output()}"

    device.signal(signal.SIGKILL)
    device.wait(5.0)
    killed = time.monotonic()
    last_twist = monitor.twists[-1]
    assert last_twist < killed

    def after_last_twist(which: str, since: float) -> list[tuple[float, np.ndarray]]:
        with monitor.lock:
            return [(t, v) for t, v in monitor.commands[which] if t > since]

    assert wait_until(lambda: any(np.all(v == 0.0) for _, v in after_last_twist("a", last_twist)), 5.0), \
        f"arm A was not stopped after the device was lost\n{run.output()}"
    time.sleep(0.5)
    after = after_last_twist("a", last_twist)
    b_after = [v for _, v in after_last_twist("b", last_twist + DEVICE_TIMEOUT + 2 * PERIOD)]
    zero_at = next(t for t, v in after if np.all(v == 0.0))
    assert all(np.all(v == 0.0) for t, v in after if t >= zero_at), "arm A moved again without the device"
    # at most timeout/period + 1 ticks may still move arm A after the last twist was sent (+1: the tick
    # that had it in flight); this holds however late the loop runs. Counted on the publishers' send
    # times, which a stall of this process cannot reorder (Monitor)
    with monitor.lock:
        last_sent = monitor.twists_sent[-1]
        sent = [(s, v) for s, (_, v) in zip(monitor.commands_sent["a"], monitor.commands["a"], strict=True)
                if s > last_sent]
    zero_sent = next(s for s, v in sent if np.all(v == 0.0))
    moving = [s for s, v in sent if s < zero_sent]
    assert len(moving) <= round(DEVICE_TIMEOUT / PERIOD) + 2, f"{len(moving)} ticks moved arm A without the device"
    # in time too, when the loop kept its grid meanwhile (the machine is shared: a loaded one makes
    # every tick late, and then the period, not the dead man, sets the delay)
    ticks = [s["t"] for s in list(monitor.hsc_status) if last_twist - 0.1 <= s["t"] <= zero_at + 0.05]
    on_time = len(ticks) > 2 and max(np.diff(ticks)) <= 1.5 * PERIOD
    delay = zero_at - last_twist
    if on_time:
        assert delay <= DEVICE_TIMEOUT + PERIOD + MONITOR_SLACK, \
            f"arm A stopped {delay * 1e3:.0f} ms after the last twist"
    assert len(b_after) > 5 and any(np.any(v != 0.0) for v in b_after), "arm B should stay autonomous"
    assert monitor.hsc_status[-1]["device_lost"] is True

    run.signal(signal.SIGINT)
    # about 1 s on a quiet machine; once in a full suite on the 2 cores it took over 10 s (the nodes'
    # middleware teardown under load), so the bound is generous and a miss shows what hsc run printed
    try:
        code = run.wait(30.0)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hsc run did not exit within 30 s of SIGINT\n{run.output()}")
    assert code == 0, run.output()
    assert any("both arms sent zero velocity" in line for line in run.stdout), run.output()
    # the ticks' grid was locked to the device's twists while it drove (hsc.ros2.pacing)
    found = (re.search(r"(\d+) locked to the device's samples", line) for line in run.stdout)
    started = [int(m.group(1)) for m in found if m]
    assert started and started[0] > 20, run.output()
    time.sleep(0.2)
    with monitor.lock:
        assert np.all(monitor.commands["a"][-1][1] == 0.0) and np.all(monitor.commands["b"][-1][1] == 0.0)
    _check_commands(monitor)
    assert math.isfinite(monitor.hsc_status[-1]["H"])
