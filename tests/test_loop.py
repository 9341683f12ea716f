"""The one closed loop (hsc.loop): its safety behaviour on the simulated backends.

Each safety rule of the loop has a test: a stale master sample (dead man), stale joint states
(stop and report), an exception inside a tick (stop before it propagates), the clutch, the
warm-up before connecting, and the real-time grid.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import hsc
from hsc.conditions import Condition
from hsc.control.controller import SharedController
from hsc.devices.base import HapticDevice, JointSample, ObjectSource, Robot
from hsc.devices.sim_robot import PlantArm
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.loop import ClosedLoop, LoopConfig, RobotLost, TickLog
from hsc.sim.cell import SimulatedCell
from hsc.sim.config import SimRates
from hsc.trial import STUDY_PARAMS


@pytest.fixture(scope="module")
def study() -> hsc.DualArmSystem:
    return hsc.paper_system(STUDY_PARAMS)


def _cell_and_loop(system: hsc.DualArmSystem, config: LoopConfig, condition: str = "SHR"
                   ) -> tuple[SimulatedCell, ClosedLoop]:
    controller = SharedController(system, Condition.parse(condition))
    cell = SimulatedCell(system)
    loop = ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, cell.objects, config)
    return cell, loop


def _push_handle(cell: SimulatedCell) -> None:
    """Give the handle a velocity so that u_m, and with it arm A's command, are non-zero."""
    cell.master.reset(twist=np.array([0.05, 0.0, 0.02, 0.0, 0.0, 0.0]))


def test_backends_satisfy_the_protocols(study: hsc.DualArmSystem) -> None:
    cell = SimulatedCell(study)
    assert isinstance(cell.robot_a, Robot) and isinstance(cell.robot_b, Robot)
    assert isinstance(cell.device, HapticDevice)
    assert isinstance(cell.objects, ObjectSource)
    assert cell.robot_a.joint_names == study.arm_a.joint_names


def test_stale_device_gives_zero_twist_zero_cue_and_stops_arm_a(study: hsc.DualArmSystem) -> None:
    # shared control: arm A has autonomous terms (eq 13's descent of H), which the dead man must stop too
    cell, loop = _cell_and_loop(study, LoopConfig(device_timeout=0.05, robot_timeout=1.0), "SHR")
    _push_handle(cell)
    fresh = loop.tick(cell.time)
    assert not fresh.device_lost
    assert np.linalg.norm(fresh.u_m) > 0.01 and np.linalg.norm(fresh.qdot_a) > 1e-3
    # the same samples seen 60 ms later: the master's sample is older than 50 ms, the arms' not
    stale = loop.tick(cell.time + 0.06)
    assert stale.device_lost
    np.testing.assert_array_equal(stale.u_m, np.zeros(6))
    np.testing.assert_array_equal(stale.wrench, np.zeros(6))
    assert np.linalg.norm(stale.command.qdot_a) > 1e-6  # the controller alone would still move A
    np.testing.assert_array_equal(cell.hub.qdot["a"], np.zeros(study.arm_a.dof))
    np.testing.assert_array_equal(cell.device.wrench, np.zeros(6))
    # B keeps its autonomous task unless asked to stop
    np.testing.assert_array_equal(cell.hub.qdot["b"], stale.command.qdot_b)
    assert loop.device_losses == 1
    # just inside the timeout the sample still counts
    again = loop.tick(cell.time + 0.049)
    assert not again.device_lost and np.linalg.norm(again.qdot_a) > 1e-3


def test_stale_device_can_also_stop_b(study: hsc.DualArmSystem) -> None:
    cell, loop = _cell_and_loop(study, LoopConfig(robot_timeout=1.0, stop_b_without_device=True))
    loop.tick(cell.time + 0.2)
    np.testing.assert_array_equal(cell.hub.qdot["b"], np.zeros(study.arm_b.dof))


def test_stale_joint_states_stop_both_arms_and_raise(study: hsc.DualArmSystem) -> None:
    cell, loop = _cell_and_loop(study, LoopConfig(device_timeout=1.0, robot_timeout=0.05), "T")
    _push_handle(cell)
    record = loop.tick(cell.time)
    cell.advance(record)
    assert np.linalg.norm(cell.hub.qdot["a"]) > 1e-3
    with pytest.raises(RobotLost, match=r"arm A .*joint states are 60 ms old \(timeout 50 ms\); both arms stopped"):
        loop.tick(cell.time + 0.06)
    np.testing.assert_array_equal(cell.hub.qdot["a"], np.zeros(study.arm_a.dof))
    np.testing.assert_array_equal(cell.hub.qdot["b"], np.zeros(study.arm_b.dof))
    np.testing.assert_array_equal(cell.device.wrench, np.zeros(6))


class _BrokenArm(PlantArm):
    """A plant arm whose readings turn to NaN on request (a faulty driver)."""

    broken = False

    def read(self) -> JointSample:
        sample = super().read()
        if self.broken:
            return JointSample(sample.stamp, np.full_like(sample.position, np.nan))
        return sample


def test_exception_in_a_tick_stops_everything_before_it_propagates(study: hsc.DualArmSystem) -> None:
    controller = SharedController(study, Condition.parse("TH"))
    cell = SimulatedCell(study)
    arm_b = _BrokenArm(cell.hub, "b")
    loop = ClosedLoop(controller, cell.robot_a, arm_b, cell.device, cell.objects, LoopConfig())
    _push_handle(cell)
    for _ in range(20):  # move towards B until the cue is non-zero is not needed: A and B move
        cell.advance(loop.tick(cell.time))
    assert np.linalg.norm(cell.hub.qdot["a"]) > 1e-3 and np.linalg.norm(cell.hub.qdot["b"]) > 1e-6
    cell.device.write_wrench(np.array([1.0, 0, 0, 0, 0, 0]))
    arm_b.broken = True
    with pytest.raises(InvalidConfiguration):
        loop.tick(cell.time)
    np.testing.assert_array_equal(cell.hub.qdot["a"], np.zeros(study.arm_a.dof))
    np.testing.assert_array_equal(cell.hub.qdot["b"], np.zeros(study.arm_b.dof))
    np.testing.assert_array_equal(cell.device.wrench, np.zeros(6))


def test_clutch_zeroes_twist_cue_and_locks(study: hsc.DualArmSystem) -> None:
    from hsc.operator import SimulatedOperator, sample_subject

    system = study
    operator = SimulatedOperator(sample_subject(0, 0), "SHR")
    controller = SharedController(system, Condition.parse("SHR"))
    cell = SimulatedCell(system, participant=operator)
    loop = ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, cell.objects)
    _push_handle(cell)
    operator.clutch.engaged = True
    record = loop.tick(cell.time)
    np.testing.assert_array_equal(record.u_m, np.zeros(6))
    np.testing.assert_array_equal(record.wrench, np.zeros(6))
    assert not record.device_lost
    operator.clutch.engaged = False
    record = loop.tick(cell.time)
    assert np.linalg.norm(record.u_m) > 0.01
    np.testing.assert_array_equal(record.wrench, record.command.master_force)


class _CountingRobot(PlantArm):
    reads = 0

    def read(self) -> JointSample:
        self.reads += 1
        return super().read()


def test_warm_up_touches_no_backend_and_the_first_tick_meets_its_deadline(study: hsc.DualArmSystem) -> None:
    controller = SharedController(study, Condition.parse("SHR"))
    cell = SimulatedCell(study)
    arm_a = _CountingRobot(cell.hub, "a")
    loop = ClosedLoop(controller, arm_a, cell.robot_b, cell.device, cell.objects)
    loop.warm_up()
    assert arm_a.reads == 0 and loop.ticks == 0
    record = loop.tick(cell.time)
    # a kernel compiled on the first tick takes seconds; a warmed tick ~1 ms (bounded loosely, so that a
    # loaded test machine does not fail it while a recompile still would)
    assert record.compute_time < 20 * loop.config.period


def test_realtime_grid_runs_the_configured_rate(study: hsc.DualArmSystem) -> None:
    controller = SharedController(study, Condition.parse("SHR"), control_period=0.02)
    cell = SimulatedCell(study, SimRates(control_hz=50), realtime=True)
    with pytest.raises(InvalidParameter, match="controller runs at 50 Hz but LoopConfig.control_hz is 100 Hz"):
        ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, cell.objects)
    loop = ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, cell.objects, LoopConfig(control_hz=50))
    loop.warm_up()
    report = loop.run_realtime(duration=0.5, after_tick=cell.advance)
    assert report.error is None and report.exit_code == 0
    assert 20 <= report.ticks <= 26  # 0.5 s at 50 Hz
    assert cell.time == pytest.approx(report.ticks * cell.rates.control_dt)


def test_realtime_stop_event_and_lost_robot(study: hsc.DualArmSystem) -> None:
    controller = SharedController(study, Condition.parse("SHR"))
    cell = SimulatedCell(study, realtime=True)
    loop = ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, cell.objects)
    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    report = loop.run_realtime(stop_event=stop, after_tick=cell.advance)
    assert report.reason == "stop requested" and report.exit_code == 0
    # no after_tick: nothing restamps the joint states, which go stale after 50 ms
    start = time.monotonic()
    report = loop.run_realtime(duration=5.0)
    assert isinstance(report.error, RobotLost) and report.exit_code == 1
    assert time.monotonic() - start < 1.0
    np.testing.assert_array_equal(cell.hub.qdot["a"], np.zeros(study.arm_a.dof))


def test_tick_log_columns(study: hsc.DualArmSystem) -> None:
    cell, loop = _cell_and_loop(study, LoopConfig())
    log = TickLog(study.cost.names, {"phase": "str"})
    for _ in range(3):
        record = loop.tick(cell.time)
        cell.advance(record)
        log.add(record, phase="x")
    series = log.arrays()
    assert series["qdot_a_cmd"].shape == (3, study.arm_a.dof) and series["qdot_b_cmd"].shape == (3, study.arm_b.dof)
    np.testing.assert_array_equal(series["qdot_b_cmd"][-1], record.qdot_b)
    assert series["phase"].tolist() == ["x"] * 3
    assert TickLog(study.cost.names).arrays()["u_m"].shape == (0, 6)


@pytest.mark.parametrize("bad", [{"control_hz": 0}, {"device_timeout": float("nan")}, {"robot_timeout": -1},
                                 {"control_hz": True}])
def test_bad_config(bad: dict) -> None:
    with pytest.raises(InvalidParameter, match="LoopConfig"):
        LoopConfig(**bad)


def test_bad_commands_never_reach_a_backend(study: hsc.DualArmSystem) -> None:
    cell = SimulatedCell(study)
    with pytest.raises(InvalidConfiguration, match="arm A"):
        cell.robot_a.write_velocity(np.full(study.arm_a.dof, np.nan))
    with pytest.raises(InvalidConfiguration, match="master wrench"):
        cell.device.write_wrench(np.ones(5))
    cell.device.write_wrench(np.array([1e9, 0, 0, 0, 0, 0]))
    assert cell.device.wrench[0] == cell.device.profile.max_force


def test_layout_objects_are_the_fixed_cell(study: hsc.DualArmSystem) -> None:
    from hsc.devices.fixed_objects import LayoutObjects
    from hsc.errors import LayoutError

    assert study.layout is not None
    objects = LayoutObjects(study.layout)
    sample = objects.read()
    np.testing.assert_array_equal(sample.object_a, study.layout.objects["cube"].position)
    np.testing.assert_array_equal(sample.target_b, study.layout.objects["parallelepiped"].position)
    assert not sample.object_held and objects.sample_age(1e9) == 0.0
    with pytest.raises(LayoutError, match="no object 'mug'"):
        LayoutObjects(study.layout, object_a="mug")
    # the loop runs with them in place of the plant's ground truth
    controller = SharedController(study, Condition.parse("SHR"))
    cell = SimulatedCell(study)
    loop = ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, objects)
    record = loop.tick(cell.time)
    np.testing.assert_array_equal(record.objects.object_a, study.layout.objects["cube"].position)


def test_loop_rate_tank_withholds_a_cue_that_pushes_a_yielding_handle(study: hsc.DualArmSystem) -> None:
    from hsc.tank import EnergyTank, TankParams

    empty = TankParams(initial=0.0, capacity=1.0, threshold=0.0, harvest_damping=False)
    controller = SharedController(study, Condition.parse("TH"))
    cell = SimulatedCell(study)
    q_a, q_b = study.configuration("pregrasp")  # next to B: a cue of a few newtons
    cell.hub.reset(cell.plant.reset(q_a, q_b))
    tank = EnergyTank(empty)
    loop = ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, cell.objects, tank=tank)
    cue = loop.tick(cell.time).command.master_force
    assert np.linalg.norm(cue[:3]) > 0.5
    # the handle moving along the cue: the cue would do positive work on it, an empty tank refuses it
    cell.master.reset(twist=np.concatenate([0.05 * cue[:3] / np.linalg.norm(cue[:3]), np.zeros(3)]))
    cell.device.touch()
    along = loop.tick(cell.time)
    np.testing.assert_allclose(along.wrench, np.zeros(6), atol=1e-12)
    assert np.linalg.norm(along.command.master_force[:3]) > 0.5
    # moving against it: the cue does negative work, is rendered in full and refills the tank
    cell.master.reset(twist=np.concatenate([-0.05 * cue[:3] / np.linalg.norm(cue[:3]), np.zeros(3)]))
    against = loop.tick(cell.time)
    np.testing.assert_allclose(against.wrench, against.command.master_force)
    assert tank.energy > 0.0
    loop.reset()
    assert tank.energy == 0.0
    with pytest.raises(InvalidParameter, match="EnergyTank"):
        ClosedLoop(controller, cell.robot_a, cell.robot_b, cell.device, cell.objects, tank=empty)  # type: ignore[arg-type]
