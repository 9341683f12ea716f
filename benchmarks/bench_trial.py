"""Benchmark: the whole trial loop (``hsc.run_trial``) at the default rates (``SimRates()``: 100 Hz
control, 1 kHz master, 1 kHz physics), paper scene, virtual subject 0, every condition.

Prints, per condition, the simulated duration, the wall time of the whole ``run_trial`` call and
its real-time factor (simulated time / wall time; set-up included: scene generation, plant,
controller, and the outputs at the end), the real-time factor of the trial loop alone (first to
last control tick), and over all control ticks the p50/p99 wall time of one tick (controller,
operator, 10 master ticks with the hand, 10 physics steps, log), measured between consecutive
calls of the trial's per-tick callback. The first trial is a warm-up (compiled kernels load).

The column ``physics RTF`` is simulated time over the wall time spent inside MuJoCo's own calls
(``mujoco.rollout`` and ``mj_step``, timed around each call): the real-time factor a trial would
have if everything else in the tick cost nothing, i.e. the ceiling the physics at its rate sets
on this machine (the timing wrappers add about a microsecond per control tick).

    python benchmarks/bench_trial.py [--subject 0] [--seed 0] [--repeat 1]
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np

import hsc
from hsc.trial import STUDY_PARAMS, run_trial


class PhysicsClock:
    """Wall time [s] spent inside MuJoCo's stepping calls, accumulated while installed."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._rollout = mujoco.rollout.Rollout.rollout
        self._mj_step = mujoco.mj_step

    def _timed(self, call: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return call(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start
        return timed

    def install(self) -> None:
        mujoco.rollout.Rollout.rollout = self._timed(self._rollout)
        mujoco.mj_step = self._timed(self._mj_step)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--subject", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=1, help="runs of each condition")
    args = parser.parse_args()
    system = hsc.paper_system(STUDY_PARAMS)
    run_trial("T", args.subject, args.seed, system=system, timeout=1.0)  # warm-up
    physics = PhysicsClock()
    physics.install()

    ticks: list[float] = []
    total_sim = total_wall = total_loop = total_physics = 0.0
    print(f"{'cond':>4} {'sim [s]':>8} {'wall [s]':>9} {'RTF':>6} {'loop RTF':>9} {'physics RTF':>12}")
    for condition in hsc.ALL_CONDITIONS:
        for _ in range(args.repeat):
            stamps: list[float] = []

            def stamp(plant: object, t: float, stamps: list[float] = stamps) -> None:
                stamps.append(time.perf_counter())

            physics.seconds = 0.0
            start = time.perf_counter()
            result = run_trial(condition, args.subject, args.seed, system=system, frame_callback=stamp)
            wall = time.perf_counter() - start
            ticks.extend(np.diff(stamps).tolist())
            sim = result.metrics["duration"]
            loop = stamps[-1] - stamps[0]  # covers sim - one control period
            total_sim, total_wall, total_loop = total_sim + sim, total_wall + wall, total_loop + loop
            total_physics += physics.seconds
            loop_rtf = (sim - 0.01) / loop
            print(f"{condition.name:>4} {sim:8.2f} {wall:9.2f} {sim / wall:6.1f} {loop_rtf:9.1f} "
                  f"{sim / physics.seconds:12.1f}")
    tick_us = 1e6 * np.asarray(ticks)
    loop_sim = total_sim - 0.01 * len(hsc.ALL_CONDITIONS) * args.repeat
    print(f"all  {total_sim:8.2f} {total_wall:9.2f} {total_sim / total_wall:6.1f} {loop_sim / total_loop:9.1f} "
          f"{total_sim / total_physics:12.1f}")
    print(f"control tick (10 ms simulated): p50 {np.percentile(tick_us, 50):.0f} us, "
          f"p99 {np.percentile(tick_us, 99):.0f} us over {tick_us.size} ticks")
    print(f"machine: {platform.machine()}, {platform.processor() or 'unknown cpu'}, python {platform.python_version()}")


if __name__ == "__main__":
    main()
