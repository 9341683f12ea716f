"""The storage function V of the closed loop, eq 18, its gradient dV/dx, and the storage at the
master port that inequality (20) is checked with when the cue runs through the energy tank.

State ordering, frames and units: see :mod:`hsc.passivity`.
"""

from __future__ import annotations

import numpy as np

from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.passivity._checks import finite_array, finite_scalar, finite_vector

INPUT_DIM = 6  # dimension of the port (u_m, f_h): a 6-DoF master
_SYMMETRY_RTOL = 1e-9  # relative asymmetry accepted in M_m


def _inverse_mass_apply(M_m: object, p: np.ndarray) -> np.ndarray:
    """M_m^-1 p for a symmetric positive-definite M_m given as (m, m) or its diagonal (m,)."""
    size = p.shape[0]
    M = finite_array(M_m, "M_m")
    if M.shape == (size,):
        if not np.all(M > 0.0):
            raise InvalidParameter(f"M_m must be positive definite, got diagonal {M}")
        return p / M
    if M.shape != (size, size):
        raise InvalidConfiguration(f"M_m must have shape ({size}, {size}) or ({size},), got {M.shape}")
    scale = float(np.max(np.abs(M))) if M.size else 0.0
    if float(np.max(np.abs(M - M.T))) > _SYMMETRY_RTOL * scale:
        raise InvalidParameter("M_m must be symmetric")
    try:
        L = np.linalg.cholesky(M)
    except np.linalg.LinAlgError as exc:
        raise InvalidParameter("M_m must be positive definite") from exc
    return np.linalg.solve(L.T, np.linalg.solve(L, p))


def stored_energy(p_m: np.ndarray, M_m: np.ndarray, H: float) -> float:
    """Total energy of eq 18, ``V = p_m^T M_m^-1 p_m / 2 + H`` [J].

    Args:
        p_m: master momentum (6,) [kg m/s, kg m^2/s] (``MasterDevice.momentum()``).
        M_m: master inertia (6, 6) [kg, kg m^2], symmetric positive definite, or its
            diagonal (6,) (``MasterDevice.mass_matrix()``, ``MasterParams.mass_diagonal()``).
        H: constraint cost ``H(q_A, q_B)`` of eq 6 [J].

    Raises:
        InvalidConfiguration: wrong shapes or non-finite entries.
        InvalidParameter: M_m not symmetric positive definite.
    """
    p = finite_vector(p_m, INPUT_DIM, "p_m")
    h = finite_scalar(H, "H")
    return 0.5 * float(p @ _inverse_mass_apply(M_m, p)) + h


def energy_gradient(p_m: np.ndarray, M_m: np.ndarray, grad_qA_H: np.ndarray,
                    grad_qB_H: np.ndarray) -> np.ndarray:
    """``dV/dx = [M_m^-1 p_m, grad_qA H, grad_qB H]`` (N,) of eq 18 for the ordering of eqs 21-23.

    Args:
        p_m: (6,) [kg m/s, kg m^2/s]; M_m: (6, 6) or its diagonal (6,) [kg, kg m^2].
        grad_qA_H: (n_a,) [J/rad or J/m]; grad_qB_H: (n_b,) (n_b may be 0).

    Returns:
        (6 + n_a + n_b,): ``u_m`` [m/s, rad/s] followed by the two gradients.
    """
    p = finite_vector(p_m, INPUT_DIM, "p_m")
    gA = finite_vector(grad_qA_H, None, "grad_qA_H")
    gB = finite_vector(grad_qB_H, None, "grad_qB_H")
    return np.concatenate([_inverse_mass_apply(M_m, p), gA, gB])


def master_port_energy(kinetic: float, potential: float, tank_energy: float = 0.0) -> float:
    """Storage [J] of eq 20 at the master port: the master's kinetic energy (first term of eq 18),
    the energy of its walls and lock springs, and the level of the cue's energy tank (hsc.tank).

    With the tank on, ``PassivityMonitor`` fed with this storage and the human port work
    (``HandDrive.human_work``) sees no surplus beyond the device's spring discretisation: the cue
    can only give back energy the tank holds. ``H`` is not part of it: what H gains from arm B, the
    primary tasks and contacts does not pass through the master port (docs/passivity.md); the
    full storage of eq 18 is ``kinetic + potential + H``.
    """
    return float(kinetic) + float(potential) + float(tank_energy)
