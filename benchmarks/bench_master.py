"""Benchmark: one servo tick of the simulated haptic master (``MasterDevice.step``, dt = 1 ms) at
the default profile (Virtuose 6D Desktop), driven like a trial: a smooth human wrench, a control
wrench that sometimes saturates, walls touched now and then, and one phase with locked axes.
Prints p50/p99 of ``step`` and the cost of the 10 ticks of one 10 ms control period.

    python benchmarks/bench_master.py [--steps 20000] [--profile virtuose6d-desktop]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DEFAULT_DEVICE


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--profile", default=DEFAULT_DEVICE)
    args = parser.parse_args()
    device = MasterDevice(args.profile)
    dt = device.profile.dt
    rng = np.random.default_rng(0)
    freq = rng.uniform(0.3, 1.5, 6)  # [Hz]
    amp_h = np.array([3.0, 3.0, 3.0, 0.05, 0.05, 0.05])  # [N, N m] pushes into the walls at times
    amp_m = np.array([12.0, 6.0, 6.0, 1.5, 0.5, 0.5])  # [N, N m] above the caps at times
    for _ in range(2000):  # warm-up (and the kernel's compilation or cache load)
        device.step(np.zeros(6), np.zeros(6))
    device.reset()
    times = np.empty(args.steps)
    for i in range(args.steps):
        t = i * dt
        f_h = amp_h * np.sin(2 * np.pi * freq * t)
        f_m = amp_m * np.sin(2 * np.pi * 0.5 * freq * t + 1.0)
        if i == args.steps // 2:
            device.lock_axes(np.array([False, True, False, True, True, False]))
        t0 = time.perf_counter()
        device.step(f_m, f_h)
        times[i] = time.perf_counter() - t0
    us = times * 1e6
    print(f"MasterDevice.step, profile {device.profile.name}, dt {dt * 1e3:g} ms "
          f"({device.profile.rate_hz:g} Hz), {args.steps} steps (locks on in the second half)")
    print(f"  p50 {np.percentile(us, 50):6.2f} us   p99 {np.percentile(us, 99):6.2f} us   max {us.max():7.1f} us")
    print(f"  10 ticks (one 10 ms control period) at p50: {10 * np.percentile(us, 50):6.1f} us")
    print(f"  machine: {platform.machine()}, {platform.processor() or 'unknown cpu'}, "
          f"Python {platform.python_version()}")


if __name__ == "__main__":
    main()
