"""A TEST DOUBLE of hsc.trial.run_trial for studies of several autonomy levels: the synthetic trial
(hsc.study.synthetic) with a known completion-time offset per level in the S conditions, and the
level it was given recorded as the metric ``autonomy_seen``. No simulation."""

from __future__ import annotations

import math
from typing import Any

from hsc.conditions import Condition
from hsc.study.synthetic import SyntheticTrialResult, synthetic_trial

LEVEL_SECONDS = {"none": 8.0, "pointing": 0.0, "pointing+roll": -3.0, "pointing+approach": 2.0,
                 "pointing+roll+approach": 5.0}  # [s] added to completion time under shared control


def level_trial(condition: Any, subject: int = 0, seed: int = 0, *, system: Any = None, params: Any = None,
                rates: Any = None, timeout: float = 120.0) -> SyntheticTrialResult:
    result = synthetic_trial(condition, subject, seed, timeout=timeout)
    level = params.control.autonomy
    metrics = dict(result.metrics, autonomy_seen=level)
    if Condition.parse(str(condition)).shared_control and math.isfinite(metrics["completion_time"]):
        metrics["completion_time"] += LEVEL_SECONDS[level]
    return SyntheticTrialResult(metrics, result.series)
