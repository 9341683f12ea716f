"""What ``hsc run`` publishes about itself every tick, for rqt, Foxglove or a logger (docs/ros2.md).

- ``/hsc/status`` (``std_msgs/String``): one JSON object per tick: ``t`` [s, loop clock], ``tick``,
  ``mode`` ("teleop", "far", "near"), ``H`` [J], ``d_min`` [m] (smallest A-B sphere distance),
  ``status`` (the ``hsc.ControlStatus`` bits as an int) and ``flags`` (their names),
  ``device_lost``, ``clutch``, ``gripper``, ``u_m`` (twist given to the controller, master frame
  [m/s, rad/s]), ``wrench`` (cue sent, master frame [N, N m]), ``qdot_a``/``qdot_b`` (sent
  [rad/s]), ``q_a``/``q_b`` (the joints read [rad], chain order), ``tcp_a`` and ``tcp_a_rotvec``
  (arm A's TCP at q_a: position [m] and rotation vector [rad], world; to compare with a pendant,
  docs/bringup.md), ``compute_time`` [s], and ``blocks``: arm A's joints at a position limit this tick
  (``Command.blocks``, hsc.control.joint_limit_yield), one object per joint with ``joint``
  (0-based index into q_a), ``name``, ``limit`` ("upper" or "lower"), ``directions`` (the master
  axes among "v_x" ... "w_z" whose commanded motion the joint blocks; empty when the autonomy
  yields and the command goes on), ``autonomy_yielded`` and ``text`` (one line saying it); an empty
  list when no joint is at a limit; ``device_forces``: with a Force Dimension device, whether it renders
  the cue (``rendering``, ``forces_on``, ``brake_on``, ``force_off_cause``, read by its servo every
  tick), else None.
- ``/hsc/commands`` (``sensor_msgs/JointState``): the commanded joint velocities of both arms in
  ``velocity`` [rad/s] and the measured positions they were computed from in ``position`` [rad];
  names ``<arm>/<joint>``. The header stamp is that of arm A's joint-state message the tick used
  (so ``receive time - stamp`` is the latency from a joint state to the command it caused).
- ``/hsc/cue`` (``geometry_msgs/WrenchStamped``): the cue sent to the device, frame ``master``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from hsc.control.joint_limit_yield import JointBlock
from hsc.control.status import ControlStatus
from hsc.geometry import so3_log
from hsc.ros2.node import RosNode, qos_command

__all__ = ["StatusPublisher", "block_entries", "status_data"]

_FLAGS = [f for f in ControlStatus if f]


def _round(values: np.ndarray, digits: int = 6) -> list[float]:
    return [round(float(v), digits) for v in values]


class StatusPublisher:
    """``StatusPublisher(node, arm_names=("arm_a", "arm_b"), joint_names=(names_a, names_b), prefix="/hsc")``;
    :meth:`publish` takes a :class:`hsc.loop.TickRecord`."""

    def __init__(self, node: RosNode, joint_names: tuple[tuple[str, ...], tuple[str, ...]],
                 arm_names: tuple[str, str] = ("arm_a", "arm_b"), prefix: str = "/hsc",
                 master_frame: str = "master", device: Any = None) -> None:
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        self.ros = node
        self.master_frame = master_frame
        self.device = device  # a backend with a force ``status`` (the Force Dimension device's), or None
        self._types = (String, JointState, WrenchStamped)
        n = node.node
        qos = qos_command()
        self._status = n.create_publisher(String, f"{prefix}/status", qos)
        self._commands = n.create_publisher(JointState, f"{prefix}/commands", qos)
        self._cue = n.create_publisher(WrenchStamped, f"{prefix}/cue", qos)
        self._names = [f"{arm}/{j}" for arm, names in zip(arm_names, joint_names, strict=True) for j in names]
        self.published = 0

    def publish(self, record: Any) -> None:
        String, JointState, WrenchStamped = self._types
        msg = String()
        device_status = getattr(self.device, "status", None)
        if device_status is not None and not hasattr(device_status, "rendering"):  # another backend's "status"
            device_status = None
        msg.data = json.dumps(status_data(record, device_status))
        self._status.publish(msg)

        js = JointState()
        stamp = record.joints_a.header_stamp
        self.ros.header(js.header, "", stamp if stamp is not None and stamp > 0 else None)
        js.name = self._names
        js.position = np.concatenate((record.joints_a.position, record.joints_b.position)).tolist()
        js.velocity = np.concatenate((record.qdot_a, record.qdot_b)).tolist()
        self._commands.publish(js)

        cue = WrenchStamped()
        self.ros.header(cue.header, self.master_frame)
        w = cue.wrench
        w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z = (float(v) for v in record.wrench)
        self._cue.publish(cue)
        self.published += 1


def status_data(record: Any, device_status: Any = None) -> dict[str, Any]:
    """The JSON object ``/hsc/status`` carries for the :class:`hsc.loop.TickRecord` ``record``
    (module docstring; JSON-able: numbers, strings, booleans, lists, None); ``device_status`` the
    device's force status at the tick (hsc.devices.forcedimension.DeviceStatus), or None."""
    command = record.command
    cost = command.cost
    status = int(command.status)
    return {
        "t": round(float(record.t), 6), "tick": int(record.tick), "mode": command.mode.value,
        "H": None if cost is None else _finite_or_none(cost.value),
        "d_min": None if cost is None else _finite_or_none(cost.margins.get("collision_ab", math.nan)),
        "status": status, "flags": [f.name for f in _FLAGS if status & f.value],
        "device_lost": bool(record.device_lost), "clutch": bool(record.device.clutch),
        "gripper": bool(record.device.gripper), "u_m": _round(record.u_m), "wrench": _round(record.wrench),
        "qdot_a": _round(record.qdot_a), "qdot_b": _round(record.qdot_b),
        # what hsc reads and computes, for checking a cell against its pendant (docs/bringup.md)
        "q_a": _round(record.joints_a.position), "q_b": _round(record.joints_b.position),
        "tcp_a": None if command.T_world_tool_a is None else _round(command.T_world_tool_a[:3, 3]),
        "tcp_a_rotvec": None if command.T_world_tool_a is None else _round(so3_log(command.T_world_tool_a[:3, :3])),
        "compute_time": round(float(record.compute_time), 6),
        "blocks": block_entries(command.blocks),
        # whether the device renders the cue: forces on, brake off, and why not (None: a device without it)
        "device_forces": None if device_status is None else {
            "rendering": bool(device_status.rendering), "forces_on": bool(device_status.forces_on),
            "brake_on": bool(device_status.brake_on), "force_off_cause": int(device_status.force_off_cause)},
    }


def block_entries(blocks: tuple[JointBlock, ...]) -> list[dict[str, Any]]:
    """``/hsc/status``'s ``blocks``: one object per joint of arm A at a limit (module docstring)."""
    return [{"joint": int(b.joint), "name": str(b.name), "limit": str(b.limit), "directions": list(b.directions),
             "autonomy_yielded": bool(b.autonomy_yielded), "text": b.describe()} for b in blocks]


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return round(value, 9) if math.isfinite(value) else None
