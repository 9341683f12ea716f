"""Port-Hamiltonian forms (eq 19) of the three modalities' closed loops: full teleoperation (eq 21),
shared control near (eq 22) and far from the object (eq 23).

Assumptions and what breaks the skew-symmetric structure: see :mod:`hsc.passivity`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hsc.errors import InvalidConfiguration
from hsc.passivity._checks import checked_gain, finite_array, finite_matrix, square_matrix
from hsc.passivity.storage import INPUT_DIM


@dataclass(frozen=True, eq=False)
class PortHamiltonianForm:
    """A port-Hamiltonian system (eq 19) frozen at one state: ``x_dot = (J - R) dV/dx + g u``,
    ``y = g^T dV/dx``.

    Attributes:
        J: (N, N) interconnection; passivity needs ``J = -J^T``.
        R: (N, N) dissipation; passivity needs its symmetric part PSD.
        g: (N, m) input matrix (m = 6 for the builders: ``u = f_h``, ``y = u_m``).

    The arrays are stored as read-only float copies. For the builders' state ordering
    ``x = [p_m, q_A, q_B]`` the units of ``x_dot`` are [N, N m | rad/s | rad/s].
    """

    J: np.ndarray
    R: np.ndarray
    g: np.ndarray
    _drift: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        J = finite_matrix(self.J, None, None, "J")
        n = J.shape[0]
        if J.shape != (n, n) or n == 0:
            raise InvalidConfiguration(f"J must be square and non-empty, got {J.shape}")
        R = finite_matrix(self.R, n, n, "R")
        g = finite_matrix(self.g, n, None, "g")
        drift = J - R
        for name, array in (("J", J), ("R", R), ("g", g), ("_drift", drift)):
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def dim(self) -> int:
        """State dimension N."""
        return int(self.J.shape[0])

    @property
    def input_dim(self) -> int:
        """Port dimension m."""
        return int(self.g.shape[1])

    def _grad(self, grad_V: np.ndarray) -> np.ndarray:
        grad = np.asarray(grad_V, dtype=float)
        if grad.shape != (self.dim,):
            raise InvalidConfiguration(f"grad_V must have shape ({self.dim},), got {grad.shape}")
        return grad

    def xdot(self, grad_V: np.ndarray, f_h: np.ndarray) -> np.ndarray:
        """``x_dot = (J - R) dV/dx + g f_h`` (eq 19), (N,).

        Args:
            grad_V: dV/dx (N,) (:func:`energy_gradient`).
            f_h: port input (m,), the human wrench [N, N m] in W for the builders.
        """
        grad = self._grad(grad_V)
        u = np.asarray(f_h, dtype=float)
        if u.shape != (self.input_dim,):
            raise InvalidConfiguration(f"f_h must have shape ({self.input_dim},), got {u.shape}")
        result: np.ndarray = self._drift @ grad + self.g @ u
        if not np.all(np.isfinite(result)):
            raise InvalidConfiguration("x_dot is not finite (non-finite grad_V or f_h)")
        return result

    def output(self, grad_V: np.ndarray) -> np.ndarray:
        """``y = g^T dV/dx`` (eq 19), (m,); for the builders ``y = u_m`` [m/s, rad/s]."""
        result: np.ndarray = self.g.T @ self._grad(grad_V)
        return result

    def dissipated_power(self, grad_V: np.ndarray) -> float:
        """``dV/dx^T R dV/dx`` [W], the term subtracted in eq 20."""
        grad = self._grad(grad_V)
        return float(grad @ (self.R @ grad))

    def supplied_power(self, grad_V: np.ndarray, f_h: np.ndarray) -> float:
        """Port power ``y^T u = u_m^T f_h`` [W] (left side of eq 20)."""
        u = np.asarray(f_h, dtype=float)
        if u.shape != (self.input_dim,):
            raise InvalidConfiguration(f"f_h must have shape ({self.input_dim},), got {u.shape}")
        return float(self.output(grad_V) @ u)

    def skew_error(self) -> float:
        """``max |J + J^T|``: zero for a power-conserving interconnection."""
        return float(np.max(np.abs(self.J + self.J.T)))

    def min_dissipation_eigenvalue(self) -> float:
        """Smallest eigenvalue of ``(R + R^T) / 2``: >= 0 for a PSD dissipation."""
        return float(np.linalg.eigvalsh(0.5 * (self.R + self.R.T))[0])

    def check(self, tol: float = 1e-9) -> bool:
        """True when the form is a PHS: ``skew_error() <= tol * max(1, max|J|)`` and
        ``min_dissipation_eigenvalue() >= -tol * max(1, max|R|)`` (tolerances relative to the
        matrices' scale, so unit choices do not matter)."""
        tolerance = checked_gain("tol", tol, allow_zero=True)
        j_scale = max(1.0, float(np.max(np.abs(self.J))))
        r_scale = max(1.0, float(np.max(np.abs(self.R))))
        return (self.skew_error() <= tolerance * j_scale
                and self.min_dissipation_eigenvalue() >= -tolerance * r_scale)


def _slave_matrix(A_a: object) -> np.ndarray:
    A = finite_matrix(A_a, None, INPUT_DIM, "A_a")
    if A.shape[0] == 0:
        raise InvalidConfiguration("A_a must have at least one row (n_a >= 1)")
    return A


def _assemble(block12: np.ndarray, block21: np.ndarray, dissipation_A: np.ndarray | None,
              B_m: object, P_b: object) -> PortHamiltonianForm:
    """Block matrices of eqs 21-23 for x = [p_m (6), q_A (n_a), q_B (n_b)]."""
    n_a = block21.shape[0]
    B = square_matrix(B_m, INPUT_DIM, "B_m")
    P = finite_array(P_b, "P_b")
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise InvalidConfiguration(f"P_b must be square (n_b, n_b), got {P.shape}")
    n_b = P.shape[0]
    a, b = INPUT_DIM, INPUT_DIM + n_a
    n = b + n_b
    J = np.zeros((n, n))
    J[:a, a:b] = block12
    J[a:b, :a] = block21
    R = np.zeros((n, n))
    R[:a, :a] = B
    if dissipation_A is not None:
        R[a:b, a:b] = dissipation_A
    R[b:, b:] = P
    g = np.zeros((n, INPUT_DIM))
    g[:a] = np.eye(INPUT_DIM)
    return PortHamiltonianForm(J, R, g)


def teleoperation_form(A_a: np.ndarray, B_m: np.ndarray, P_b: np.ndarray, k: float) -> PortHamiltonianForm:
    """Closed loop of full teleoperation as a PHS, eq 21 (``k_M = k_A = k``).

    ``J = [0, -k A_a^T, 0; k A_a, 0, 0; 0, 0, 0]``, ``R = blockdiag(B_m, 0, P_b)``,
    ``g = [I; 0; 0]``. The (1,2) block is the cue of eq 15 (``f_m = -k A_a^T grad_qA H``), the
    (2,1) block the controller of eq 8 (``q_A_dot = A_a u_A``, ``u_A = k u_m``).

    Args:
        A_a: (n_a, 6) twist-to-joint-velocity map of manipulator A (``J_A^-1`` or a damped
            inverse) [rad/m | rad/rad].
        B_m: master viscous friction (6, 6) or its diagonal (6,) [N s/m, N m s/rad].
        P_b: (n_b, n_b) null-space action of manipulator B, ``k_B2 P`` (eq 7) [rad^2/(J s)].
        k: matched gain ``k_M = k_A`` > 0 [-].
    """
    A = _slave_matrix(A_a)
    gain = checked_gain("k", k)
    return _assemble(-gain * A.T, gain * A, None, B_m, P_b)


def shared_near_form(A_a: np.ndarray, N: np.ndarray, Lambda: np.ndarray, B_m: np.ndarray, P_b: np.ndarray,
                     k: float) -> PortHamiltonianForm:
    """Closed loop of shared control near the object (d < d_th) as a PHS, eq 22
    (``k_M = k_A2 = k``, primary task at ``p = p_d``).

    ``J = [0, -k Lambda^T N^T A_a^T, 0; k A_a N Lambda, 0, 0; 0, 0, 0]``,
    ``R = blockdiag(B_m, 0, P_b)``. The (1,2) block is the cue of eq 16, the (2,1) block the
    teleoperated part of eq 11.

    Args:
        A_a: (n_a, 6) as in :func:`teleoperation_form`.
        N: (6, r) null-space basis of the pointing task (eq 12: r = 4, columns n_1..n_4).
        Lambda: (r, 6) selection of the master twist components (eq 11).
        B_m, P_b: as in :func:`teleoperation_form`.
        k: matched gain ``k_M = k_A2`` > 0 [-].
    """
    A = _slave_matrix(A_a)
    Nm = finite_matrix(N, INPUT_DIM, None, "N")
    L = finite_matrix(Lambda, Nm.shape[1], INPUT_DIM, "Lambda")
    gain = checked_gain("k", k)
    block12 = -gain * (L.T @ (Nm.T @ A.T))  # eq 16
    block21 = gain * (A @ (Nm @ L))  # eq 11
    return _assemble(block12, block21, None, B_m, P_b)


def shared_far_form(A_a: np.ndarray, S: np.ndarray, Z: np.ndarray, B_m: np.ndarray, P_b: np.ndarray, k: float,
                    k_A2: float) -> PortHamiltonianForm:
    """Closed loop of shared control far from the object (d >= d_th) as a PHS, eq 23
    (``k_M = k_A1 = k``).

    ``J = [0, -k S A_a^T, 0; k A_a S, 0, 0; 0, 0, 0]``,
    ``R = blockdiag(B_m, k_A2 A_a Z A_a^T, P_b)``. The (1,2) block is the cue of eq 17, the
    (2,1) block the teleoperated part of eq 13 and the q_A dissipation its autonomous part
    ``-k_A2 Z J_A^-T grad_qA H``. The paper writes ``k J_A^-1 S^T`` for the (2,1) block; the
    controller's ``k A_a S`` equals it for the symmetric selection of eq 14, and an asymmetric
    S shows up as a non-zero :meth:`PortHamiltonianForm.skew_error`.

    Args:
        A_a: (n_a, 6) as in :func:`teleoperation_form`.
        S: (6, 6) selection of the teleoperated components (eq 14: ``diag(I3, 0)``).
        Z: (6, 6) selection of the autonomous components (eq 14: ``diag(0, I3)``).
        B_m, P_b: as in :func:`teleoperation_form`.
        k: matched gain ``k_M = k_A1`` > 0 [-].
        k_A2: gain of the autonomous orientation >= 0 [rad/(N m s)].
    """
    A = _slave_matrix(A_a)
    Sm = finite_matrix(S, INPUT_DIM, INPUT_DIM, "S")
    Zm = finite_matrix(Z, INPUT_DIM, INPUT_DIM, "Z")
    gain = checked_gain("k", k)
    gain2 = checked_gain("k_A2", k_A2, allow_zero=True)
    block12 = -gain * (Sm @ A.T)  # eq 17
    block21 = gain * (A @ Sm)  # eq 13, teleoperated part
    dissipation = gain2 * (A @ (Zm @ A.T))  # eq 13, autonomous part
    return _assemble(block12, block21, dissipation, B_m, P_b)
