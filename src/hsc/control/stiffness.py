"""The sampled-passivity bound of the haptic channel: the stiffness of H that the cue renders at
the master handle, kept below what a 100 Hz sample-and-hold can render passively.

Every mode couples master and slave through one map G (n_a x 6, joint velocity per master twist):

    TELEOP  G = k_A  A T              cue  f = -(k_M / k_A ) G^T grad_qA H       (eqs 8, 15)
    NEAR    G = k_A2 A N_w Lambda_l   cue  f = -(k_M / k_A2) G^T grad_qA H       (eqs 11, 16)
    FAR     G = k_A1 A S T            cue  f = -(k_M / k_A1) G^T grad_qA H       (eqs 13, 17)

(A the damped inverse of J_A, T = blockdiag(R_world_master, R_world_master), N_w the null-space
basis of eq 12 in world axes, Lambda_l the autonomy level's selection of hsc.control.autonomy;
at level none the near phase is TELEOP's; the too-close fallback is FAR's with k_A2). A handle displacement
dx moves the slave by G dx, so the cue changes by -K dx with the rendered stiffness

    K = (k_M / k) G^T (d^2 H / dq_A^2) G                     [N/m, N m/rad; master coordinates]

The controller samples the handle twist at T (10 ms), the slave integrates it over the period
and the cue is held until the next tick. For a handle with damping b this loop is passive only
while K < b / T (docs/control.md, "The limit cycle near the cube": Colgate and Schenkel's
b > K T / 2 for a sampled spring, with another T / 2 for the slave's integration of the sampled
velocity). Near arm B the orbit directions of eq 12 put some 23 rad of joint motion on one metre
of handle motion, and K reaches 3.4 kN/m: an 11 Hz limit cycle.

:func:`channel_scaling` returns the master-side map S that keeps ``S^T K S`` below the bound
``D = diag(b / T, b / T, b / T, b_r / T, b_r / T, b_r / T)``: with ``K~ = D^-1/2 K D^-1/2 = W diag(l) W^T``,
``S = D^-1/2 W diag(min(1, l^-1/2)) W^T D^1/2``. The controller then commands the slave with
``S u_m`` and sends ``S^T f``: law and cue keep using the same map (G S), so the
skew-symmetric interconnection of eqs 21-23 is unchanged and the power balance
``u_m^T f + grad H^T qdot_A = 0`` still holds exactly. Only directions whose stiffness exceeds
the bound are scaled, each by the square root of the excess; the others pass unchanged.

The Hessian is taken along the columns of G only (one-sided differences of grad_qA H, one
gradient evaluation per used master axis: 6 in TELEOP, 4 in NEAR, 3 in FAR). The term of K from
the change of G itself with q_A (geometric stiffness) is left out: along the trial it stays below
5 % of the Hessian term.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hsc.control.kinematic_utils import twist_rotation
from hsc.control.operator_arm import S_TRANSLATION, SELECTION, OperatorCommand
from hsc.control.status import Mode
from hsc.params import ControlParams

HESSIAN_STEP = 1e-5  # [rad] joint-space length of each difference step


def channel_map(mode: Mode, command: OperatorCommand, params: ControlParams,
                R_world_master: np.ndarray | None, too_close: bool) -> tuple[np.ndarray, float]:
    """G (n_a, 6) of the tick's mode and the slave gain k of that channel (module docstring)."""
    A = command.inverse
    if command.limit_yield is not None and mode is not Mode.TELEOP:  # the law's map after yielding to a limit
        return command.limit_yield.operator_map, command.limit_yield.gain
    if mode is Mode.NEAR and command.N_world is not None:
        selection = SELECTION if command.selection is None else command.selection  # the autonomy level's
        return params.k_A2 * (A @ (command.N_world @ selection)), params.k_A2
    T = np.eye(6) if R_world_master is None else twist_rotation(R_world_master)
    if mode is Mode.TELEOP:
        return params.k_A * (A @ T), params.k_A
    k = params.k_A2 if too_close else params.k_A1
    return k * (A @ (S_TRANSLATION @ T)), k


def rendered_stiffness(G: np.ndarray, grads_at: Callable[[np.ndarray], np.ndarray], grad0: np.ndarray,
                       q_a: np.ndarray, gain_ratio: float) -> np.ndarray:
    """K (6, 6), symmetric part of (k_M / k) G^T Hess G, Hess by one-sided differences along G's columns.

    ``grads_at(Q)`` returns grad_qA H (m, n_a) at the configurations Q (m, n_a) (arm B fixed; all the
    steps in one call); ``grad0`` at q_a. A column of G below 1e-12 gets no step (its Hessian column is 0).
    The two halves, for a caller that batches these steps with others: :func:`difference_steps` and
    :func:`stiffness_from_differences`.
    """
    used, h, Q = difference_steps(G, q_a)
    grads = grads_at(Q) if used else None
    return stiffness_from_differences(G, used, h, grads, grad0, gain_ratio)


def difference_steps(G: np.ndarray, q_a: np.ndarray) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The columns of G that get a difference step (norm not below 1e-12; a NaN column is stepped and
    refused by the configuration check), their step lengths h (m, 1) [rad / |column|] and the stepped
    configurations ``q_a + h * G[:, used].T`` (m, n_a) of :func:`rendered_stiffness`."""
    used, steps = [], []
    for i in range(G.shape[1]):
        g = G[:, i]
        norm = math.sqrt(float(g @ g))
        if not norm < 1e-12:
            used.append(i)
            steps.append(HESSIAN_STEP / norm)
    h = np.array(steps)[:, None]
    return used, h, q_a + h * G[:, used].T


def stiffness_from_differences(G: np.ndarray, used: list[int], h: np.ndarray, grads: np.ndarray | None,
                               grad0: np.ndarray, gain_ratio: float) -> np.ndarray:
    """K (6, 6) of :func:`rendered_stiffness` from grad_qA H ``grads`` (m, n_a) at the rows of
    :func:`difference_steps` (None when no column is used) and ``grad0`` at q_a."""
    HG = np.zeros_like(G)
    if used:
        HG[:, used] = ((grads - grad0) / h).T  # column i: (grad_i - grad0) / h_i
    K = gain_ratio * (G.T @ HG)
    return 0.5 * (K + K.T)


def stiffness_bound(params: ControlParams, period: float) -> np.ndarray:
    """D (6,): the largest rendered stiffness per master axis, b / T [N/m x3, N m/rad x3]."""
    return np.array([params.handle_damping] * 3 + [params.handle_rotational_damping] * 3) / period


def channel_scaling(K: np.ndarray, bound: np.ndarray) -> tuple[np.ndarray, bool]:
    """S (6, 6) with S^T K S <= diag(bound) (module docstring) and whether any direction was scaled."""
    root = np.sqrt(bound)
    K_n = K / np.outer(root, root)
    sym = 0.5 * (K_n + K_n.T)
    # Gershgorin: every eigenvalue lies below max_i (K_ii + sum_j!=i |K_ij|); below 1 none exceeds the
    # bound, and the eigendecomposition (most of this function's cost) is not needed: the same S = I
    if float((np.diag(sym) + (np.abs(sym).sum(axis=1) - np.abs(np.diag(sym)))).max()) < 1.0:
        return np.eye(K.shape[0]), False
    lam, W = np.linalg.eigh(sym)
    over = lam > 1.0
    if not over.any():
        return np.eye(K.shape[0]), False
    Wo = W[:, over]
    shrink = 1.0 - 1.0 / np.sqrt(lam[over])  # 1 - sigma per scaled direction
    S_n = np.eye(K.shape[0]) - (Wo * shrink) @ Wo.T
    return (S_n / root[:, None]) * root[None, :], True
