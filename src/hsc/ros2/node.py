"""A ROS 2 node with its own rclpy context and a spinning executor thread.

``RosNode("hsc")`` initialises rclpy in a *private* context (so several nodes can live in one
process, e.g. in tests, and no global signal handler is installed: the caller decides what
Ctrl-C does), makes the node, and spins its callbacks in a daemon thread. Subscription callbacks
therefore run in that thread; the backends hand samples to the control thread by replacing one
immutable object (an atomic assignment), so no lock is held in a callback.

Discovery stays on this machine unless the environment says otherwise
(:func:`hsc.ros2.loopback_by_default`); the domain is ``ROS_DOMAIN_ID`` (or ``domain_id``).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from hsc.errors import DeviceUnavailable, InvalidParameter
from hsc.ros2 import INSTALL_HINT, _first_line, loopback_by_default, require_rclpy

__all__ = ["RosNode", "qos_command", "qos_latched", "qos_state", "quaternion_matrix", "stamp_seconds", "stamp_to_msg"]


def qos_state() -> Any:
    """QoS of incoming state streams (joint states, twists, points): keep the newest few, best
    effort, which matches both reliable and best-effort publishers."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)


def qos_command() -> Any:
    """QoS of outgoing commands and streams: reliable, keep the newest few (a reliable publisher
    matches reliable and best-effort subscribers; ros2_control's command topics are reliable)."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE)


def qos_latched() -> Any:
    """QoS of slowly changing settings (axis locks): reliable, the last value kept for late joiners."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` as float seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def stamp_to_msg(seconds: float, msg: Any) -> Any:
    """Fill the ``builtin_interfaces/Time`` ``msg`` with ``seconds`` (>= 0) and return it."""
    sec = int(seconds)
    msg.sec = sec
    msg.nanosec = min(999_999_999, int(round((seconds - sec) * 1e9)))
    return msg


class RosNode:
    """``RosNode(name, *, namespace="", domain_id=None, spin=True)``: one node, its context and executor.

    Use as a context manager or call :meth:`shutdown`. ``node`` is the ``rclpy.node.Node``;
    ``wall_time()`` is the ROS clock of the node (system time, seconds) used for header stamps.
    With ``spin=False`` no thread is started and the owner calls :meth:`spin_once` itself.
    """

    def __init__(self, name: str, *, namespace: str = "", domain_id: int | None = None, spin: bool = True,
                 ros_args: Sequence[str] = ()) -> None:
        if domain_id is not None and not (isinstance(domain_id, int) and 0 <= domain_id <= 232):
            raise InvalidParameter(f"ROS domain id must be an integer in [0, 232], got {domain_id!r}")
        rclpy = require_rclpy()
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        loopback_by_default()
        self.name = name
        self.context = Context()
        try:
            # the command line's --ros-args (remaps, parameters, a parameters file) reach this node's context
            rclpy.init(args=[name, *ros_args, "--ros-args", "--disable-external-lib-logs"], context=self.context,
                       domain_id=domain_id)
        except Exception as exc:  # rclpy raises its own RCLError types (e.g. a missing middleware library)
            raise DeviceUnavailable(f"ROS 2 could not start: {_first_line(exc)}; {INSTALL_HINT}") from exc
        try:
            # a parameter given with -p or --params-file is declared by giving it (hsc.ros2.parameters reads them)
            self.node = rclpy.create_node(name, namespace=namespace, context=self.context,
                                          automatically_declare_parameters_from_overrides=True)
        except Exception as exc:
            rclpy.try_shutdown(context=self.context)
            raise InvalidParameter(f"cannot create ROS 2 node {name!r}: {_first_line(exc)}") from exc
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread: threading.Thread | None = None
        self._closed = False
        if spin:
            self._thread = threading.Thread(target=self._spin, name=f"ros2-{name}", daemon=True)
            self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # the context was shut down under the executor: nothing left to do
            if not self._closed:
                raise

    def spin_once(self, timeout: float = 0.0) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def wall_time(self) -> float:
        """[s] the node's clock (ROS time: system time unless use_sim_time), for header stamps."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def header(self, header: Any, frame_id: str, stamp: float | None = None) -> Any:
        """Fill a ``std_msgs/Header``: ``frame_id`` and ``stamp`` (default now)."""
        stamp_to_msg(self.wall_time() if stamp is None else stamp, header.stamp)
        header.frame_id = frame_id
        return header

    def count_subscribers(self, topic: str) -> int:
        return int(self.node.count_subscribers(topic))

    def count_publishers(self, topic: str) -> int:
        return int(self.node.count_publishers(topic))

    def wait_for(self, predicate: Any, timeout: float, period: float = 0.01) -> bool:
        """Poll ``predicate()`` until true or ``timeout`` [s] passed (spinning here when not threaded)."""
        end = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            if time.monotonic() >= end:
                return False
            if self._thread is None:
                self.spin_once(period)
            else:
                time.sleep(period)

    @property
    def ok(self) -> bool:
        return not self._closed and bool(self.context.ok())

    def release(self, *entities: Any) -> None:
        """Destroy the node's subscriptions and publishers given (None skipped); nothing once shut down."""
        if not self.ok:
            return
        for entity in entities:
            if entity is not None and not self.node.destroy_subscription(entity):
                self.node.destroy_publisher(entity)

    def shutdown(self) -> None:
        """Stop the executor, destroy the node and shut the context down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        import rclpy

        # order matters: the spinning thread must have left the executor before the node and the
        # context it waits on are destroyed (destroying them under a waiting executor can crash)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            if self._thread is not None:
                self._thread.join(timeout=2.0)
        finally:
            try:
                self.executor.remove_node(self.node)
                self.node.destroy_node()
            finally:
                rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> RosNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray | None:
    """R (3, 3) of a ROS quaternion (x, y, z, w), normalised; None for a non-finite or zero one."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 1e-9):
        return None
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
