"""Passivity of the closed loop (paper Sec. III, eqs 18-23): storage function, port-Hamiltonian
forms of the three modalities, and an online monitor of inequality (20).

One module per job: :mod:`~hsc.passivity.storage` (V of eq 18, dV/dx, the master port's storage),
:mod:`~hsc.passivity.forms` (the PHS of eq 19 and its builders for eqs 21-23),
:mod:`~hsc.passivity.monitor` (inequality 20 online, the per-trial summary); the names below are
re-exported here.

Pure computation: nothing here imports the simulator; callers pass the matrices and samples.

State, frames and units
-----------------------
The closed-loop state is ``x = [p_m (6), q_A (n_a), q_B (n_b)]`` (``N = 6 + n_a + n_b``), with

- ``p_m = M_m u_m`` the master momentum (6,) [kg m/s, kg m^2/s], ``u_m = [v, omega]`` the handle
  twist [m/s, rad/s] in the device frame W (see :mod:`hsc.devices.master_dynamics`);
- ``q_A`` (n_a,), ``q_B`` (n_b,) the joint vectors of the two velocity-controlled slaves
  [rad or m]. ``n_a`` and ``n_b`` are arbitrary (the paper's arms have 6); ``n_b = 0`` is allowed.

The storage function is eq 18, ``V = p_m^T M_m^-1 p_m / 2 + H(q_A, q_B)`` [J], so
``dV/dx = [u_m, grad_qA H, grad_qB H]`` ([m/s, rad/s], [J/rad or J/m]) -- see
:func:`energy_gradient`. The input is the human wrench ``f_h`` (6,) [N, N m] in W and the
input matrix is ``g = [I_6; 0; 0]`` (N, 6), so the PHS output ``y = g^T dV/dx`` is ``u_m``
(eq 19) and the port power is ``u_m^T f_h`` [W].

In the builders ``A_a`` (n_a, 6) stands for the paper's ``J_A^-1``: the controller's map from
a commanded gripper twist ``u_A`` to joint velocities, ``q_A_dot = A_a u_A``. For a square
invertible Jacobian it is ``J_A^-1``; for a redundant or near-singular arm it is whatever
(damped) inverse the controller uses. The force cues' ``J_A^-T`` is then ``A_a^T`` -- the
structure is skew-symmetric only when the cue uses the transpose of the *same* map.
The gains ``k`` are dimensionless (``u_A = k u_m``); ``k_A2`` [rad/(N m s)] maps the
rotational part of ``A_a^T grad H`` (a torque) to an angular velocity (eq 13).

Every builder computes the (1,2) block from the force cue (eqs 15-17) and the (2,1) block from
the slave controller (eqs 8, 11, 13) *separately*, so :meth:`PortHamiltonianForm.skew_error`
measures how well the two actually match (floating-point rounding, ~1e-16 relative, when
``k_M = k_A = k``); it is not zero by construction.

Assumptions of Sec. III (what the PHS forms do and do not cover)
----------------------------------------------------------------
- The primary tasks are at steady state: ``s = s_d`` in eq 7 (so manipulator B only runs its
  null-space action ``q_B_dot = -k_B2 P grad_qB H``; pass ``P_b = k_B2 P``, symmetric PSD
  (n_b, n_b) [rad^2/(J s)]) and ``p = p_d`` in eq 11 (the ``k_A1 L_p^+ (p_d - p)`` term vanishes).
  While a primary task is converging (or tracking a moving target), its term moves the slave
  independently of the master and its power ``grad H^T q_dot`` is sign-indefinite: it is not
  part of these forms.
- Both slaves are ideal velocity-controlled robots, i.e. integrators ``q_dot = command``
  (no tracking error, no joint dynamics); the master is eq 2 with ``C_m = 0`` (see
  :mod:`hsc.devices.master_dynamics`) and the walls / axis locks of the device are left out.
- Gains are matched: ``k_M = k_A`` (eq 21), ``k_M = k_A2`` (eq 22), ``k_M = k_A1`` (eq 23).
- Controller switching between the near (d < d_th) and far shared-control modes is *not*
  covered (footnote 2). ``V`` itself is the same function in every mode, so a switch does not
  make ``V`` jump; what the analysis leaves out is what surrounds a switch: the primary task of
  the new mode is not at steady state right after it, and the master axis lock of footnote 1
  engages or releases with spring energy of its own. The paper points to energy tanks [29] if
  this matters; :class:`PassivityMonitor` measures it.
- Continuous time. A sampled (100 Hz - 1 kHz) zero-order-hold implementation is only
  approximately passive; :class:`PassivityMonitor` measures the discrete energy balance.

What breaks the structure
-------------------------
- Gain mismatch ``k_M != k_A``: the (1,2) block is ``-k_M A_a^T`` but the (2,1) block is
  ``k_A A_a``, so ``J + J^T != 0`` and ``dV/dx^T J dV/dx = (k_A - k_M) grad_qA H^T A_a u_m`` is
  no longer zero: energy is created whenever that term is positive, e.g. for ``k_M > k_A``
  while the cue pushes the handle away from a constraint (the master gains more kinetic
  energy than ``H`` releases).
- Velocity-limit scaling of the slave: if the slave command is scaled, ``q_A_dot = sigma k A_a
  u_m`` with ``0 < sigma < 1``, but the force cue is not, the power the cue delivers to the
  master (``-k u_m^T A_a^T grad H``) and the power drawn from ``H`` by the slave motion
  (``sigma k grad H^T A_a u_m``) no longer cancel: it is the gain mismatch above with an
  effective ``k_A = sigma k < k_M``. Scaling the cue by the same ``sigma`` (a state-dependent
  ``J(x)`` is allowed) restores skew-symmetry.
- Force saturation of the cue: the device renders ``sat(f_m)`` while the slave still moves
  with the full ``k A_a u_m``; the cross terms then sum to ``u_m^T (sat(f_m) - f_m)``, positive
  whenever the handle moves against a clipped cue (e.g. the operator pushes toward a
  constraint): ``H`` rises faster than the work done against the rendered force, so ``V`` can
  exceed ``V(0) + int u_m^T f_h dt``.
"""

from __future__ import annotations

from hsc.passivity.forms import PortHamiltonianForm, shared_far_form, shared_near_form, teleoperation_form
from hsc.passivity.monitor import IntegrationRule, PassivityMonitor
from hsc.passivity.storage import INPUT_DIM, energy_gradient, master_port_energy, stored_energy

__all__ = [
    "INPUT_DIM",
    "IntegrationRule",
    "PassivityMonitor",
    "master_port_energy",
    "PortHamiltonianForm",
    "energy_gradient",
    "shared_far_form",
    "shared_near_form",
    "stored_energy",
    "teleoperation_form",
]
