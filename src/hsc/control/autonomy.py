"""Autonomy levels of arm A near the object: which degrees of freedom of the gripper the autonomous
law takes and which the operator keeps (the paper's future work: how the number of autonomously
controlled DoF affects performance). ``ControlParams.autonomy`` names the level; docs/control.md
("Autonomy levels") derives each and says what was chosen.

Near the object (d < d_th, eq 11) the gripper twist in the gripper frame G splits into the pointing
task (the bearing p of eq 9 onto p_d, 2 DoF, L_p of eq 10) and its null space N = [n1 n2 n3 n4] of
eq 12: n1 = [p; 0] the approach along p, n2 = [0; p] the roll about p, n3 and n4 the two orbits
about the object. A level names the columns of N the autonomous law takes besides pointing; the
operator keeps the others through the rows of eq 11's Lambda that drive them:

    level                      autonomous (G frame)          operator: columns <- master axes    locked
    none                       nothing: eq 8 near the object all six (u = k_A T u_m)             --
    pointing (the paper)       k_A1 L_p^+ (p_d - p)          n1 n2 n3 n4 <- v_z w_z v_x v_y      w_x w_y
    pointing+roll              + k_A1 e_r n2                 n1 n3 n4    <- v_z v_x v_y          w_x w_y w_z
    pointing+approach          + c n1                        n2 n3 n4    <- w_z v_x v_y          v_z w_x w_y
    pointing+roll+approach     + k_A1 e_r n2 + c n1          n3 n4       <- v_x v_y              v_z w_x w_y w_z

with the roll error e_r = sin(m theta) / m [rad] (theta: the angle about p from the gripper's x axis
to the nearest face normal of the object across p; m = ``roll_symmetry``, 4 for a cube: e_r is zero
and stable at every face alignment and smooth everywhere) and the approach rate
c = clip(k_A1 (d - d_a), -v_a, v_a) [m/s] (d_a = ``approach_distance``, v_a = ``approach_speed``):
with the object at rest d_dot = -p^T v_G = -c.

The level's selection Lambda_l (4, 6) is eq 11's Lambda with the rows of the autonomous columns
zero, so N Lambda_l = N_l Lambda_r for the kept columns N_l and their rows Lambda_r: the law's
operator part k_A2 N Lambda_l u_m, the cue -k_M Lambda_l^T N^T J_A^-T grad H (eq 16 projected on
the kept columns) and the PHS of eq 22 (hsc.passivity.shared_near_form with N and Lambda_l) keep
the skew-symmetric interconnection of eqs 21-23 at every level. The autonomous terms lie in
null(L_p) and are orthogonal to the kept columns (n1, n2 are orthogonal to each other and to n3,
n4), so they neither disturb the pointing task nor move the gripper along what the operator drives;
at their steady state (p = p_d, e_r = 0, d = d_a) they vanish, as eq 11's alignment does in Sec. III.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hsc.control._operator_arm_kernels import LAMBDA_COMPONENTS
from hsc.errors import InvalidParameter
from hsc.params import AUTONOMY_LEVEL_NAMES

__all__ = ["AUTONOMY_LEVELS", "DEFAULT_AUTONOMY", "AutonomyLevel", "autonomy_level"]

APPROACH_COLUMN = 0  # n1 of eq 12
ROLL_COLUMN = 1  # n2 of eq 12


@dataclass(frozen=True)
class AutonomyLevel:
    """One autonomy level near the object (module docstring).

    Attributes:
        name: the level's name, as ``ControlParams.autonomy`` gives it.
        autonomous_columns: the columns of eq 12's N (0 = n1 approach, 1 = n2 roll) the autonomous law
            drives besides pointing; the orbits n3, n4 always stay with the operator.
        pointing: whether the autonomous law points the gripper at the object (eq 11); False only for
            ``none``, whose near phase is eq 8.
    """

    name: str
    autonomous_columns: tuple[int, ...]
    pointing: bool = True
    components: np.ndarray = field(init=False, repr=False, compare=False)
    selection: np.ndarray = field(init=False, repr=False, compare=False)
    locked_axes: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # components (4,) int: per column of N the master component that drives it (eq 11's Lambda), -1
        # where the autonomous law drives it (the compiled law's form of Lambda_l)
        components = np.array([-1 if c in self.autonomous_columns else LAMBDA_COMPONENTS[c] for c in range(4)],
                              dtype=np.int64)
        # selection: Lambda_l (4, 6), eq 11's Lambda with the rows of the autonomous columns zero
        selection = np.zeros((4, 6))
        for column, component in enumerate(components):
            if component >= 0:
                selection[column, component] = 1.0
        # locked_axes (6,) bool: the master axes no kept column uses, locked on the device near the
        # object (footnote 1 of the paper for the pointing level: w_x, w_y); none at level none (eq 8)
        locked = ~selection.any(axis=0) if self.pointing else np.zeros(6, dtype=bool)
        for name, value in (("components", components), ("selection", selection), ("locked_axes", locked)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def roll(self) -> bool:
        """Whether the autonomous law rolls the gripper about p onto the object's faces."""
        return ROLL_COLUMN in self.autonomous_columns

    @property
    def approach(self) -> bool:
        """Whether the autonomous law drives the distance d to the object."""
        return APPROACH_COLUMN in self.autonomous_columns


AUTONOMY_LEVELS: dict[str, AutonomyLevel] = {
    level.name: level for level in (
        AutonomyLevel("none", (), pointing=False),
        AutonomyLevel("pointing", ()),
        AutonomyLevel("pointing+roll", (ROLL_COLUMN,)),
        AutonomyLevel("pointing+approach", (APPROACH_COLUMN,)),
        AutonomyLevel("pointing+roll+approach", (APPROACH_COLUMN, ROLL_COLUMN)),
    )
}
DEFAULT_AUTONOMY = "pointing"  # the paper's eq 11
if tuple(AUTONOMY_LEVELS) != AUTONOMY_LEVEL_NAMES:  # the parameters validate against those names
    raise ImportError("hsc.control.autonomy's levels and hsc.params.AUTONOMY_LEVEL_NAMES differ")


def autonomy_level(name: str) -> AutonomyLevel:
    """The level called ``name`` (InvalidParameter lists the valid names)."""
    level = AUTONOMY_LEVELS.get(name.strip().lower()) if isinstance(name, str) else None
    if level is None:
        raise InvalidParameter(f"unknown autonomy level {name!r}; valid: {', '.join(AUTONOMY_LEVELS)}")
    return level
