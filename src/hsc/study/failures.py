"""Why a trial failed, read from its per-tick series (hsc.trial.run_trial's ``series``, or a study's
``trials/*.parquet`` read back with hsc.trial_io.read_series).

:func:`diagnose` measures, over the whole trial:

- per joint of arm A, the time spent within ``NEAR_LIMIT`` of a position limit, and the longest
  *commanded hold*: a stretch in which the joint stays within ``NEAR_LIMIT`` of one limit (gaps
  shorter than ``HOLD_GAP`` bridged) while the operator commands (master twist non-zero, not
  clutched) and the controller caps or cuts that joint's motion toward the limit (status
  A_POSITION_BRAKED or A_COMMAND_BLOCKED);
- A-B collision events and the time of the first;
- the share of ticks with the damped inverse of J_A in use (A_NEAR_SINGULAR);
- the task phases: how often the participant backed off (BACK_OFF entries) and the phase it
  timed out in.

:func:`classify` names one cause per failed trial, in this order: a commanded hold at a joint
limit over ``HOLD_CAUSE`` s ("joint limit"); what stopped the first blocked approach (the first
BACK_OFF), when the participant then backed off at least ``LOOP_CAUSE`` times: an A-B collision
before it ("collision, then a loop of back-offs") or the joints at a limit at that moment ("joint 5
upper limit, then a loop of back-offs"), else "loop of back-offs"; any collision ("collision"); a
singular share over 20 % ("singularity"); else "slow" (the participant was still making progress).
The thresholds are the issue's (5 s) or round numbers; docs/control.md, "Every failed trial", gives
the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsc.control.status import ControlStatus

__all__ = ["HOLD_CAUSE", "NEAR_LIMIT", "TrialDiagnosis", "classify", "diagnose", "longest_commanded_hold"]

NEAR_LIMIT = 0.02  # [rad] a joint this close to a position limit is at it (the braking curve ends 5 mrad inside)
HOLD_GAP = 0.5  # [s] shorter breaks of a hold (a decision's pause, a clutch) do not end it
HOLD_CAUSE = 5.0  # [s] a commanded hold this long is the trial's cause (the target bound)
LOOP_CAUSE = 3  # back-offs from this many on make a loop of task phases
SINGULAR_CAUSE = 0.2  # [-] share of ticks with the damped inverse in use

_HELD = int(ControlStatus.A_POSITION_BRAKED) | int(ControlStatus.A_COMMAND_BLOCKED)
_SINGULAR = int(ControlStatus.A_NEAR_SINGULAR)


@dataclass(frozen=True)
class TrialDiagnosis:
    """What :func:`diagnose` measured (module docstring); times in s, joints 1-based in ``describe``."""

    near_limit_time: dict[int, tuple[float, str]]  # joint -> (time within NEAR_LIMIT of a limit, "upper"/"lower")
    hold: tuple[int, str, float, float]  # longest commanded hold: (joint, limit, start, length); joint -1: none
    collisions: int
    first_collision: float | None
    singular_share: float
    back_offs: int
    final_phase: str
    duration: float
    first_back_off: float | None = None  # [s] the first blocked approach
    at_limit_then: tuple[tuple[int, str], ...] = ()  # (joint, limit) within NEAR_LIMIT at the first back-off

    @property
    def hold_time(self) -> float:
        return self.hold[3]


def _stretches(mask: np.ndarray, t: np.ndarray, gap: float) -> list[tuple[float, float]]:
    """(start, end) [s] of the runs of ``mask``, runs closer than ``gap`` merged."""
    out: list[tuple[float, float]] = []
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return out
    start = prev = float(t[idx[0]])
    for k in idx[1:]:
        tk = float(t[k])
        if tk - prev > gap:
            out.append((start, prev))
            start = tk
        prev = tk
    out.append((start, prev))
    return out


def longest_commanded_hold(t: np.ndarray, q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray,
                           commanding: np.ndarray, held: np.ndarray) -> tuple[int, str, float, float]:
    """(joint, "upper"/"lower", start [s], length [s]) of the longest commanded hold (module docstring),
    (-1, "", 0, 0) when there is none. ``t`` (k,), ``q`` (k, n) [rad], ``commanding`` and ``held`` (k,) bool."""
    best = (-1, "", 0.0, 0.0)
    for j in range(q.shape[1]):
        for limit, near in (("upper", q[:, j] > q_max[j] - NEAR_LIMIT), ("lower", q[:, j] < q_min[j] + NEAR_LIMIT)):
            pressed = near & commanding & held
            for start, end in _stretches(pressed, t, HOLD_GAP):
                # the hold ends where the joint leaves the limit, whatever the operator does
                inside = near[(t >= start) & (t <= end)]
                if inside.all() and end - start > best[3]:
                    best = (j, limit, start, end - start)
    return best


def diagnose(series: dict[str, np.ndarray], q_min: np.ndarray, q_max: np.ndarray) -> TrialDiagnosis:
    """Measure a trial (module docstring) from its series and arm A's joint range (n,) [rad]."""
    t = np.asarray(series["t"], dtype=float)
    q = np.asarray(series["q_a"], dtype=float)
    status = np.asarray(series["status"]).astype(np.int64)
    u_m = np.asarray(series["u_m"], dtype=float)
    clutch = np.asarray(series["clutch"], dtype=bool)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    near_time: dict[int, tuple[float, str]] = {}
    for j in range(q.shape[1]):
        up = int(np.count_nonzero(q[:, j] > q_max[j] - NEAR_LIMIT))
        down = int(np.count_nonzero(q[:, j] < q_min[j] + NEAR_LIMIT))
        if up or down:
            near_time[j] = ((up + down) * dt, "upper" if up >= down else "lower")
    commanding = (np.abs(u_m).max(axis=1) > 1e-6) & ~clutch
    hold = longest_commanded_hold(t, q, q_min, q_max, commanding, (status & _HELD) != 0)
    collisions = np.asarray(series["collisions"]).astype(np.int64)
    hit = np.flatnonzero(collisions > 0)
    phases = [str(p) for p in series["phase"]]
    entries = [k for k in range(1, len(phases)) if phases[k] == "BACK_OFF" and phases[k - 1] != "BACK_OFF"]
    first, at_limit = None, []
    if entries:
        k = entries[0]
        first = float(t[k])
        for j in range(q.shape[1]):
            if q[k, j] > q_max[j] - NEAR_LIMIT:
                at_limit.append((j, "upper"))
            elif q[k, j] < q_min[j] + NEAR_LIMIT:
                at_limit.append((j, "lower"))
    return TrialDiagnosis(near_time, hold, int(collisions[-1]) if collisions.size else 0,
                          float(t[hit[0]]) if hit.size else None,
                          float(np.count_nonzero(status & _SINGULAR)) / max(1, status.size), len(entries),
                          phases[-1] if phases else "", float(t[-1]) if t.size else 0.0, first, tuple(at_limit))


def classify(d: TrialDiagnosis) -> str:
    """The one cause of a failed trial (module docstring)."""
    if d.hold_time > HOLD_CAUSE:
        return "joint limit"
    if d.back_offs >= LOOP_CAUSE:
        if d.first_collision is not None and d.first_back_off is not None and d.first_collision <= d.first_back_off:
            return "collision, then a loop of back-offs"
        if d.at_limit_then:
            limits = " and ".join(f"joint {j + 1} {side}" for j, side in d.at_limit_then)
            return f"{limits} limit, then a loop of back-offs"
        return "loop of back-offs"
    if d.collisions:
        return "collision"
    if d.singular_share > SINGULAR_CAUSE:
        return "singularity"
    return "slow"
