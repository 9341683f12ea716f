"""Haptic guidance: the master force cues of eqs 15-17, saturated at the device's limits.

    TELEOP (eq 15):  f_m = -k_M J_A^-T grad_qA H
    NEAR   (eq 16):  f_m = -k_M Lambda^T N^T J_A^-T grad_qA H   (Lambda: the autonomy level's Lambda_l,
                     so the cue is projected on the null-space columns the operator keeps; hsc.control.autonomy)
    FAR    (eq 17):  f_m = -k_M S J_A^-T grad_qA H

J_A^-T is the transpose of the same damped inverse A that maps u_A to qdot_A, and the cue is
taken back into the master frame with R_world_master^T, so each cue is the exact adjoint of
its control law (the skew-symmetric interconnection of eqs 21-23). The locks of the unused
master axes (footnote 1) are rendered by the device loop (hsc.devices.master_dynamics), not here.
"""

from __future__ import annotations

import numpy as np

from hsc.control import _guidance_kernels
from hsc.control.kinematic_utils import twist_rotation
from hsc.control.operator_arm import S_TRANSLATION, SELECTION, OperatorCommand
from hsc.control.status import Mode


def guidance_force(mode: Mode, command: OperatorCommand, grad_qa_H: np.ndarray, k_M: float,
                   R_world_master: np.ndarray | None = None) -> np.ndarray:
    """Unsaturated cue f_m (6,) [N, N m] in the master frame (view: identity if None).

    When the law yielded to a joint limit (``command.limit_yield``), its map of the master twist is X M
    (hsc.control.joint_limit_yield) and the cue is that map's adjoint, -(k_M / k) (X M)^T grad_qA H, k the
    phase's gain (k_A2 near and in the near fallback, k_A1 far): law and cue keep one map (eqs 21-23).
    """
    if command.limit_yield is not None and mode is not Mode.TELEOP:
        limit_yield = command.limit_yield
        return -(k_M / limit_yield.gain) * (limit_yield.operator_map.T @ grad_qa_H)
    wrench_world = command.inverse.T @ grad_qa_H  # J_A^-T grad H: wrench at the TCP, world axes
    if mode is Mode.NEAR and command.N_world is not None:
        selection = SELECTION if command.selection is None else command.selection
        return -k_M * (selection.T @ (command.N_world.T @ wrench_world))  # eq 16
    wrench_master = wrench_world if R_world_master is None else twist_rotation(R_world_master).T @ wrench_world
    if mode is Mode.TELEOP:
        return -k_M * wrench_master  # eq 15
    return -k_M * (S_TRANSLATION @ wrench_master)  # eq 17 (and the too-close fallback)


def saturated(force: np.ndarray, caps: np.ndarray) -> tuple[np.ndarray, bool]:
    """Per-axis clamp at the device caps (6,) [N, N m] (``hsc.devices.saturation.wrench_caps``), and
    whether it clamped."""
    return _guidance_kernels.clamp(np.ascontiguousarray(force, dtype=float), np.ascontiguousarray(caps, dtype=float))
