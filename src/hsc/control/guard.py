"""The controller's input bounds and output guard: never a NaN or infinite command.

Inputs (:func:`bounded_vector`, :func:`check_feature`): finite is not enough. A finite but absurd
entry (a master twist of 1e308 m/s, a feature at x = 1e200) overflows on the way (x^2, J^T J)
and ends as NaN. Every entry must satisfy |v| <= :data:`INPUT_BOUND` (1e6 in its unit: metres,
m/s, rad/s, or the normalised image coordinate). That is far above anything physical (a real
image coordinate is |x| < ~2, a workspace a few metres, a master twist < ~1 m/s) and far below
where squares and products of a few such numbers overflow (1e6^2 * 1e6 = 1e18 << 1e308).
Out-of-bound input raises :class:`~hsc.errors.InvalidConfiguration` naming the input.

Outputs (:func:`guard_outputs`, run by :meth:`hsc.control.controller.SharedController.step`):
if H, either gradient, a law's joint velocities or the cue is non-finite, the tick's command
becomes the safe one: zero joint-velocity demand for both arms (then still through the rate
limits, so the arms decelerate within their acceleration and jerk limits) and zero cue, with
:attr:`~hsc.control.status.ControlStatus.OUTPUT_GUARDED` set. If the limited command is still
non-finite (a limiter's state was poisoned), the command is zero and the limiters are reset.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from hsc.errors import InvalidConfiguration
from hsc.validation import finite_vector

__all__ = ["INPUT_BOUND", "all_finite", "bounded_vector", "check_feature", "guard_outputs"]

INPUT_BOUND = 1e6  # [unit of the input] largest |entry| accepted (module docstring)


def bounded_vector(value: object, n: int, what: str) -> np.ndarray:
    """``value`` as a contiguous float (n,) array with every |entry| <= INPUT_BOUND, else InvalidConfiguration."""
    return finite_vector(value, n, what, bound=INPUT_BOUND)  # a new contiguous array: one kernel signature


def check_feature(x: float, y: float, Z: float, what: str = "observation.feature_b") -> None:
    """A measured feature (x, y [-], Z [m]) within the bound (NaN and inf are refused too)."""
    for name, value in (("x", x), ("y", y), ("Z", Z)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not abs(value) <= INPUT_BOUND:
            # the comparison is also False for NaN
            raise InvalidConfiguration(f"{what}.{name} must be a finite number of magnitude <= {INPUT_BOUND:g}, "
                                       f"got {value!r}")


def all_finite(*values: float | np.ndarray) -> bool:
    """Whether every number and every array entry is finite (one cheap sum each)."""
    for value in values:
        total = value if isinstance(value, float | int) else sum(np.asarray(value).ravel().tolist())
        # an overflowing sum of finite entries is not a non-finite entry: look closer then
        if not math.isfinite(total) and (isinstance(value, float | int) or not np.all(np.isfinite(value))):
            return False
    return True


def guard_outputs(qdot_a: np.ndarray, qdot_b: np.ndarray,
                  force: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """None when the laws' outputs are all finite; else the safe (qdot_a, qdot_b, master force) =
    zeros of the same shapes. (H and its gradients are checked once before the laws run.)"""
    if all_finite(qdot_a, qdot_b, force):
        return None
    return np.zeros(qdot_a.shape), np.zeros(qdot_b.shape), np.zeros(6)
