"""The servo's velocity ramp over a control period, and when a period may run as one MuJoCo rollout.

The plant's interpolator ramps each joint's velocity reference from the previous command to the
new one over the period (docs/simulation.md); near a joint limit the plant steps one by one so it
can stop the target on the limit. :func:`clear_of_limits` decides, before the period, that no
limit stop can act in it (then the rolled-out period is bit-identical to the stepped one).

Compiled (Numba): a dozen joints per period as NumPy calls cost more than the loops. Each loop
does the same float operations, in the same order, as the NumPy form it replaced (the plant's
results are bit-identical, docs/simulation.md).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)

# a rollout runs a control period only while every servo target stays this far inside its limits [rad]
LIMIT_MARGIN = 1e-9


@_jit
def clear_of_limits(q_ref: np.ndarray, v_prev: np.ndarray, v: np.ndarray, T: float,
                    q_min_inside: np.ndarray, q_max_inside: np.ndarray) -> bool:
    """Whether every servo target (n,) stays strictly within ``[q_min_inside, q_max_inside]`` [rad] over a
    control period of T [s] whose velocity reference ramps from ``v_prev`` to ``v`` [rad/s]: a ramp
    moves the target at most ``T max(v_prev, v, 0)`` up and ``T min(v_prev, v, 0)`` down from
    ``q_ref``."""
    for i in range(q_ref.shape[0]):
        q, a, b, lo, hi = q_ref[i], v_prev[i], v[i], q_min_inside[i], q_max_inside[i]
        up, down = (a, b) if a > b else (b, a)
        if (up > 0.0 and q + T * up >= hi) or (down < 0.0 and q + T * down <= lo) or not lo < q < hi:
            return False
    return True


@_jit
def ramp_acceleration(acceleration: np.ndarray, at: np.ndarray, v_prev: np.ndarray, v: np.ndarray, T: float) -> None:
    """The ramp's reference acceleration ``(v - v_prev) / T`` [rad/s^2] of joint i into ``acceleration[at[i]]``."""
    for i in range(at.shape[0]):
        acceleration[at[i]] = (v[i] - v_prev[i]) / T


@_jit
def servo_rows(rows: np.ndarray, v_prev: np.ndarray, v: np.ndarray, ramp: np.ndarray, held: bool,
               target_at: np.ndarray, feedforward_at: np.ndarray) -> None:
    """Per-step inputs of a rolled-out period in place: ``rows`` (n_sub, m) starts with the inputs held
    over the period in row 0; every row gets them, and substep k's servo commands (target rate and
    velocity feed-forward of joint i, columns ``target_at[i]``, ``feedforward_at[i]``) [rad/s] are the
    ramp at the substep's midpoint, ``v_prev + (v - v_prev) ramp[k]``, or ``v`` when ``held``."""
    for k in range(1, rows.shape[0]):
        rows[k, :] = rows[0, :]
    for k in range(rows.shape[0]):
        for i in range(v.shape[0]):
            command = v[i] if held else v_prev[i] + (v[i] - v_prev[i]) * ramp[k]
            rows[k, target_at[i]] = command
            rows[k, feedforward_at[i]] = command


@_jit
def within_following_error(q_ref: np.ndarray, q_ref_at: np.ndarray, q: np.ndarray, q_at: np.ndarray, e: float,
                           q_min: np.ndarray, q_max: np.ndarray) -> None:
    """Keep the servo targets ``q_ref[q_ref_at]`` within ``e`` of the joint positions ``q[q_at]`` and
    inside ``[q_min, q_max]`` [rad], in place: NumPy's ``minimum(maximum(...))`` order and NaN rule
    (a NaN first operand is kept)."""
    for i in range(q_ref_at.shape[0]):
        qi = q[q_at[i]]
        x = q_ref[q_ref_at[i]]
        low, high = qi - e, qi + e
        x = x if x >= low or x != x else low
        x = x if x <= high or x != x else high
        x = x if x >= q_min[i] or x != x else q_min[i]
        q_ref[q_ref_at[i]] = x if x <= q_max[i] or x != x else q_max[i]


@_jit
def all_finite(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether every entry of both vectors is finite."""
    return bool(np.isfinite(a).all() and np.isfinite(b).all())
