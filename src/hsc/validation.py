"""The input checks of hsc, in one place and one message style.

Every check refuses bad input with a one-line message that names the field and what it must be,
``<field> must be <what it must be>, got <the value, shortened>``, and raises an
:class:`~hsc.errors.HscError` subclass: :class:`~hsc.errors.InvalidParameter` for parameters
(scalars), :class:`~hsc.errors.InvalidConfiguration` for state vectors, or the class a caller
passes as ``error`` (e.g. :class:`~hsc.errors.LayoutError` for a layout file's entries).

A field is named ``owner.name`` for a dataclass field (:func:`require_positive`, ...), or by the
caller's ``what`` ("f_m", "layout camera.top.position", ...). Values are checked to be real numbers
(``bool`` is not one), finite and in range; NaN fails every check.

The vector checks run in the control loops at up to 1 kHz: they convert once and test finiteness
with a Python sum over the few entries, cheaper than NumPy's reductions on small arrays.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from hsc.errors import HscError, InvalidConfiguration, InvalidParameter

_SHOWN = 60  # [characters] longest value repr in a message

# The bounds of physical quantities in the files hsc reads (layouts, URDFs; docs/frames-and-units.md,
# "Input limits"): far beyond any cell on a floor, far below where the kinematics' products overflow or
# lose every digit of a millimetre (1e100 m is finite and meaningless).
POSITION_BOUND = 100.0  # [m] |coordinate| of a position in the world or a link frame, a size, a joint offset
ANGLE_BOUND = 4.0 * math.pi  # [rad] |angle| of a roll, pitch or yaw
JOINT_BOUND = 1000.0  # [rad or m] |joint value| (a configuration, a locked joint, a URDF limit): 159 turns


def show(value: object) -> str:
    """``repr(value)`` on one line and at most 60 characters (a huge integer by its digit count)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"a {len(str(abs(value)))}-digit integer"
    text = " ".join(repr(value).split())  # an array's repr spans lines
    return text if len(text) <= _SHOWN else text[:_SHOWN - 3] + "..."


def is_real(value: object) -> bool:
    """True for a real number (int, float, NumPy scalars; not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


# --------------------------------------------------------------------------- scalars
def _as_float(value: object) -> float:
    """A real number (or a 0-d NumPy array of one) as a float; NaN for anything else (a bool, a
    text, an integer beyond float range), which every check then refuses."""
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "fiu":
        value = value.item()
    if _complex(value):  # a NumPy complex scalar is a numbers.Complex, not Real: refused below anyway
        return math.nan
    if not is_real(value):
        return math.nan
    try:
        return float(value)  # type: ignore[arg-type]
    except OverflowError:
        return math.nan


def _in(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def finite_number(value: object, what: str, error: type[HscError] = InvalidParameter, *, unit: str = "") -> float:
    """``value`` as a float, refused unless a finite real number."""
    number = _as_float(value)
    if not math.isfinite(number):
        raise error(f"{what} must be a finite number{_in(unit)}, got {show(value)}")
    return number


def positive_number(value: object, what: str, error: type[HscError] = InvalidParameter, *, unit: str = "") -> float:
    """``value`` as a float, refused unless a finite real number > 0."""
    number = _as_float(value)
    if not 0.0 < number < math.inf:
        raise error(f"{what} must be a finite number > 0{_in(unit)}, got {show(value)}")
    return number


def nonnegative_number(value: object, what: str, error: type[HscError] = InvalidParameter, *,
                       unit: str = "") -> float:
    """``value`` as a float, refused unless a finite real number >= 0."""
    number = _as_float(value)
    if not 0.0 <= number < math.inf:
        raise error(f"{what} must be a finite number >= 0{_in(unit)}, got {show(value)}")
    return number


def require_positive(owner: str, name: str, value: object, unit: str = "") -> None:
    """The dataclass field ``owner.name`` must be a finite number > 0 (InvalidParameter)."""
    positive_number(value, f"{owner}.{name}", unit=unit)


def require_nonnegative(owner: str, name: str, value: object, unit: str = "") -> None:
    """The dataclass field ``owner.name`` must be a finite number >= 0 (InvalidParameter)."""
    nonnegative_number(value, f"{owner}.{name}", unit=unit)


def require_range(owner: str, name: str, value: object, lo: float, hi: float) -> None:
    """The dataclass field ``owner.name`` must lie in the closed interval [lo, hi] (InvalidParameter)."""
    if not lo <= _as_float(value) <= hi:
        raise InvalidParameter(f"{owner}.{name} must be in [{lo:g}, {hi:g}], got {show(value)}")


# --------------------------------------------------------------------------- vectors and matrices
def _complex(value: object) -> bool:
    """A NumPy array or scalar of complex numbers (NumPy would keep the real part with a warning)."""
    dtype = getattr(value, "dtype", None)
    return dtype is not None and getattr(dtype, "kind", "") == "c"


def finite_vector(value: object, size: int, what: str, error: type[HscError] = InvalidConfiguration, *,
                  bound: float = math.inf, positive: bool = False, unit: str = "") -> np.ndarray:
    """``value`` as a new float (size,) array of finite entries (each |entry| <= ``bound``; each
    > 0 with ``positive``), else ``error`` naming ``what`` and what is wrong (numbers, shape, entries).
    Complex numbers are refused (not cut to their real part)."""
    if _complex(value):
        raise error(f"{what} must be {size} real numbers, got complex {show(value)}")
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{what} must be {size} numbers, got {show(value)}") from None
    if array.shape != (size,):
        raise error(f"{what} must have shape ({size},), got shape {array.shape}: {show(value)}")
    entries = array.tolist()
    # a sum is non-finite if an entry is (or the entries overflow it): only then look at each entry
    if not math.isfinite(sum(entries)) and not all(map(math.isfinite, entries)):
        raise error(f"{what} has non-finite entries: {show(value)}")
    if bound < math.inf and entries and max(map(abs, entries)) > bound:
        raise error(f"{what} must be {size} finite numbers of magnitude <= {bound:g}{_in(unit)}, got {show(value)}")
    if positive and min(entries, default=1.0) <= 0.0:
        raise error(f"{what} must be {size} finite numbers > 0{_in(unit)}, got {show(value)}")
    return array


def finite_matrix(value: object, rows: int | None, cols: int | None, what: str,
                  error: type[HscError] = InvalidConfiguration) -> np.ndarray:
    """``value`` as a new finite float (rows, cols) array; None leaves that dimension free."""
    try:
        array = None if _complex(value) else np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        array = None
    if array is None or array.ndim != 2 or (rows is not None and array.shape[0] != rows) or (
            cols is not None and array.shape[1] != cols) or not np.all(np.isfinite(array)):
        shape = f"{'n' if rows is None else rows}x{'m' if cols is None else cols}"
        raise error(f"{what} must be a finite {shape} matrix of numbers, got {show(value)}")
    return array


def _is_rotation(R: np.ndarray) -> bool:
    """Orthonormal to 1e-6 and right-handed."""
    return bool(np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0)


def rigid_transform(T: object, what: str, error: type[HscError] = InvalidConfiguration) -> np.ndarray:
    """``T`` as a new float 4x4 rigid transform (orthonormal rotation with det +1, last row 0 0 0 1)."""
    M = finite_matrix(T, 4, 4, what, error)
    if not _is_rotation(M[:3, :3]) or not np.allclose(M[3], [0, 0, 0, 1]):
        raise error(f"{what} must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return M


def rotation_matrix(R: object, what: str, error: type[HscError] = InvalidConfiguration) -> np.ndarray:
    """``R`` as a new float (3, 3) rotation matrix (finite, orthonormal to 1e-6, det +1)."""
    try:
        M = finite_matrix(R, 3, 3, what, error)
    except HscError:
        M = None
    if M is None or not _is_rotation(M):
        raise error(f"{what} must be a (3, 3) rotation matrix (orthonormal, det +1)")
    return M


__all__ = ["ANGLE_BOUND", "JOINT_BOUND", "POSITION_BOUND", "finite_matrix", "finite_number", "finite_vector",
           "is_real", "nonnegative_number", "positive_number", "require_nonnegative", "require_positive",
           "require_range", "rigid_transform", "rotation_matrix", "show"]
