"""hsc.ros2.pacing: when hsc run's ticks happen over ROS 2.

Without ROS 2: the pacer on a simulated clock, with samples arriving at given times (the grid
locked just after a 200 Hz device's samples at 100 Hz, the period kept when they stop, the timer
alone, a stop request). With ROS 2: the spinning taken over from the node's thread and given
back, the grid locked to the twists of another node, and ``hsc run --tick`` refused in one line
where it cannot apply.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from hsc.errors import DeviceLost, InvalidParameter
from hsc.ros2.pacing import RosPacer, resolve_tick


@dataclass
class _Sample:
    stamp: float


class _Source:
    """A backend whose newest sample is stamped with its arrival time."""

    def __init__(self) -> None:
        self.sample: _Sample | None = None

    def read(self) -> _Sample:
        if self.sample is None:
            raise DeviceLost("nothing yet")
        return self.sample


class _SimNode:
    """take_spinning() on a simulated clock: spin(timeout) advances it to the next arrival (which
    the source then holds) or by the timeout."""

    def __init__(self, arrivals: list[float], source: _Source) -> None:
        self.t = 0.0
        self.arrivals = list(arrivals)
        self.source = source
        self.spins = 0
        self.given_back = False

    def clock(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds

    def take_spinning(self, executor: str = "events"):
        def spin(timeout: float) -> int:
            self.spins += 1
            end = self.t + timeout
            if self.arrivals and self.arrivals[0] <= end:
                self.t = max(self.t, self.arrivals.pop(0))
                self.source.sample = _Sample(self.t)
                return 1
            self.t = end
            return 0
        return spin

    def give_back_spinning(self) -> None:
        self.given_back = True


def _ticks(pacer: RosPacer, node: _SimNode, n: int) -> list[tuple[float, bool]]:
    stop = threading.Event()
    slot, out = node.t, []
    for _ in range(n):
        node.t += 0.001  # the tick's own time
        slot = pacer.wait(slot + pacer.period, stop)
        out.append((node.t, pacer.triggered))
    return out


def test_locked_ticks_keep_the_period_half_a_millisecond_after_the_samples() -> None:
    rng = np.random.default_rng(1)
    arrivals = [0.0031 + 0.005 * k + float(rng.uniform(-2e-4, 2e-4)) for k in range(600)]
    source = _Source()
    node = _SimNode(arrivals, source)
    pacer = RosPacer(node, 0.01, (source,), clock=node.clock, sleep=node.sleep)  # type: ignore[arg-type]
    ticks = _ticks(pacer, node, 250)
    times = np.array([t for t, _ in ticks])
    # the period never moves by more than LOCK_STEP a tick, and locked it stays within the samples' jitter
    assert np.all(np.abs(np.diff(times) - 0.01) <= 0.02 * 0.01 + 1e-9)
    late = times[100:]
    since = np.array([t - max(a for a in arrivals if a <= t) for t in late])
    assert np.all(np.abs(since - 0.5e-3) < 0.45e-3), since
    assert all(trig for _, trig in ticks[100:])
    source.sample = None
    node.arrivals = []  # the samples stop: the timer goes on at the period
    more = np.array([t for t, _ in _ticks(pacer, node, 30)])
    np.testing.assert_allclose(np.diff(more), 0.01, atol=0.02 * 0.01 + 1e-9)


def test_no_sources_is_the_timer_on_the_grid() -> None:
    source = _Source()
    node = _SimNode([0.003 * k for k in range(200)], source)
    pacer = RosPacer(node, 0.004, (), clock=node.clock, sleep=node.sleep)  # type: ignore[arg-type]
    ticks = _ticks(pacer, node, 50)
    assert not any(trig for _, trig in ticks)
    np.testing.assert_allclose(np.diff([t for t, _ in ticks]), 0.004, atol=1e-9)


def test_a_stop_request_ends_the_wait() -> None:
    source = _Source()
    node = _SimNode([], source)
    pacer = RosPacer(node, 0.01, (source,), clock=node.clock, sleep=node.sleep)  # type: ignore[arg-type]
    stop = threading.Event()
    stop.set()
    assert pacer.wait(5.0, stop) == 5.0 and node.spins == 0


def test_resolve_tick_defaults_and_one_line_errors() -> None:
    assert resolve_tick(None, "ros2", "ros2") == "device"
    assert resolve_tick(None, "ros2", "forcedimension") == "robot"
    assert resolve_tick(None, "sim", "sim") == "timer"
    assert resolve_tick("timer", "ros2", "ros2") == "timer"
    with pytest.raises(InvalidParameter, match="--tick device needs a ROS 2 device"):
        resolve_tick("device", "ros2", "spacemouse")
    with pytest.raises(InvalidParameter, match="--tick robot needs ROS 2 arms"):
        resolve_tick("robot", "sim", "ros2")
    with pytest.raises(InvalidParameter, match="--tick must be one of"):
        resolve_tick("often", "ros2", "ros2")


# ---------------------------------------------------------------- over ROS 2


def test_a_twist_from_another_node_starts_the_tick_and_the_thread_spins_again(tmp_path) -> None:
    from ros2_support import new_domain_id, rclpy_or_skip

    rclpy_or_skip()
    from geometry_msgs.msg import TwistStamped

    from hsc.devices.profiles import DeviceProfile
    from hsc.devices.ros2_device import Ros2Device
    from hsc.ros2.node import RosNode, qos_command

    domain = new_domain_id()
    node = RosNode("hsc_pacing_test", domain_id=domain)
    peer = RosNode("pacing_peer", domain_id=domain)
    try:
        device = Ros2Device(DeviceProfile(), node=node, open_timeout=0.0)
        device.open()
        pub = peer.node.create_publisher(TwistStamped, "/master/twist", qos_command())
        assert peer.wait_for(lambda: pub.get_subscription_count() > 0, 10.0)
        sending = threading.Event()

        def send() -> None:  # a 100 Hz driver
            while not sending.is_set():
                msg = TwistStamped()
                msg.twist.linear.x = 0.01
                pub.publish(msg)
                time.sleep(0.01)

        driver = threading.Thread(target=send, daemon=True)
        driver.start()
        stop = threading.Event()
        pacer = RosPacer(node, 0.01, (device,))  # locked: on the timer, just after the twists
        slot, since = time.monotonic(), []
        for _ in range(150):
            slot = pacer.wait(slot + 0.01, stop)
            if pacer.triggered:
                since.append(slot - device.read().stamp)
        pacer.close()
        assert len(since) >= 50, since  # locked most of the time (where, exactly, depends on the machine's load)
        before = device.read().stamp
        assert node.wait_for(lambda: device.read().stamp != before, 5.0)  # the node's thread spins again
        sending.set()
        driver.join(2.0)
        device.close()
    finally:
        peer.shutdown()
        node.shutdown()


def test_callbacks_keep_their_message_info_while_the_spinning_is_taken() -> None:
    from ros2_support import new_domain_id, rclpy_or_skip

    rclpy_or_skip()
    from std_msgs.msg import String

    from hsc.ros2.node import RosNode, qos_command

    domain = new_domain_id()
    node = RosNode("hsc_pacing_info", domain_id=domain)
    peer = RosNode("pacing_info_peer", domain_id=domain)
    try:
        plain: list[str] = []
        stamped: list[int] = []
        node.node.create_subscription(String, "/x", lambda m: plain.append(m.data), qos_command())
        node.node.create_subscription(String, "/x", lambda m, info: stamped.append(info["source_timestamp"]),
                                      qos_command())
        pub = peer.node.create_publisher(String, "/x", qos_command())
        assert peer.wait_for(lambda: pub.get_subscription_count() >= 2, 10.0)
        spin = node.take_spinning()
        pub.publish(String(data="a"))
        ran, end = 0, time.monotonic() + 5.0
        while ran < 2 and time.monotonic() < end:
            ran += spin(0.05)
        node.give_back_spinning()
        assert ran == 2 and plain == ["a"] and len(stamped) == 1 and stamped[0] > 0
        pub.publish(String(data="b"))  # the node's own thread again, the callbacks as they were
        assert node.wait_for(lambda: plain == ["a", "b"] and len(stamped) == 2, 5.0)
    finally:
        peer.shutdown()
        node.shutdown()


def test_take_spinning_twice_and_a_wrong_executor_are_refused() -> None:
    from ros2_support import new_domain_id, rclpy_or_skip

    rclpy_or_skip()
    from hsc.ros2.node import RosNode

    node = RosNode("hsc_pacing_refuse", domain_id=new_domain_id())
    try:
        with pytest.raises(InvalidParameter, match="executor must be one of events, single"):
            node.take_spinning("fast")
        node.take_spinning()
        with pytest.raises(InvalidParameter, match="already taken"):
            node.take_spinning()
        node.give_back_spinning()
    finally:
        node.shutdown()
