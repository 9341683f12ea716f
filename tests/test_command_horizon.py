"""Trajectories that end at rest within a horizon (hsc.control.command_horizon): what a
joint_trajectory_controller is sent so that the arm stops by itself when the commands stop; and the
stand-in's trajectory follower (hsc.ros2.sim_robot.TrajectoryFollower)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hsc.control.command_horizon import MAX_HORIZON, HorizonTrajectory
from hsc.control.limits import JointRateLimiter
from hsc.errors import InvalidParameter

T = 0.01  # [s] control period
ACC = np.array([7.5, 7.5, 7.5, 15.0, 15.0, 15.0])  # [rad/s^2] ControlParams' defaults
JERK = np.array([375.0, 375.0, 375.0, 750.0, 750.0, 750.0])  # [rad/s^3]
QDOT_MAX = np.array([4.36, 4.36, 4.36, 6.54, 6.54, 10.47])  # [rad/s] the Viper 850's


def _limits_hold(points) -> None:
    """The points' segment accelerations within ACC, their changes (and the last one's drop to zero at
    rest) within JERK; the first segment is the controller's own step (checked by its limiter)."""
    a = points.accelerations
    assert np.all(np.abs(a[1:]) <= ACC * (1 + 1e-9)), np.abs(a).max(axis=0)
    jerk = np.diff(np.vstack([a, np.zeros(a.shape[1])]), axis=0) / T
    assert np.all(np.abs(jerk) <= JERK * (1 + 1e-9)), np.abs(jerk).max(axis=0)


@pytest.mark.parametrize("horizon", [0.1, 0.2])
def test_every_command_within_the_caps_ends_at_rest_within_the_horizon(horizon: float) -> None:
    stream = HorizonTrajectory(ACC, JERK, QDOT_MAX, T, horizon)
    caps = stream.speed_caps()
    rng = np.random.default_rng(1)
    limiter = JointRateLimiter(ACC, JERK, caps, T)
    q = np.zeros(6)
    for k in range(600):  # a command stream the controller's limiter produces: random targets within the caps
        wanted = rng.uniform(-1.0, 1.0, 6) * caps if k % 40 < 30 else np.zeros(6)
        qdot = limiter.step(wanted).qdot
        points = stream.next(k * T, qdot, q)
        assert points.time_from_start[-1] <= horizon + 1e-12
        np.testing.assert_array_equal(points.velocities[-1], 0.0)
        np.testing.assert_allclose(points.velocities[0], qdot)
        _limits_hold(points)
        # positions are the integral of the velocities (linear between points)
        v = np.vstack([points.start_velocity, points.velocities])
        p = np.vstack([points.start_position, points.positions])
        np.testing.assert_allclose(np.diff(p, axis=0), 0.5 * T * (v[1:] + v[:-1]), atol=1e-12)
        q = points.positions[0]  # the arm follows the reference
    assert stream.over_caps == 0 and stream.reseeds == 1  # one start from the measurement, then a seamless stream


def test_the_caps_are_the_speeds_the_tail_can_stop_in_time() -> None:
    """Above the caps (less the safety share) the tail does not reach rest within the horizon; at 1.0 x the
    caps it does, from full acceleration the wrong way."""
    stream = HorizonTrajectory(ACC, JERK, QDOT_MAX, T, 0.1)
    exact = stream.speed_caps(safety=1.0)
    assert np.all(exact < QDOT_MAX) and np.all(exact > 0.2)
    for i in range(6):
        v, a = np.zeros(6), np.zeros(6)
        v[i], a[i] = exact[i], ACC[i]
        assert stream._tail(v, a) is not None
        v[i] = 1.02 * exact[i]
        assert stream._tail(v, a) is None
    caps = stream.speed_caps()  # the default keeps a margin below the boundary: the worst case still stops
    for i in range(6):
        v, a = np.zeros(6), np.zeros(6)
        v[i], a[i] = caps[i], ACC[i]
        assert stream._tail(v, a) is not None
    # a longer horizon allows more speed
    assert np.all(HorizonTrajectory(ACC, JERK, QDOT_MAX, T, 0.2).speed_caps() > 2.5 * stream.speed_caps())


def test_the_tail_ends_with_an_acceleration_that_may_drop_to_zero() -> None:
    """Braking hard (full deceleration while already slow), the tail does not end on the first point whose
    velocity is zero: the acceleration there must drop to zero within the jerk limit, as the arm holds."""
    stream = HorizonTrajectory(ACC, JERK, QDOT_MAX, T, 0.1)
    caps = stream.speed_caps()
    for i in range(6):
        v, a = np.zeros(6), np.zeros(6)
        v[i], a[i] = 0.5 * caps[i], -ACC[i]
        tail = stream._tail(v, a)
        assert tail is not None
        last_acceleration = (tail[-1, i] - tail[-2, i]) / T
        assert abs(last_acceleration) <= JERK[i] * T * (1 + 1e-9), (i, last_acceleration)


def test_after_the_last_message_the_arm_stops_at_the_last_point() -> None:
    """What the controller does when commands stop: it runs out the last trajectory and holds its last
    point. From a TCP-scale joint speed the arm comes to rest within the horizon, having moved about
    v x horizon / 2 at most; the reference is then constant."""
    stream = HorizonTrajectory(ACC, JERK, QDOT_MAX, T, 0.1)
    caps = stream.speed_caps()
    limiter = JointRateLimiter(ACC, JERK, caps, T)
    q = np.zeros(6)
    for k in range(100):  # accelerate to the caps' speed
        qdot = limiter.step(caps).qdot
        last = stream.next(k * T, qdot, q)
        q = last.positions[0]
    at_kill, _ = last.sample(T)
    end, v_end = last.sample(0.1)
    later, v_later = last.sample(5.0)
    np.testing.assert_array_equal(v_end, 0.0)
    np.testing.assert_array_equal(later, end)
    travelled = np.abs(end - at_kill)
    assert np.all(travelled <= caps * 0.1 * 0.6), travelled / caps
    assert np.all(travelled > 0.0)


def test_stop_brakes_from_the_reference_and_a_diverged_arm_restarts_from_its_measurement() -> None:
    stream = HorizonTrajectory(ACC, JERK, QDOT_MAX, T, 0.1)
    caps = stream.speed_caps()
    limiter = JointRateLimiter(ACC, JERK, caps, T)
    q = np.zeros(6)
    for k in range(60):
        last = stream.next(k * T, limiter.step(0.8 * caps).qdot, q)
        q = last.positions[0]
    stopping = stream.stop(60 * T, q)
    np.testing.assert_allclose(stopping.start_velocity, last.velocities[0])
    assert np.all(np.abs(stopping.velocities[0]) < np.abs(stopping.start_velocity))  # braking from the first point
    np.testing.assert_array_equal(stopping.velocities[-1], 0.0)
    assert stopping.time_from_start[-1] <= 0.1 + 1e-12
    reseeds = stream.reseeds
    far = q + np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])  # something else moved the arm 0.1 rad
    again = stream.next(61 * T, np.zeros(6), far)
    assert stream.reseeds == reseeds + 1
    np.testing.assert_array_equal(again.start_position, far)


@pytest.mark.parametrize("horizon", [0.25, 0.015, math.nan, -0.1, True, "0.1"])
def test_a_horizon_out_of_range_is_refused(horizon: object) -> None:
    with pytest.raises(InvalidParameter, match="horizon"):
        HorizonTrajectory(ACC, JERK, QDOT_MAX, T, horizon)  # type: ignore[arg-type]
    assert MAX_HORIZON == 0.2


# -- the stand-in's follower

def _msg(names: list[str], times: list[float], positions: list[list[float]],
         velocities: list[list[float]] | None = None, stamp: float = 0.0) -> SimpleNamespace:
    points = []
    for k, t in enumerate(times):
        sec = int(t)
        points.append(SimpleNamespace(positions=positions[k], velocities=[] if velocities is None else velocities[k],
                                      time_from_start=SimpleNamespace(sec=sec, nanosec=int(round((t - sec) * 1e9)))))
    sec = int(stamp)
    return SimpleNamespace(joint_names=names, points=points,
                           header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=int((stamp - sec) * 1e9))))


def test_the_follower_interpolates_the_points_and_holds_the_last() -> None:
    from hsc.ros2.sim_robot import JTC_POSITION_GAIN, TrajectoryFollower

    follower = TrajectoryFollower(["j1", "j2"], np.array([1.0, 1.0]))
    stream = HorizonTrajectory([7.5, 7.5], [375.0, 375.0], [1.0, 1.0], T, 0.1)
    points = stream.next(0.0, np.array([0.05, -0.05]), np.zeros(2))
    # sent in the other joint order: matched by name
    msg = _msg(["j2", "j1"], points.time_from_start.tolist(), points.positions[:, ::-1].tolist(),
               points.velocities[:, ::-1].tolist())
    assert follower.accept(msg, 10.0, 0.0, np.zeros(2)) is None
    for t in (0.005, 0.01, 0.037, 0.09):  # the Hermite interpolation reproduces the points' own profile
        q_ref, v_ref = follower.reference(10.0 + t)
        q_own, v_own = points.sample(t)
        np.testing.assert_allclose(q_ref, q_own, atol=1e-9)
        np.testing.assert_allclose(v_ref, v_own, atol=1e-9)
    q_end, v_end = follower.reference(11.0)
    np.testing.assert_allclose(q_end, points.positions[-1])
    np.testing.assert_array_equal(v_end, 0.0)
    # the command: the reference's velocity plus the position feedback
    q = q_end - np.array([0.01, 0.0])
    np.testing.assert_allclose(follower.command(11.0, q), [JTC_POSITION_GAIN * 0.01, 0.0])


@pytest.mark.parametrize("names, times, positions, velocities, why", [
    (["j1", "x"], [0.1], [[0.0, 0.0]], None, "joint_names"),
    (["j1", "j2"], [0.1], [[0.0]], None, "positions"),
    (["j1", "j2"], [0.1], [[0.0, math.nan]], None, "non-finite"),
    (["j1", "j2"], [0.1, 0.1], [[0.0, 0.0], [0.0, 0.0]], None, "not increasing"),
    (["j1", "j2"], [0.1], [[0.0, 0.0]], [[0.0, 0.0, 0.0]], "velocities"),
])
def test_the_follower_refuses_a_malformed_trajectory(names, times, positions, velocities, why) -> None:
    from hsc.ros2.sim_robot import TrajectoryFollower

    follower = TrajectoryFollower(["j1", "j2"], np.array([1.0, 1.0]))
    reason = follower.accept(_msg(names, times, positions, velocities), 0.0, 0.0, np.zeros(2))
    assert reason is not None and why in reason and follower.active is None
