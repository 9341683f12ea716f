"""A TEST DOUBLE of hsc.trial.run_trial for the tuner's tests: metrics are known functions of the
parameters (a bowl with its minimum at collision rho = 1e-3 J m and k_B2 = 0.5, and in shared control an
offset per autonomy level, least at pointing+roll), no simulation."""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

RHO_BEST, K_B2_BEST = 1e-3, 0.5  # completion time's minimum
# [s] added to completion time in shared control by the autonomy level (none at the study's level): the best
# level is pointing+roll, 2 s faster than pointing
AUTONOMY_SECONDS = {"none": 6.0, "pointing": 0.0, "pointing+roll": -2.0, "pointing+approach": 1.0,
                    "pointing+roll+approach": 3.0}
BEST_LEVEL = "pointing+roll"
RHO_SHORTEST = 1e-2  # path length's minimum (the two conflict: a Pareto front between 1e-3 and 1e-2)


@dataclass(frozen=True)
class StandinResult:
    metrics: dict[str, Any]
    series: dict[str, Any] = field(default_factory=dict)


def bowl_trial(condition: Any, subject: int = 0, seed: int = 0, *, system: Any = None, params: Any = None,
               rates: Any = None, timeout: float = 120.0) -> StandinResult:
    del system, rates, seed
    delay = float(os.environ.get("HSC_TUNE_STANDIN_DELAY", "0"))
    if delay:
        time.sleep(delay)
    rho, k_b2 = params.cost.collision.rho, params.control.k_B2
    completion = 10.0 + 4.0 * math.log10(rho / RHO_BEST) ** 2 + 20.0 * (k_b2 - K_B2_BEST) ** 2 + 0.01 * subject
    if str(condition).startswith("S"):  # the level acts near the object under shared control only
        completion += AUTONOMY_SECONDS[params.control.autonomy]
    path = 1.0 + math.log10(rho / RHO_SHORTEST) ** 2
    success = completion < timeout
    return StandinResult({"success": success, "completion_time": completion if success else None,
                          "duration": min(completion, timeout), "collisions": 0, "path_length": path,
                          "peak_force": 2.0 * params.control.k_M, "min_distance": 0.05, "condition": str(condition),
                          "subject": subject})


RATES_SEEN: list[Any] = []  # the rates every call of rates_trial got, in order (executor "serial" only)


def rates_trial(condition: Any, subject: int = 0, seed: int = 0, *, system: Any = None, params: Any = None,
                rates: Any = None, timeout: float = 120.0) -> StandinResult:
    """bowl_trial that records the loop rates it is given (None: the trial's defaults)."""
    RATES_SEEN.append(rates)
    return bowl_trial(condition, subject, seed, system=system, params=params, rates=rates, timeout=timeout)
