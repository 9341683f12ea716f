"""B servoes on rendered images over ROS 2 on loopback: ``hsc sim-robot --camera-hz`` publishes
B's camera as ``sensor_msgs/Image`` + ``CameraInfo``; in this process the one closed loop runs with
the ROS 2 arms, no operator (arm A stopped by the dead man) and :class:`Ros2Camera` as the object
source, after arm B was turned away from its target: the detected feature must come back to s_d."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from ros2_support import children, new_domain_id, rclpy_or_skip, ros_env, wait_until

pytest.importorskip("cv2")


class NoOperator:
    """A haptic device nobody holds: never a fresh sample, so the loop stops arm A (dead man)."""

    renders_force = False

    def __init__(self, profile):
        self.profile = profile

    def open(self): ...

    def close(self): ...

    def __enter__(self):
        return self

    def __exit__(self, *exc): ...

    def read(self):
        from hsc.devices.base import DeviceSample

        return DeviceSample(-math.inf, np.zeros(6))

    def write_wrench(self, wrench): ...

    def set_axis_locks(self, mask): ...

    def sample_age(self, now):
        return math.inf


def test_b_servoes_on_rendered_images_over_ros2(tmp_path, monkeypatch):
    rclpy_or_skip()
    from hsc.sim.render import renderer_available

    ok, why = renderer_available()
    if not ok:
        pytest.skip(why)
    domain = new_domain_id()
    env = ros_env(domain, tmp_path)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    env["MUJOCO_GL"] = env.get("MUJOCO_GL", "egl")

    import hsc
    from hsc.conditions import Condition
    from hsc.control.controller import SharedController
    from hsc.devices.ros2_camera import Ros2Camera
    from hsc.devices.ros2_objects import Ros2Objects
    from hsc.devices.ros2_robot import Ros2Robot
    from hsc.loop import ClosedLoop, LoopConfig
    from hsc.perception.handeye import CameraMount
    from hsc.perception.sim import scene_tag_detector
    from hsc.ros2.node import RosNode
    from hsc.trial import STUDY_PARAMS

    system = hsc.paper_system(STUDY_PARAMS)
    with children(env) as start:
        robot = start("sim-robot", "sim-robot", "--duration", "60", "--camera-hz", "20")
        node = RosNode("test_camera_loop", domain_id=domain)
        try:
            arm_a = Ros2Robot(system.arm_a, name="arm_a", node=node, open_timeout=30.0)
            arm_b = Ros2Robot(system.arm_b, name="arm_b", node=node, gripper_topic=None, open_timeout=30.0)
            arm_a.open()
            arm_b.open()
            mount = CameraMount(system.arm_b)
            camera = Ros2Camera(scene_tag_detector(system.layout),
                                Ros2Objects(node=node, target_topic=None, open_timeout=30.0), node=node,
                                camera_pose=lambda: mount.camera_pose(arm_b.read().position), open_timeout=30.0)
            camera.open()
            assert robot.alive(), robot.output()
            # turn B away from its target: joint 1 for 0.4 s
            arm_b.write_velocity(np.array([0.25, 0.0, 0.0, 0.0, 0.0, 0.0]))
            time.sleep(0.4)
            arm_b.stop()
            images = camera.images
            assert wait_until(lambda: camera.images >= images + 3, 5.0), robot.output()
            first = camera.read().feature_b
            assert first is not None and first.usable, "the turned camera still sees the tag"
            s0 = math.hypot(first.x, first.y)
            assert s0 > 0.05, f"B was not turned away (|s| = {s0:.3f})"

            profile = system.params.device_profile()
            controller = SharedController(system, Condition.parse("SHR"), device=profile)
            config = LoopConfig(robot_timeout=2.0)  # generous: a shared machine stalls processes (tested elsewhere)
            loop = ClosedLoop(controller, arm_a, arm_b, NoOperator(profile), camera, config)
            loop.warm_up()
            used_features, smallest = 0, math.inf
            end = time.monotonic() + 3.0
            next_t = time.monotonic()
            while time.monotonic() < end:
                record = loop.tick(time.monotonic())
                feature = record.objects.feature_b
                if feature is not None and feature.usable:
                    used_features += 1
                    smallest = min(smallest, math.hypot(feature.x, feature.y))
                assert np.all(record.qdot_a == 0.0)  # nobody at the master: arm A stays still
                next_t += config.period
                time.sleep(max(0.0, next_t - time.monotonic()))
            loop.safe_stop()
            assert used_features > 0.8 * loop.ticks
            assert smallest < 0.2 * s0, f"|s| went from {s0:.3f} to {smallest:.3f} at best"
            assert camera.detected > 30  # ~20 Hz over the run
        finally:
            node.shutdown()


def test_cube_for_a_and_blob_for_b_over_ros2(tmp_path, monkeypatch):
    """``hsc sim-robot --scene-camera-hz`` publishes the layout's scene camera; the objects of
    ``hsc run --robot ros2 --vision tag+a`` perceive the cube from it (published on
    /hsc/perceived/object_a, within a few mm of the plant's cube on /hsc/object_a), and those of
    ``--vision blob`` detect B's green target in B's images."""
    rclpy_or_skip()
    from hsc.sim.render import renderer_available

    ok, why = renderer_available()
    if not ok:
        pytest.skip(why)
    domain = new_domain_id()
    env = ros_env(domain, tmp_path)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    env["MUJOCO_GL"] = env.get("MUJOCO_GL", "egl")

    from geometry_msgs.msg import PointStamped

    import hsc
    from hsc.devices.ros2_robot import Ros2Robot
    from hsc.perception.detectors import BlobDetector
    from hsc.ros2.node import RosNode, qos_state
    from hsc.ros2.run import camera_objects
    from hsc.trial import STUDY_PARAMS

    system = hsc.paper_system(STUDY_PARAMS)
    truth: list[np.ndarray] = []
    perceived: list[np.ndarray] = []

    def keep(into):
        return lambda msg: into.append(np.array([msg.point.x, msg.point.y, msg.point.z]))

    with children(env) as start:
        robot = start("sim-robot", "sim-robot", "--duration", "60", "--camera-hz", "10",
                      "--scene-camera-hz", "10")
        node = RosNode("test_scene_camera", domain_id=domain)
        try:
            node.node.create_subscription(PointStamped, "/hsc/object_a", keep(truth), qos_state())
            node.node.create_subscription(PointStamped, "/hsc/perceived/object_a", keep(perceived), qos_state())
            arm_b = Ros2Robot(system.arm_b, name="arm_b", node=node, gripper_topic=None, open_timeout=30.0)
            arm_b.open()
            wait = {"open_timeout": 30.0}
            with_a = camera_objects(system, arm_b, node, wait, {}, "tag+a")
            blob = camera_objects(system, arm_b, node, wait, {"camera": {"feature_topic": "/test/blob_feature",
                                                                         "perceived_topic": None}}, "blob")
            assert isinstance(blob.detector, BlobDetector)
            with_a.open()
            blob.open()
            assert robot.alive(), robot.output()
            # 30 s: on a loaded 2-core machine the scene camera's tag is found in few of its 10 Hz images
            assert wait_until(lambda: len(perceived) >= 5 and with_a.images >= 5 and blob.detected >= 3, 30.0), \
                robot.output()
            cube = truth[-1]
            errors = [float(np.linalg.norm(p - cube)) for p in perceived]
            assert max(errors) < 0.005, f"perceived cube {perceived[-1]} vs the plant's {cube}: {max(errors):.4f} m"
            sample = with_a.read()
            assert np.linalg.norm(sample.object_a - cube) < 0.005  # what shared control of A is given
            b_tag, b_blob = sample.feature_b, blob.read().feature_b
            assert b_tag is not None and b_tag.usable and b_blob is not None and b_blob.usable
            assert math.hypot(b_blob.x - b_tag.x, b_blob.y - b_tag.y) < 0.03  # the same target, two detectors
            assert abs(b_blob.Z - b_tag.Z) < 0.15 * b_tag.Z
        finally:
            node.shutdown()
