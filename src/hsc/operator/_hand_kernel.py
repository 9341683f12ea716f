"""Compiled hand model of :class:`hsc.operator.hand.Hand` and its coupling to the master device (eq 2).

The maths is documented in :class:`hsc.operator.hand.Hand`; this module runs it at the master rate
without Python overhead. :func:`drive_device` integrates ``ticks`` master ticks of hand + device
in one call: per tick the hand wrench f_h from the current handle state, the faded cue f_m, then
one :func:`hsc.devices._master_dynamics_kernel.master_step`, with the cue passed through the energy tank of
:mod:`hsc.tank` (exact accounting: a tick whose cue work would take the tank below its floor is
stepped again with the cue scaled down). The trial loop calls it once per control period.

Layouts (flat float arrays):

- hand state ``hs`` (HS_SIZE,): equilibrium position x_e (3,), R_e row-major (9,), equilibrium
  twist v_e (6,), commanded twist (6,), hand clock [s], brace wrench (6,), brace start [s],
  brace duration [s], brace share done [-];
- hand parameters ``hp``: K (6,), B (6,), neuromuscular bandwidth [rad/s], lock relax time [s],
  tremor amplitude [m], number of tremor components n, then omega (3 n,) [rad/s] and phase
  (3 n,) [rad], both row-major (axis, component);
- device state and parameters: the layouts of :mod:`hsc.devices._master_dynamics_kernel` (``X_*``,
  ``P_*``); the device hands out its own state (``MasterDevice.coupling``), which :func:`drive_device`
  writes only once every tick succeeded;
- tank state and parameters: the layouts of :mod:`hsc.tank`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hsc import tank as _tank
from hsc.devices import _master_dynamics_kernel as _mk

_jit = njit(cache=True, nogil=True)

# hand state offsets
H_XE = 0
H_RE = 3
H_VE = 12
H_CMD = 18
H_TIME = 24
H_BRACE = 25
H_BRACE_START = 31
H_BRACE_DURATION = 32
H_BRACE_DONE = 33
HS_SIZE = 34

# hand parameter offsets
HP_K = 0
HP_B = 6
HP_BANDWIDTH = 12
HP_LOCK_RELAX = 13
HP_TREMOR_AMPLITUDE = 14
HP_TREMOR_N = 15
HP_TREMOR = 16  # omega (3 n,), then phase (3 n,)

# result of drive_device: f_h sum (6,), f_m sum (6,) (as rendered, after the tank), human work [J],
# status, failed tick, cue work on the port [J], smallest tank scale [-]
D_FH = 0
D_FM = 6
D_WORK = 12
D_STATUS = 13
D_TICK = 14
D_CUE_WORK = 15
D_SCALE = 16
D_SIZE = 17
TANK_RETRIES = 3  # scaled re-steps before a refused tick is rendered without cue


@_jit
def _rotate_left(r0, r1, r2, R, E, T):
    """R <- exp(skew(r)) @ R, row-major (9,) arrays; E, T scratch (9,)."""
    _mk.so3_exp_flat(r0, r1, r2, E)
    _mk.mat3_product(E, R, T, False)
    for i in range(9):
        R[i] = T[i]


@_jit
def _log_of_product_transposed(A, B, G, out, o):
    """out[o:o+3] = log(A @ B^T) for row-major (9,) A, B; G scratch (9,)."""
    _mk.mat3_product(A, B, G, True)
    _mk.so3_log_flat(G, out, o)


@_jit
def hand_wrench(hs, hp, x, prm, dt, f):
    """Advance the hand by ``dt`` [s] against the device state ``x`` and write f_h (6,) into ``f``."""
    E = np.empty(9)
    T = np.empty(9)
    G = np.empty(9)
    r = np.empty(3)
    R_e = hs[H_RE:H_RE + 9]  # a view: rotations below update the state in place
    # first-order neuromuscular lag of the equilibrium twist
    lag = 1.0 - math.exp(-dt * hp[HP_BANDWIDTH])
    for i in range(6):
        hs[H_VE + i] += (hs[H_CMD + i] - hs[H_VE + i]) * lag
    for i in range(3):
        hs[H_XE + i] += dt * hs[H_VE + i]
    _rotate_left(dt * hs[H_VE + 3], dt * hs[H_VE + 4], dt * hs[H_VE + 5], R_e, E, T)
    hs[H_TIME] += dt
    now = hs[H_TIME]
    # anticipatory brace: shift the equilibrium by -wrench / K as the expected force fades in
    if hs[H_BRACE_DONE] < 1.0:
        if hs[H_BRACE_DURATION] <= 0.0:
            share = 1.0
        else:
            share = min(1.0, (now - hs[H_BRACE_START]) / hs[H_BRACE_DURATION])
        step = share - hs[H_BRACE_DONE]
        hs[H_BRACE_DONE] = share
        for i in range(3):
            hs[H_XE + i] -= step * hs[H_BRACE + i] / hp[HP_K + i]
        _rotate_left(-step * hs[H_BRACE + 3] / hp[HP_K + 3], -step * hs[H_BRACE + 4] / hp[HP_K + 4],
                     -step * hs[H_BRACE + 5] / hp[HP_K + 5], R_e, E, T)
    R = x[_mk.X_ROTATION:_mk.X_ROTATION + 9]
    # on locked axes the equilibrium relaxes toward the handle
    if prm[_mk.P_ANY_LOCK] != 0.0:
        relax = dt / hp[HP_LOCK_RELAX]
        for i in range(3):
            if prm[_mk.P_LOCK_MASK + i] != 0.0:
                hs[H_XE + i] -= relax * (hs[H_XE + i] - x[_mk.X_POSITION + i])
        if prm[_mk.P_LOCK_MASK + 3] != 0.0 or prm[_mk.P_LOCK_MASK + 4] != 0.0 or prm[_mk.P_LOCK_MASK + 5] != 0.0:
            _log_of_product_transposed(R_e, R, G, r, 0)
            _rotate_left(-relax * r[0] * prm[_mk.P_LOCK_MASK + 3], -relax * r[1] * prm[_mk.P_LOCK_MASK + 4],
                         -relax * r[2] * prm[_mk.P_LOCK_MASK + 5], R_e, E, T)
    # tremor: n sinusoids per axis moving the equilibrium
    n = int(hp[HP_TREMOR_N])
    a = hp[HP_TREMOR_AMPLITUDE]
    for i in range(3):
        dx = 0.0
        dv = 0.0
        for c in range(n):
            omega = hp[HP_TREMOR + i * n + c]
            arg = omega * now + hp[HP_TREMOR + 3 * n + i * n + c]
            dx += math.sin(arg)
            dv += omega * math.cos(arg)
        f[i] = (hp[HP_K + i] * (hs[H_XE + i] + a * dx - x[_mk.X_POSITION + i])
                + hp[HP_B + i] * (hs[H_VE + i] + a * dv - x[_mk.X_TWIST + i]))
    _log_of_product_transposed(R_e, R, G, r, 0)
    for i in range(3):
        f[3 + i] = hp[HP_K + 3 + i] * r[i] + hp[HP_B + 3 + i] * (hs[H_VE + 3 + i] - x[_mk.X_TWIST + 3 + i])


@_jit
def _tank_tick(state, f, f_h, h, n_sub, prm, ts, tp, g):
    """One device tick with the cue ``f`` through the tank: the step result, with the rendered cue in
    ``g`` (6,), and the tank booked. A tick the tank refuses is stepped again at the scale that
    would exactly fit on a linear model of the cue work, halved up to TANK_RETRIES times, and
    finally without cue (which draws nothing, so it always fits)."""
    step = _mk.master_step(state, f, f_h, h, n_sub, prm)
    if step[_mk.O_STATUS] != _mk.STATUS_OK:
        return step
    wanted = step[_mk.O_CUE_WORK]
    alpha = 1.0
    if _tank.accepts(ts, tp, step[_mk.O_DAMPING_WORK], wanted):
        for i in range(6):
            g[i] = f[i]
    else:
        alpha = _tank.first_scale(ts, tp, step[_mk.O_DAMPING_WORK], wanted)
        for attempt in range(TANK_RETRIES + 1):
            if attempt == TANK_RETRIES:
                alpha = 0.0
            for i in range(6):
                g[i] = alpha * f[i]
            step = _mk.master_step(state, g, f_h, h, n_sub, prm)
            if step[_mk.O_STATUS] != _mk.STATUS_OK:
                return step
            if alpha == 0.0 or _tank.accepts(ts, tp, step[_mk.O_DAMPING_WORK], step[_mk.O_CUE_WORK]):
                break
            alpha *= 0.5
    _tank.commit(ts, tp, step[_mk.O_DAMPING_WORK], step[_mk.O_CUE_WORK], wanted, alpha)
    return step


@_jit
def drive_device(hs, hp, x, prm, f_m, t0, fade_from, fade_time, dt, ticks, n_sub, h, ts, tp):
    """``ticks`` master ticks of dt [s] from time t0 [s]: hand wrench, cue f_m (6,) scaled by the
    fade-in min(1, max(0, (t - fade_from) / fade_time)) at the end t of each tick, energy tank
    (``ts`` state, ``tp`` parameters, :mod:`hsc.tank`), device step.

    ``hs``, ``x`` and ``ts`` are updated in place only when every tick succeeded; the result holds
    the sums of f_h and of the rendered f_m over the ticks, the human port work [J], the status of
    :mod:`hsc.devices._master_dynamics_kernel`, the failed tick, the cue's port work [J] and the smallest tank
    scale of the period.
    """
    out = np.zeros(D_SIZE)
    hand = hs.copy()
    state = x.copy()
    tank = ts.copy()
    f_h = np.empty(6)
    f = np.empty(6)
    g = np.empty(6)
    scale = 1.0
    for k in range(ticks):
        t_end = t0 + (k + 1) * dt
        fade = (t_end - fade_from) / fade_time if fade_time > 0.0 else 1.0
        if not fade > 0.0:  # also before the first release (fade_from = inf)
            fade = 0.0
        elif fade > 1.0:
            fade = 1.0
        for i in range(6):
            f[i] = fade * f_m[i]
        hand_wrench(hand, hp, state, prm, dt, f_h)
        step = _tank_tick(state, f, f_h, h, n_sub, prm, tank, tp, g)
        if step[_mk.O_STATUS] != _mk.STATUS_OK:
            out[D_STATUS] = step[_mk.O_STATUS]
            out[D_TICK] = k
            return out
        for i in range(_mk.STATE_SIZE):
            state[i] = step[_mk.O_STATE + i]
        for i in range(6):
            out[D_FH + i] += f_h[i]
            out[D_FM + i] += g[i]
        out[D_WORK] += step[_mk.O_HUMAN_WORK]
        out[D_CUE_WORK] += step[_mk.O_CUE_WORK]
        if tank[_tank.T_SCALE] < scale:
            scale = tank[_tank.T_SCALE]
    out[D_SCALE] = scale
    for i in range(HS_SIZE):
        hs[i] = hand[i]
    for i in range(_mk.STATE_SIZE):
        x[i] = state[i]
    for i in range(_tank.TS_SIZE):
        ts[i] = tank[i]
    return out
