"""Arm B's camera over ROS 2 as an :class:`~hsc.devices.base.ObjectSource`: images in, B's
detected feature out (``hsc run --vision tag``, docs/perception.md).

- in: ``sensor_msgs/Image`` on ``image_topic`` (default ``/arm_b/camera/image_raw``; encodings
  rgb8, bgr8, mono8) and ``sensor_msgs/CameraInfo`` on ``info_topic`` (default
  ``/arm_b/camera/camera_info``), whose K and D (OpenCV's model) calibrate the detector; a
  ``calibration`` given here (a ``camera_info`` YAML file) wins over the topic;
- each image runs the tracker (:mod:`hsc.perception.tracker`) in the subscription's thread; the
  newest result is what :meth:`Ros2Camera.read` hands the controller: a found target as
  ``feature_b`` (x, y, Z in the optical frame), a hidden or lost one as ``target_b`` = its last
  world position (through ``camera_pose``: B's kinematics at the joint state of arrival and the
  hand-eye mount), and with no usable result a ``NOT_DETECTED`` feature, so eq 7 only descends H.
  A result older than ``image_timeout`` (0.5 s: the camera stream stopped) counts as not detected;
- out: ``geometry_msgs/PointStamped`` on ``feature_topic`` (default ``/hsc/feature_b``): the
  detected point in the optical frame [m] (``x = X / Z``, ``y = Y / Z``), frame = the image's;
  and on ``perceived_topic`` (default ``/hsc/perceived/target_b``): the same point in the world [m],
  frame ``world``, when ``camera_pose`` is given;
- arm A's object and the grasp sensor come from ``objects`` (another ObjectSource, e.g.
  :class:`~hsc.devices.ros2_objects.Ros2Objects` without a target topic).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hsc.devices.base import ObjectSample, ObjectSource
from hsc.errors import DeviceUnavailable, InvalidParameter
from hsc.perception.calibration import CameraCalibration
from hsc.perception.detectors import Detector
from hsc.perception.tracker import FeatureTracker, Percept
from hsc.ros2.node import RosNode, qos_state
from hsc.validation import nonnegative_number
from hsc.vision import Feature, FeatureStatus

__all__ = ["Ros2Camera", "image_array"]

_NOT_DETECTED = Feature(0.0, 0.0, 0.0, FeatureStatus.NOT_DETECTED)


def image_array(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/Image`` as (H, W, 3) RGB or (H, W) grey uint8; raises InvalidParameter."""
    encoding = str(msg.encoding).lower()
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1}.get(encoding)
    if channels is None:
        raise InvalidParameter(f"image encoding {msg.encoding!r} is not supported (rgb8, bgr8, mono8)")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if h < 1 or w < 1 or step < w * channels or data.size < h * step:
        raise InvalidParameter(f"image of {w}x{h} px with step {step} has {data.size} bytes")
    rows = data[:h * step].reshape(h, step)[:, :w * channels]
    if channels == 1:
        return np.ascontiguousarray(rows)
    img = rows.reshape(h, w, 3)
    return np.ascontiguousarray(img[:, :, ::-1] if encoding == "bgr8" else img)


class Ros2Camera:
    """``Ros2Camera(detector, objects, *, node=None, calibration=None, camera_pose=None,
    image_topic=..., info_topic=..., feature_topic="/hsc/feature_b",
    perceived_topic="/hsc/perceived/target_b", image_timeout=0.5, open_timeout=5.0,
    clock=time.monotonic)`` (module docstring). ``camera_pose()`` returns T_world_camera (4, 4) now."""

    def __init__(self, detector: Detector, objects: ObjectSource, *, node: RosNode | None = None,
                 calibration: CameraCalibration | None = None,
                 camera_pose: Callable[[], np.ndarray] | None = None,
                 image_topic: str = "/arm_b/camera/image_raw", info_topic: str = "/arm_b/camera/camera_info",
                 feature_topic: str | None = "/hsc/feature_b",
                 perceived_topic: str | None = "/hsc/perceived/target_b", image_timeout: float = 0.5,
                 open_timeout: float = 5.0, clock: Callable[[], float] = time.monotonic) -> None:
        for name, value in (("image_timeout", image_timeout), ("open_timeout", open_timeout)):
            nonnegative_number(value, name, unit="s")
        self.detector, self.objects = detector, objects
        self.fixed_calibration = calibration
        self.calibration: CameraCalibration | None = calibration
        self.camera_pose = camera_pose
        self.image_topic, self.info_topic = image_topic, info_topic
        self.feature_topic, self.perceived_topic = feature_topic, perceived_topic
        self.image_timeout, self.open_timeout = float(image_timeout), float(open_timeout)
        self._clock = clock
        self._node, self._own_node = node, node is None
        self._lock = threading.Lock()
        self._tracker: FeatureTracker | None = None
        self._percept: Percept | None = None
        self._arrived = -math.inf
        self.images = 0
        self.detected = 0
        self.rejected_count = 0
        self._rejected: str | None = None
        self._subs: list[Any] = []
        self._pubs: dict[str, Any] = {}

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self._subs:
            return
        if hasattr(self.objects, "open"):
            self.objects.open()
        if self._node is None:
            self._node = RosNode("hsc_camera")
        from geometry_msgs.msg import PointStamped
        from sensor_msgs.msg import CameraInfo, Image

        self._Point = PointStamped
        n = self._node.node
        self._subs.append(n.create_subscription(CameraInfo, self.info_topic, self._on_info, qos_state()))
        self._subs.append(n.create_subscription(Image, self.image_topic, self._on_image, qos_state()))
        if self.feature_topic:
            self._pubs["feature"] = n.create_publisher(PointStamped, self.feature_topic, qos_state())
        if self.perceived_topic and self.camera_pose is not None:
            self._pubs["perceived"] = n.create_publisher(PointStamped, self.perceived_topic, qos_state())
        if self.open_timeout > 0 and not self._node.wait_for(lambda: self.detected > 0, self.open_timeout):
            seen = f"{self.images} images" + ("" if self.calibration else ", no camera_info")
            self.close()
            raise DeviceUnavailable(f"camera: the target was not detected within {self.open_timeout:g} s on "
                                    f"{self.image_topic} ({seen}); is the camera driver (or `hsc sim-robot "
                                    "--camera-hz`) running in the same ROS_DOMAIN_ID, and the target in view?")

    def close(self) -> None:
        if self._node is not None:
            self._node.release(*self._subs)
            self._subs = []
            if self._own_node:
                self._node.shutdown()
                self._node = None
        if hasattr(self.objects, "close"):
            self.objects.close()

    def __enter__(self) -> Ros2Camera:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ callbacks
    def _reject(self, why: str) -> None:
        self.rejected_count += 1
        self._rejected = why

    def _on_info(self, msg: Any) -> None:
        if self.fixed_calibration is not None:
            return
        try:
            calibration = CameraCalibration.from_camera_info(msg)
        except InvalidParameter as exc:
            self._reject(f"camera: {exc} (dropped)")
            return
        with self._lock:
            if calibration != self.calibration:
                self.calibration = calibration
                self._tracker = None  # rebuilt on the next image

    def _on_image(self, msg: Any) -> None:
        arrived = self._clock()
        self.images += 1
        calibration = self.calibration
        if calibration is None:
            return  # no camera_info yet
        try:
            image = image_array(msg)
            if self._tracker is None:
                self._tracker = FeatureTracker(self.detector, calibration)
            T = self._pose_now()
            percept = self._tracker.update(image, arrived, T)
        except InvalidParameter as exc:
            self._reject(f"camera: {exc} (dropped)")
            return
        with self._lock:
            self._percept, self._arrived = percept, arrived
        d = percept.detection
        if d.status.found and d.p_camera is not None:
            self.detected += 1
            self._publish("feature", msg.header.frame_id, d.p_camera, msg.header.stamp)
            if percept.p_world is not None:
                self._publish("perceived", "world", percept.p_world, msg.header.stamp)

    def _pose_now(self) -> np.ndarray | None:
        if self.camera_pose is None:
            return None
        try:
            return self.camera_pose()
        except Exception as exc:  # no joint state yet, a bad one: no world position for this image
            self._reject(f"camera: no camera pose for an image: {exc}")
            return None

    def _publish(self, key: str, frame: str, p: np.ndarray, stamp: Any) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            return
        out = self._Point()
        out.header.frame_id = frame
        out.header.stamp = stamp
        out.point.x, out.point.y, out.point.z = (float(v) for v in p)
        pub.publish(out)

    # ------------------------------------------------------------------ ObjectSource
    def read(self) -> ObjectSample:
        inner = self.objects.read()
        with self._lock:
            percept, arrived = self._percept, self._arrived
        feature: Feature | None = _NOT_DETECTED
        target: np.ndarray | None = None
        if percept is not None and self._clock() - arrived <= self.image_timeout:
            found = percept.detection.feature(self.calibration)
            if found is not None:
                feature = found
            elif percept.p_world is not None:
                feature, target = None, percept.p_world
        return ObjectSample(inner.stamp, inner.object_a, target, feature, inner.object_held, inner.object_a_rotation)

    def sample_age(self, now: float) -> float:
        return self.objects.sample_age(now)

    @property
    def percept(self) -> Percept | None:
        return self._percept

    @property
    def rejection(self) -> str | None:
        return self._rejected
