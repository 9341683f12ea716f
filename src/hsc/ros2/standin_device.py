"""``hsc sim-device``: a stand-in haptic device node held by the simulated participant (docs/ros2.md).

It plays the part of a lab's device driver with a person at the handle, for trying ``hsc run
--device ros2`` without hardware. The handle is the eq-2 master (:class:`hsc.devices.master_dynamics.MasterDevice`
behind :class:`hsc.devices.sim_master.SimulatedMaster`), held by :class:`hsc.operator.SimulatedOperator`
exactly as in ``hsc trial``; only what the participant sees and feels comes over ROS 2:

- it sees the scene: arm A's joint states (``/arm_a/joint_states``, matched by name; the gripper
  pose from the arm model's kinematics), the cube's pose (``/sim/cube_pose``) and the finger gap
  (``/sim/gripper_opening``), as ``hsc sim-robot`` publishes them, and the mode and status flags
  on hsc's display (``/hsc/status``, JSON), as a participant watches the screen;
- it feels the cue (``/master/wrench``, WrenchStamped in the master frame, rendered by the
  device for the whole period) and the axis locks (``/master/axis_locks``);
- it publishes what a driver publishes: the handle's twist (``/master/twist``, TwistStamped in
  the master frame ``master``, [m/s, rad/s]) and the buttons (``/master/buttons``, ``sensor_msgs/Joy``,
  ``buttons = [clutch, gripper]``), every control period.

Until it has seen the arm, the cube and hsc's status it holds still and publishes a zero twist
(so hsc's device check sees a live device). Compared with ``hsc trial`` the participant sees and
feels everything one transport hop (and up to a period) later.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from typing import Any

import numpy as np

from hsc.conditions import Condition
from hsc.control.controller import Command
from hsc.control.interface_map import interface_map
from hsc.control.status import ControlStatus, Mode
from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.sim_master import SimulatedMaster
from hsc.errors import InvalidParameter
from hsc.ros2.node import RosNode, qos_command, qos_latched, qos_state, quaternion_matrix
from hsc.sim.config import SimRates
from hsc.system import DualArmSystem
from hsc.trial import make_participant

__all__ = ["StandInDeviceNode", "main"]

MASTER_FRAME = "master"


class StandInDeviceNode:
    """``StandInDeviceNode(system, condition, subject=0, seed=0, rates=None, *, arm="arm_a")``."""

    def __init__(self, system: DualArmSystem, condition: str | Condition, subject: int = 0, seed: int = 0,
                 rates: SimRates | None = None, *, arm: str = "arm_a", node_name: str = "hsc_sim_device") -> None:
        cond = Condition.parse(condition) if isinstance(condition, str) else condition
        self.system, self.condition = system, cond
        self.rates = rates or SimRates()
        params = system.params
        profile = params.device_profile()
        layout = system.layout
        if layout is None or "cube" not in layout.objects:
            raise InvalidParameter("hsc sim-device needs a layout with a 'cube' object")
        self.operator = make_participant(system, cond, subject, seed, self.rates, profile)
        self.master = MasterDevice(profile)
        self._t0 = time.monotonic()
        self.device = SimulatedMaster(self.master, self._now, self.operator)
        self.operator.reset(self.master)
        self.ros = RosNode(node_name)
        from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
        from sensor_msgs.msg import JointState, Joy
        from std_msgs.msg import Float64, String, UInt8MultiArray

        self._twist_cls, self._joy_cls = TwistStamped, Joy
        n = self.ros.node
        self._names = tuple(system.arm_a.joint_names)
        self.q_a: np.ndarray | None = None
        self.T_cube: np.ndarray | None = None
        self.opening: float | None = None
        self.mode: Mode | None = None
        self.status = ControlStatus.OK
        self.wrench = np.zeros(6)
        self.locks = np.zeros(6, dtype=bool)
        n.create_subscription(JointState, f"/{arm}/joint_states", self._on_joints, qos_state())
        n.create_subscription(PoseStamped, "/sim/cube_pose", self._on_cube, qos_state())
        n.create_subscription(Float64, "/sim/gripper_opening", self._on_opening, qos_state())
        n.create_subscription(String, "/hsc/status", self._on_status, qos_state())
        n.create_subscription(WrenchStamped, "/master/wrench", self._on_wrench, qos_state())
        n.create_subscription(UInt8MultiArray, "/master/axis_locks", self._on_locks, qos_latched())
        self._twist_pub = n.create_publisher(TwistStamped, "/master/twist", qos_command())
        self._joy_pub = n.create_publisher(Joy, "/master/buttons", qos_command())
        self.periods = 0
        self.engaged_at: float | None = None  # [s] node time when the participant started

    def _now(self) -> float:
        return time.monotonic() - self._t0

    # -- what the participant sees and feels
    def _on_joints(self, msg: Any) -> None:
        where = {name: i for i, name in enumerate(msg.name)}
        if not all(name in where for name in self._names) or len(msg.position) != len(msg.name):
            return
        q = np.array([msg.position[where[name]] for name in self._names], dtype=float)
        if math.isfinite(float(np.sum(q))):
            self.q_a = q

    def _on_cube(self, msg: Any) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        R = quaternion_matrix(o.x, o.y, o.z, o.w)
        if R is None:
            return
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, (p.x, p.y, p.z)
        if math.isfinite(float(np.sum(T))):
            self.T_cube = T

    def _on_opening(self, msg: Any) -> None:
        if math.isfinite(msg.data):
            self.opening = float(msg.data)

    def _on_status(self, msg: Any) -> None:
        try:
            data = json.loads(msg.data)
            self.mode = Mode(data["mode"])
            self.status = ControlStatus(int(data["status"]))
        except (ValueError, KeyError, TypeError):
            return

    def _on_wrench(self, msg: Any) -> None:
        f, t = msg.wrench.force, msg.wrench.torque
        w = np.array([f.x, f.y, f.z, t.x, t.y, t.z], dtype=float)
        self.wrench = w if math.isfinite(float(np.sum(w))) else np.zeros(6)

    def _on_locks(self, msg: Any) -> None:
        if len(msg.data) == 6:
            self.locks = np.array([bool(v) for v in msg.data])

    # -- one control period
    def step_once(self) -> None:
        t = self._now()
        q_a, T_cube, opening, mode = self.q_a, self.T_cube, self.opening, self.mode
        if q_a is not None and T_cube is not None and opening is not None and mode is not None:
            if self.engaged_at is None:
                self.engaged_at = t
            self.operator.perceive(t, self.system.arm_a.tool_pose(q_a), T_cube, opening)
            self.device.write_wrench(self.wrench)
            self.device.set_axis_locks(self.locks)
            # the controller's phase and status arrive over ROS, its interface map does not: rebuilt
            # from them with this node's gains (the participant evaluates it on what it sees)
            too_close = ControlStatus.A_TARGET_TOO_CLOSE in self.status
            command = Command(qdot_a=np.zeros(self.system.arm_a.dof), qdot_b=np.zeros(self.system.arm_b.dof),
                              master_force=self.wrench, mode=mode, status=self.status, locked_axes=self.locks,
                              interface=interface_map(mode, self.system.params.control, translation_only=too_close))
            self.device.advance(command, t, self.rates.master_ticks, self.rates.control_dt / self.rates.master_ticks)
        self.publish()
        self.periods += 1

    def publish(self) -> None:
        u = self.master.twist if self.engaged_at is not None else np.zeros(6)
        msg = self._twist_cls()
        self.ros.header(msg.header, MASTER_FRAME)
        tw = msg.twist
        tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z = (float(v) for v in u)
        self._twist_pub.publish(msg)
        joy = self._joy_cls()
        self.ros.header(joy.header, MASTER_FRAME)
        joy.buttons = [int(self.operator.clutched), int(self.operator.gripper_closed)]
        self._joy_pub.publish(joy)

    def run(self, duration: float | None = None, stop_event: threading.Event | None = None) -> int:
        stop = stop_event or threading.Event()
        T = self.rates.control_dt
        t0 = next_t = time.monotonic()
        while not stop.is_set():
            if duration is not None and time.monotonic() - t0 >= duration:
                break
            self.step_once()
            next_t += T
            if next_t < time.monotonic() - 5 * T:
                next_t = time.monotonic()
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
        return 0

    def shutdown(self) -> None:
        self.ros.shutdown()


def main(system: DualArmSystem, condition: str, subject: int, seed: int, rates: SimRates, *,
         duration: float | None) -> int:
    """The body of ``hsc sim-device`` (the CLI builds the system)."""
    from hsc.ros2.sim_robot import install_stop_signals

    stop = threading.Event()
    install_stop_signals(stop)
    node = StandInDeviceNode(system, condition, subject, seed, rates)
    try:
        print(f"hsc sim-device: simulated participant {subject} (seed {seed}, condition {node.condition.name}) on "
              "/master/twist and /master/buttons (Ctrl-C stops)", flush=True)
        code = node.run(duration, stop)
    finally:
        node.shutdown()
    print(f"hsc sim-device: stopped after {node.periods} periods, phase {node.operator.phase.value}",
          file=sys.stdout, flush=True)
    return code
