"""Benchmark: ``hsc run`` over ROS 2 measured from outside its process, against the timing targets.

Four processes on loopback, a private domain: ``hsc sim-robot`` (the plant behind the arm
topics, ``--robot-hz``, default 200 Hz), a step device (this script with ``--device-node``: a
stand-in driver that publishes ``/master/twist`` and ``/master/buttons`` at ``--device-hz`` on a
grid of its own clock, at rest, then a step of 2 cm/s along x or -x for 0.1 s, at rest again,
the rest lasting 0.3 s plus a random number of its periods), ``hsc run --robot ros2 --device
ros2`` (condition THR by default: arm A follows the twist alone, so it is exactly at rest before
each step, and the haptic channel's cost is in every tick), and the listener, which is this
process. The listener takes the DDS source timestamps of the twists and of arm A's commands (the
send times in their processes, on the system clock) and the arrival times of the commands here:

- command period jitter: |period - 1/control_hz| between arm A's consecutive commands, from
  the send stamps (target: p99 <= 1 ms at 100 Hz);
- twist-to-command reaction: from the send stamp of the first twist of a step to the first
  command of arm A that moves (any joint above 1e-3 rad/s) after it, at its send and at its
  arrival here (target: p99 <= 10 ms at 100 Hz, judged at the arrival; a listener that falls
  behind, as at 250 Hz and more on the 2 cores, inflates the arrival, not the send);
- late ticks: periods longer than 1.5 periods (a tick that missed its slot), from outside, and
  the count ``hsc run`` prints itself (target: below 1 % at 250 and 500 Hz).

At 100 Hz the listener also takes ``/hsc/status`` (the tick's own time) and arm A's joint states
(the robot stand-in's own gaps); faster, it takes only the twists and the commands, as its Python
executor (about 0.35 ms a message here) would otherwise fall behind and drop commands.

    python benchmarks/bench_ros2.py [--control-hz 100] [--seconds 20] [--load] [--hsc-args "--tick timer"]

``--load`` runs two simulated trials beside the measurement (both cores busy). Arguments after
``--hsc-args`` go to ``hsc run`` as they are (one string), to compare its options.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import random
import re
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from ros2_support import Child, children, new_domain_id, ros_env  # noqa: E402

STEP_SPEED = 0.02  # [m/s] the twist step along x
STEP_LENGTH = 0.1  # [s]
REST = 0.3  # [s] at least, between steps
MOVING = 1e-3  # [rad/s] a command above this on any joint moves the arm
AT_REST = 1e-4  # [rad/s] every joint below this: the arm was at rest before the step


def device_node(hz: float, seconds: float, seed: int) -> int:
    """The step device (module docstring); runs until ``seconds`` passed or SIGTERM."""
    import signal

    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import Joy

    from hsc.ros2.node import RosNode, qos_command

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    ros = RosNode("bench_step_device")
    twist_pub = ros.node.create_publisher(TwistStamped, "/master/twist", qos_command())
    joy_pub = ros.node.create_publisher(Joy, "/master/buttons", qos_command())
    rng = random.Random(seed)
    period = 1.0 / hz
    rest_ticks = lambda: int(round(REST * hz)) + rng.randrange(0, 8)  # noqa: E731
    step_ticks = int(round(STEP_LENGTH * hz))
    sign, left, moving = 1.0, rest_ticks(), False
    t0 = next_t = time.monotonic()
    try:
        while not stop.is_set() and time.monotonic() - t0 < seconds:
            left -= 1
            if left <= 0:
                moving = not moving
                left = step_ticks if moving else rest_ticks()
                if not moving:
                    sign = -sign
            msg = TwistStamped()
            ros.header(msg.header, "master")
            msg.twist.linear.x = sign * STEP_SPEED if moving else 0.0
            twist_pub.publish(msg)
            joy = Joy()
            ros.header(joy.header, "master")
            joy.buttons = [0, 0]
            joy_pub.publish(joy)
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            elif delay < -5 * period:
                next_t = time.monotonic()
    finally:
        ros.shutdown()
    return 0


def fifo(pid: int, priority: int) -> None:
    """Every thread of process ``pid`` (a child runs its interpreter in a grandchild: those too) at
    SCHED_FIFO ``priority``."""
    pids = [pid]
    with contextlib.suppress(OSError):
        pids += [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    for p in pids:
        for tid in os.listdir(f"/proc/{p}/task"):
            with contextlib.suppress(OSError):
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))


def pct(values: np.ndarray, scale: float = 1e3) -> str:
    if len(values) == 0:
        return "no samples"
    v = np.asarray(values) * scale
    return f"p50 {np.percentile(v, 50):6.2f} ms   p99 {np.percentile(v, 99):6.2f} ms   max {np.max(v):6.1f} ms"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--control-hz", type=float, default=100.0, help="hsc run's rate [Hz] (default 100)")
    parser.add_argument("--device-hz", type=float, default=None,
                        help="the step device's rate [Hz] (default 200, or the control rate above 200 Hz)")
    parser.add_argument("--robot-hz", type=float, default=200.0, help="hsc sim-robot's rate [Hz] (default 200)")
    parser.add_argument("--condition", default="THR", help="a teleoperated condition: T, TH, TR or THR (default)")
    parser.add_argument("--seconds", type=float, default=20.0, help="measured time [s] (default 20)")
    parser.add_argument("--load", action="store_true", help="two simulated trials beside the measurement")
    parser.add_argument("--hsc-args", default="", help="more arguments for hsc run, as one string")
    parser.add_argument("--seed", type=int, default=0, help="the step device's random rests (default 0)")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="hsc run --rt-priority N, the stand-ins at SCHED_FIFO N + 1 (a robot's controller "
                        "or a device's servo is not starved by the loop) and this listener at N - 1 (default 0: "
                        "normal scheduling for all)")
    parser.add_argument("--device-node", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    device_hz = args.device_hz or (200.0 if args.control_hz <= 200.0 else args.control_hz)
    if args.device_node:
        return device_node(device_hz, args.seconds, args.seed)
    if not args.condition.upper().startswith("T"):
        parser.error("--condition must be teleoperated (T...): in shared control arm A moves without a twist")

    tmp = Path(tempfile.mkdtemp(prefix="hsc_bench_ros2_"))
    domain = new_domain_id()
    env = ros_env(domain, tmp)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        os.environ[key] = env[key]
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    from hsc.ros2.node import RosNode

    twists: list[tuple[float, bool]] = []  # (send stamp [s], moving)
    commands: list[tuple[float, float, float]] = []  # (send stamp [s], arrival [s], max |qdot|)
    node = RosNode("bench_listener", domain_id=domain)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    def on_twist(msg: TwistStamped, info: dict) -> None:
        twists.append((info["source_timestamp"] * 1e-9, msg.twist.linear.x != 0.0))

    def on_command(msg: Float64MultiArray, info: dict) -> None:
        arrived = time.time()
        commands.append((info["source_timestamp"] * 1e-9, arrived, float(np.max(np.abs(msg.data)))))

    compute: list[float] = []  # [s] the ticks' own time, from /hsc/status

    def on_status(msg: String) -> None:
        compute.append(json.loads(msg.data)["compute_time"])

    states: list[float] = []  # [s] send stamps of arm A's joint states (the robot stand-in's own timing)

    def on_state(msg: JointState, info: dict) -> None:
        states.append(info["source_timestamp"] * 1e-9)

    node.node.create_subscription(TwistStamped, "/master/twist", on_twist, qos)
    if args.control_hz <= 100.0:  # faster, the listener (rclpy's Python executor) takes only what it judges
        node.node.create_subscription(JointState, "/arm_a/joint_states", on_state, qos)
        node.node.create_subscription(String, "/hsc/status", on_status, qos)
    node.node.create_subscription(Float64MultiArray, "/arm_a/forward_velocity_controller/commands", on_command, qos)
    duration = str(args.seconds + 40.0)
    hsc_bin = str(Path(sys.executable).with_name("hsc"))
    loaders: list[subprocess.Popen] = []
    try:
        with children(env) as start:
            robot = start("sim-robot", "sim-robot", "--control-hz", f"{args.robot_hz:g}", "--duration", duration)
            device = Child("step device", [sys.executable, str(Path(__file__).resolve()), "--device-node",
                                           "--device-hz", f"{device_hz:g}", "--seconds", duration,
                                           "--seed", str(args.seed)], env)
            if args.rt_priority:  # from the start, so that the threads they make inherit it
                for pid in (robot.proc.pid, device.proc.pid):
                    fifo(pid, args.rt_priority + 1)
            # velocity commands: the listener measures them on the forward controller's topic
            run = start("hsc run", "run", "--robot", "ros2", "--device", "ros2", "--command-out", "velocity",
                        "--condition", args.condition,
                        "--control-hz", f"{args.control_hz:g}", "--duration", str(args.seconds + 8.0),
                        "--connect-timeout", "40",
                        *shlex.split(args.hsc_args), *(["--rt-priority", str(args.rt_priority)]
                                                       if args.rt_priority else []))
            try:
                t0 = time.monotonic()
                while len(commands) < 100 and time.monotonic() - t0 < 60.0 and run.alive():
                    time.sleep(0.1)
                if len(commands) < 100:
                    print("bench_ros2: hsc run sent no commands within 40 s\n" + run.output(), file=sys.stderr)
                    return 1
                if args.rt_priority:  # the stand-ins and the listener, every thread they have by now
                    for pid in (robot.proc.pid, device.proc.pid):
                        fifo(pid, args.rt_priority + 1)
                    fifo(os.getpid(), args.rt_priority - 1)
                if args.load:
                    loaders = [subprocess.Popen([hsc_bin, "trial", "--condition", "SHR", "--subject", str(i),
                                                 "--out", str(tmp / f"load{i}")], stdout=subprocess.DEVNULL,
                                                stderr=subprocess.DEVNULL) for i in range(2)]
                    time.sleep(2.0)
                load0 = os.getloadavg()[0]
                n0, k0, c0, s0 = len(commands), len(twists), len(compute), len(states)
                time.sleep(args.seconds)
                n1, k1, c1, s1 = len(commands), len(twists), len(compute), len(states)
                load1 = os.getloadavg()[0]
                run.wait(30.0)
            finally:
                device.kill()
    finally:
        for p in loaders:
            p.kill()
        node.shutdown()
    if any("Traceback" in line for line in run.stderr):
        print(run.output(), file=sys.stderr)
    summary = next((line for line in reversed(run.stdout) if "stopped" in line or "error" in line),
                   " ".join(run.stderr[-1:]))
    period = 1.0 / args.control_hz
    if n1 - n0 < 10:
        print(f"bench_ros2: hsc run sent {n1 - n0} commands in the measured {args.seconds:g} s\n{run.output()}",
              file=sys.stderr)
        return 1
    cmd = np.array(commands[n0:n1])
    sent, arrived, size = cmd[:, 0], cmd[:, 1], cmd[:, 2]
    periods = np.diff(sent)
    jitter = np.abs(periods - period)
    late_outside = int(np.sum(periods > 1.5 * period))
    reaction_sent, reaction_arrived = [], []
    tw = twists[k0:k1]
    j = 0
    for i in range(1, len(tw)):
        if not (tw[i][1] and not tw[i - 1][1]):
            continue
        t_step = tw[i][0]
        while j < len(sent) and sent[j] <= t_step:
            j += 1
        if j == 0 or j == len(sent) or size[j - 1] > AT_REST:
            continue
        k = j
        while k < len(sent) and size[k] <= MOVING and sent[k] - t_step < 0.1:
            k += 1
        if k < len(sent) and size[k] > MOVING:
            reaction_sent.append(sent[k] - t_step)
            reaction_arrived.append(arrived[k] - t_step)
    r_arr = np.array(reaction_arrived)
    hz = f"{args.control_hz:g} Hz"
    loaded = "two simulated trials beside it" if args.load else "nothing of its own beside it"
    if args.rt_priority:
        loaded += (f", SCHED_FIFO {args.rt_priority} (stand-ins {args.rt_priority + 1}, "
                   f"listener {args.rt_priority - 1})")
    print(f"hsc run {args.condition} at {hz} {args.hsc_args}".rstrip()
          + f", {loaded}; load average {load0:.2f} -> {load1:.2f}; device {device_hz:g} Hz, robot {args.robot_hz:g} Hz")
    print(f"  {len(sent)} commands in {args.seconds:g} s, {len(r_arr)} twist steps")
    print(f"  command period                 {pct(periods)}")
    print(f"  command period jitter          {pct(jitter)}")
    print(f"  twist -> command, sent         {pct(np.array(reaction_sent))}")
    print(f"  twist -> command, arrived here {pct(r_arr)}")
    print(f"  the tick's own time (status)   {pct(np.array(compute[c0:c1]))}")
    gaps = np.diff(np.array(states[s0:s1]))
    if len(gaps):
        print(f"  robot stand-in's joint states: largest gap between sends {gaps.max() * 1e3:.1f} ms")
    print(f"  late (period > 1.5 T), outside {late_outside} of {len(periods)} "
          f"({100.0 * late_outside / max(1, len(periods)):.2f} %)")
    print(f"  hsc run: {summary.strip()}")
    if args.control_hz == 100.0 and len(r_arr):
        ok_j = np.percentile(jitter, 99) <= 1e-3
        ok_r = np.percentile(r_arr, 99) <= 10e-3
        print(f"  targets at 100 Hz: jitter p99 <= 1 ms {'met' if ok_j else 'NOT met'}, "
              f"reaction p99 <= 10 ms {'met' if ok_r else 'NOT met'}")
    else:
        ok = late_outside < 0.01 * len(periods)
        print(f"  target at {hz}: late ticks < 1 % {'met' if ok else 'NOT met'}")
    match = re.search(r"(\d+) late", summary)
    if match:
        print(f"  late ticks counted by hsc run: {match.group(1)}")
    print(f"  machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"middleware {os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
