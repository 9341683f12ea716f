"""Benchmark: one full ``cost.value_and_grad(q_a, q_b)`` of the paper scene, both arms'
kinematics included. Prints p50/p99 over many calls at random configurations near the scene's
named configurations (so the collision term is active).

    python benchmarks/bench_cost.py [--calls 20000] [--vendor]

``--vendor``: the same with arm A a UR5 and arm B a Panda from the example-robot-data package
(spheres fitted to their collision meshes), standing where the paper's arms stand.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import hsc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--vendor", action="store_true", help="UR5 (A) and Panda (B) instead of the Vipers")
    args = parser.parse_args()
    system = hsc.paper_system()
    scene = "paper scene"
    if args.vendor:
        import sys
        from pathlib import Path

        root = next(Path(p) / "cmeel.prefix/share/example-robot-data/robots" for p in sys.path
                    if (Path(p) / "cmeel.prefix/share/example-robot-data/robots").is_dir())
        layout = system.layout
        arm_a = hsc.Arm.from_urdf(root / "ur_description/urdf/ur5_robot.urdf", tool_frame="tool0",
                                  base_pose=layout.arm_a.T_world_base, name="A")
        arm_b = hsc.Arm.from_urdf(root / "panda_description/urdf/panda.urdf", tool_frame="panda_hand_tcp",
                                  base_pose=layout.arm_b.T_world_base, name="B")
        system = hsc.DualArmSystem(arm_a, arm_b, system.environment, system.params)
        scene = "UR5 + Panda"
    rng = np.random.default_rng(0)
    states = []
    if args.vendor:  # random configurations in the middle half of the ranges
        for _ in range(256):
            states.append((system.arm_a.random_configuration(rng, 0.25), system.arm_b.random_configuration(rng, 0.25)))
    else:
        names = list(system.layout.configurations)
        for k in range(256):
            qa, qb = system.configuration(names[k % len(names)])
            states.append((qa + rng.normal(0, 0.05, 6), qb + rng.normal(0, 0.05, 6)))
    for qa, qb in states:  # warm-up (compiles the kernels on a first run)
        system.cost.value_and_grad(qa, qb)
    times = np.empty(args.calls)
    for i in range(args.calls):
        qa, qb = states[i % len(states)]
        t0 = time.perf_counter()
        system.cost.value_and_grad(qa, qb)
        times[i] = time.perf_counter() - t0
    us = times * 1e6
    spheres = len(system.arm_a.sphere_radii), len(system.arm_b.sphere_radii)
    print(f"value_and_grad, {scene} ({spheres[0]} x {spheres[1]} sphere pairs, "
          f"{len(system.cost.term_list)} terms), {args.calls} calls")
    print(f"  p50 {np.percentile(us, 50):7.1f} us   p99 {np.percentile(us, 99):7.1f} us   "
          f"max {us.max():7.1f} us")
    print(f"  machine: {platform.machine()}, {platform.processor() or 'unknown cpu'}, "
          f"Python {platform.python_version()}, numpy {np.__version__}")


if __name__ == "__main__":
    main()
