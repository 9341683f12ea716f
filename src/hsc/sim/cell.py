"""A simulated cell behind the hardware seams: the MuJoCo plant's two arms and objects, and the
eq-2 master, optionally held by the simulated participant.

:class:`SimulatedCell` builds the backends (:mod:`hsc.devices.sim_robot`,
:mod:`hsc.devices.sim_master`) on one plant, hands them to :class:`hsc.loop.ClosedLoop`, and
advances the world by one control period after each tick (:meth:`SimulatedCell.advance`)::

    participant perceives the scene of t_k (TCP from the tick's kinematics, cube, finger gap)
    master: participant plans with the tick's Command, then master_ticks device steps with the
      hand and the wrench/locks the loop wrote                                    eq 2
    plant: one control period with the velocity and gripper commands the loop wrote

In a trial the clock is the plant's simulated time; in a real-time run (``hsc run --robot sim``)
it is the monotonic clock, and the plant advances one period per tick.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DeviceProfile
from hsc.devices.sim_master import SimulatedMaster
from hsc.devices.sim_robot import PlantArm, PlantHub, PlantObjects
from hsc.sim.config import SimRates
from hsc.sim.plant import Plant, PlantState
from hsc.system import DualArmSystem

if TYPE_CHECKING:
    from hsc.operator.simulated_operator import SimulatedOperator

__all__ = ["SimulatedCell"]


class SimulatedCell:
    """``SimulatedCell(system, rates, profile, participant=None, realtime=False)``.

    ``participant``: a :class:`hsc.operator.simulated_operator.SimulatedOperator` (reset on the device here) or None.
    ``realtime``: stamp samples with ``time.monotonic()`` instead of simulated time.
    Attributes: ``plant``, ``robot_a``, ``robot_b``, ``objects``, ``device`` (the
    :class:`SimulatedMaster`), ``master`` (its :class:`MasterDevice`), ``state`` (latest PlantState).
    """

    def __init__(self, system: DualArmSystem, rates: SimRates | None = None, profile: DeviceProfile | None = None,
                 participant: SimulatedOperator | None = None, *, realtime: bool = False,
                 plant: Plant | None = None) -> None:
        self.system = system
        self.rates = rates or SimRates()
        self.plant = plant or Plant(system, self.rates)
        q_a0, q_b0 = system.configuration("home")
        state = self.plant.reset(q_a0, q_b0)
        self.clock: Callable[[], float] = time.monotonic if realtime else (lambda: self.plant.time)
        self.hub = PlantHub(self.plant, state, self.clock)
        self.robot_a = PlantArm(self.hub, "a")
        self.robot_b = PlantArm(self.hub, "b")
        layout = self.plant.system.layout
        self.objects = PlantObjects(self.hub, layout.grasp_object, layout.target_object) if layout is not None \
            else PlantObjects(self.hub)
        self.master = MasterDevice(profile or system.params.device_profile())
        self.device = SimulatedMaster(self.master, self.clock, participant)
        self.participant: SimulatedOperator | None = participant
        if participant is not None:
            participant.reset(self.master)
        self._master_ticks = self.rates.master_ticks
        self.dt_master = self.rates.control_dt / self._master_ticks

    @property
    def state(self) -> PlantState:
        return self.hub.state

    @property
    def time(self) -> float:
        """[s] simulated time of the latest state."""
        return self.hub.state.t

    def use_master(self, master: MasterDevice, participant: SimulatedOperator | None = None) -> None:
        """Put another handle (a new device profile) and holder in the cell (``hsc teleop`` rebuilds
        on parameter changes and ghost on/off). A participant starts on a centred handle."""
        self.master = master
        self.device = SimulatedMaster(master, self.clock, participant)
        self.participant = participant
        if participant is not None:
            master.reset()
            participant.reset(master)

    def reset(self) -> PlantState:
        """Arms home, objects at their layout poses, handle centred, commands zero."""
        q_a0, q_b0 = self.system.configuration("home")
        self.hub.reset(self.plant.reset(q_a0, q_b0))
        self.master.reset()
        if self.participant is not None:
            self.participant.reset(self.master)
        self.device.touch()
        return self.hub.state

    def advance(self, record: object) -> np.ndarray:
        """One control period after the loop's tick ``record`` (module docstring). Returns the mean
        wrench the master rendered [N, N m]. Plant failures raise :class:`hsc.errors.HscError`."""
        command = record.command  # type: ignore[attr-defined]
        state = self.hub.state
        op = self.participant
        if op is not None:
            op.perceive(state.t, command.T_world_tool_a, state.T_world_cube, state.gripper_opening)
        mean = self.device.advance(command, state.t, self._master_ticks, self.dt_master)
        self.hub.step()
        self.device.touch()
        return mean
