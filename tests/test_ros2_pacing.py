"""hsc.ros2.pacing: what starts hsc run's ticks over ROS 2.

Without ROS 2: the pacer on a simulated clock, with samples arriving at given times (decimated
to the control rate, following the samples, the timer when they stop, the timer alone). With
ROS 2: the spinning taken over from the node's thread and given back, a tick started by a twist
from another node, and ``hsc run --tick`` refused in one line where it cannot apply.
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


def test_ticks_follow_a_200_hz_device_at_100_hz() -> None:
    rng = np.random.default_rng(0)
    arrivals = [0.0013 + 0.005 * k + float(rng.uniform(-4e-4, 4e-4)) for k in range(400)]
    source = _Source()
    node = _SimNode(arrivals, source)
    pacer = RosPacer(node, 0.01, (source,), clock=node.clock)  # type: ignore[arg-type]
    ticks = _ticks(pacer, node, 150)
    assert not any(trig for _, trig in ticks[:4])  # the timer until eight intervals are known
    later = ticks[10:]
    assert all(trig for _, trig in later)
    times = np.array([t for t, _ in later])
    # every tick at a sample's arrival, every second sample (100 Hz out of 200 Hz)
    assert all(any(abs(t - a) < 1e-12 for a in arrivals) for t in times)
    np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-3)
    pacer.close()
    assert node.given_back


def test_timer_ticks_when_the_samples_stop_and_again_samples_when_they_return() -> None:
    arrivals = [0.01 * k + 0.002 for k in range(30)] + [0.6 + 0.01 * k + 0.0047 for k in range(30)]
    source = _Source()
    node = _SimNode(arrivals, source)
    pacer = RosPacer(node, 0.01, (source,), clock=node.clock)  # type: ignore[arg-type]
    ticks = _ticks(pacer, node, 85)
    gap = [(t, trig) for t, trig in ticks if 0.32 < t < 0.58]
    assert gap and not any(trig for _, trig in gap)  # the timer in the gap, every period
    np.testing.assert_allclose(np.diff([t for t, _ in gap]), 0.01, atol=1e-9)
    assert all(trig for t, trig in ticks if 0.63 < t < 0.85)  # locked on the samples again


def test_no_sources_is_the_timer_on_the_grid() -> None:
    source = _Source()
    node = _SimNode([0.003 * k for k in range(200)], source)
    pacer = RosPacer(node, 0.004, (), clock=node.clock)  # type: ignore[arg-type]
    ticks = _ticks(pacer, node, 50)
    assert not any(trig for _, trig in ticks)
    np.testing.assert_allclose(np.diff([t for t, _ in ticks]), 0.004, atol=1e-9)


def test_a_stop_request_ends_the_wait() -> None:
    source = _Source()
    node = _SimNode([], source)
    pacer = RosPacer(node, 0.01, (source,), clock=node.clock)  # type: ignore[arg-type]
    stop = threading.Event()
    stop.set()
    assert pacer.wait(5.0, stop) == 5.0 and node.spins == 1  # only the drain, which finds nothing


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
        pacer = RosPacer(node, 0.01, (device,))
        stop = threading.Event()
        slot, triggered, matched = time.monotonic(), 0, 0
        for _ in range(60):
            slot = pacer.wait(slot + 0.01, stop)
            if pacer.triggered:
                triggered += 1
                matched += slot == device.read().stamp  # the slot is the twist's arrival
        pacer.close()
        assert triggered >= 20 and matched == triggered
        before = device.read().stamp
        assert node.wait_for(lambda: device.read().stamp != before, 5.0)  # the node's thread spins again
        sending.set()
        driver.join(2.0)
        device.close()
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
