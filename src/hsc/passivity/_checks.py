"""Argument checks of hsc.passivity beyond hsc.validation's (whose finite_matrix it uses): arrays of
any size, vectors of a free length, a square matrix given by its diagonal, gains; a clear
InvalidConfiguration (shape, finiteness) or InvalidParameter (a gain's range), never a NaN."""

from __future__ import annotations

import math

import numpy as np

from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.validation import finite_matrix

__all__ = ["checked_gain", "finite_array", "finite_matrix", "finite_scalar", "finite_vector", "square_matrix"]


def finite_array(value: object, what: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidConfiguration(f"{what} must be an array of numbers: {exc}") from exc
    if not np.all(np.isfinite(array)):
        raise InvalidConfiguration(f"{what} has non-finite entries")
    return array


def finite_vector(value: object, size: int | None, what: str) -> np.ndarray:
    array = finite_array(value, what)
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        expected = "(n,)" if size is None else f"({size},)"
        raise InvalidConfiguration(f"{what} must have shape {expected}, got {array.shape}")
    return array


def checked_gain(name: str, value: object, allow_zero: bool = False) -> float:
    number = math.nan
    if isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool):
        number = float(value)
    if not (math.isfinite(number) and (number >= 0.0 if allow_zero else number > 0.0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidParameter(f"{name} must be a finite number {bound}, got {value!r}")
    return number


def finite_scalar(value: object, what: str) -> float:
    """A finite real scalar (Python or NumPy number, or a 0-d array); else InvalidConfiguration."""
    if isinstance(value, float | int) and not isinstance(value, bool):
        number = float(value)  # fast path (called at the control rate)
    elif isinstance(value, bool | str | bytes) or np.ndim(value) != 0:  # type: ignore[arg-type]
        raise InvalidConfiguration(f"{what} must be a finite number, got {value!r}")
    else:
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError) as exc:
            raise InvalidConfiguration(f"{what} must be a finite number, got {value!r}") from exc
    if not math.isfinite(number):
        raise InvalidConfiguration(f"{what} must be a finite number, got {value!r}")
    return number


def square_matrix(value: object, size: int, what: str) -> np.ndarray:
    """A (size, size) matrix; a (size,) vector is taken as its diagonal."""
    array = finite_array(value, what)
    if array.shape == (size,):
        return np.diag(array)
    if array.shape != (size, size):
        raise InvalidConfiguration(f"{what} must have shape ({size}, {size}) or ({size},), got {array.shape}")
    return array
