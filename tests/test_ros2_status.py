"""What ``/hsc/status`` says about arm A's joints at a limit (``blocks``), without ROS 2: the JSON
object of :func:`hsc.ros2.status.status_data` for real controller ticks (the message itself on a
real topic: test_ros2_backends.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hsc
from hsc.control.controller import Observation, SharedController
from hsc.control.joint_limit_yield import JointBlock
from hsc.devices.base import DeviceSample, JointSample, ObjectSample
from hsc.loop import TickRecord
from hsc.ros2.status import block_entries, status_data


def limit_record(system: hsc.DualArmSystem, condition: str, q_a: list[float], u_m: list[float]) -> TickRecord:
    """A tick record of one controller step at ``q_a`` with the master twist ``u_m``."""
    controller = SharedController(system, hsc.Condition.parse(condition))
    q_b = system.configuration("home")[1]
    cube = system.layout.objects["cube"].position
    box = system.layout.objects["parallelepiped"].position
    u = np.array(u_m, dtype=float)
    command = controller.step(Observation(np.array(q_a, dtype=float), q_b, cube, box), u)
    return TickRecord(3, 0.03, JointSample(0.03, np.array(q_a, dtype=float)), JointSample(0.03, q_b),
                      DeviceSample(0.03, u), ObjectSample(0.03, cube, box), u, command, command.qdot_a,
                      command.qdot_b, command.master_force, False)


# eq 8 with the wrist (joint 5) just below its upper limit, the operator commanding v_z up
WRIST_AT_LIMIT = ([0.0, -1.315, 2.385, 0.0, 2.09, 0.0], [0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
# shared control (far phase) with the elbow (joint 3) near its upper limit, v_z down
ELBOW_NEAR_LIMIT = ([0.0, -1.361, 3.652, 0.0, 0.891, 0.0], [0.0, 0.0, -0.1, 0.0, 0.0, 0.0])


def test_a_joint_that_blocks_the_command_is_in_the_status(system) -> None:
    record = limit_record(system, "T", *WRIST_AT_LIMIT)
    assert record.command.blocks  # the controller names the wrist
    data = json.loads(json.dumps(status_data(record)))  # what a subscriber parses
    assert data["blocks"] == [{"joint": 4, "name": "joint5", "limit": "upper", "directions": ["v_z"],
                               "autonomy_yielded": False,
                               "text": "arm A joint 5 (joint5) at its upper limit blocks the commanded v_z"}]


def test_a_joint_the_autonomy_yields_to_is_in_the_status(system) -> None:
    record = limit_record(system, "S", *ELBOW_NEAR_LIMIT)
    data = json.loads(json.dumps(status_data(record)))
    assert data["blocks"] == block_entries(record.command.blocks) and data["blocks"]
    entry = data["blocks"][0]
    assert {k: entry[k] for k in ("joint", "name", "limit", "autonomy_yielded")} == {
        "joint": 2, "name": "joint3", "limit": "upper", "autonomy_yielded": True}
    assert entry["directions"] == [] and entry["text"].endswith("the autonomous part of the law yields to it")
    assert "A_AUTONOMY_YIELDED" in data["flags"]


def test_no_joint_at_a_limit_is_an_empty_list_and_every_field_stays(system) -> None:
    q_a = system.configuration("home")[0]
    record = limit_record(system, "SHR", list(q_a), [0.02, 0.0, 0.0, 0.0, 0.0, 0.0])
    data = json.loads(json.dumps(status_data(record)))
    assert data["blocks"] == []
    assert set(data) == {"t", "tick", "mode", "H", "d_min", "status", "flags", "device_lost", "clutch", "gripper",
                         "u_m", "wrench", "qdot_a", "qdot_b", "q_a", "q_b", "tcp_a", "tcp_a_rotvec", "compute_time",
                         "blocks", "device_forces"}
    assert data["device_forces"] is None  # a device without a force status
    assert data["tick"] == 3 and data["mode"] == record.command.mode.value
    # the joints read and arm A's TCP there, as a pendant shows them
    np.testing.assert_allclose(data["q_a"], q_a, atol=1e-6)
    T = system.arm_a.tool_pose(np.array(q_a))
    np.testing.assert_allclose(data["tcp_a"], T[:3, 3], atol=1e-6)
    from hsc.geometry import so3_exp
    np.testing.assert_allclose(so3_exp(np.array(data["tcp_a_rotvec"])), T[:3, :3], atol=1e-5)
    assert data["H"] == pytest.approx(record.command.cost.value)


def test_block_entries_keep_every_direction_in_order() -> None:
    blocks = (JointBlock(0, "waist", "lower", ("v_x", "w_z"), True), JointBlock(5, "wrist_rotate", "upper", (), True))
    assert block_entries(blocks) == [
        {"joint": 0, "name": "waist", "limit": "lower", "directions": ["v_x", "w_z"], "autonomy_yielded": True,
         "text": "arm A joint 1 (waist) at its lower limit blocks the commanded v_x, w_z"},
        {"joint": 5, "name": "wrist_rotate", "limit": "upper", "directions": [], "autonomy_yielded": True,
         "text": "arm A joint 6 (wrist_rotate) at its upper limit: the autonomous part of the law yields to it"}]
    assert block_entries(()) == []


def test_the_devices_force_status_is_in_the_status(system) -> None:
    """With a Force Dimension device, /hsc/status says whether it renders the cue and why not."""
    from hsc.devices.forcedimension import DeviceStatus

    q_a = system.configuration("home")[0]
    record = limit_record(system, "SHR", list(q_a), [0.0] * 6)
    braked = json.loads(json.dumps(status_data(record, DeviceStatus(True, True, 2))))["device_forces"]
    assert braked == {"rendering": False, "forces_on": True, "brake_on": True, "force_off_cause": 2}
    on = status_data(record, DeviceStatus(True, False, 0))["device_forces"]
    assert on["rendering"] is True and on["force_off_cause"] == 0
