"""The servo's velocity ramp over a control period, and when a period may run as one MuJoCo rollout.

The plant's interpolator ramps each joint's velocity reference from the previous command to the
new one over the period (docs/simulation.md); near a joint limit the plant steps one by one so it
can stop the target on the limit. :func:`clear_of_limits` decides, before the period, that no
limit stop can act in it (then the rolled-out period is bit-identical to the stepped one).
"""

from __future__ import annotations

# a rollout runs a control period only while every servo target stays this far inside its limits [rad]
LIMIT_MARGIN = 1e-9


def clear_of_limits(q_ref: list[float], v_prev: list[float], v: list[float], T: float,
                     q_min_inside: list[float], q_max_inside: list[float]) -> bool:
    """Whether every servo target stays strictly within ``[q_min_inside, q_max_inside]`` [rad] over a
    control period of T [s] whose velocity reference ramps from ``v_prev`` to ``v`` [rad/s]: a ramp
    moves the target at most ``T max(v_prev, v, 0)`` up and ``T min(v_prev, v, 0)`` down from
    ``q_ref``. Python floats: for a dozen joints a loop beats a dozen small NumPy calls."""
    for q, a, b, lo, hi in zip(q_ref, v_prev, v, q_min_inside, q_max_inside, strict=True):
        up, down = (a, b) if a > b else (b, a)
        if (up > 0.0 and q + T * up >= hi) or (down < 0.0 and q + T * down <= lo) or not lo < q < hi:
            return False
    return True
