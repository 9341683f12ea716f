"""Benchmark: one full ``SharedController.step`` (both arms' kinematics, H and its gradients,
both arms' laws, the haptic cue) on the paper scene, condition SHR, in each mode of arm A, and in
condition S with A's wrist at its upper limit, where the law yields to it (hsc.control.joint_limit_yield;
the share of ticks it re-solved is printed). Prints p50/p99.

    python benchmarks/bench_step.py [--calls 10000]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import hsc


def _time(controller: hsc.SharedController, observations: list, master: np.ndarray, calls: int, label: str,
          reset: bool = False) -> np.ndarray:
    """Time ``calls`` steps over the observations and master twists (after a warm-up); print p50/p99 [us]."""
    for k in range(64):  # warm-up (kernel compilation on a first run)
        controller.step(observations[k], master[k])
    times = np.empty(calls)
    yielded = 0
    for i in range(calls):
        if reset:  # each tick from rest, so the rate limiter does not carry the arm away from the state
            controller.reset()
        t0 = time.perf_counter()
        command = controller.step(observations[i % 64], master[i % 64])
        times[i] = time.perf_counter() - t0
        yielded += bool(command.status & hsc.ControlStatus.A_AUTONOMY_YIELDED)
    us = times * 1e6
    share = f"   yielded in {100 * yielded / calls:.0f} % of the ticks" if yielded else ""
    print(f"step, {label:15s} p50 {np.percentile(us, 50):7.1f} us   p99 {np.percentile(us, 99):7.1f} us{share}")
    return us


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--calls", type=int, default=10000)
    args = parser.parse_args()
    system = hsc.paper_system()
    objects = system.layout.objects
    rng = np.random.default_rng(0)
    cases = {  # (configuration, condition, cube position)
        "near (SHR)": ("pregrasp", "SHR", objects["cube"].position),
        "far (SHR)": ("home", "SHR", objects["cube"].position),
        "teleop (THR)": ("home", "THR", objects["cube"].position),
    }
    all_times = []
    for label, (config, condition, cube) in cases.items():
        controller = hsc.SharedController(system, hsc.Condition.parse(condition))
        q_a, q_b = system.configuration(config)
        observations = [hsc.Observation(q_a + rng.normal(0, 0.01, 6), q_b + rng.normal(0, 0.01, 6), cube,
                                        objects["parallelepiped"].position) for _ in range(64)]
        master = rng.normal(0, 0.02, (64, 6))
        all_times.append(_time(controller, observations, master, args.calls, label))
    # the wrist (joint 5) 2 cm from its upper limit in the near phase, the cube 0.15 rad off the approach
    # axis (SR, subject 0 at t = 6.5 s before the yield existed); the operator descends along v_z
    q_a = np.array([-0.3346, -0.2158, 1.5811, 0.0798, system.arm_a.q_max[4] - 0.02, -0.2836])
    q_b = np.array([-1.0105, -1.619, 2.8076, 0.6579, 1.8141, -0.8056])
    T = system.arm_a.tool_pose(q_a)
    cube = T[:3, 3] + 0.12 * (T[:3, :3] @ np.array([np.sin(0.15), 0.0, np.cos(0.15)]))
    controller = hsc.SharedController(system, hsc.Condition.parse("S"))
    wiggle = np.array([1, 1, 1, 1, 0, 1]) * 0.002  # the wrist stays where it is
    observations = [hsc.Observation(q_a + wiggle * rng.normal(0, 1, 6), q_b, cube, objects["parallelepiped"].position)
                    for _ in range(64)]
    master = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0]) + rng.normal(0, 0.005, (64, 6))
    all_times.append(_time(controller, observations, master, args.calls, "wrist limit (S)", reset=True))
    us = np.concatenate(all_times)
    print(f"step, all modes     p50 {np.percentile(us, 50):7.1f} us   p99 {np.percentile(us, 99):7.1f} us")
    print(f"  machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}")


if __name__ == "__main__":
    main()
