"""The simulated participant of the user study (paper sec. IV-A; docs/human-model.md), one job per module:

- :mod:`~hsc.operator.subject`: the person, a :class:`SubjectProfile` drawn from the documented ranges;
- :mod:`~hsc.operator.population`: how skilled it is with the 6-DoF handle (expert, novice, learning);
- :mod:`~hsc.operator.hand`: the hand/arm impedance on the handle (its compiled kernel,
  :mod:`~hsc.operator._hand_kernel`, runs it with the device at the master rate);
- :mod:`~hsc.operator.task`: the grasp's phases and the gripper twist wanted in each;
- :mod:`~hsc.operator.interface`: the handle twist through the map the controller publishes (eqs 8, 11, 13);
- :mod:`~hsc.operator.clutch`: clutching near the edge of the handle workspace;
- :mod:`~hsc.operator.simulated_operator`: :class:`SimulatedOperator`, which composes them per tick.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hsc.operator.clutch import FORCE_FADE_IN, Clutch
    from hsc.operator.hand import Hand, HandDrive
    from hsc.operator.interface import InterfaceInversion, handle_twist
    from hsc.operator.population import EXPERT, NOVICE, POPULATIONS, Skill
    from hsc.operator.simulated_operator import SimulatedOperator
    from hsc.operator.subject import RANGES, ParameterRange, SubjectProfile, sample_subject
    from hsc.operator.task import GraspTask, Percept, Phase

# the public names and their modules; imported on first use, so that the light modules (the CLI
# needs only hsc.operator.population's names) do not load the hand kernel and the controller
_MODULE_OF = {
    "FORCE_FADE_IN": "clutch", "Clutch": "clutch", "Hand": "hand", "HandDrive": "hand",
    "InterfaceInversion": "interface", "handle_twist": "interface", "EXPERT": "population", "NOVICE": "population",
    "POPULATIONS": "population", "Skill": "population", "SimulatedOperator": "simulated_operator",
    "RANGES": "subject", "ParameterRange": "subject", "SubjectProfile": "subject", "sample_subject": "subject",
    "GraspTask": "task", "Percept": "task", "Phase": "task",
}

__all__ = ["EXPERT", "FORCE_FADE_IN", "NOVICE", "POPULATIONS", "RANGES", "Clutch", "GraspTask", "Hand", "HandDrive",
           "InterfaceInversion", "ParameterRange", "Percept", "Phase", "SimulatedOperator", "Skill", "SubjectProfile",
           "handle_twist", "sample_subject"]


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'hsc.operator' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"hsc.operator.{module}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value
