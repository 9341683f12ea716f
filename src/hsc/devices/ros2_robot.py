"""An arm behind ros2_control's topics, as a :class:`~hsc.devices.base.Robot`: velocity or trajectory commands.

- in: ``sensor_msgs/JointState`` on ``state_topic`` (default ``/<name>/joint_states``, as a
  namespaced ``joint_state_broadcaster`` publishes it). Joints are matched **by name** to the arm
  model's chain (``Arm.joint_names``, or the ``joint_names`` given here when the robot names them
  otherwise, e.g. with a prefix); extra joints (a gripper's fingers, another arm) are ignored.
- out, ``command_out="velocity"`` (the default): ``std_msgs/Float64MultiArray`` on ``command_topic``
  (default ``/<name>/forward_velocity_controller/commands``), ``data`` = joint velocities [rad/s] in
  the chain order, which must be the order of the controller's ``joints`` parameter. A forward
  controller holds its last command, so :meth:`stop` publishes zeros, and :meth:`close` stops first;
  if this process dies the arm keeps its last velocity.
- out, ``command_out="trajectory"``: ``trajectory_msgs/JointTrajectory`` on ``trajectory_topic``
  (default ``/<name>/joint_trajectory_controller/joint_trajectory``), for a
  joint_trajectory_controller: ``joint_names`` the wire names, header stamp zero (start on arrival),
  one point a control period ahead at the commanded velocity and a braking tail to rest, the last
  point at most ``horizon`` [s] ahead (:mod:`hsc.control.command_horizon`). When the commands stop,
  for whatever reason, the controller runs out the last trajectory and holds its last point: the arm
  stops by itself within the horizon. Needs the controller's ``rate_limits`` (acceleration, jerk per
  joint) and ``period``; the commands must respect :meth:`trajectory_speed_caps` (``hsc run`` caps the
  arm's speed limits there). :meth:`open` waits ``open_timeout`` for the controller to subscribe and
  names the topic when none does.
- out: ``std_msgs/Bool`` on ``gripper_topic`` (default ``/<name>/gripper/command``; true = close),
  published on every :meth:`write_gripper`. ``gripper_topic=None`` for an arm without a gripper.

Bad input never reaches the robot. A joint-state message without any of the arm's joints is
ignored (another broadcaster on the same topic, say). One that does not fit the arm (some of its
joints missing, a repeated name, arrays of the wrong length) is a configuration error: :meth:`read` raises
:class:`hsc.errors.DeviceError` naming the topic and the joints while the newest message is such
a one. A message with a non-finite position, or one beyond the bound the arm model itself enforces
(:data:`hsc.validation.JOINT_BOUND`, 1000 rad or m, which would end the run), is dropped: counted
(:attr:`rejected_count`), flagged (:attr:`dropping`), logged at most once a second
(:mod:`hsc.devices.drops`), :attr:`rejection` says why. The last good sample ages, so a robot that
keeps sending such states is stopped by the loop's timeout. Velocities that are not finite or
beyond :data:`hsc.control.guard.INPUT_BOUND` are not reported (``velocity`` None).
A command that is not n finite numbers publishes zeros and raises
:class:`hsc.errors.InvalidConfiguration`. Commands are clipped to the model's joint speed limits
``Arm.qdot_max`` [rad/s] as a last guard (the controller already respects them).

Samples are stamped with ``clock()`` (default ``time.monotonic``) when they arrive; the message's
header stamp (sender's clock) is kept as ``header_stamp``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hsc.control.command_horizon import DEFAULT_HORIZON, HorizonTrajectory, TrajectoryPoints
from hsc.control.guard import INPUT_BOUND
from hsc.devices.base import JointSample
from hsc.devices.drops import Drops, ReportsDrops
from hsc.errors import DeviceError, DeviceLost, DeviceUnavailable, InvalidConfiguration, InvalidParameter
from hsc.ros2.node import RosNode, qos_command, qos_state, stamp_seconds
from hsc.validation import JOINT_BOUND, nonnegative_number

__all__ = ["COMMAND_OUTS", "Ros2Robot"]

COMMAND_OUTS = ("velocity", "trajectory")  # command_out: forward velocity controller, joint_trajectory_controller

_LOG = logging.getLogger(__name__)

FINAL_COMMAND_GRACE = 0.05  # [s] close() waits this long after the final zero command


class Ros2Robot(ReportsDrops):
    """``Ros2Robot(arm, name="arm_a", *, node=None, state_topic=None, command_topic=None,
    gripper_topic="", joint_names=None, open_timeout=5.0, clock=time.monotonic, command_out="velocity",
    trajectory_topic=None, horizon=0.1, rate_limits=None, period=None)``.

    ``arm`` is the :class:`hsc.Arm` model (its chain order, names and ``qdot_max``). ``node``: a
    :class:`hsc.ros2.node.RosNode` shared with the other backends (``hsc run`` uses one node named
    ``hsc``); without one the robot makes its own node ``hsc_<name>`` at :meth:`open` and shuts it
    down at :meth:`close`. Empty ``gripper_topic`` means the default, None (or False) no gripper.
    :meth:`open` waits up to ``open_timeout`` [s] for the first joint state and raises
    :class:`hsc.errors.DeviceUnavailable` naming the topic when none comes.
    """

    def __init__(self, arm: Any, name: str = "arm_a", *, node: RosNode | None = None,
                 state_topic: str | None = None, command_topic: str | None = None,
                 gripper_topic: str | bool | None = "",
                 joint_names: Sequence[str] | None = None, open_timeout: float = 5.0,
                 clock: Callable[[], float] = time.monotonic, command_out: str = "velocity",
                 trajectory_topic: str | None = None, horizon: float = DEFAULT_HORIZON,
                 rate_limits: tuple[Sequence[float], Sequence[float]] | None = None,
                 period: float | None = None) -> None:
        self.arm = arm
        self.name = str(name)
        self.joint_names: tuple[str, ...] = tuple(arm.joint_names)
        wire = tuple(joint_names) if joint_names is not None else self.joint_names
        if len(wire) != len(self.joint_names) or len(set(wire)) != len(wire) or not all(
                isinstance(j, str) and j for j in wire):
            raise InvalidParameter(f"{self.name}: joint_names must be {len(self.joint_names)} distinct names (the "
                                   f"robot's names of {', '.join(self.joint_names)}, in that order), "
                                   f"got {joint_names!r}")
        self.wire_names = wire
        self.dof = len(wire)
        self.qdot_max = np.array(arm.qdot_max, dtype=float)
        self.state_topic = state_topic or f"/{self.name}/joint_states"
        self.command_topic = command_topic or f"/{self.name}/forward_velocity_controller/commands"
        if command_out not in COMMAND_OUTS:
            raise InvalidParameter(f"{self.name}: command_out must be one of {', '.join(COMMAND_OUTS)}, got "
                                   f"{command_out!r}")
        self.command_out = command_out
        self.trajectory_topic = trajectory_topic or f"/{self.name}/joint_trajectory_controller/joint_trajectory"
        self.trajectory: HorizonTrajectory | None = None
        if command_out == "trajectory":
            if rate_limits is None or period is None:
                raise InvalidParameter(f"{self.name}: command_out 'trajectory' needs the controller's rate_limits "
                                       "(acceleration, jerk per joint) and its period")
            self.trajectory = HorizonTrajectory(rate_limits[0], rate_limits[1], self.qdot_max, period, horizon)
        if not (gripper_topic is None or gripper_topic is False or isinstance(gripper_topic, str)):
            raise InvalidParameter(f"{self.name}: gripper_topic must be a topic name, \"\" (the default) or "
                                   f"None/false (no gripper), got {gripper_topic!r}")
        self.gripper_topic: str | None = (f"/{self.name}/gripper/command" if gripper_topic == ""
                                          else gripper_topic or None)
        self.open_timeout = nonnegative_number(open_timeout, "open_timeout", unit="s")
        self._clock = clock
        self._node = node
        self._own_node = node is None
        self._sample: JointSample | None = None
        self._fatal: str | None = None  # the newest message does not fit the arm (read() raises it)
        self.drops = Drops(_LOG, clock)  # dropped messages: count, why the last, the flag, the log line
        self.foreign_count = 0  # messages without any of this arm's joints (ignored)
        self._index_cache: tuple[tuple[str, ...], np.ndarray | None, str | None] = ((), None, None)
        self._pub: Any = None
        self._grip_pub: Any = None
        self._sub: Any = None
        self._msg_cls: Any = None
        self._bool_cls: Any = None
        self._point_cls: Any = None
        self.last_command = np.zeros(self.dof)  # [rad/s] chain order, as last published
        self.last_command_time = -math.inf  # [s] clock() when it was published
        self.commands_sent = 0

    # -- life cycle
    def open(self) -> None:
        if self._pub is not None:
            return
        if self._node is None:
            self._node = RosNode(f"hsc_{self.name}")
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64MultiArray

        node = self._node.node
        self._bool_cls = Bool
        if self.trajectory is None:
            self._msg_cls = Float64MultiArray
            self._pub = node.create_publisher(Float64MultiArray, self.command_topic, qos_command())
        else:
            from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

            self._msg_cls, self._point_cls = JointTrajectory, JointTrajectoryPoint
            self._pub = node.create_publisher(JointTrajectory, self.trajectory_topic, qos_command())
        if self.gripper_topic:
            self._grip_pub = node.create_publisher(Bool, self.gripper_topic, qos_command())
        self._sub = node.create_subscription(JointState, self.state_topic, self._on_state, qos_state())
        if self.open_timeout > 0 and not self._node.wait_for(lambda: self._sample is not None or self._fatal,
                                                             self.open_timeout):
            self.close()
            raise DeviceUnavailable(f"{self.name}: no joint states on {self.state_topic} within "
                                    f"{self.open_timeout:g} s; is the robot's driver (or `hsc sim-robot`) running "
                                    "in the same ROS_DOMAIN_ID?")
        if self._fatal is not None and self._sample is None:
            error = self._fatal
            self.close()
            raise DeviceError(error)
        if self.trajectory is not None and self.open_timeout > 0 and not self._node.wait_for(
                lambda: self._node.count_subscribers(self.trajectory_topic) > 0, self.open_timeout):
            self.close()
            raise DeviceUnavailable(f"{self.name}: no joint_trajectory_controller subscribes to "
                                    f"{self.trajectory_topic} within {self.open_timeout:g} s; is it loaded and active "
                                    "(or `hsc sim-robot` running)?")

    def close(self) -> None:
        if self._node is None:
            return
        try:
            if self._pub is not None and self._node.ok:
                self.stop()
                # let the final zeros leave before the publisher goes. Not wait_for_all_acked: with a
                # reader that died unacknowledged (a killed robot), deleting the participant afterwards
                # crashed Fast DDS in about one exit in ten here
                time.sleep(FINAL_COMMAND_GRACE)
        finally:
            self._node.release(self._sub, self._pub, self._grip_pub)
            self._sub = self._pub = self._grip_pub = None
            if self._own_node:
                self._node.shutdown()
                self._node = None

    def __enter__(self) -> Ros2Robot:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state in
    def _indices(self, names: tuple[str, ...]) -> tuple[np.ndarray | None, str | None]:
        cached_names, index, error = self._index_cache
        if names == cached_names:
            return index, error
        where = {n: i for i, n in enumerate(names)}
        missing = [n for n in self.wire_names if n not in where]
        if len(missing) == len(self.wire_names):
            index, error = None, ""  # none of this arm's joints (another broadcaster on the topic): ignored
        elif missing:
            index, error = None, (f"{self.name}: joint state on {self.state_topic} lacks joint(s) "
                                  f"{', '.join(missing)} (it has {', '.join(names) or 'no names'})")
        elif len(where) != len(names):
            index, error = None, f"{self.name}: joint state on {self.state_topic} repeats a joint name"
        else:
            index, error = np.array([where[n] for n in self.wire_names], dtype=np.intp), None
        self._index_cache = (names, index, error)
        return index, error

    def _on_state(self, msg: Any) -> None:
        arrived = self._clock()
        names = tuple(msg.name)
        index, error = self._indices(names)
        if error == "":
            self.foreign_count += 1
            return
        if error is None:
            position = np.asarray(msg.position, dtype=float)
            velocity = np.asarray(msg.velocity, dtype=float)
            if position.shape != (len(names),):
                error = (f"{self.name}: joint state on {self.state_topic} has {position.size} positions for "
                         f"{len(names)} names")
            elif velocity.size not in (0, len(names)):
                error = (f"{self.name}: joint state on {self.state_topic} has {velocity.size} velocities for "
                         f"{len(names)} names")
            else:
                assert index is not None
                q = position[index]
                qdot = velocity[index] if velocity.size else None
                self._fatal = None
                if not np.all(np.abs(q) <= JOINT_BOUND):  # NaN fails the comparison too
                    kind = ("non-finite positions" if not np.all(np.isfinite(q))
                            else f"positions beyond {JOINT_BOUND:g} rad or m")
                    self.drops.drop(f"{self.name}: joint state on {self.state_topic} has {kind} {q.tolist()} "
                                    "(dropped)")
                    return
                if qdot is not None and not np.all(np.abs(qdot) <= INPUT_BOUND):
                    qdot = None  # positions are usable; velocities are not reported then
                self.drops.accept()
                self._sample = JointSample(arrived, q, qdot, stamp_seconds(msg.header.stamp))
                return
        self.drops.drop(error)
        self._fatal = error

    def read(self) -> JointSample:
        """The newest valid joint state (chain order). Raises DeviceError while the newest message
        does not fit the arm (missing joint, bad lengths) and DeviceLost before the first sample."""
        if self._fatal is not None:
            raise DeviceError(self._fatal)
        sample = self._sample
        if sample is None:
            raise DeviceLost(f"{self.name}: no joint state received on {self.state_topic} yet")
        return sample

    def sample_age(self, now: float) -> float:
        sample = self._sample
        return math.inf if sample is None else now - sample.stamp

    # -- commands out
    def trajectory_speed_caps(self) -> np.ndarray | None:
        """(n,) [rad/s] the joint speeds the trajectory's braking tail stops within the horizon
        (None in velocity mode)."""
        return None if self.trajectory is None else self.trajectory.speed_caps()

    def _trajectory_msg(self, points: TrajectoryPoints) -> Any:
        msg = self._msg_cls()
        msg.joint_names = list(self.wire_names)  # header stamp zero: the controller starts it on arrival
        # positions and velocities: the controller interpolates them with cubic splines, which reproduce the
        # points' own profile exactly (velocity linear between points); accelerations would make it quintic
        for t, q, v in zip(points.time_from_start.tolist(), points.positions.tolist(), points.velocities.tolist(),
                           strict=True):
            point = self._point_cls()
            point.positions, point.velocities = q, v
            nanoseconds = int(round(t * 1e9))
            point.time_from_start.sec, point.time_from_start.nanosec = divmod(nanoseconds, 1_000_000_000)
            msg.points.append(point)
        return msg

    def _publish(self, qdot: np.ndarray, stopping: bool = False) -> None:
        if self._pub is None:
            raise DeviceError(f"{self.name}: not open")
        if self.trajectory is None:
            msg = self._msg_cls()
            msg.data = qdot.tolist()
        else:
            sample = self._sample
            if sample is None:
                if stopping:  # nothing was ever sent: the controller holds its own reference
                    return
                raise DeviceLost(f"{self.name}: no joint state received on {self.state_topic} yet")
            now = self._clock()
            points = (self.trajectory.stop(now, sample.position) if stopping
                      else self.trajectory.next(now, qdot, sample.position))
            msg = self._trajectory_msg(points)
        self._pub.publish(msg)
        self.last_command = qdot
        self.last_command_time = self._clock()
        self.commands_sent += 1

    def write_velocity(self, qdot: np.ndarray) -> None:
        """Publish joint velocities (n,) [rad/s] in chain order, clipped to ``qdot_max``."""
        try:
            v = np.array(qdot, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            v = np.full(1, math.nan)
        if v.shape != (self.dof,) or not math.isfinite(float(np.sum(v))):
            self._publish(np.zeros(self.dof))
            raise InvalidConfiguration(f"{self.name}: velocity command must be {self.dof} finite numbers [rad/s], got "
                                       f"{qdot!r}; sent zeros instead")
        self._publish(np.clip(v, -self.qdot_max, self.qdot_max))

    def stop(self) -> None:
        """Publish zero velocity (the forward controller holds it), or, in trajectory mode, a braking
        tail from the controller's reference to rest within the horizon."""
        self._publish(np.zeros(self.dof), stopping=True)

    def write_gripper(self, closed: bool) -> None:
        if self._grip_pub is None:
            return
        msg = self._bool_cls()
        msg.data = bool(closed)
        self._grip_pub.publish(msg)
