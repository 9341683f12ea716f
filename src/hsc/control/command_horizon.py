"""Joint trajectories that end at rest within a short horizon: a command that stops the arm by itself.

A forward velocity controller holds the last velocity it received, so an arm driven by one goes on
moving when the process that commands it dies. A joint_trajectory_controller (JTC) instead
follows the last trajectory it received and then holds its last point. hsc's trajectory output
(``hsc run --command-out trajectory``, docs/ros2.md) therefore sends, every control period, a short
trajectory that

1. moves at the tick's commanded joint velocity for one period (the first point, at ``T``), and
2. then brakes to rest under the same acceleration and jerk limits the controller's command obeys
   (:class:`hsc.control.limits.JointRateLimiter` with a wanted velocity of zero), the last point at
   rest (velocity and acceleration zero) at most ``horizon`` after the message's start.

While commands arrive, each new trajectory replaces the previous one after one period, so only
its first point is ever reached and the arm moves as commanded. When they stop, the arm runs out
the braking tail and stands still within the horizon: no watchdog of ours is needed.

That the tail fits the horizon is a limit on speed: from |qdot_i| the braking takes about
|qdot_i| / a_i plus the jerk ramps. :meth:`HorizonTrajectory.speed_caps` gives, per joint, the
largest speed from which the tail (starting at full acceleration the wrong way, the worst case)
still ends within the horizon; ``hsc run`` caps the arm's joint speed limits there in trajectory
mode, so the controller never commands a velocity the tail could not stop in time.

Each trajectory starts from the reference the JTC is following when it arrives: the previous
trajectory sampled at the time elapsed since it was sent (its positions integrate its velocities,
linear between points), or, once the previous one has run out or the measured joints are farther
than ``reseed_tolerance`` from it (the arm was stopped by something else), from the measured joint
positions at rest.

Frames and units: joint space of one arm, chain order; rad, rad/s, rad/s^2, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hsc.control.limits import JointRateLimiter
from hsc.errors import InvalidParameter
from hsc.validation import finite_vector, positive_number

__all__ = ["DEFAULT_HORIZON", "MAX_HORIZON", "RESEED_TOLERANCE", "HorizonTrajectory", "TrajectoryPoints"]

DEFAULT_HORIZON = 0.1  # [s] the last point's time from the message's start
MAX_HORIZON = 0.2  # [s] longest horizon accepted: the arm must stop soon after its commands stop
RESEED_TOLERANCE = 0.05  # [rad] measured joints this far from the reference: start again from the measurement
_AT_REST = 1e-12  # [rad/s] a braking tail ends once every joint is slower than this


@dataclass(frozen=True, slots=True)
class TrajectoryPoints:
    """One trajectory message's points; K points, n joints (chain order)."""

    time_from_start: np.ndarray  # (K,) [s], increasing, the last <= the horizon
    positions: np.ndarray  # (K, n) [rad]
    velocities: np.ndarray  # (K, n) [rad/s]; the last row zero
    # (K, n) [rad/s^2] the constant acceleration of the segment that ends at each point (the velocity is
    # linear between points; after the last point it is zero, a change within the jerk limit)
    accelerations: np.ndarray
    start_position: np.ndarray  # (n,) [rad] the reference the trajectory starts from (t = 0)
    start_velocity: np.ndarray  # (n,) [rad/s]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (n,) [rad], velocity (n,) [rad/s]) at ``t`` [s] after the start: velocity
        linear between points (the start state included), positions its integral; after the last
        point, at rest there."""
        times = self.time_from_start
        if t >= float(times[-1]):
            return self.positions[-1].copy(), np.zeros_like(self.start_velocity)
        t = max(0.0, t)
        k = int(np.searchsorted(times, t, side="right"))  # the segment ends at point k
        t0 = 0.0 if k == 0 else float(times[k - 1])
        p0 = self.start_position if k == 0 else self.positions[k - 1]
        v0 = self.start_velocity if k == 0 else self.velocities[k - 1]
        v1 = self.velocities[k]
        span = float(times[k]) - t0
        s = t - t0
        v = v0 + (v1 - v0) * (s / span)
        return p0 + s * v0 + 0.5 * (v1 - v0) * (s * s / span), v


class HorizonTrajectory:
    """The trajectory stream of one arm (module docstring).

    Args:
        acceleration_max, jerk_max: (n,) [rad/s^2], [rad/s^3] the controller's per-joint command
            limits (those of its :class:`~hsc.control.limits.JointRateLimiter`).
        qdot_max: (n,) [rad/s] the arm's joint speed limits.
        period: control period T [s] (one point per period).
        horizon: [s] the last point's time from start, in [2 T, MAX_HORIZON] (default DEFAULT_HORIZON).
        reseed_tolerance: [rad] see the module docstring.
    """

    def __init__(self, acceleration_max: object, jerk_max: object, qdot_max: object, period: float,
                 horizon: float = DEFAULT_HORIZON, reseed_tolerance: float = RESEED_TOLERANCE) -> None:
        self.period = positive_number(period, "control period", unit="s")
        if not (isinstance(horizon, (int, float)) and not isinstance(horizon, bool) and math.isfinite(horizon)
                and 2.0 * self.period - 1e-12 <= horizon <= MAX_HORIZON):
            raise InvalidParameter(f"trajectory horizon must be a number in [{2.0 * self.period:g}, {MAX_HORIZON:g}] s "
                                   f"(two control periods at least: one moving, one at rest), got {horizon!r}")
        self.horizon = float(horizon)
        self.reseed_tolerance = positive_number(reseed_tolerance, "reseed_tolerance", unit="rad")
        n = int(np.size(np.asarray(qdot_max, dtype=object)))
        self.qdot_max = finite_vector(qdot_max, n, "joint speed limits", InvalidParameter, positive=True)
        self.acceleration_max = finite_vector(acceleration_max, n, "acceleration limits", InvalidParameter,
                                              positive=True)
        self.jerk_max = finite_vector(jerk_max, n, "jerk limits", InvalidParameter, positive=True)
        self._brake = JointRateLimiter(self.acceleration_max, self.jerk_max, self.qdot_max, self.period)
        # the tail has at most this many points after the first (the last at rest within the horizon)
        self._tail_points = int(math.floor(self.horizon / self.period + 1e-9)) - 1
        self.last: TrajectoryPoints | None = None
        self.last_start = -math.inf  # [s] clock time the last trajectory started
        self.reseeds = 0  # trajectories started from the measured joints
        self.over_caps = 0  # commands too fast for the tail to brake within the horizon (stopped linearly)

    @property
    def dof(self) -> int:
        return int(self.qdot_max.shape[0])

    def reset(self) -> None:
        """Forget the reference: the next trajectory starts from the measured joints."""
        self.last = None
        self.last_start = -math.inf

    # -- the braking tail
    def _tail(self, velocity: np.ndarray, acceleration: np.ndarray, points: int | None = None) -> np.ndarray | None:
        """Velocities (k, n) of the braking from (velocity, acceleration), the last at rest, or None when
        rest is not reached within ``points`` (default: the tail's, the horizon less the first period).
        The limiter lands on rest with an acceleration within one period's jerk (its ramp-down ``b_i``),
        so the hold after the last point is within the jerk limit too."""
        brake = self._brake
        brake.velocity, brake.acceleration = velocity.copy(), acceleration.copy()
        zero = np.zeros(self.dof)
        vs = []
        for _ in range(self._tail_points if points is None else points):
            v, _ = brake.command(zero)
            vs.append(v)
            if float(np.max(np.abs(v))) < _AT_REST:
                vs[-1] = zero.copy()
                return np.array(vs)
        return None

    def speed_caps(self, safety: float = 0.95) -> np.ndarray:
        """(n,) [rad/s] per joint, ``safety`` x the largest speed from which the braking tail, started at
        full acceleration away from rest, ends at rest within the horizon (module docstring), and at most
        ``qdot_max``."""
        caps = np.zeros(self.dof)
        for i in range(self.dof):
            lo, hi = 0.0, float(self.qdot_max[i])
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                v = np.zeros(self.dof)
                a = np.zeros(self.dof)
                v[i], a[i] = mid, self.acceleration_max[i]
                if self._tail(v, a) is not None:
                    lo = mid
                else:
                    hi = mid
            caps[i] = lo
        return np.minimum(safety * caps, self.qdot_max)

    # -- the stream
    def reference(self, now: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(position, velocity) (n,) the previous trajectory has the arm at ``now`` [s], or None
        when there is none or it has run out."""
        last = self.last
        if last is None or now - self.last_start >= float(last.time_from_start[-1]):
            return None
        return last.sample(now - self.last_start)

    def _start(self, now: float, q_measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ref = self.reference(now)
        if ref is None or float(np.max(np.abs(ref[0] - q_measured))) > self.reseed_tolerance:
            self.reseeds += 1
            return q_measured.copy(), np.zeros(self.dof)
        return ref

    def _points(self, now: float, q0: np.ndarray, v0: np.ndarray, velocities: np.ndarray) -> TrajectoryPoints:
        T = self.period
        times = T * np.arange(1, len(velocities) + 1)
        positions = np.empty_like(velocities)
        p, v_prev = q0, v0
        for k in range(len(velocities)):  # velocity linear between points: the trapezoid rule is exact
            p = p + 0.5 * T * (v_prev + velocities[k])
            positions[k] = p
            v_prev = velocities[k]
        accelerations = np.diff(np.vstack([v0, velocities]), axis=0) / T
        points = TrajectoryPoints(times, positions, velocities, accelerations, q0, v0)
        self.last, self.last_start = points, now
        return points

    def stop(self, now: float, q_measured: np.ndarray) -> TrajectoryPoints:
        """A trajectory that brakes from the reference at ``now`` to rest within the horizon, at once (no
        period at the commanded velocity first): what :meth:`hsc.devices.base.Robot.stop` sends."""
        q0, v0 = self._start(now, np.asarray(q_measured, dtype=float))
        points = int(math.floor(self.horizon / self.period + 1e-9))
        tail = self._tail(v0, np.zeros(self.dof), points)
        if tail is None:  # (only above the speed caps) linearly to rest over the horizon
            self.over_caps += 1
            tail = np.outer(np.linspace(1.0, 0.0, points + 1)[1:], v0)
        return self._points(now, q0, v0, tail)

    def next(self, now: float, qdot: np.ndarray, q_measured: np.ndarray) -> TrajectoryPoints:
        """The trajectory to send at ``now`` [s] (the clock the caller stamps its messages with) for
        the tick's joint velocity command ``qdot`` (n,) [rad/s] (finite, within the speed caps), the
        measured joints ``q_measured`` (n,) [rad]."""
        T = self.period
        qdot = np.asarray(qdot, dtype=float)
        q0, v0 = self._start(now, np.asarray(q_measured, dtype=float))
        a1 = (qdot - v0) / T  # the command's change over this period
        tail = self._tail(qdot, a1)
        if tail is None:
            # faster than the speed caps allow (they were not applied): ending at rest within the horizon
            # wins over the acceleration limits, as stopping wins over smoothness
            self.over_caps += 1
            tail = np.outer(np.linspace(1.0, 0.0, self._tail_points + 1)[1:], qdot)
        return self._points(now, q0, v0, np.vstack([qdot, tail]))
