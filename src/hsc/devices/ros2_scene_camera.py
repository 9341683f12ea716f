"""Arm A's object perceived by a fixed camera over ROS 2, as an
:class:`~hsc.devices.base.ObjectSource` (``hsc run --robot ros2 --vision tag+a``, docs/perception.md).

- in: ``sensor_msgs/Image`` + ``sensor_msgs/CameraInfo`` of a fixed camera (default
  ``/scene_camera/image_raw`` and ``/scene_camera/camera_info``: ``hsc sim-robot --camera-hz``
  publishes the layout's ``[camera.scene]`` there), whose pose ``T_world_camera`` (4, 4) is known
  (the layout's, :class:`hsc.sim.scene_cameras.SceneCamera`); the grasp sensor ``std_msgs/Bool`` on
  ``held_topic`` (default ``/hsc/object_held``; None: never held);
- each image runs the cube's tag detector through the tracker, as :class:`Ros2Camera` does for B;
  :meth:`Ros2SceneCamera.read` gives ``object_a`` = the newest detected world position [m], and
  while the cube is hidden (the gripper over it) or the stream stops, the last one: the cube is
  assumed still until it is seen again, as in simulation (:class:`hsc.devices.sim_camera.SceneCameraObject`).
  ``target_b`` and ``feature_b`` are None (B's come from its own camera: wrap this source in a
  :class:`Ros2Camera`);
- out: ``geometry_msgs/PointStamped`` on ``perceived_topic`` (default ``/hsc/perceived/object_a``),
  frame ``world`` [m], per image in which the cube is found.

:meth:`open` waits (``open_timeout``) for a first detection; before it, :meth:`read` raises
DeviceLost (there is no position to give shared control).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from hsc.devices.base import ObjectSample
from hsc.devices.ros2_camera import Ros2Camera
from hsc.errors import DeviceLost
from hsc.perception.calibration import CameraCalibration
from hsc.perception.detectors import Detector
from hsc.ros2.node import RosNode, qos_state
from hsc.validation import rigid_transform

__all__ = ["Ros2SceneCamera"]


class Ros2SceneCamera(Ros2Camera):
    """``Ros2SceneCamera(detector, T_world_camera, *, node=None, calibration=None,
    image_topic="/scene_camera/image_raw", info_topic="/scene_camera/camera_info",
    perceived_topic="/hsc/perceived/object_a", held_topic="/hsc/object_held", open_timeout=5.0,
    clock=time.monotonic)`` (module docstring)."""

    def __init__(self, detector: Detector, T_world_camera: Any, *, node: RosNode | None = None,
                 calibration: CameraCalibration | None = None, image_topic: str = "/scene_camera/image_raw",
                 info_topic: str = "/scene_camera/camera_info",
                 perceived_topic: str | None = "/hsc/perceived/object_a",
                 held_topic: str | None = "/hsc/object_held", open_timeout: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        T = rigid_transform(T_world_camera, "scene camera: T_world_camera")
        self.T_world_camera = T
        super().__init__(detector, None, node=node, calibration=calibration,  # type: ignore[arg-type]
                         camera_pose=lambda: T, image_topic=image_topic, info_topic=info_topic,
                         feature_topic=None, perceived_topic=perceived_topic,
                         open_timeout=open_timeout, clock=clock)
        self.held_topic = held_topic
        self._held = False

    def open(self) -> None:
        if self._subs:
            return
        if self._node is None:
            self._node = RosNode("hsc_scene_camera")
        super().open()  # waits for the first detection
        if self.held_topic and self._node is not None:
            from std_msgs.msg import Bool

            self._subs.append(self._node.node.create_subscription(Bool, self.held_topic, self._on_held, qos_state()))

    def _on_held(self, msg: Any) -> None:
        self._held = bool(msg.data)

    def read(self) -> ObjectSample:
        with self._lock:
            percept, arrived = self._percept, self._arrived
        if percept is None or percept.p_world is None:
            raise DeviceLost(f"scene camera: the object was not detected yet on {self.image_topic}")
        return ObjectSample(arrived, percept.p_world, None, None, object_held=self._held)

    def sample_age(self, now: float) -> float:
        return float(now) - self._arrived
