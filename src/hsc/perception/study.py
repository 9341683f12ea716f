"""Trial functions of the study runner with camera-in-the-loop vision for arm B.

``hsc study --vision tag`` runs every trial as ``run_trial(..., objects=SimVision("tag").source)``;
the runner imports these functions by name in its worker processes (``hsc.perception.study:tag_trial``),
so each vision is one module-level function with the runner's signature. The camera runs at the
defaults of :class:`hsc.devices.sim_camera.CameraTiming` (25 Hz, 40 ms latency, 320 x 240 px).
"""

from __future__ import annotations

from typing import Any

from hsc.perception.sim import SimVision

__all__ = ["TRIAL_FUNCTIONS", "blob_trial", "ideal_trial", "tag_a_trial", "tag_trial"]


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


TRIAL_FUNCTIONS = {"tag": "hsc.perception.study:tag_trial", "blob": "hsc.perception.study:blob_trial",
                   "ideal": "hsc.perception.study:ideal_trial", "tag+a": "hsc.perception.study:tag_a_trial"}
