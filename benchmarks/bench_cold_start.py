"""Benchmark: the cold start of a fresh install, i.e. the first SharedController.step in a new process,
with an empty kernel cache (what the first run compiles) and after ``hsc compile`` filled it (what
every later process pays). Each case runs in fresh interpreters with a private NUMBA_CACHE_DIR.
Prints p50/p99 over the runs.

    python benchmarks/bench_cold_start.py [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

FIRST_STEP = """
import time
t0 = time.perf_counter()
import numpy as np, hsc
system = hsc.paper_system()
controller = hsc.SharedController(system, hsc.Condition.parse("SHR"))
q_a, q_b = system.configuration("home")
objects = system.layout.objects
controller.step(hsc.Observation(q_a, q_b, objects["cube"].position, objects["parallelepiped"].position), np.zeros(6))
print(time.perf_counter() - t0)
"""


def first_step(cache: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", FIRST_STEP], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    cold = []
    for _ in range(max(1, args.runs // 2)):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(first_step(cache))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hsc.cli", "compile"], env=env, capture_output=True, check=True)
        compile_time = time.perf_counter() - t0
        warm = [first_step(cache) for _ in range(args.runs)]
    for label, values in (("first step, empty cache", cold), ("first step after hsc compile", warm)):
        v = np.array(values)
        print(f"{label:30s} p50 {np.percentile(v, 50):6.2f} s   p99 {np.percentile(v, 99):6.2f} s   ({v.size} runs)")
    print(f"{'hsc compile (once)':30s} {compile_time:6.1f} s")
    print(f"  machine: {platform.machine()}, Python {platform.python_version()}, {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
