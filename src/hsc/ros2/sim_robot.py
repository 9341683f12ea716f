"""``hsc sim-robot``: the MuJoCo plant served behind ros2_control-style topics (docs/ros2.md).

A stand-in for the two real arms, in its own process, so that ``hsc run --robot ros2`` can be
tried (and tested) without hardware, over the same topics a ros2_control system has. Every
control period (``--control-hz``, default 100 Hz, on a fixed grid of the monotonic clock):

1. apply the newest command of each arm and the gripper command (``std_msgs/Bool`` on
   ``/arm_a/gripper/command``, true = close). Each arm has both controllers a ros2_control cell
   offers, and the newest message decides which one drives it:
   - a forward velocity controller: ``std_msgs/Float64MultiArray`` on
     ``/<arm>/forward_velocity_controller/commands``, [rad/s] in the URDF chain order; the last
     command is held until the next one (``--command-timeout`` makes it stop instead after that
     many seconds without a command);
   - a joint_trajectory_controller: ``trajectory_msgs/JointTrajectory`` on
     ``/<arm>/joint_trajectory_controller/joint_trajectory`` (:class:`TrajectoryFollower`): joints
     by name, a zero header stamp starts on arrival, from the reference being followed then;
     cubic Hermite interpolation through the points' positions and velocities; after the last
     point that point is held. The plant gets the reference's velocity plus
     ``JTC_POSITION_GAIN`` x its position error, as a JTC on a velocity interface commands. A
     malformed trajectory (unknown or missing joints, wrong lengths, non-finite values, times not
     increasing, an end in the past) is refused with one log line naming the topic, and the
     previous one goes on;
2. step the plant one period;
3. publish ``sensor_msgs/JointState`` of each arm on ``/<arm>/joint_states`` (position [rad],
   velocity [rad/s]). The names are the URDF joint names, sorted by name as a broadcaster may
   do, and arm A's message also carries the finger gap as an extra prismatic-like joint
   ``gripper_opening`` [m] (clients match joints by name and ignore the rest);
4. publish the objects, world frame ``world`` [m]: ``geometry_msgs/PointStamped`` of the cube's
   centre on ``/hsc/object_a`` and of the box's on ``/hsc/target_b``, and the grasp sensor
   (``std_msgs/Bool``, the cube touches both fingers) on ``/hsc/object_held``;
5. publish what a person watching the scene sees, for the stand-in participant
   (``hsc sim-device``): the cube's pose (``geometry_msgs/PoseStamped``, ``/sim/cube_pose``) and the
   finger gap (``std_msgs/Float64`` [m], ``/sim/gripper_opening``); and, every 0.1 s and at the
   end, ``/sim/status`` (``std_msgs/String``, JSON: t, success, cube_in_gripper, cube_clearance
   [m], collisions, commands, rejected).

With ``camera_hz`` > 0 (``--camera-hz``), B's vision sensor is rendered every 1/camera_hz s of plant
time at ``--camera-size`` (default 320x240) and published as ``sensor_msgs/Image`` (rgb8) on
``/arm_b/camera/image_raw`` with its distortion-free ``sensor_msgs/CameraInfo`` on
``/arm_b/camera/camera_info`` (frame ``camera_optical``), so ``hsc run --vision tag`` can servo B on
what the camera sees (docs/perception.md). With ``scene_camera_hz`` > 0 (``--scene-camera-hz``) the
layout's fixed scene camera (``[camera.scene]``; refused without one) is published at that rate
and its layout size on ``/scene_camera/image_raw`` and
``/scene_camera/camera_info`` (``hsc run --vision tag+a`` perceives the cube from it).

Success is the trial's: the cube in both fingers with its bottom ``LIFT_SUCCESS_HEIGHT`` above the
belt. It is printed once (``hsc sim-robot: SUCCESS: cube lifted at t=... s``) and reported in
``/sim/status``; ``--exit-on-success`` then ends the node (exit 0). A command of the wrong length
is ignored (the previous one is held; counted and reported once per topic); one with a
non-finite entry stops that arm (zeros), as the safe reading of a corrupt command.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import signal
import threading
import time
from typing import Any

import numpy as np

from hsc.errors import HscError, InvalidParameter
from hsc.ros2.node import RosNode, qos_command, qos_state
from hsc.sim.config import SimRates
from hsc.sim.plant import Plant, PlantState
from hsc.system import DualArmSystem
from hsc.trial import LIFT_SUCCESS_HEIGHT

__all__ = ["SimRobotNode", "main"]

STATUS_PERIOD = 0.1  # [s]
JTC_POSITION_GAIN = 30.0  # [1/s] the follower's position feedback (a JTC's velocity-interface p gain; 33 ms)
WORLD_FRAME = "world"

_log = logging.getLogger(__name__)


class _ArmPort:
    """The command side of one arm: the held command and its bookkeeping."""

    def __init__(self, which: str, dof: int, qdot_max: np.ndarray) -> None:
        self.which, self.dof = which, dof
        self.qdot_max = qdot_max
        self.command = np.zeros(dof)
        self.stamp = -math.inf  # [s] monotonic, newest command
        self.received = 0
        self.rejected = 0
        self.warned = False

    def on_command(self, msg: Any, topic: str) -> None:
        data = np.asarray(msg.data, dtype=float)
        now = time.monotonic()
        if data.shape != (self.dof,):
            self.rejected += 1
            if not self.warned:
                self.warned = True
                _log.warning("ignoring a command on %s with %d values (arm has %d joints); the previous command "
                             "is held", topic, data.size, self.dof)
            return
        if not math.isfinite(float(np.sum(data))):
            self.rejected += 1
            if not self.warned:
                self.warned = True
                _log.warning("a command on %s has non-finite entries; stopping that arm", topic)
            data = np.zeros(self.dof)
        self.command = data
        self.stamp = now
        self.received += 1


class TrajectoryFollower:
    """What a joint_trajectory_controller does with the trajectories of one arm (module docstring).

    ``names``: the arm's joints in chain order; ``qdot_max`` (n,) [rad/s] caps the command. All times
    are monotonic seconds; ``offset`` = monotonic - ROS time converts a non-zero header stamp."""

    def __init__(self, names: list[str], qdot_max: np.ndarray) -> None:
        self.names, self.qdot_max = names, qdot_max
        self.dof = len(names)
        self._index = {n: i for i, n in enumerate(names)}
        # the active trajectory: start [s], times (K,), positions (K, n), velocities (K, n), and the
        # reference state it starts from; None: no trajectory yet
        self.active: tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.received = self.rejected = 0

    def reference(self, now: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(position, velocity) (n,) of the reference at ``now``, None before any trajectory."""
        if self.active is None:
            return None
        start, times, qs, vs, q0, v0 = self.active
        t = now - start
        if t >= times[-1]:
            return qs[-1].copy(), np.zeros(self.dof)
        t = max(t, 0.0)
        k = int(np.searchsorted(times, t, side="right"))
        t0, p0, d0 = (0.0, q0, v0) if k == 0 else (float(times[k - 1]), qs[k - 1], vs[k - 1])
        h = float(times[k]) - t0
        s = (t - t0) / h
        p1, d1 = qs[k], vs[k]
        # cubic Hermite: positions and velocities at both ends of the segment
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        g00, g10, g01, g11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        return (h00 * p0 + h10 * h * d0 + h01 * p1 + h11 * h * d1,
                (g00 * p0 + g01 * p1) / h + g10 * d0 + g11 * d1)

    def accept(self, msg: Any, now: float, offset: float, q_measured: np.ndarray) -> str | None:
        """Take ``msg`` (a JointTrajectory) received at ``now``; the reason it was refused, or None."""
        names = list(msg.joint_names)
        if sorted(names) != sorted(self.names) or len(set(names)) != len(names):
            return f"joint_names {names} are not the arm's joints {self.names}"
        order = np.array([names.index(n) for n in self.names], dtype=np.intp)
        points = list(msg.points)
        reference = self.reference(now)
        if not points:  # an empty trajectory: hold where the arm is
            q = q_measured.copy() if reference is None else reference[0]
            self.active = (now, np.array([1e-9]), q[None, :], np.zeros((1, self.dof)), q, np.zeros(self.dof))
            return None
        n = self.dof
        times, qs, vs = [], [], []
        for k, point in enumerate(points):
            q = np.asarray(point.positions, dtype=float)
            v = np.asarray(point.velocities, dtype=float)
            if q.shape != (n,) or v.size not in (0, n):
                return f"point {k} has {q.size} positions and {v.size} velocities for {n} joints"
            v = np.zeros(n) if v.size == 0 else v
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                return f"point {k} has non-finite values"
            times.append(float(point.time_from_start.sec) + 1e-9 * float(point.time_from_start.nanosec))
            qs.append(q[order])
            vs.append(v[order])
        t = np.array(times)
        if t[0] < 0.0 or np.any(np.diff(t) <= 0.0):
            return f"times_from_start {t.tolist()} are not increasing"
        stamp = float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)
        start = now if stamp == 0.0 else stamp + offset
        if start + t[-1] < now:
            return "its end is in the past"
        q0, v0 = (q_measured.copy(), np.zeros(n)) if reference is None else reference
        if t[0] == 0.0:  # a first point at the start replaces the reference there
            q0, v0 = qs[0], vs[0]
            t, qs, vs = t[1:], qs[1:], vs[1:]
            if t.size == 0:
                t, qs, vs = np.array([1e-9]), [q0], [np.zeros(n)]
        self.active = (start, t, np.array(qs), np.array(vs), q0, v0)
        self.received += 1
        return None

    def command(self, now: float, q_measured: np.ndarray) -> np.ndarray:
        """Joint velocity (n,) [rad/s] for the plant: the reference's velocity plus the position feedback."""
        ref = self.reference(now)
        if ref is None:
            return np.zeros(self.dof)
        q_ref, v_ref = ref
        return np.clip(v_ref + JTC_POSITION_GAIN * (q_ref - q_measured), -self.qdot_max, self.qdot_max)


class SimRobotNode:
    """``SimRobotNode(system, rates=None, *, node_name="hsc_sim_robot", arms=("arm_a", "arm_b"),
    command_timeout=None)``: the plant of ``system`` behind the topics of the module docstring.

    :meth:`run` blocks, stepping the plant on the monotonic clock; :meth:`step_once` does one
    period (tests). ``success_time`` [s] is the plant time of the lift (None before).
    """

    def __init__(self, system: DualArmSystem, rates: SimRates | None = None, *, node_name: str = "hsc_sim_robot",
                 arms: tuple[str, str] = ("arm_a", "arm_b"), command_timeout: float | None = None,
                 node: RosNode | None = None, camera_hz: float = 0.0,
                 camera_size: tuple[int, int] = (320, 240), scene_camera_hz: float = 0.0) -> None:
        if command_timeout is not None and not (math.isfinite(command_timeout) and command_timeout > 0):
            raise InvalidParameter(f"--command-timeout must be a number > 0 [s], got {command_timeout!r}")
        self.system = system
        self.rates = rates or SimRates()
        self.plant = Plant(system, self.rates)
        self.state: PlantState = self.plant.state()
        self.command_timeout = command_timeout
        self.names = arms
        self._own_node = node is None
        self.ros = node or RosNode(node_name)
        from geometry_msgs.msg import PointStamped, PoseStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64, Float64MultiArray, String
        from trajectory_msgs.msg import JointTrajectory

        self._types = {"js": JointState, "point": PointStamped, "pose": PoseStamped, "bool": Bool, "f64": Float64,
                       "str": String}
        n = self.ros.node
        qos = qos_command()
        self.ports = {which: _ArmPort(which, arm.dof, np.array(arm.qdot_max, dtype=float))
                      for which, arm in (("a", system.arm_a), ("b", system.arm_b))}
        self._joint_order: dict[str, tuple[list[str], np.ndarray]] = {}
        self.followers: dict[str, TrajectoryFollower] = {}
        self.driven_by = {"a": "velocity", "b": "velocity"}  # the controller the newest message went to
        self._lock = threading.Lock()  # the executor thread takes messages, the stepping thread reads them
        self._js_pub: dict[str, Any] = {}
        for which, name, arm in (("a", arms[0], system.arm_a), ("b", arms[1], system.arm_b)):
            names = list(arm.joint_names) + (["gripper_opening"] if which == "a" else [])
            order = sorted(range(len(names)), key=names.__getitem__)
            self._joint_order[which] = ([names[i] for i in order], np.array(order, dtype=np.intp))
            self._js_pub[which] = n.create_publisher(JointState, f"/{name}/joint_states", qos)
            topic = f"/{name}/forward_velocity_controller/commands"
            port = self.ports[which]
            n.create_subscription(Float64MultiArray, topic, functools.partial(self._on_velocity, which, topic),
                                  qos_state())
            self.followers[which] = TrajectoryFollower(list(arm.joint_names), port.qdot_max)
            topic = f"/{name}/joint_trajectory_controller/joint_trajectory"
            n.create_subscription(JointTrajectory, topic, functools.partial(self._on_trajectory, which, topic),
                                  qos_state())
        self.gripper_closed = False
        n.create_subscription(Bool, f"/{arms[0]}/gripper/command", self._on_gripper, qos_state())
        self._pubs = {
            "object_a": n.create_publisher(PointStamped, "/hsc/object_a", qos),
            "target_b": n.create_publisher(PointStamped, "/hsc/target_b", qos),
            "held": n.create_publisher(Bool, "/hsc/object_held", qos),
            "cube_pose": n.create_publisher(PoseStamped, "/sim/cube_pose", qos),
            "opening": n.create_publisher(Float64, "/sim/gripper_opening", qos),
            "status": n.create_publisher(String, "/sim/status", qos),
        }
        self.camera: Any = None
        self.scene_camera: Any = None
        from hsc.ros2.camera_publisher import CameraPublisher, scene_camera_publisher

        if camera_hz:
            self.camera = CameraPublisher(self.ros, self.plant, camera_hz, camera_size)
        if scene_camera_hz:
            self.scene_camera = scene_camera_publisher(self.ros, self.plant, scene_camera_hz)
        self.success_time: float | None = None
        self.failure: str | None = None
        self.periods = 0
        self._last_status = -math.inf

    def _on_gripper(self, msg: Any) -> None:
        self.gripper_closed = bool(msg.data)

    def _on_velocity(self, which: str, topic: str, msg: Any) -> None:
        with self._lock:
            self.ports[which].on_command(msg, topic)
            self.driven_by[which] = "velocity"

    def _on_trajectory(self, which: str, topic: str, msg: Any) -> None:
        now = time.monotonic()
        offset = now - self.ros.wall_time()
        q = self.state.q_a if which == "a" else self.state.q_b
        with self._lock:
            follower = self.followers[which]
            why = follower.accept(msg, now, offset, np.asarray(q, dtype=float))
            if why is not None:
                follower.rejected += 1
                _log.warning("refusing a trajectory on %s: %s; the previous one goes on", topic, why)
                return
            self.driven_by[which] = "trajectory"

    # -- one period
    def _held_command(self, which: str, now: float) -> np.ndarray:
        with self._lock:
            if self.driven_by[which] == "trajectory":
                q = self.state.q_a if which == "a" else self.state.q_b
                return self.followers[which].command(now, np.asarray(q, dtype=float))
            port = self.ports[which]
            if self.command_timeout is not None and now - port.stamp > self.command_timeout:
                return np.zeros(port.dof)
            return port.command

    def step_once(self) -> PlantState:
        now = time.monotonic()
        self.state = self.plant.step(self._held_command("a", now), self._held_command("b", now),
                                     bool(self.gripper_closed))
        self.periods += 1
        self.publish(self.state)
        if self.success_time is None and self.state.cube_grasped_and_lifted(LIFT_SUCCESS_HEIGHT):
            self.success_time = self.state.t
            _log.info("SUCCESS: cube lifted at t=%.2f s (%d A-B collisions)", self.state.t,
                      self.state.ab_contact_events)
            self.publish_status(force=True)
        return self.state

    def publish(self, s: PlantState) -> None:
        ros, T = self.ros, self._types
        stamp = ros.wall_time()
        for which, q, qdot in (("a", s.q_a, s.qdot_a), ("b", s.q_b, s.qdot_b)):
            names, order = self._joint_order[which]
            if which == "a":
                q = np.append(q, s.gripper_opening)
                qdot = np.append(qdot, 0.0)
            msg = T["js"]()
            ros.header(msg.header, "", stamp)
            msg.name = names
            msg.position = q[order].tolist()
            msg.velocity = qdot[order].tolist()
            self._js_pub[which].publish(msg)
        for key, pose in (("object_a", s.T_world_cube), ("target_b", s.T_world_parallelepiped)):
            if pose is None:
                continue
            msg = T["point"]()
            ros.header(msg.header, WORLD_FRAME, stamp)
            msg.point.x, msg.point.y, msg.point.z = (float(v) for v in pose[:3, 3])
            self._pubs[key].publish(msg)
        held = T["bool"]()
        held.data = bool(s.cube_in_gripper)
        self._pubs["held"].publish(held)
        pose_msg = T["pose"]()
        ros.header(pose_msg.header, WORLD_FRAME, stamp)
        p = s.T_world_cube[:3, 3]
        pose_msg.pose.position.x, pose_msg.pose.position.y, pose_msg.pose.position.z = (float(v) for v in p)
        x, y, z, w = _matrix_quaternion(s.T_world_cube[:3, :3])
        o = pose_msg.pose.orientation
        o.x, o.y, o.z, o.w = x, y, z, w
        self._pubs["cube_pose"].publish(pose_msg)
        opening = T["f64"]()
        opening.data = float(s.gripper_opening)
        self._pubs["opening"].publish(opening)
        self.publish_status()
        for camera in (self.camera, self.scene_camera):
            if camera is not None:
                camera.maybe_publish(s.t, stamp)

    def status(self) -> dict[str, Any]:
        s = self.state
        return {"t": round(s.t, 4), "success": self.success_time is not None, "success_time": self.success_time,
                "cube_in_gripper": bool(s.cube_in_gripper), "cube_clearance": round(s.cube_clearance, 5),
                "collisions": int(s.ab_contact_events), "failure": self.failure,
                "commands": {w: p.received + self.followers[w].received for w, p in self.ports.items()},
                "rejected": {w: p.rejected + self.followers[w].rejected for w, p in self.ports.items()},
                "driven_by": dict(self.driven_by)}

    def publish_status(self, force: bool = False) -> None:
        t = self.state.t
        if not force and t - self._last_status < STATUS_PERIOD:
            return
        self._last_status = t
        msg = self._types["str"]()
        msg.data = json.dumps(self.status())
        self._pubs["status"].publish(msg)

    # -- real time
    def run(self, duration: float | None = None, stop_event: threading.Event | None = None,
            exit_on_success: bool = False) -> int:
        """Step on the monotonic clock until ``duration`` [s], ``stop_event`` or (with
        ``exit_on_success``) the lift; returns the exit code (0, or 1 after a plant failure)."""
        stop = stop_event or threading.Event()
        T = self.rates.control_dt
        self.publish(self.state)  # the initial state, before the first period
        t0 = next_t = time.monotonic()
        code = 0
        linger_until: float | None = None
        while not stop.is_set():
            now = time.monotonic()
            if duration is not None and now - t0 >= duration:
                break
            if linger_until is not None and now >= linger_until:
                break
            try:
                self.step_once()
            except HscError as exc:
                self.failure = str(exc)
                _log.error("the plant failed at t=%.2f s: %s", self.state.t, exc)
                code = 1
                break
            if exit_on_success and self.success_time is not None and linger_until is None:
                linger_until = time.monotonic() + 0.2  # let the last status reach its subscribers
            next_t += T
            if next_t < time.monotonic() - 5 * T:  # far behind (machine stalled): restart the grid
                next_t = time.monotonic()
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
        self.publish_status(force=True)
        return code

    def shutdown(self) -> None:
        if self._own_node:
            self.ros.shutdown()


def _matrix_quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = R
    tr = float(m[0, 0] + m[1, 1] + m[2, 2])
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(m)))
    if i == 0:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        return (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    if i == 1:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        return ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
    return ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)


def install_stop_signals(stop: threading.Event) -> None:
    """SIGINT and SIGTERM set ``stop`` (the loop then ends cleanly) instead of raising."""
    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def main(system: DualArmSystem, rates: SimRates, *, duration: float | None, exit_on_success: bool,
         command_timeout: float | None, camera_hz: float = 0.0, camera_size: tuple[int, int] = (320, 240),
         scene_camera_hz: float = 0.0) -> int:
    """The body of ``hsc sim-robot`` (the CLI builds the system)."""
    stop = threading.Event()
    install_stop_signals(stop)
    node = SimRobotNode(system, rates, command_timeout=command_timeout, camera_hz=camera_hz, camera_size=camera_size,
                        scene_camera_hz=scene_camera_hz)
    try:
        print(f"hsc sim-robot: serving the plant at {rates.control_hz:g} Hz on /{node.names[0]}/... and "
              f"/{node.names[1]}/... (Ctrl-C stops)", flush=True)
        code = node.run(duration, stop, exit_on_success)
    finally:
        node.shutdown()
    print(f"hsc sim-robot: stopped after {node.periods} periods at t={node.state.t:.2f} s "
          f"({'success' if node.success_time is not None else 'no success'})", flush=True)
    return code
