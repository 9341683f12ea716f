"""The interface map arm A's law applies at a tick (eqs 8, 11, 13), published in
:attr:`hsc.control.controller.Command.interface`.

G (6, 6) maps the master twist u_m = [v; w] (master frame M) to the part of the gripper twist the law
commands for it (world axes, at the TCP); with T = blockdiag(R_world_master, R_world_master) and
T_g = blockdiag(R_world_gripper, R_world_gripper):

    TELEOP                          G = k_A T                   (eq 8)
    FAR                             G = k_A1 S T                (eq 13, S of eq 14)
    NEAR                            G = k_A2 T_g N Lambda_l     (eq 11, N of eq 12 at the bearing of eq 9,
                                                                 Lambda_l of the autonomy level)
    NEAR, d < hold_distance or held G = k_A2 S T                (eq 11's translation fallback)

The terms of the laws that do not depend on u_m (the far phase's descent, the near phase's alignment)
are not part of G; nor are the autonomy level's autonomous columns (hsc.control.autonomy), whose
rows of Lambda_l are zero (:attr:`InterfaceMap.autonomous_columns` names them). At level none the
near phase runs eq 8 and publishes TELEOP's map. When the stiffness bound scales the channel, the
slave gets G S u_m (:attr:`Command.channel_scaling` is that S); G here is the law's map before it.

:meth:`InterfaceMap.at` evaluates the same rule at another gripper pose and view: the simulated
participant (hsc.operator) uses it on the scene it sees (delayed) and the view it believes in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsc.control.kinematic_utils import twist_rotation
from hsc.control.operator_arm import S_TRANSLATION, SELECTION, bearing, shared_null_space
from hsc.control.status import Mode
from hsc.params import ControlParams

__all__ = ["InterfaceMap", "interface_map"]


@dataclass(frozen=True, slots=True)
class InterfaceMap:
    """Which map of eqs 8, 11, 13 arm A's law applied this tick (module docstring).

    Attributes:
        mode: the law's phase (TELEOP, FAR, NEAR).
        gain: [-] k_A (eq 8), k_A1 (eq 13) or k_A2 (eq 11 and its fallback).
        selection: the master-side selection: None (all six axes, eq 8), S of eq 14 (6, 6) (eq 13 and
            the fallback: translation only) or Lambda_l (4, 6) of the autonomy level (eq 11's Lambda at
            the paper's pointing level).
        translation_only: NEAR only: the target was too close (d < hold_distance) or held, so the law
            fell back to k_A2 S T (A_TARGET_TOO_CLOSE).
        null_space_world: T_g N (6, 4), the null-space basis of eq 12 applied this tick, world axes
            (NEAR with the bearing only; else None, also when unknown: a guarded tick).
        R_world_master: the controller's view, master frame -> world (None: identity).
        orbit_distance: [m] d0 of the scaled orbit directions of eq 12 (ControlParams.orbit_distance).
        hold_distance: [m] below this bearing distance eq 11 falls back to translation.
        autonomous_columns: NEAR with the bearing only: the columns of eq 12's N (0 = n1 approach,
            1 = n2 roll) the autonomy level's law drives instead of the operator (hsc.control.autonomy).
    """

    mode: Mode
    gain: float
    selection: np.ndarray | None
    translation_only: bool
    null_space_world: np.ndarray | None
    R_world_master: np.ndarray | None
    orbit_distance: float
    hold_distance: float
    autonomous_columns: tuple[int, ...] = ()

    @property
    def follows_bearing(self) -> bool:
        """Whether G changes with the gripper pose (eq 11 through the bearing) rather than being constant."""
        return self.mode is Mode.NEAR and not self.translation_only

    @property
    def matrix(self) -> np.ndarray:
        """G (6, 6) as applied this tick [m/s per m/s, rad/s per rad/s, world axes per master axes]."""
        if self.follows_bearing:
            if self.null_space_world is None:
                raise ValueError("this tick's null-space basis is unknown (guarded tick); use at()")
            return self.gain * (self.null_space_world @ self._near_selection)
        return self._constant(self.R_world_master)

    def at(self, T_world_gripper: np.ndarray, p_world_object: np.ndarray,
           R_world_master: np.ndarray | None) -> np.ndarray:
        """G (6, 6) of this tick's law for a gripper at ``T_world_gripper`` (4, 4, world), the object at
        ``p_world_object`` (3,) [m, world] and the view ``R_world_master`` (None: identity). The near
        phase takes the bearing (eq 9) of that pose, and falls back to translation when its distance
        is below ``hold_distance``, as the law does."""
        if self.mode is not Mode.NEAR or self.translation_only:
            return self._constant(R_world_master)
        p, d = bearing(T_world_gripper, p_world_object)
        if d < self.hold_distance:
            return self._constant(R_world_master, fallback=True)
        T_g = twist_rotation(T_world_gripper[:3, :3])
        return self.gain * (T_g @ shared_null_space(p, d, self.orbit_distance) @ self._near_selection)

    @property
    def _near_selection(self) -> np.ndarray:
        return SELECTION if self.selection is None else self.selection

    def _constant(self, R_world_master: np.ndarray | None, fallback: bool = False) -> np.ndarray:
        T = np.eye(6) if R_world_master is None else twist_rotation(np.asarray(R_world_master, dtype=float))
        if self.mode is Mode.TELEOP:
            return self.gain * T
        return self.gain * (S_TRANSLATION @ T)  # FAR (eq 13) and the near fallback share S of eq 14


def interface_map(mode: Mode, params: ControlParams, R_world_master: np.ndarray | None = None, *,
                  translation_only: bool = False, null_space_world: np.ndarray | None = None,
                  selection: np.ndarray | None = None, autonomous_columns: tuple[int, ...] = ()) -> InterfaceMap:
    """The :class:`InterfaceMap` of ``mode`` with the gains of ``params`` (``translation_only``: NEAR's
    fallback; ``null_space_world``: this tick's T_g N of eq 12, from the law; ``selection``: the
    autonomy level's Lambda_l, default eq 11's Lambda, and ``autonomous_columns`` the columns it leaves to
    the autonomous law)."""
    near = mode is Mode.NEAR and not translation_only
    if mode is Mode.TELEOP:
        gain, selection = params.k_A, None
    elif mode is Mode.FAR:
        gain, selection = params.k_A1, S_TRANSLATION
    else:
        gain, selection = params.k_A2, ((SELECTION if selection is None else selection) if near else S_TRANSLATION)
    return InterfaceMap(mode, float(gain), selection, bool(translation_only and mode is Mode.NEAR),
                        null_space_world if near else None, R_world_master, float(params.orbit_distance),
                        float(params.hold_distance), tuple(autonomous_columns) if near else ())
