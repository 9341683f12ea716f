"""The participant's interface inversion (docs/human-model.md, "Interface knowledge"): from the map G
the controller publishes with each Command (:class:`hsc.control.interface_map.InterfaceMap`, eqs 8,
11, 13), the handle twist that moves the gripper as wanted.

The operator is an expert of the interface: it reads the phase's map from the Command and evaluates it
on the scene it sees (its delayed percept: the near phase's bearing of eq 9 from the seen gripper and
cube) and in the view it believes in (a novice's turned master frame, hsc.operator.population). It
picks the handle twist by weighted, regularised least squares, ``argmin |W (G u - u_d)|^2 + mu^2 |u|^2``
with W = diag(1 I3, ROTATION_WEIGHT I3) [-, m/rad] and mu = REGULARISATION.

Frames: handle twists in the master frame M (= the device workspace W), gripper twists in world axes.
"""

from __future__ import annotations

import numpy as np

from hsc.control.interface_map import InterfaceMap
from hsc.errors import InvalidParameter

__all__ = ["REGULARISATION", "ROTATION_WEIGHT", "InterfaceInversion", "handle_twist", "least_squares_map"]

ROTATION_WEIGHT = 0.03  # [m/rad] weight of gripper rotation errors in the least squares
REGULARISATION = 0.02  # [-] Tikhonov term of the least squares (gains are ~2)

_LSQ_WEIGHTS = np.array([1.0, 1.0, 1.0] + [ROTATION_WEIGHT] * 3) ** 2  # W^2 of handle_twist


def least_squares_map(G: np.ndarray) -> np.ndarray:
    """(G^T W^2 G + mu^2 I)^-1 G^T W^2 (6, 6): the map from wanted gripper twist to handle twist of
    :func:`handle_twist`."""
    GtW = G.T * _LSQ_WEIGHTS
    return np.linalg.solve(GtW @ G + REGULARISATION**2 * np.eye(6), GtW)


def handle_twist(G: np.ndarray, u_gripper: np.ndarray) -> np.ndarray:
    """Least-squares handle twist (6,) [m/s, rad/s, M] for the wanted gripper twist ``u_gripper`` (6,)
    [world] through G (module docstring). T: the angular rows carry the wanted rotation; S: wanted
    rotations are roll only, other rotations are wanted zero."""
    return least_squares_map(G) @ u_gripper


class InterfaceInversion:
    """The operator's use of the published map, for one trial.

    Args:
        R_world_master: the view the operator believes in (master frame -> world; None: identity).
            An expert's is the controller's; a novice's is turned (hsc.trial.make_participant).

    The constant maps (eq 8, eq 13, the near fallback) depend on the gain and the view only: they and
    their least-squares maps are kept per (phase, fallback, gain) for the trial.
    """

    def __init__(self, R_world_master: np.ndarray | None = None) -> None:
        R = None if R_world_master is None else np.asarray(R_world_master, dtype=float)
        if R is not None and (R.shape != (3, 3) or not np.all(np.isfinite(R))
                              or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0):
            raise InvalidParameter("R_world_master (the operator's view) must be a 3x3 rotation matrix")
        self.R_world_master = R
        self._constant: dict[tuple[object, ...], tuple[np.ndarray, np.ndarray]] = {}

    def maps(self, interface: InterfaceMap, T_world_gripper: np.ndarray,
             p_world_object: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(G, its least-squares map, or None where G follows the bearing) for the gripper and object
        the operator sees (world)."""
        if interface.follows_bearing:
            return interface.at(T_world_gripper, p_world_object, self.R_world_master), None
        key = (interface.mode, interface.translation_only, interface.gain)
        cached = self._constant.get(key)
        if cached is None:
            G = interface.at(T_world_gripper, p_world_object, self.R_world_master)
            cached = self._constant[key] = (G, least_squares_map(G))
        return cached
