"""What the tuner minimises: objectives over a batch of simulated trials (docs/tuning.md).

Each objective reduces the batch (every subject x condition of one parameter point) to one
number, smaller being better:

=================  ==========================================================================
completion_time    mean task time [s]; a trial that fails counts at its timeout
collisions         mean A-B collision events per trial
cue_roughness      mean over haptic trials of the cue's TV per stroke (hsc.cue_smoothness;
                   1 for a cue monotone within each stroke) plus 10 x its share above 5 Hz
peak_force         mean over haptic trials of the largest cue [N]
path_length        mean path of A's gripper [m]
=================  ==========================================================================

In ``weighted`` mode the score is sum_i w_i v_i / r_i with r_i the objective's value at the
reference point (the base parameters, run first), so weights compare relative changes and the
reference scores sum(w). In ``pareto`` mode the objectives are minimised jointly.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hsc.cue_smoothness import cue_smoothness
from hsc.errors import InvalidParameter

HF_WEIGHT = 10.0  # cue_roughness: a share of 0.1 above 5 Hz counts like one extra reversal per stroke
REFERENCE_FLOOR = 1e-3  # objectives whose reference is below this are scaled by 1 instead


@dataclass(frozen=True)
class TrialRecord:
    """What an objective reads of one finished trial."""

    condition: str
    subject: int
    metrics: Mapping[str, Any]
    timeout: float
    cue: Mapping[str, float] | None  # hsc.cue_smoothness.cue_smoothness of a haptic trial, else None

    @property
    def haptic(self) -> bool:
        return "H" in self.condition


def record_of(condition: str, subject: int, metrics: Mapping[str, Any], series_parquet: bytes | None,
              timeout: float) -> TrialRecord:
    """A :class:`TrialRecord` from a worker's outcome (the series as Parquet bytes)."""
    cue = None
    if "H" in condition and series_parquet is not None:
        import pyarrow.parquet as pq

        table = pq.read_table(io.BytesIO(series_parquet), columns=["t", "f_m_0", "f_m_1", "f_m_2", "clutch"])
        t = np.asarray(table.column("t"), dtype=float)
        f = np.column_stack([np.asarray(table.column(f"f_m_{i}"), dtype=float) for i in range(3)])
        cue = cue_smoothness(t, f, np.asarray(table.column("clutch"), dtype=bool))
    return TrialRecord(condition, int(subject), metrics, float(timeout), cue)


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if values else 0.0


def _completion_time(records: Sequence[TrialRecord]) -> float:
    return _mean([float(r.metrics["completion_time"]) if r.metrics.get("success") and
                  r.metrics.get("completion_time") is not None else r.timeout for r in records])


def _collisions(records: Sequence[TrialRecord]) -> float:
    return _mean([float(r.metrics.get("collisions", 0)) for r in records])


def _cue_roughness(records: Sequence[TrialRecord]) -> float:
    return _mean([r.cue["tv_per_stroke"] + HF_WEIGHT * r.cue["hf_share"] for r in records if r.cue is not None])


def _peak_force(records: Sequence[TrialRecord]) -> float:
    return _mean([float(r.metrics.get("peak_force", 0.0)) for r in records if r.haptic])


def _path_length(records: Sequence[TrialRecord]) -> float:
    return _mean([float(r.metrics.get("path_length", 0.0)) for r in records])


OBJECTIVES: dict[str, Callable[[Sequence[TrialRecord]], float]] = {
    "completion_time": _completion_time,
    "collisions": _collisions,
    "cue_roughness": _cue_roughness,
    "peak_force": _peak_force,
    "path_length": _path_length,
}
DEFAULT_WEIGHTS = {"completion_time": 1.0, "collisions": 1.0, "cue_roughness": 0.5, "peak_force": 0.25,
                   "path_length": 0.25}


def check_weights(weights: Mapping[str, float]) -> dict[str, float]:
    """Known objectives with finite weights >= 0, at least one > 0."""
    unknown = sorted(set(weights) - set(OBJECTIVES))
    if unknown:
        raise InvalidParameter(f"unknown objectives {', '.join(unknown)}; valid: {', '.join(OBJECTIVES)}")
    out = {}
    for name, w in weights.items():
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w) or w < 0:
            raise InvalidParameter(f"the weight of {name} must be a finite number >= 0, got {w!r}")
        out[name] = float(w)
    if not any(w > 0 for w in out.values()):
        raise InvalidParameter("at least one objective needs a weight > 0")
    return out


def evaluate(records: Sequence[TrialRecord], names: Sequence[str]) -> dict[str, float]:
    """{objective: value} of one batch."""
    if not records:
        raise InvalidParameter("no trials to evaluate")
    return {name: OBJECTIVES[name](records) for name in names}


def weighted_score(values: Mapping[str, float], reference: Mapping[str, float], weights: Mapping[str, float]) -> float:
    """sum_i w_i v_i / r_i (module docstring); r_i below REFERENCE_FLOOR scales by 1."""
    total = 0.0
    for name, w in weights.items():
        r = reference[name]
        total += w * values[name] / (r if r > REFERENCE_FLOOR else 1.0)
    return total
