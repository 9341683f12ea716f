"""A haptic master whose driver runs as a ROS 2 node, as a :class:`~hsc.devices.base.HapticDevice`.

This is how most lab device drivers already run: the driver publishes the handle and takes a
wrench. Topics (every name a parameter; frame M = the device's workspace frame, the controller's
"master frame"):

- in: ``geometry_msgs/TwistStamped`` on ``twist_topic`` (default ``/master/twist``): u_m =
  [linear [m/s], angular [rad/s]] in M. It is the liveness signal: the sample's age is the age of
  the newest twist. A twist with a non-finite entry, or one beyond the controller's own bound
  (:data:`hsc.control.guard.INPUT_BOUND`, 1e6 m/s or rad/s, which the controller would refuse and
  end the run), is dropped: counted (:attr:`rejected_count`), flagged (:attr:`dropping`), logged
  at most once a second (:mod:`hsc.devices.drops`), :attr:`rejection` says why. A driver that
  keeps sending such twists ages out and the loop zeroes u_m and the cue, as for a silent one.
  When ``frame_id`` is set, a twist whose header names another frame is dropped too (no TF here).
- in: ``sensor_msgs/Joy`` on ``buttons_topic`` (default ``/master/buttons``): ``buttons[clutch_button]``
  (default 0) non-zero = the operator holds the clutch, ``buttons[gripper_button]`` (default 1)
  non-zero = close the gripper. Until a Joy message arrives both are released; a message too
  short for the indices is dropped.
- in (optional): ``geometry_msgs/PoseStamped`` on ``pose_topic`` (default None, off): the handle's
  pose relative to the workspace centre, in M [m] (sample ``position``/``rotation``).
- out: ``geometry_msgs/WrenchStamped`` on ``wrench_topic`` (default ``/master/wrench``): the cue
  [N, N m] in M, saturated per axis by the device profile (:func:`hsc.devices.saturation.saturate_wrench`);
  header ``frame_id`` = ``frame_id`` (default ``master``). A profile with ``max_torque = 0`` (or
  ``renders_force=False``) publishes zero torque (zero wrench).
- out: ``std_msgs/UInt8MultiArray`` on ``locks_topic`` (default ``/master/axis_locks``): 6 entries
  [vx vy vz wx wy wz], 1 = hold that component (footnote 1 of the paper), published when the mask
  changes, kept for late joiners (transient local). A driver that cannot lock ignores it.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hsc.control.guard import INPUT_BOUND
from hsc.devices.backends import DeviceContext, keyword_options
from hsc.devices.base import DeviceSample
from hsc.devices.drops import Drops, ReportsDrops
from hsc.devices.profiles import DeviceProfile
from hsc.devices.saturation import saturate_wrench
from hsc.errors import DeviceError, DeviceLost, DeviceUnavailable, InvalidConfiguration, InvalidParameter
from hsc.ros2.node import RosNode, qos_command, qos_latched, qos_state, quaternion_matrix, stamp_seconds
from hsc.validation import nonnegative_number

__all__ = ["Ros2Device"]

_ZERO6 = np.zeros(6)
_LOG = logging.getLogger(__name__)


def _beyond(values: list[float]) -> str | None:
    """Why these twist or pose entries may not reach the controller, or None."""
    if not all(abs(v) <= INPUT_BOUND for v in values):  # NaN fails the comparison too
        if not all(map(math.isfinite, values)):
            return f"has non-finite entries {values}"
        return f"has entries beyond the controller's bound of {INPUT_BOUND:g} {values}"
    return None


class Ros2Device(ReportsDrops):
    """``Ros2Device(profile, *, node=None, twist_topic="/master/twist", buttons_topic="/master/buttons",
    wrench_topic="/master/wrench", locks_topic="/master/axis_locks", pose_topic=None, clutch_button=0,
    gripper_button=1, frame_id="master", renders_force=True, open_timeout=5.0, clock=time.monotonic)``.

    ``node``: a shared :class:`hsc.ros2.node.RosNode` (else one named ``hsc_master`` is made at
    :meth:`open`). :meth:`open` waits up to ``open_timeout`` [s] for the first twist and raises
    :class:`hsc.errors.DeviceUnavailable` naming the topic when none comes (0: do not wait).
    """

    def __init__(self, profile: DeviceProfile, *, node: RosNode | None = None, twist_topic: str = "/master/twist",
                 buttons_topic: str | None = "/master/buttons", wrench_topic: str = "/master/wrench",
                 locks_topic: str | None = "/master/axis_locks", pose_topic: str | None = None,
                 clutch_button: int = 0, gripper_button: int = 1, frame_id: str = "master",
                 renders_force: bool = True, open_timeout: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not isinstance(profile, DeviceProfile):
            raise InvalidParameter(f"profile must be a DeviceProfile, got {type(profile).__name__}")
        for what, index in (("clutch_button", clutch_button), ("gripper_button", gripper_button)):
            if isinstance(index, bool) or not isinstance(index, int) or index < 0:
                raise InvalidParameter(f"{what} must be a button index >= 0, got {index!r}")
        nonnegative_number(open_timeout, "open_timeout", unit="s")
        self.profile = profile
        self.renders_force = bool(renders_force)
        self.twist_topic, self.buttons_topic, self.wrench_topic = twist_topic, buttons_topic, wrench_topic
        self.locks_topic, self.pose_topic = locks_topic, pose_topic
        self.clutch_button, self.gripper_button = int(clutch_button), int(gripper_button)
        self.frame_id = str(frame_id)
        self.open_timeout = float(open_timeout)
        self._clock = clock
        self._node = node
        self._own_node = node is None
        self._sample: DeviceSample | None = None
        self._buttons = (False, False)  # (clutch, gripper)
        self._pose = (np.zeros(3), np.eye(3))
        self.drops = Drops(_LOG, clock)
        self._locks: np.ndarray | None = None
        self.last_wrench = np.zeros(6)  # [N, N m] in M, as last published (after saturation)
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._types: dict[str, Any] = {}

    # -- life cycle
    def open(self) -> None:
        if self._pubs:
            return
        if self._node is None:
            self._node = RosNode("hsc_master")
        from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
        from sensor_msgs.msg import Joy
        from std_msgs.msg import UInt8MultiArray

        node = self._node.node
        self._types = {"wrench": WrenchStamped, "locks": UInt8MultiArray}
        self._pubs["wrench"] = node.create_publisher(WrenchStamped, self.wrench_topic, qos_command())
        if self.locks_topic:
            self._pubs["locks"] = node.create_publisher(UInt8MultiArray, self.locks_topic, qos_latched())
        self._subs.append(node.create_subscription(TwistStamped, self.twist_topic, self._on_twist, qos_state()))
        if self.buttons_topic:
            self._subs.append(node.create_subscription(Joy, self.buttons_topic, self._on_buttons, qos_state()))
        if self.pose_topic:
            self._subs.append(node.create_subscription(PoseStamped, self.pose_topic, self._on_pose, qos_state()))
        if self.open_timeout > 0 and not self._node.wait_for(lambda: self._sample is not None, self.open_timeout):
            self.close()
            raise DeviceUnavailable(f"haptic device: no twist on {self.twist_topic} within {self.open_timeout:g} s; "
                                    "is the device's driver (or `hsc sim-device`) running in the same ROS_DOMAIN_ID?")

    def close(self) -> None:
        if self._node is None:
            return
        try:
            if "wrench" in self._pubs and self._node.ok:
                self._publish_wrench(_ZERO6)
        finally:
            self._node.release(*self._subs, *self._pubs.values())
            self._subs, self._pubs = [], {}
            if self._own_node:
                self._node.shutdown()
                self._node = None

    def __enter__(self) -> Ros2Device:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- samples in
    def _reject(self, why: str) -> None:
        self.drops.drop(why)

    def _on_twist(self, msg: Any) -> None:
        arrived = self._clock()
        frame = msg.header.frame_id
        if self.frame_id and frame and frame != self.frame_id:
            self._reject(f"haptic device: twist on {self.twist_topic} in frame {frame!r}, expected "
                         f"{self.frame_id!r} (dropped)")
            return
        lin, ang = msg.twist.linear, msg.twist.angular
        values = [float(lin.x), float(lin.y), float(lin.z), float(ang.x), float(ang.y), float(ang.z)]
        why = _beyond(values)
        if why is not None:
            self._reject(f"haptic device: twist on {self.twist_topic} {why} (dropped)")
            return
        self.drops.accept()
        u = np.array(values)
        clutch, gripper = self._buttons
        position, rotation = self._pose
        self._sample = DeviceSample(arrived, u, position, rotation, clutch=clutch, gripper=gripper,
                                    header_stamp=stamp_seconds(msg.header.stamp))

    def _on_buttons(self, msg: Any) -> None:
        buttons = list(msg.buttons)
        need = max(self.clutch_button, self.gripper_button) + 1
        if len(buttons) < need:
            self._reject(f"haptic device: Joy on {self.buttons_topic} has {len(buttons)} buttons, the clutch and "
                         f"gripper indices need {need} (dropped)")
            return
        self._buttons = (bool(buttons[self.clutch_button]), bool(buttons[self.gripper_button]))

    def _on_pose(self, msg: Any) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        values = [float(p.x), float(p.y), float(p.z)]
        rotation = quaternion_matrix(o.x, o.y, o.z, o.w)
        if rotation is None or _beyond(values) is not None:
            self._reject(f"haptic device: pose on {self.pose_topic} is not finite, beyond {INPUT_BOUND:g} m or has "
                         "a zero quaternion (dropped)")
            return
        position = np.array(values)
        self._pose = (position, rotation)

    def read(self) -> DeviceSample:
        """The newest twist with the newest buttons (and pose). DeviceLost before the first twist."""
        sample = self._sample
        if sample is None:
            raise DeviceLost(f"haptic device: no twist received on {self.twist_topic} yet")
        return sample

    def sample_age(self, now: float) -> float:
        sample = self._sample
        return math.inf if sample is None else now - sample.stamp

    # -- outputs
    def _publish_wrench(self, f: np.ndarray) -> None:
        pub = self._pubs.get("wrench")
        if pub is None or self._node is None:
            raise DeviceError("haptic device: not open")
        msg = self._types["wrench"]()
        self._node.header(msg.header, self.frame_id)
        w = msg.wrench
        w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z = (float(v) for v in f)
        pub.publish(msg)
        self.last_wrench = f

    def write_wrench(self, wrench: np.ndarray) -> None:
        """Publish the cue (6,) [N, N m] in M, saturated per axis by the profile. A wrench with NaN
        (or of the wrong size) publishes zero and raises InvalidConfiguration."""
        try:
            f = saturate_wrench(wrench, self.profile)
        except InvalidConfiguration:
            self._publish_wrench(_ZERO6)
            raise
        if not self.renders_force:
            f = np.zeros(6)
        self._publish_wrench(f)

    def set_axis_locks(self, mask: np.ndarray) -> None:
        m = np.array(mask, dtype=bool).reshape(-1)
        if m.shape != (6,):
            raise InvalidConfiguration(f"axis lock mask must be 6 booleans (vx vy vz wx wy wz), got {mask!r}")
        if self._locks is not None and np.array_equal(m, self._locks):
            return
        self._locks = m
        pub = self._pubs.get("locks")
        if pub is not None:
            msg = self._types["locks"]()
            msg.data = [int(v) for v in m]
            pub.publish(msg)


def from_run(context: DeviceContext) -> Ros2Device:
    """``hsc run --device ros2``: the parameters' profile, the run's node, the [device] options."""
    return keyword_options(Ros2Device, "device", {"open_timeout": context.connect_timeout, **context.options},
                           context.profile, node=context.ros_node)
