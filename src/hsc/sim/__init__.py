"""MuJoCo plant of the paper's simulated slave side (sec. IV-A), built from the same arm models.

- :mod:`hsc.sim.mjcf` turns a :class:`~hsc.layout.SceneLayout` and the URDF files Pinocchio reads
  (imported by MuJoCo's own URDF reader, :mod:`hsc.urdf_model`) into one :class:`mujoco.MjSpec`;
- :mod:`hsc.sim.scene` compiles it, sets the servo gains and indexes the MuJoCo ids;
- :mod:`hsc.sim.plant` is the velocity-controlled plant (:class:`Plant`, :class:`PlantState`);
- :mod:`hsc.sim.contacts` counts ground-truth A-B collision events;
- :mod:`hsc.sim.render` renders offscreen images when an OpenGL backend exists.

    plant = hsc.sim.Plant(hsc.paper_system())
    state = plant.reset(*plant.system.configuration("pregrasp"))
    state = plant.step(qdot_a, qdot_b, gripper_closed=False)   # one 10 ms control period
"""

from __future__ import annotations

from hsc.extras import require

require("sim", "hsc.sim (the MuJoCo plant)")


from hsc.sim.config import ServoGains, SimRates
from hsc.sim.mjcf import CAMERA_NAME, OVERVIEW_CAMERA
from hsc.sim.plant import Plant, PlantState
from hsc.sim.render import render, renderer_available
from hsc.sim.scene import Scene, build_scene

__all__ = ["CAMERA_NAME", "OVERVIEW_CAMERA", "Plant", "PlantState", "Scene", "ServoGains", "SimRates",
           "build_scene", "render", "renderer_available"]
