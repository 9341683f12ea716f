"""A ROS 2 node with its own rclpy context and a spinning executor thread.

``RosNode("hsc")`` initialises rclpy in a *private* context (so several nodes can live in one
process, e.g. in tests, and no global signal handler is installed: the caller decides what
Ctrl-C does), makes the node, and spins its callbacks in a daemon thread. Subscription callbacks
therefore run in that thread; the backends hand samples to the control thread by replacing one
immutable object (an atomic assignment), so no lock is held in a callback.

Discovery stays on this machine unless the environment says otherwise
(:func:`hsc.ros2.loopback_by_default`); the domain is ``ROS_DOMAIN_ID`` (or ``domain_id``).

:meth:`RosNode.take_spinning` hands the spinning to the caller instead: the thread stops, and the
caller (``hsc run``'s loop, hsc.ros2.pacing) takes the messages itself between its ticks with
rclpy's events executor, whose wait and dispatch run in C++ (docs/ros2.md, "Timing").
:meth:`RosNode.give_back_spinning` starts the thread again.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hsc.errors import DeviceUnavailable, InvalidParameter
from hsc.ros2 import INSTALL_HINT, _first_line, loopback_by_default, require_rclpy

__all__ = ["EXECUTORS", "RosNode", "make_executor", "qos_command", "qos_latched", "qos_state", "quaternion_matrix",
           "stamp_seconds", "stamp_to_msg"]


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


EXECUTORS = ("events", "single")  # rclpy's EventsExecutor (C++), its SingleThreadedExecutor (Python)


def make_executor(kind: str, context: Any) -> Any:
    """An rclpy executor on ``context``: "events" (rclpy.experimental's EventsExecutor) or "single"."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise InvalidParameter(f"executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")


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
        self._threaded = spin
        self._handed_over = False
        self._taken: Any = None  # the caller's executor while it spins (take_spinning)
        self._counted: list[tuple[Any, Any]] = []  # (subscription, its own callback) while taken
        if spin:
            self._start_thread()

    def _start_thread(self) -> None:
        self._handed_over = False
        self._thread = threading.Thread(target=self._spin, name=f"ros2-{self.name}", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not (self._handed_over or self._closed):
                self.executor.spin_once(timeout_sec=0.1)
        except Exception:  # the context was shut down under the executor: nothing left to do
            if not self._closed:
                raise

    def take_spinning(self, executor: str = "events") -> Callable[[float], int]:
        """Stop the executor thread and return ``spin(timeout)``: the caller's thread then waits up
        to ``timeout`` [s] for messages and runs the callback of one that came (``spin`` returns how
        many subscription callbacks ran), with an ``executor`` of :data:`EXECUTORS` ("events":
        rclpy's EventsExecutor, in C++; "single" instead when a subscription's callback takes the
        message info, which that executor fails on in this rclpy). Callbacks then never run beside
        the caller's own work, so they neither delay it nor hold the interpreter lock it needs.
        :meth:`give_back_spinning` undoes it."""
        if self._taken is not None:
            raise InvalidParameter(f"the spinning of ROS 2 node {self.name!r} is already taken")
        if executor not in EXECUTORS:  # refused before anything changes
            raise InvalidParameter(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
        if executor == "events" and any(sub._callback_type is not type(sub._callback_type).MessageOnly
                                        for sub in self.node.subscriptions):
            executor = "single"  # rclpy's events executor here fails on a callback taking the message info
        taken = make_executor(executor, self.context)
        if self._thread is not None:
            self._handed_over = True
            self.executor.wake()
            self._thread.join(timeout=2.0)
            self._thread = None
        self.executor.remove_node(self.node)
        taken.add_node(self.node)
        self._taken = taken
        spin_once = taken.spin_once
        ran = [0]
        for sub in self.node.subscriptions:  # counted, so that the caller can tell when none is left
            self._counted.append((sub, sub.callback))
            sub.callback = _counted(sub.callback, ran, with_info=sub._callback_type is not
                                    type(sub._callback_type).MessageOnly)

        def spin(timeout: float) -> int:
            before = ran[0]
            spin_once(timeout_sec=max(0.0, float(timeout)))
            return ran[0] - before

        return spin

    def give_back_spinning(self) -> None:
        """The node's own executor (and thread, unless made with ``spin=False``) spins again."""
        taken, self._taken = self._taken, None
        for sub, callback in self._counted:
            sub.callback = callback
        self._counted = []
        if taken is None or self._closed:
            return
        taken.remove_node(self.node)
        taken.shutdown(timeout_sec=1.0)
        self.executor.add_node(self.node)
        if self._threaded:
            self._start_thread()

    def spin_once(self, timeout: float = 0.0) -> None:
        (self._taken or self.executor).spin_once(timeout_sec=float(timeout))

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
            if self._taken is not None:
                self._taken.shutdown(timeout_sec=1.0)
        finally:
            try:
                (self._taken or self.executor).remove_node(self.node)
                self.node.destroy_node()
            finally:
                rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> RosNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


def _counted(callback: Any, ran: list[int], with_info: bool) -> Any:
    """``callback`` counting its calls in ``ran[0]``, with its own arity (rclpy reads from the
    signature whether a subscription's callback takes the message info too)."""
    if with_info:
        def counted_info(message: Any, info: Any) -> Any:
            ran[0] += 1
            return callback(message, info)

        return counted_info

    def counted(message: Any) -> Any:
        ran[0] += 1
        return callback(message)

    return counted


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray | None:
    """R (3, 3) of a ROS quaternion (x, y, z, w), normalised; None for a non-finite or zero one."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 1e-9):
        return None
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
