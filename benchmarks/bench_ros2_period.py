"""Benchmark: hsc run's command period seen from outside its process, quiet or under load.

``hsc sim-robot``, ``hsc sim-device`` and ``hsc run --robot ros2 --device ros2`` run as child
processes (loopback, a private domain); this process only listens on arm A's command topic and
``/hsc/status``. Prints p50/p99/max of the period between arm A's commands, from the DDS source
timestamps (the send times in hsc run's process) and from the arrival times here, and how many
status ticks had the law yielding to a joint limit (docs/control.md, "Yielding to the joint limits").

    python benchmarks/bench_ros2_period.py [--condition S] [--seconds 15] [--load] [--params SET|FILE]

``--load`` runs two simulated trials beside it (both cores busy) while it measures.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from ros2_support import children, new_domain_id, ros_env  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--condition", default="S")
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--load", action="store_true", help="two simulated trials beside the measurement")
    parser.add_argument("--params", default=None, help="parameter set or file for hsc run")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    domain = new_domain_id()
    env = ros_env(domain, tmp)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        os.environ[key] = env[key]
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray, String

    from hsc.ros2.node import RosNode

    sent: list[float] = []  # [s] source timestamps (system clock of hsc run's process)
    arrived: list[float] = []  # [s] monotonic, here
    yielded: list[bool] = []
    node = RosNode("period_listener", domain_id=domain)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    def on_command(msg: Float64MultiArray, info: dict) -> None:
        sent.append(info["source_timestamp"] * 1e-9)
        arrived.append(time.monotonic())

    node.node.create_subscription(Float64MultiArray, "/arm_a/forward_velocity_controller/commands", on_command, qos)
    node.node.create_subscription(String, "/hsc/status", lambda m: yielded.append("A_AUTONOMY_YIELDED" in m.data), qos)
    extra = ["--params", args.params] if args.params else []
    duration = str(args.seconds + 30.0)
    hsc_bin = str(Path(sys.executable).with_name("hsc"))
    loaders: list[subprocess.Popen] = []
    try:
        with children(env) as start:
            start("sim-robot", "sim-robot", "--duration", duration)
            start("sim-device", "sim-device", "--condition", args.condition, "--duration", duration)
            start("hsc run", "run", "--robot", "ros2", "--device", "ros2", "--command-out", "velocity",
                  "--condition", args.condition,
                  "--duration", duration, *extra)
            t0 = time.monotonic()
            while len(sent) < 50 and time.monotonic() - t0 < 30.0:
                time.sleep(0.1)
            if len(sent) < 50:
                print("bench_ros2_period: hsc run sent no commands within 30 s", file=sys.stderr)
                return 1
            if args.load:
                loaders = [subprocess.Popen([hsc_bin, "trial", "--condition", "SHR", "--subject", str(i), "--out",
                                             str(tmp / f"load{i}")], stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL) for i in range(2)]
            n0, y0 = len(sent), len(yielded)
            time.sleep(args.seconds)
            n1, y1 = len(sent), len(yielded)
    finally:
        for p in loaders:
            p.kill()
        node.shutdown()
    from_sent = np.diff(np.array(sent[n0:n1])) * 1e3
    from_arrival = np.diff(np.array(arrived[n0:n1])) * 1e3
    label = f"{args.condition}, {'under load' if args.load else 'quiet'}, params {args.params or 'study'}"
    print(f"{label}: {n1 - n0} commands in {args.seconds:g} s, yielding in {sum(yielded[y0:y1])} of "
          f"{y1 - y0} status ticks")
    for name, v in (("period, send stamps", from_sent), ("period, arrival here", from_arrival)):
        print(f"  {name:21s} p50 {np.percentile(v, 50):6.2f} ms   p99 {np.percentile(v, 99):6.2f} ms   "
              f"max {v.max():6.1f} ms")
    print(f"  machine: {platform.machine()}, Python {platform.python_version()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
