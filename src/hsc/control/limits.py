"""Joint acceleration and jerk limits of one arm's velocity command, enforced at the control rate.

A real arm refuses (Franka: the "discontinuity" reflex) or follows badly commands whose joint
velocities jump between ticks. :class:`JointRateLimiter` keeps, per arm, the previous tick's
command ``v`` and acceleration ``a`` and turns the control law's wanted velocity ``w`` into

    e  = w - v                                       the wanted change of velocity
    a* = s e / T,   s = min(1, min_i a_max_i T / |e_i|, min_i b_i T / |e_i|)
                    b_i = sqrt((j_i T / 2)^2 + 2 j_i |e_i|) - j_i T / 2
    a  = a + r (a* - a),   r = min(1, min_i j_i T / |a*_i - a_i|)
    qdot = v + T a

(T the control period, a_max and j the per-joint limits). ``s`` is one factor for the whole arm
(as MoveIt Servo scales a whole command), so the target acceleration points along ``e``: the arm
moves toward the law's command along a straight line in joint space, and where no limit binds
the law's command passes unchanged. ``b_i`` is the largest acceleration from which a jerk-limited
ramp down still ends on the wanted velocity without overshoot (``b^2 / (2 j) + b T / 2 = |e|``).
``r`` blends the previous acceleration into the target with one factor as well: both lie within
the acceleration box, so their blend does too, and the change per tick stays within ``j T``.

By construction, at every tick and for every joint:
``|qdot_k - qdot_{k-1}| / T <= a_max`` and ``|a_k - a_{k-1}| / T <= j`` (up to rounding), and the
command stays finite. Priorities when they cannot all hold (the jerk blend toward a new target
can overshoot a speed limit, or after a change of parameters): finite > speed limit >
acceleration > jerk; the speed limit then scales the command uniformly (``speed_scaled``).

**Braking before a position limit.** Given the measured joint positions q and the joint range
[q_min, q_max] (``step(wanted, q)``), the wanted velocity of each joint is first capped, toward
either limit, at the speed from which the joint still stops before ``q_limit -+ LIMIT_MARGIN``
within the acceleration and jerk limits:

    d_i   = distance from q_i to the limit it moves toward, less LIMIT_MARGIN (>= 0)
    c_i   = a_max_i / j_i + 2 T      (the jerk ramp to full deceleration, and the period the command
                                     is held plus the period the robot interpolates it over)
    cap_i = sqrt((a_max_i c_i)^2 + 2 a_max_i d_i) - a_max_i c_i
           (the root of cap^2 / (2 a_max) + cap c = d: braking at a_max after c_i at full speed)

as ros2_control's joint limiters and MoveIt Servo slow joints near their position limits
(|qdot| <= sqrt(2 a_max d)), with the delays of a sampled, jerk-limited command added. The cap is
per joint: a joint at its limit stops while the others go on, so the arm's direction is not kept
there (a common scale would freeze the whole arm at any joint's limit). Without it the law's
command drove joints into their limits at up to 1.2 rad/s, and the plant (like a robot's own
position-limit reflex) stopped them within one tick: 44-77 rad/s^2 in the logged joint positions
(docs/control.md, "Braking before the joint limits").

``reset()`` forgets the state: the arm is taken to be at rest (v = a = 0), as at the start of a
trial; ``reset(qdot)`` starts from a known (measured) velocity instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hsc.control._limits_kernel import (
    ACCELERATION_LIMITED,
    JERK_LIMITED,
    POSITION_BRAKED,
    SPEED_SCALED,
    rate_limit_step,
)
from hsc.control.guard import all_finite
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.validation import finite_vector, positive_number

LIMIT_MARGIN = 0.005  # [rad] the braking curve ends this far inside the joint range


@dataclass(frozen=True, slots=True)
class LimitResult:
    qdot: np.ndarray  # (n,) the command sent [rad/s]
    acceleration_limited: bool  # s < 1: the target acceleration was scaled (limit or braking curve)
    jerk_limited: bool  # r < 1: the change of acceleration was scaled
    speed_scaled: bool  # the speed limits overrode the acceleration limits this tick (should not happen)
    position_braked: bool = False  # the wanted velocity of a joint was capped before its position limit


class JointRateLimiter:
    """Acceleration and jerk limits of one arm's joint-velocity command (module docstring).

    Args:
        acceleration_max: (n,) [rad/s^2] per joint.
        jerk_max: (n,) [rad/s^3] per joint.
        qdot_max: (n,) [rad/s] speed limits (the command the law hands in already respects them).
        period: control period T [s].
        q_min, q_max: (n,) [rad] the joint range; with both, :meth:`step` given the measured q brakes
            each joint before its limits (module docstring). None: no position braking; a joint
            given (-inf, +inf) (a continuous joint) is never braked.
    """

    def __init__(self, acceleration_max: object, jerk_max: object, qdot_max: object, period: float,
                 q_min: object = None, q_max: object = None) -> None:
        positive_number(period, "control period", unit="s")
        self.qdot_max = np.asarray(qdot_max, dtype=float)
        n = self.qdot_max.shape[0]
        self.acceleration_max = finite_vector(acceleration_max, n, "acceleration limits (one per joint)",
                                             InvalidParameter, positive=True)
        self.jerk_max = finite_vector(jerk_max, n, "jerk limits (one per joint)", InvalidParameter, positive=True)
        self.period = float(period)
        self.q_min = self.q_max = None
        if (q_min is None) != (q_max is None):
            raise InvalidParameter("give both q_min and q_max (the joint range) or neither")
        if q_min is not None:
            lo, hi = np.asarray(q_min, dtype=float), np.asarray(q_max, dtype=float)
            # a continuous joint's pair is (-inf, +inf): its braking distances are infinite, so it is never braked
            if lo.shape != (n,) or hi.shape != (n,) or \
                    not np.all(((lo == -np.inf) & (hi == np.inf)) | (np.isfinite(lo) & np.isfinite(hi) & (hi > lo))):
                raise InvalidParameter(f"joint range must be {n} pairs q_min < q_max, finite or (-inf, inf), got "
                                       f"{q_min!r}, {q_max!r}")
            self.q_min, self.q_max = lo, hi
        # braking curve constants (module docstring): c_i and a_max_i c_i
        self._brake_delay = self.acceleration_max / self.jerk_max + 2.0 * self.period
        self._no_range = np.zeros(n)  # placeholder arrays for the kernel when there is no joint range
        self.reset()

    @property
    def dof(self) -> int:
        return int(self.qdot_max.shape[0])

    def reset(self, qdot: np.ndarray | None = None) -> None:
        """Forget the history: at rest (default) or moving at ``qdot`` (n,) [rad/s] with zero acceleration."""
        n = self.dof
        if qdot is None:
            self.velocity = np.zeros(n)
        else:
            self.velocity = finite_vector(qdot, n, "initial joint velocity")
        self.acceleration = np.zeros(n)

    def braking_caps(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) speeds [rad/s] >= 0 allowed toward q_max and toward q_min at the measured q (module docstring)."""
        assert self.q_min is not None and self.q_max is not None
        a, c = self.acceleration_max, self._brake_delay
        ac = a * c
        up = np.maximum(self.q_max - q - LIMIT_MARGIN, 0.0)
        down = np.maximum(q - self.q_min - LIMIT_MARGIN, 0.0)
        return np.sqrt(ac * ac + 2.0 * a * up) - ac, np.sqrt(ac * ac + 2.0 * a * down) - ac

    def step(self, wanted: np.ndarray, q: np.ndarray | None = None) -> LimitResult:
        """The command for this tick, given the law's wanted joint velocity (n,) [rad/s] and, for the
        braking before the joint limits, the measured joint positions q (n,) [rad]."""
        qdot, flags = self.command(wanted, q)
        return LimitResult(qdot, bool(flags & ACCELERATION_LIMITED), bool(flags & JERK_LIMITED),
                           bool(flags & SPEED_SCALED), bool(flags & POSITION_BRAKED))

    def command(self, wanted: np.ndarray, q: np.ndarray | None = None) -> tuple[np.ndarray, int]:
        """:meth:`step` as (qdot (n,) [rad/s], flags): the bits ACCELERATION_LIMITED, JERK_LIMITED,
        SPEED_SCALED and POSITION_BRAKED of the :class:`LimitResult` fields (the controller's tick)."""
        w = np.asarray(wanted, dtype=float)
        if w.shape != (self.dof,):
            raise InvalidConfiguration(f"wanted joint velocity must be {self.dof} numbers, got shape {w.shape}")
        if not all_finite(w):
            w = np.zeros(self.dof)  # never propagate a NaN: brake toward rest
        use_q = q is not None and self.q_min is not None
        if use_q:
            qv = np.asarray(q, dtype=float)
            if qv.shape != (self.dof,) or not all_finite(qv):
                raise InvalidConfiguration(f"joint positions must be {self.dof} finite numbers, got {q!r}")
            lo, hi = self.q_min, self.q_max
        else:
            qv = lo = hi = self._no_range
        qdot, a, flags = rate_limit_step(np.ascontiguousarray(w), np.ascontiguousarray(qv), use_q, self.velocity,
                                         self.acceleration, self.acceleration_max, self.jerk_max, self.qdot_max,
                                         lo, hi, self._brake_delay, self.period, LIMIT_MARGIN)
        self.velocity, self.acceleration = qdot, a
        return qdot.copy(), flags


def arm_rate_limits(arm: Any, params: Any, which: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(acceleration [rad/s^2], jerk [rad/s^3]) per joint of arm ``which`` ("a" or "b"): the layout's
    per-joint figures (``arm.acceleration_max``/``jerk_max``, joint_limits in docs/scene-layout.md)
    where it gives them, since they describe that robot, else ControlParams' ``acceleration_limit_<which>``
    and ``jerk_limit_<which>`` (``params``)."""
    acc = tuple(arm.acceleration_max) if arm.acceleration_max is not None else getattr(
        params, f"acceleration_limit_{which}")
    jerk = tuple(arm.jerk_max) if arm.jerk_max is not None else getattr(params, f"jerk_limit_{which}")
    if len(acc) != arm.dof or len(jerk) != arm.dof:
        raise InvalidParameter(f"ControlParams.acceleration_limit_{which} and jerk_limit_{which} need {arm.dof} "
                               f"values (arm {which.upper()}'s joints), got {len(acc)} and {len(jerk)}")
    return acc, jerk
