"""A synthetic trial function: a TEST DOUBLE of :func:`hsc.trial.run_trial`, not a simulation.

It draws a trial's metrics from a seeded statistical model with known factor effects, in a
few microseconds, so the study machinery (design, runner, store, statistics, figures) can be
tested and demonstrated without the simulator. Same call signature, result shape and seed
contract as ``run_trial``: ``seed`` selects the population, the subject's traits come from
(seed, subject), the trial's noise from (seed, subject, condition); deterministic in all three.

Model (seconds, metres, counts; ``s``, ``r``, ``h`` are 1 when shared control, reactive arm B,
haptic cues are on):

    completion_time = 40 + u_subject - 12 s - 3 r + e,     u ~ N(0, 5^2), e ~ N(0, 2^2)
    path_length     = 1.5 + v_subject - 0.3 s - 0.1 r + e, v ~ N(0, 0.2^2), e ~ N(0, 0.08^2)
    collisions      ~ Poisson(0 if r else (0.3 if h else 0.8))
    success         ~ Bernoulli(0.92)  (a failed trial has no completion time)

Haptics has no effect on completion time or path length (a null effect for the tests).
Setting the environment variable ``HSC_SYNTHETIC_DELAY`` to a number of seconds makes every
call sleep that long (to test interruption of a running study).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hsc.conditions import ALL_CONDITIONS, Condition

EFFECTS: dict[str, dict[str, float]] = {
    "completion_time": {"base": 40.0, "shared_control": -12.0, "reactive_b": -3.0, "haptics": 0.0,
                        "subject_sd": 5.0, "noise_sd": 2.0},
    "path_length": {"base": 1.5, "shared_control": -0.3, "reactive_b": -0.1, "haptics": 0.0,
                    "subject_sd": 0.2, "noise_sd": 0.08},
}
"""The model's true effects (added when the factor is on) and standard deviations."""

SUCCESS_RATE = 0.92
COLLISION_RATE = {"still_no_haptics": 0.8, "still_haptics": 0.3, "reactive": 0.0}


@dataclass(frozen=True)
class SyntheticTrialResult:
    metrics: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)


def _subject_traits(subject: int, seed: int) -> np.ndarray:
    return np.random.default_rng([int(seed), int(subject)]).standard_normal(2)


def synthetic_trial(condition: str | Condition, subject: int = 0, seed: int = 0, *, system: Any = None,
                    params: Any = None, rates: Any = None, timeout: float = 120.0,
                    frame_callback: Any = None) -> SyntheticTrialResult:
    """Metrics and a short time series of one fake trial (see the module docstring)."""
    del system, params, rates, frame_callback  # the model ignores them
    start = time.perf_counter()
    delay = float(os.environ.get("HSC_SYNTHETIC_DELAY", "0") or 0.0)
    if delay > 0:
        time.sleep(delay)
    cond = condition if isinstance(condition, Condition) else Condition.parse(condition)
    s, h, r = float(cond.shared_control), float(cond.haptics), float(cond.reactive_b)
    traits = _subject_traits(subject, seed)
    rng = np.random.default_rng([int(seed), int(subject), 1 + ALL_CONDITIONS.index(cond)])
    ct, pl = EFFECTS["completion_time"], EFFECTS["path_length"]
    time_needed = (ct["base"] + ct["subject_sd"] * traits[0] + ct["shared_control"] * s + ct["reactive_b"] * r
                   + ct["haptics"] * h + ct["noise_sd"] * rng.standard_normal())
    path = (pl["base"] + pl["subject_sd"] * traits[1] + pl["shared_control"] * s + pl["reactive_b"] * r
            + pl["haptics"] * h + pl["noise_sd"] * rng.standard_normal())
    if r:
        rate = COLLISION_RATE["reactive"]
    else:
        rate = COLLISION_RATE["still_haptics"] if h else COLLISION_RATE["still_no_haptics"]
    collisions = int(rng.poisson(rate))
    success = bool(rng.random() < SUCCESS_RATE)
    time_needed = max(time_needed, 5.0)
    reason = "lifted"
    if time_needed > timeout:
        success, reason = False, "timeout"
    elif not success:
        reason = "dropped"
    duration = time_needed if success else min(timeout, time_needed)
    n = max(2, min(2000, int(duration / 0.1)))
    t = np.linspace(0.0, duration, n)
    d_min = 0.05 + 0.3 * np.abs(np.sin(t / max(duration, 1e-9) * math.pi * 2)) + 0.01 * rng.standard_normal(n)
    force = (h * 2.0 / (1.0 + 20.0 * np.clip(d_min, 0.0, None)))[:, None] * rng.uniform(-1, 1, (n, 6))
    speed_b = r * 0.05 * np.exp(-d_min * 10)
    series = {"t": t, "d_min": d_min, "H": 1e-3 / np.clip(d_min, 1e-3, None), "f_m": force, "speed_b": speed_b,
              "mode": np.where(t < duration / 2, "far", "near").astype(str)}
    f_norm = np.linalg.norm(force[:, :3], axis=1)
    metrics: dict[str, Any] = {
        "success": success, "reason": reason, "completion_time": time_needed if success else math.nan,
        "collisions": collisions, "path_length": float(path), "min_distance": float(d_min.min()),
        "peak_force": float(f_norm.max()), "mean_force": float(f_norm.mean()), "mean_speed_b": float(speed_b.mean()),
        "passive_port": True, "passive_with_h": True, "passivity_violation_time": None,
        "condition": cond.name, "subject": int(subject), "seed": int(seed),
        "version": "synthetic", "param_hash": "synthetic", "duration": float(duration),
        "wall_time": time.perf_counter() - start,
    }
    return SyntheticTrialResult(metrics, series)
