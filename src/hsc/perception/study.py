"""Trial functions of the study runner with camera-in-the-loop vision for arm B.

``hsc study --vision tag`` runs every trial as ``run_trial(..., objects=SimVision("tag").source)``;
the runner imports these functions by name in its worker processes (``hsc.perception.study:tag_trial``),
so each vision is one module-level function with the runner's signature. The camera runs at the
defaults of :class:`hsc.devices.sim_camera.CameraTiming` (25 Hz, 40 ms latency, 320 x 240 px).

``hsc study --vision V --population P`` (P novice or paper, :mod:`hsc.operator.population`) uses the function
``<V>_trial_<P>`` (e.g. ``tag_trial_novice``), the same trial with that population's participants;
:func:`trial_function` names it. The expert functions are those without a suffix.
"""

from __future__ import annotations

from typing import Any

from hsc.errors import InvalidParameter
from hsc.operator.population import POPULATIONS
from hsc.perception.sim import SimVision

__all__ = ["TRIAL_FUNCTIONS", "blob_trial", "ideal_trial", "tag_a_trial", "tag_trial", "trial_function"]


def _trial(mode: str, condition: Any, perceive_a: bool = False, **kwargs: Any) -> Any:
    from hsc.trial import run_trial

    result = run_trial(condition, objects=SimVision(mode, perceive_a=perceive_a).source, **kwargs)
    result.metrics["vision"] = mode + ("+a" if perceive_a else "")
    return result


def tag_a_trial(condition: Any, **kwargs: Any) -> Any:
    """B on its detected tag, and A's shared control on the cube's tag seen by the scene camera."""
    return _trial("tag", condition, perceive_a=True, **kwargs)


def tag_trial(condition: Any, **kwargs: Any) -> Any:
    """A trial in which B servoes on the AprilTag its camera detects."""
    return _trial("tag", condition, **kwargs)


def blob_trial(condition: Any, **kwargs: Any) -> Any:
    """A trial in which B servoes on the green blob its camera detects."""
    return _trial("blob", condition, **kwargs)


def ideal_trial(condition: Any, **kwargs: Any) -> Any:
    """Ideal vision through the camera source (nothing rendered; its ground-truth statistics kept)."""
    return _trial("ideal", condition, **kwargs)


# the novice and paper populations of each vision (module docstring)
def tag_a_trial_novice(condition: Any, **kwargs: Any) -> Any:
    return _trial("tag", condition, perceive_a=True, population="novice", **kwargs)


def tag_a_trial_paper(condition: Any, **kwargs: Any) -> Any:
    return _trial("tag", condition, perceive_a=True, population="paper", **kwargs)


def tag_trial_novice(condition: Any, **kwargs: Any) -> Any:
    return _trial("tag", condition, population="novice", **kwargs)


def tag_trial_paper(condition: Any, **kwargs: Any) -> Any:
    return _trial("tag", condition, population="paper", **kwargs)


def blob_trial_novice(condition: Any, **kwargs: Any) -> Any:
    return _trial("blob", condition, population="novice", **kwargs)


def blob_trial_paper(condition: Any, **kwargs: Any) -> Any:
    return _trial("blob", condition, population="paper", **kwargs)


def ideal_trial_novice(condition: Any, **kwargs: Any) -> Any:
    return _trial("ideal", condition, population="novice", **kwargs)


def ideal_trial_paper(condition: Any, **kwargs: Any) -> Any:
    return _trial("ideal", condition, population="paper", **kwargs)


TRIAL_FUNCTIONS = {"tag": "hsc.perception.study:tag_trial", "blob": "hsc.perception.study:blob_trial",
                   "ideal": "hsc.perception.study:ideal_trial", "tag+a": "hsc.perception.study:tag_a_trial"}


def trial_function(vision: str, population: str = "expert") -> str:
    """The study's trial function (``module:function``) for ``vision`` and ``population``."""
    if vision not in TRIAL_FUNCTIONS:
        raise InvalidParameter(f"unknown vision {vision!r}; choose from {', '.join(TRIAL_FUNCTIONS)}")
    if population not in POPULATIONS:
        raise InvalidParameter(f"unknown population {population!r}; valid: {', '.join(POPULATIONS)}")
    name = TRIAL_FUNCTIONS[vision]
    return name if population == "expert" else f"{name}_{population}"
