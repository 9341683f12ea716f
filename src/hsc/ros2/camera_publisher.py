"""Rendered plant cameras as ROS 2 topics, for ``hsc sim-robot --camera-hz`` (a stand-in for a
camera driver): ``sensor_msgs/Image`` (rgb8, row 0 at the top) and its ``sensor_msgs/CameraInfo``
(no distortion: the renderer's pinhole), both stamped with the wall time of the plant state they show.

- B's vision sensor (MuJoCo camera ``B_camera``) on ``/arm_b/camera/image_raw`` and
  ``/arm_b/camera/camera_info``, frame ``camera_optical``, at ``--camera-size``;
- the layout's fixed scene camera (``[camera.scene]``, :mod:`hsc.sim.scene_cameras`), when the
  layout has one, on ``/scene_camera/image_raw`` and ``/scene_camera/camera_info`` (``--scene-camera-hz``), frame
  ``scene_camera_optical``, at the layout's image size. Its pose is the layout's (a fixed camera:
  the consumer reads it from the same layout, ``hsc run --vision tag+a``)."""

from __future__ import annotations

import math
from typing import Any

from hsc.errors import InvalidParameter
from hsc.ros2.node import RosNode, qos_command

__all__ = ["CameraPublisher", "scene_camera_publisher"]

IMAGE_TOPIC = "/arm_b/camera/image_raw"
INFO_TOPIC = "/arm_b/camera/camera_info"
FRAME = "camera_optical"
SCENE_IMAGE_TOPIC = "/scene_camera/image_raw"
SCENE_INFO_TOPIC = "/scene_camera/camera_info"
SCENE_FRAME = "scene_camera_optical"


class CameraPublisher:
    """``CameraPublisher(ros, plant, rate_hz, size=(320, 240), *, camera="B_camera",
    image_topic=IMAGE_TOPIC, info_topic=INFO_TOPIC, frame=FRAME)``; call :meth:`maybe_publish`
    after every plant step."""

    def __init__(self, ros: RosNode, plant: Any, rate_hz: float, size: tuple[int, int] = (320, 240), *,
                 camera: str = "B_camera", image_topic: str = IMAGE_TOPIC, info_topic: str = INFO_TOPIC,
                 frame: str = FRAME, flag: str = "--camera-hz") -> None:
        if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and 0 < rate_hz <= 200):
            raise InvalidParameter(f"{flag} must be in (0, 200] [Hz], got {rate_hz!r}")
        from sensor_msgs.msg import CameraInfo, Image

        from hsc.devices.sim_camera import render_calibration
        from hsc.sim.render import renderer_available

        ok, why = renderer_available()
        if not ok:
            raise InvalidParameter(f"{flag} needs offscreen rendering: {why}")
        self.ros, self.plant = ros, plant
        self.camera, self.frame = camera, frame
        self.width, self.height = size
        self.period = 1.0 / float(rate_hz)
        self.calibration = render_calibration(plant.model, self.width, self.height, camera)
        self._Image, self._CameraInfo = Image, CameraInfo
        self._image_pub = ros.node.create_publisher(Image, image_topic, qos_command())
        self._info_pub = ros.node.create_publisher(CameraInfo, info_topic, qos_command())
        self._next = -math.inf
        self.published = 0

    def maybe_publish(self, plant_time: float, stamp: float) -> bool:
        """Render and publish when a camera period of plant time has passed; True if it did."""
        if plant_time < self._next - 1e-9:
            return False
        from hsc.sim.render import render

        self._next = plant_time + self.period if not math.isfinite(self._next) else \
            max(self._next + self.period, plant_time + 1e-9)
        image = render(self.plant, self.camera, self.width, self.height)
        msg = self._Image()
        self.ros.header(msg.header, self.frame, stamp)
        msg.height, msg.width = self.height, self.width
        msg.encoding, msg.is_bigendian, msg.step = "rgb8", 0, 3 * self.width
        msg.data = image.tobytes()
        info = self.calibration.fill_camera_info(self._CameraInfo())
        self.ros.header(info.header, self.frame, stamp)
        self._image_pub.publish(msg)
        self._info_pub.publish(info)
        self.published += 1
        return True


def scene_camera_publisher(ros: RosNode, plant: Any, rate_hz: float) -> CameraPublisher:
    """The publisher of the layout's ``[camera.scene]`` (InvalidParameter when the layout has none)."""
    from hsc.perception.sim import SCENE_CAMERA
    from hsc.sim.scene_cameras import scene_cameras

    cam = scene_cameras(plant.system.layout.raw).get(SCENE_CAMERA)
    if cam is None:
        raise InvalidParameter(f"--scene-camera-hz needs a [camera.{SCENE_CAMERA}] in the layout")
    return CameraPublisher(ros, plant, rate_hz, (cam.width, cam.height), camera=cam.name,
                           image_topic=SCENE_IMAGE_TOPIC, info_topic=SCENE_INFO_TOPIC, frame=SCENE_FRAME,
                           flag="--scene-camera-hz")
