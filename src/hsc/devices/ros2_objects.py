"""Object positions from ROS 2 topics, as an :class:`~hsc.devices.base.ObjectSource`.

- in: ``geometry_msgs/PointStamped`` on ``object_topic`` (default ``/hsc/object_a``): the centre of
  the object arm A is to grasp [m], world frame W;
- in: ``geometry_msgs/PointStamped`` on ``target_topic`` (default ``/hsc/target_b``): the point arm B
  keeps in view [m], W;
- in (optional): ``std_msgs/Bool`` on ``held_topic`` (default ``/hsc/object_held``): the gripper's
  grasp sensor (true = the object is in the fingers); false until a message arrives;
- in (optional): ``geometry_msgs/PoseStamped`` on ``orientation_topic`` (default None; ``hsc sim-robot``
  publishes ``/sim/cube_pose``): the orientation of A's object, W from object axes, which the autonomy
  levels with roll need (``ObjectSample.object_a_rotation``; its position is not used). When set, the
  sample's age includes it.

There is no TF lookup: a point (or pose) whose header names a frame other than ``world_frame`` (default
``world``; empty accepts any) is dropped, as is one with a non-finite coordinate or one beyond the
controller's own bound (:data:`hsc.control.guard.INPUT_BOUND`, 1e6 m; the controller would refuse
it and end the run): counted (:attr:`rejected_count`), flagged (:attr:`dropping`), logged at most
once a second (:mod:`hsc.devices.drops`), :attr:`rejection` says why. The sample's age
(:meth:`sample_age`) is that of the older of the two points, so it grows when either stream stops
or sends only bad points; the last good points stay in use meanwhile (the closed loop has no
timeout of its own on the objects, unlike the device and the robots).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hsc.control.guard import INPUT_BOUND
from hsc.devices.base import ObjectSample
from hsc.devices.drops import Drops, ReportsDrops
from hsc.errors import DeviceLost, DeviceUnavailable
from hsc.ros2.node import RosNode, qos_state, quaternion_matrix
from hsc.validation import nonnegative_number

__all__ = ["Ros2Objects"]

_LOG = logging.getLogger(__name__)


class Ros2Objects(ReportsDrops):
    """``Ros2Objects(*, node=None, object_topic="/hsc/object_a", target_topic="/hsc/target_b",
    held_topic="/hsc/object_held", world_frame="world", open_timeout=5.0, clock=time.monotonic)``.

    ``target_topic=None``: arm B has no target point (a measured feature comes another way).
    """

    def __init__(self, *, node: RosNode | None = None, object_topic: str = "/hsc/object_a",
                 target_topic: str | None = "/hsc/target_b", held_topic: str | None = "/hsc/object_held",
                 world_frame: str = "world", open_timeout: float = 5.0,
                 clock: Callable[[], float] = time.monotonic, orientation_topic: str | None = None) -> None:
        nonnegative_number(open_timeout, "open_timeout", unit="s")
        self.object_topic, self.target_topic, self.held_topic = object_topic, target_topic, held_topic
        self.orientation_topic = orientation_topic
        self._orientation: tuple[float, np.ndarray] | None = None  # (arrival [s], (3, 3) R_W_object)
        self.world_frame = str(world_frame)
        self.open_timeout = float(open_timeout)
        self._clock = clock
        self._node = node
        self._own_node = node is None
        self._object: tuple[float, np.ndarray] | None = None  # (arrival [s], (3,) [m] W)
        self._target: tuple[float, np.ndarray] | None = None
        self._held = False
        self.drops = Drops(_LOG, clock)
        self._subs: list[Any] = []

    def open(self) -> None:
        if self._subs:
            return
        if self._node is None:
            self._node = RosNode("hsc_objects")
        from geometry_msgs.msg import PointStamped, PoseStamped
        from std_msgs.msg import Bool

        node = self._node.node
        self._subs.append(node.create_subscription(PointStamped, self.object_topic, self._on_object, qos_state()))
        if self.target_topic:
            self._subs.append(node.create_subscription(PointStamped, self.target_topic, self._on_target, qos_state()))
        if self.held_topic:
            self._subs.append(node.create_subscription(Bool, self.held_topic, self._on_held, qos_state()))
        if self.orientation_topic:
            self._subs.append(node.create_subscription(PoseStamped, self.orientation_topic, self._on_orientation,
                                                       qos_state()))
        if self.open_timeout > 0 and not self._node.wait_for(self._complete, self.open_timeout):
            missing = [t for t, v in self._streams() if t and v is None]
            self.close()
            raise DeviceUnavailable(f"objects: no point on {' and '.join(missing)} within {self.open_timeout:g} s; "
                                    "is the object tracker (or `hsc sim-robot`) running in the same ROS_DOMAIN_ID?")

    def close(self) -> None:
        if self._node is None:
            return
        self._node.release(*self._subs)
        self._subs = []
        if self._own_node:
            self._node.shutdown()
            self._node = None

    def __enter__(self) -> Ros2Objects:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _streams(self) -> tuple[tuple[str | None, tuple[float, np.ndarray] | None], ...]:
        return ((self.object_topic, self._object), (self.target_topic, self._target),
                (self.orientation_topic, self._orientation))

    def _complete(self) -> bool:
        return all(value is not None for topic, value in self._streams() if topic)

    def _point(self, msg: Any, topic: str) -> tuple[float, np.ndarray] | None:
        arrived = self._clock()
        frame = msg.header.frame_id
        if self.world_frame and frame and frame != self.world_frame:
            self.drops.drop(f"objects: point on {topic} in frame {frame!r}, expected {self.world_frame!r} (dropped)")
            return None
        values = [float(msg.point.x), float(msg.point.y), float(msg.point.z)]
        if not all(abs(v) <= INPUT_BOUND for v in values):  # NaN fails the comparison too
            kind = "non-finite coordinates" if not all(map(math.isfinite, values)) else \
                f"coordinates beyond the controller's bound of {INPUT_BOUND:g} m"
            self.drops.drop(f"objects: point on {topic} has {kind} {values} (dropped)")
            return None
        self.drops.accept()
        return arrived, np.array(values)

    def _on_object(self, msg: Any) -> None:
        point = self._point(msg, self.object_topic)
        if point is not None:
            self._object = point

    def _on_target(self, msg: Any) -> None:
        point = self._point(msg, str(self.target_topic))
        if point is not None:
            self._target = point

    def _on_held(self, msg: Any) -> None:
        self._held = bool(msg.data)

    def _on_orientation(self, msg: Any) -> None:
        arrived, topic = self._clock(), str(self.orientation_topic)
        frame = msg.header.frame_id
        if self.world_frame and frame and frame != self.world_frame:
            self.drops.drop(f"objects: pose on {topic} in frame {frame!r}, expected {self.world_frame!r} (dropped)")
            return
        o = msg.pose.orientation
        R = quaternion_matrix(o.x, o.y, o.z, o.w)
        if R is None:
            self.drops.drop(f"objects: pose on {topic} has a zero or non-finite quaternion (dropped)")
            return
        self._orientation = (arrived, R)

    def read(self) -> ObjectSample:
        obj, target, orientation = self._object, self._target, self._orientation
        if not self._complete():
            missing = [t for t, v in self._streams() if t and v is None]
            raise DeviceLost(f"objects: nothing received yet on {' and '.join(str(t) for t in missing)}")
        assert obj is not None
        return ObjectSample(self._oldest(), obj[1], None if target is None else target[1], object_held=self._held,
                            object_a_rotation=None if orientation is None else orientation[1])

    def _oldest(self) -> float:
        """[s] arrival of the oldest configured stream's last message."""
        return min(value[0] for topic, value in self._streams() if topic and value is not None)

    def sample_age(self, now: float) -> float:
        if not self._complete():
            return math.inf
        return now - self._oldest()
