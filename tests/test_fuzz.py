"""Fuzzing the entry points with hostile input (seeded, so every run tries the same cases; set
HSC_FUZZ_SEED to try others):

- the command line: random hostile values and files for every subcommand's inputs, each run must
  end with one error line and exit code 2, never a traceback or a hang;
- ROS 2 samples: random twists, object points and joint states, hostile and plain, through the
  real backends' callbacks into the real closed loop; every bad one is dropped and counted, and
  every command the loop sends (joint velocities, the cue) is finite and within the arms' limits.

Fast enough for every CI run (about 20 s here).
"""

from __future__ import annotations

import math
import os
import random
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hsc.cli import main

SEED = int(os.environ.get("HSC_FUZZ_SEED", "29"))
CLI_CASES = 120
ROS_TICKS = 400
HANG = 30.0  # [s] a run taking longer counts as a hang

# numbers as the command line gets them: each is refused where a positive finite number is needed
BAD_NUMBERS = ["nan", "inf", "-inf", "1e309", "-1", "0", "abc", "", "1j", "0x", "--", "1e", "-1e308", "9" * 400]
# joint values: each refused (non-finite, beyond the bound of 1000 rad, not a number)
BAD_JOINTS = ["nan", "inf", "-inf", "1e309", "1e308", "-1e308", "2e6", "1e4", "abc", "1j", "0x1p3"]
PLAIN_JOINTS = ["0", "-0", "0.3", "-1.2", "1e-320", "3.14159"]


class Hang(Exception):
    pass


@pytest.fixture()
def hang_alarm() -> Iterator[None]:
    if not hasattr(signal, "setitimer"):
        pytest.skip("no interval timer here")

    def ring(signum: int, frame: object) -> None:
        raise Hang(f"no answer within {HANG:g} s")

    previous = signal.signal(signal.SIGALRM, ring)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0.0)
    signal.signal(signal.SIGALRM, previous)


def hostile_files(folder: Path, rng: random.Random) -> dict[str, str]:
    """Files no command may accept (as a layout, parameters, URDF, sphere model, config, study)."""
    from hsc.layout import PAPER_LAYOUT

    files: dict[str, str] = {}
    if Path("/dev/zero").exists():
        files.update(zero="/dev/zero", urandom="/dev/urandom")
    if hasattr(os, "mkfifo"):
        os.mkfifo(folder / "fifo")
        files["fifo"] = str(folder / "fifo")
    (folder / "dir").mkdir()
    files["folder"] = str(folder / "dir")
    files["missing"] = str(folder / "missing.toml")
    with open(folder / "huge.toml", "wb") as f:
        f.truncate(5 * 2**20)
    files["huge"] = str(folder / "huge.toml")
    (folder / "garbage").write_bytes(bytes(rng.randrange(256) for _ in range(2048)))
    files["garbage"] = str(folder / "garbage")
    (folder / "latin1.toml").write_bytes(b'name = "caf\xe9"\n')
    files["not utf-8"] = str(folder / "latin1.toml")
    (folder / "deep.toml").write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    files["deep"] = str(folder / "deep.toml")
    (folder / "bigint.toml").write_text("k_A = " + "9" * 400 + "\n")
    files["400 digits"] = str(folder / "bigint.toml")
    layout = PAPER_LAYOUT.read_text().replace("base_xyz = [0.2, 0.55, 0.0]", "base_xyz = [1e308, 0.55, 0.0]")
    (folder / "absurd.toml").write_text(layout)
    files["absurd layout"] = str(folder / "absurd.toml")
    (folder / "absurd_params.toml").write_text("[control]\nk_A = 1e308\n[cost.collision]\nrho = nan\n")
    files["absurd parameters"] = str(folder / "absurd_params.toml")
    (folder / "arm.urdf").write_text('<robot name="r"><link name="a"/><link name="b"/><joint name="j" '
                                     'type="revolute"><origin xyz="1e308 0 0"/><parent link="a"/><child link="b"/>'
                                     '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>')
    files["absurd URDF"] = str(folder / "arm.urdf")
    (folder / "loop").symlink_to(folder / "loop")
    files["symlink loop"] = str(folder / "loop")
    return files


def _vector(rng: random.Random) -> str:
    """A joint vector for an arm of 6 joints that must be refused: a bad entry, or the wrong length."""
    if rng.random() < 0.3:
        n = rng.choice([0, 1, 5, 7, 40])
        return ",".join(rng.choice(PLAIN_JOINTS) for _ in range(n)) or ","
    values = [rng.choice(PLAIN_JOINTS) for _ in range(6)]
    values[rng.randrange(6)] = rng.choice(BAD_JOINTS)
    return ",".join(values)


def cli_cases(folder: Path, rng: random.Random) -> list[list[str]]:
    files = hostile_files(folder, rng)
    names = sorted(files)

    def file() -> str:
        return files[rng.choice(names)]

    def out() -> str:
        return str(folder / f"out{rng.randrange(10**6)}")

    makers = [
        lambda: ["cost", "--q-a", _vector(rng)],
        lambda: ["cost", "--q-b", _vector(rng), "--json"],
        lambda: ["cost", "--layout", file()],
        lambda: ["cost", "--params", file(), "--json"],
        lambda: ["cost", "--config", rng.choice(["", "nope", "../home", "home\n", "\x00"])],
        lambda: ["trial", "--out", out(), "--timeout", rng.choice(BAD_NUMBERS)],
        lambda: ["trial", "--out", out(), "--layout", file()],
        lambda: ["trial", "--out", out(), "--params", file()],
        lambda: ["trial", "--out", out(), "--condition", rng.choice(["", "XYZ", "SHRX", "S" * 300])],
        lambda: ["spheres", file(), "--tool", "tool0", "--out", out() + ".toml"],
        lambda: ["layout", "init", "--arm-a", file(), "--tool-a", "tool0", "--out", out() + ".toml"],
        lambda: ["analyze", file()],
        lambda: ["export", file()],
        lambda: ["run", "--robot", "sim", "--device", "sim", "--duration", "0.1", "--ros2-config", file()],
        lambda: ["run", "--robot", "sim", "--device", "sim", "--duration", "0.1", "--view-yaw",
                 rng.choice(BAD_NUMBERS + ["30"])],
        lambda: ["teleop", "--duration", "0.1", "--port", rng.choice(["0", "-1", "70000", "http", "", "1e3"])],
        lambda: ["teleop", "--duration", "0.1", "--watchdog-timeout", rng.choice(BAD_NUMBERS + ["1e9"])],
        lambda: ["study", "--out", out(), "--no-progress", "--subjects", rng.choice(["0", "-1", "abc", "1e3", ""])],
    ]
    return [rng.choice(makers)() for _ in range(CLI_CASES)]


def test_hostile_command_lines(capsys, tmp_path: Path, hang_alarm: None) -> None:
    pytest.importorskip("mujoco")
    rng = random.Random(SEED)
    failures = []
    for argv in cli_cases(tmp_path, rng):
        signal.setitimer(signal.ITIMER_REAL, HANG)
        try:
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse: its usage line, then the one error line
                code = exc.code
        except Hang as exc:
            failures.append((argv, f"hang: {exc}"))
            continue
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.strip() and not line.startswith(("usage:", " "))]
        if code != 2 or "Traceback" in err or len(lines) != 1:
            failures.append((argv, f"exit {code}: {err!r}"))
    assert not failures, "\n".join(f"hsc {' '.join(map(repr, a))}: {why}" for a, why in failures[:10])


# --------------------------------------------------------------------------- ROS 2 samples
HOSTILE = [math.nan, math.inf, -math.inf, 1e308, -1e308, 2e6, -1.5e6, 1e300, 5e-324, -0.0]


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _value(rng: random.Random, plain: float, hostile: bool) -> float:
    return rng.choice(HOSTILE) if hostile and rng.random() < 0.5 else plain * (1.0 + 0.1 * rng.uniform(-1, 1))


def test_hostile_ros2_samples_are_dropped_and_the_commands_stay_finite(system) -> None:
    from ros2_support import rclpy_or_skip

    rclpy_or_skip()
    from geometry_msgs.msg import PointStamped, TwistStamped
    from sensor_msgs.msg import JointState

    from hsc.conditions import Condition
    from hsc.control.controller import SharedController
    from hsc.control.guard import INPUT_BOUND
    from hsc.devices.ros2_device import Ros2Device
    from hsc.devices.ros2_objects import Ros2Objects
    from hsc.devices.ros2_robot import Ros2Robot
    from hsc.errors import DeviceLost
    from hsc.loop import ClosedLoop, LoopConfig
    from hsc.validation import JOINT_BOUND

    rng = random.Random(SEED)
    clock = Clock()
    profile = system.params.device_profile()
    controller = SharedController(system, Condition.parse("SHR"), device=profile, control_period=0.01)
    sent: list[tuple[str, np.ndarray]] = []
    robots = []
    for arm, name in ((system.arm_a, "arm_a"), (system.arm_b, "arm_b")):
        robot = Ros2Robot(arm, name=name, open_timeout=0.0, clock=clock)
        robot._publish = lambda qdot, stopping=False, name=name: sent.append((name, np.array(qdot)))  # type: ignore[method-assign]
        robots.append(robot)
    device = Ros2Device(profile, open_timeout=0.0, clock=clock)
    device._publish_wrench = lambda f: sent.append(("wrench", np.array(f)))  # type: ignore[method-assign]
    objects = Ros2Objects(open_timeout=0.0, clock=clock)
    loop = ClosedLoop(controller, robots[0], robots[1], device, objects, LoopConfig(control_hz=100.0))
    q_home = system.configuration("home")
    cube = system.layout.objects[system.layout.grasp_object].position
    target = system.layout.objects[system.layout.target_object].position

    def joint_state(robot: Ros2Robot, q: np.ndarray, hostile: bool) -> JointState:
        msg = JointState()
        msg.name = list(robot.wire_names)
        msg.position = [_value(rng, float(v), hostile) for v in q]
        msg.velocity = [_value(rng, 0.01, hostile) for _ in q] if rng.random() < 0.5 else []
        return msg

    def twist(hostile: bool) -> TwistStamped:
        msg = TwistStamped()
        msg.header.frame_id = "master"
        v = [_value(rng, p, hostile) for p in (0.02, -0.01, 0.0, 0.0, 0.05, -0.02)]
        (msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z,
         msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z) = v
        return msg

    def point(p: np.ndarray, hostile: bool) -> PointStamped:
        msg = PointStamped()
        msg.header.frame_id = "world"
        msg.point.x, msg.point.y, msg.point.z = (_value(rng, float(v), hostile) for v in p)
        return msg

    def bad(values: list[float], bound: float) -> bool:
        return not all(abs(v) <= bound for v in values)

    def feed(hostile: bool) -> None:
        """One message of each stream (hostile ones at random); every bad one must be dropped."""
        for robot, q in zip(robots, q_home, strict=True):
            msg, before = joint_state(robot, q, hostile), robot.rejected_count
            robot._on_state(msg)
            assert robot.rejected_count == before + bad(list(msg.position), JOINT_BOUND)
        msg, before = twist(hostile), device.rejected_count
        device._on_twist(msg)
        lin, ang = msg.twist.linear, msg.twist.angular
        assert device.rejected_count == before + bad([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z], INPUT_BOUND)
        for p, on in ((cube, objects._on_object), (target, objects._on_target)):
            msg, before = point(p, hostile), objects.rejected_count
            on(msg)
            assert objects.rejected_count == before + bad([msg.point.x, msg.point.y, msg.point.z], INPUT_BOUND)

    feed(False)
    lost = 0
    for _ in range(ROS_TICKS):
        clock.t += 0.01
        feed(hostile=rng.random() < 0.7)
        try:
            loop.tick(clock())
        except DeviceLost:  # a robot's stream of only bad states aged out: both arms stopped (zeros sent)
            lost += 1
        # what the controller got is within its bounds
        assert np.all(np.abs(device.read().twist) <= INPUT_BOUND)
        assert np.all(np.abs(robots[0].read().position) <= JOINT_BOUND)
    assert sent and lost < ROS_TICKS
    limits = {"arm_a": system.arm_a.qdot_max, "arm_b": system.arm_b.qdot_max}
    for name, value in sent:
        assert np.all(np.isfinite(value)), (name, value)
        if name in limits:
            assert np.all(np.abs(value) <= limits[name] + 1e-12), (name, value)
    assert device.rejected_count > 50 and objects.rejected_count > 50 and robots[0].rejected_count > 50
