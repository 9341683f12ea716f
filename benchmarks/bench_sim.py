"""Benchmark: one control period of the MuJoCo plant (``Plant.step``: command checks, all physics
substeps with contact sampling, the state snapshot) at the default rates (``SimRates()``: 100 Hz
control, 1 kHz physics unless ``--physics-hz`` says otherwise; below 1 kHz as the coarse physics of
searches, ``SimRates(allow_coarse_physics=True)``), paper scene. The arms follow
smooth joint-velocity commands around the ``pregrasp`` configuration, the fingers close and
open, the objects rest on the belt. Prints p50/p99 of ``step``, the real-time factor (simulated
time / wall time) and how much of a step is MuJoCo's own ``mj_step`` (its engine timer) and how
much the Python around it.

``--step-by-step``: the plant steps physics one by one with Python between the steps
(``Plant(rollout=False)``) instead of one ``mujoco.rollout`` per period. ``--compare``: both
plants, their periods interleaved (one of each in turn, same commands), so a loaded machine
slows both alike.

    python benchmarks/bench_sim.py [--steps 3000] [--physics-hz 1000] [--step-by-step | --compare]
"""

from __future__ import annotations

import argparse
import platform
import time

import mujoco
import numpy as np

import hsc
from hsc.sim import Plant, SimRates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--physics-hz", type=float, default=SimRates().physics_hz)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--step-by-step", action="store_true", help="Plant(rollout=False)")
    mode.add_argument("--compare", action="store_true", help="rollout and step-by-step plants interleaved")
    args = parser.parse_args()
    system = hsc.paper_system()
    rates = SimRates(physics_hz=args.physics_hz, allow_coarse_physics=args.physics_hz < SimRates().physics_hz)
    modes = [True, False] if args.compare else [not args.step_by_step]
    plants = [Plant(system, rates, rollout=rollout) for rollout in modes]
    q_a, q_b = system.configuration("pregrasp")
    timers = []
    for plant in plants:
        plant.reset(q_a, q_b)
        for _ in range(50):  # warm-up
            plant.step(np.zeros(6), np.zeros(6))
        timer = plant.data.timer[mujoco.mjtTimer.mjTIMER_STEP]
        timer.duration, timer.number = 0.0, 0
        timers.append(timer)
    rng = np.random.default_rng(0)
    freq = rng.uniform(0.2, 0.6, (2, 6))  # [Hz]
    amp = rng.uniform(0.05, 0.15, (2, 6))  # [rad/s]
    times = np.empty((len(plants), args.steps))
    wall0 = time.perf_counter()
    for i in range(args.steps):
        t = i * rates.control_dt
        v = amp * np.sin(2 * np.pi * freq * t)
        closed = (i // 200) % 2 == 1
        for k, plant in enumerate(plants):
            t0 = time.perf_counter()
            plant.step(v[0], v[1], closed)
            times[k, i] = time.perf_counter() - t0
    wall = time.perf_counter() - wall0
    print(f"Plant.step, paper scene, control {rates.control_hz:g} Hz, physics {rates.physics_hz:g} Hz "
          f"({rates.substeps} substeps), {args.steps} steps")
    for rollout, timer, seconds in zip(modes, timers, times, strict=True):
        engine = timer.duration / args.steps * 1e6  # [us] of mj_step per control period
        us = seconds * 1e6
        print(f" {'one rollout per period' if rollout else 'step by step'}:")
        print(f"  p50 {np.percentile(us, 50):7.1f} us   p99 {np.percentile(us, 99):7.1f} us   max {us.max():7.1f} us")
        print(f"  mean {us.mean():7.1f} us = mj_step {engine:7.1f} us ({engine / rates.substeps:5.1f} us per physics "
              f"step) + Python {us.mean() - engine:6.1f} us")
        print(f"  real-time factor {rates.control_dt / np.percentile(seconds, 50):5.1f} (at p50)")
    print(f"  real-time factor {len(plants) * args.steps * rates.control_dt / wall:5.1f} (whole loop)")
    print(f"  machine: {platform.machine()}, {platform.processor() or 'unknown cpu'}, "
          f"Python {platform.python_version()}, MuJoCo {mujoco.__version__}")


if __name__ == "__main__":
    main()
