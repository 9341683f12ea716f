"""Report: the commands with the analytic curvature of H against those with the difference steps it replaced.

Until issue 30 the stiffness bound (hsc.control.stiffness) and the far phase's descent step took the
curvature of H along their directions from one-sided differences of grad_qA H (step 1e-5 rad / |g|);
now it comes from the analytic Hessian-vector products (ConstraintCost.hessian_a_times). This script
runs trials of the study's population with today's controller and steps, beside it on every tick's
observation and master twist, a shadow controller that takes the curvature by those difference
steps (the former computation, rebuilt from ConstraintCost.grad_a_at_many), each with its own state
(phase, rate limiters). It prints, over all ticks, the largest differences of the commands (joint
velocities of both arms, the cue) in absolute terms and relative to the command's size, p50/p99.

    python benchmarks/report_analytic_curvature.py [--subjects 15] [--population paper] [--conditions SHR,...]
                                                   [--workers 2]

Closed-loop trials cannot be compared tick by tick after the first difference (a trial is chaotic:
any change, however small, moves a later grasp); on the same inputs they can. In TR and T (teleoperation
without cues) neither the stiffness bound nor the far descent runs: their commands are the same by
construction, and the default leaves them out.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

import hsc
import hsc.trial as trial_module
from hsc.conditions import ALL_CONDITIONS
from hsc.control.controller import SharedController

STEP = 1e-5  # [rad] the former difference step's joint-space length


class DifferenceStepController(SharedController):
    """The controller with the former curvature: one-sided differences of grad_qA H along each direction."""

    def _curvatures(self, kin_a: Any, kin_b: Any, H: float, descent: Any, channel: Any) -> np.ndarray:
        columns = []
        if descent is not None:
            columns.append(descent[0][:, None])
        if channel is not None and channel.used:
            columns.append(channel.G[:, channel.used])
        if not columns:
            return np.empty((kin_a.q.shape[0], 0))
        V = np.concatenate(columns, axis=1)
        h = STEP / np.linalg.norm(V, axis=0)
        grads = self.system.cost.grad_a_at_many(kin_a.q[None, :] + (h * V).T, kin_b)
        grad0 = self.system.cost.evaluate(kin_a, kin_b).grad_a
        return ((grads - grad0) / h[:, None]).T


def run(condition: str, subject: int, population: str) -> dict[str, np.ndarray]:
    """One trial with today's controller; the shadow's command differences per tick."""
    diffs: dict[str, list[float]] = {"qdot_a": [], "qdot_b": [], "force": [], "qdot_a_rel": [], "force_rel": []}
    original = trial_module.SharedController

    class Shadowed(SharedController):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self._shadow = DifferenceStepController(*args, **kwargs)

        def reset(self) -> None:
            super().reset()
            self._shadow.reset()

        def step(self, observation: Any, master_twist: np.ndarray) -> Any:
            command = super().step(observation, master_twist)
            old = self._shadow.step(observation, master_twist)
            for key, new_v, old_v in (("qdot_a", command.qdot_a, old.qdot_a), ("qdot_b", command.qdot_b, old.qdot_b),
                                      ("force", command.master_force, old.master_force)):
                gap = float(np.abs(new_v - old_v).max())
                diffs[key].append(gap)
                if key in ("qdot_a", "force"):
                    diffs[key + "_rel"].append(gap / max(float(np.abs(old_v).max()), 1e-9))
            return command

    trial_module.SharedController = Shadowed
    try:
        trial_module.run_trial(condition, subject=subject, population=population)
    finally:
        trial_module.SharedController = original
    return {k: np.array(v) for k, v in diffs.items()}


def _run_job(job: tuple[str, int, str]) -> dict[str, np.ndarray]:
    return run(*job)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--subjects", type=int, default=15)
    parser.add_argument("--population", default="paper")
    parser.add_argument("--conditions", default=",".join(c.name for c in ALL_CONDITIONS if c.name not in ("TR", "T")))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--only", default=None, metavar="COND:SUBJECT,...",
                        help="just these trials, e.g. SHR:4,S:2 (instead of --conditions x --subjects)")
    args = parser.parse_args()
    start = time.perf_counter()
    every: dict[str, list[np.ndarray]] = {}
    jobs = [(c, s, args.population) for c in args.conditions.split(",") for s in range(args.subjects)]
    if args.only:
        jobs = [(c, int(s), args.population) for c, s in (item.split(":") for item in args.only.split(","))]
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        for job, result in zip(jobs, pool.map(_run_job, jobs), strict=True):
            for key, values in result.items():
                every.setdefault(key, []).append(values)
            print(f"  {job[0]:4s} subject {job[1]:2d}: {len(result['qdot_a'])} ticks, largest qdot_a difference "
                  f"{result['qdot_a'].max():.2e} rad/s, cue {result['force'].max():.2e}", flush=True)
    print(f"{len(jobs)} trials ({args.population}), "
          f"{sum(len(v) for v in every['qdot_a'])} ticks, {time.perf_counter() - start:.0f} s")
    units = {"qdot_a": "rad/s", "qdot_b": "rad/s", "force": "N or N m", "qdot_a_rel": "of |qdot_a|",
             "force_rel": "of |f|"}
    for key, parts in every.items():
        v = np.concatenate(parts)
        print(f"  {key:10s} p50 {np.percentile(v, 50):.2e}  p99 {np.percentile(v, 99):.2e}  max {v.max():.2e} "
              f"[{units[key]}]")
    print(f"  machine: hsc {hsc.__version__}")


if __name__ == "__main__":
    main()
