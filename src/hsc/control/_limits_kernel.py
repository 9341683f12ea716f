"""Compiled step of :class:`hsc.control.limits.JointRateLimiter` (the maths is documented there).

One joint-rate-limiter step is some fifty operations on 6-vectors: as NumPy calls it cost ~75 us
per arm and tick, compiled ~2 us. The arithmetic is the same, operation for operation, as the
NumPy form it replaced, so the commands are bit-identical (tests/test_limits.py compares them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)

# bits of the returned flags
ACCELERATION_LIMITED = 1
JERK_LIMITED = 2
SPEED_SCALED = 4
POSITION_BRAKED = 8


@_jit
def rate_limit_step(w, q, use_q, v, a_prev, a_max, j_max, qdot_max, q_min, q_max, brake_delay, T, margin):
    """(qdot (n,), a (n,), flags): one tick of the limiter from the wanted velocity w (finite, (n,)),
    the measured q (used when use_q), the previous command v and acceleration a_prev."""
    n = w.shape[0]
    w = w.copy()
    own = np.zeros(n, dtype=np.bool_)
    braked = False
    if use_q:
        for i in range(n):
            ac = a_max[i] * brake_delay[i]
            up_d = max(q_max[i] - q[i] - margin, 0.0)
            down_d = max(q[i] - q_min[i] - margin, 0.0)
            up = math.sqrt(ac * ac + 2.0 * a_max[i] * up_d) - ac
            down = math.sqrt(ac * ac + 2.0 * a_max[i] * down_d) - ac
            capped = min(max(w[i], -down), up)
            if capped != w[i] or v[i] > up or v[i] < -down:
                own[i] = True
                braked = True
            w[i] = capped
    e = w - v
    s = 1.0
    s_joint = np.ones(n)
    any_common = False
    for i in range(n):
        ae = abs(e[i])
        if ae > 1e-15:
            jm = j_max[i]
            half = 0.5 * jm * T
            brake = math.sqrt(half * half + 2.0 * jm * ae) - half
            bound = min(1.0, min(a_max[i], brake) * T / ae)
            s_joint[i] = bound
            if not (braked and own[i]):
                if not any_common or bound < s:
                    s = bound
                any_common = True
    if not any_common:
        s = 1.0
    target = np.empty(n)
    for i in range(n):
        if braked:
            target[i] = (s_joint[i] if own[i] else s) * e[i] / T
        else:
            target[i] = (s / T) * e[i]
    change = target - a_prev
    r = 1.0
    r_joint = np.ones(n)
    big = False
    for i in range(n):
        if abs(change[i]) > j_max[i] * T:
            r_joint[i] = j_max[i] * T / abs(change[i])
            big = True
    if big:
        r = 1.0
        r_common = 1.0
        first_common = True
        for i in range(n):
            r = min(r, r_joint[i])
            if not own[i]:
                r_common = r_joint[i] if first_common else min(r_common, r_joint[i])
                first_common = False
        for i in range(n):
            if braked:
                change[i] = (r_joint[i] if own[i] else r_common) * change[i]
            else:
                change[i] = r * change[i]
    a = a_prev + change
    qdot = np.empty(n)
    excess = 0.0
    for i in range(n):
        a[i] = min(max(a[i], -a_max[i]), a_max[i])
        qdot[i] = v[i] + T * a[i]
        excess = max(excess, abs(qdot[i]) / qdot_max[i])
    flags = 0
    if excess > 1.0 + 1e-12:
        for i in range(n):
            qdot[i] = qdot[i] / excess
            a[i] = (qdot[i] - v[i]) / T
        flags |= SPEED_SCALED
    if s < 1.0 - 1e-12:
        flags |= ACCELERATION_LIMITED
    if r < 1.0 - 1e-12:
        flags |= JERK_LIMITED
    if braked:
        flags |= POSITION_BRAKED
    return qdot, a, flags
