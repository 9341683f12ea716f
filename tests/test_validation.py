"""hsc.validation: every check refuses with a one-line message naming the field, and passes good input unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsc.errors import InvalidConfiguration, InvalidParameter, LayoutError
from hsc.validation import (
    finite_matrix,
    finite_number,
    finite_vector,
    nonnegative_number,
    positive_number,
    require_nonnegative,
    require_positive,
    require_range,
    rigid_transform,
    show,
)


def _one_line(exc: pytest.ExceptionInfo[BaseException]) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_show_is_one_short_line() -> None:
    assert show(1.5) == "1.5"
    assert "\n" not in show(np.eye(4)) and len(show(np.eye(4))) <= 60
    assert show(10**400) == "a 401-digit integer"
    assert show("x" * 100).endswith("...")


@pytest.mark.parametrize("bad", [0, -1.0, math.nan, math.inf, True, "1", None])
def test_require_positive_names_the_field(bad: object) -> None:
    with pytest.raises(InvalidParameter) as exc:
        require_positive("LoopConfig", "control_hz", bad)
    assert _one_line(exc).startswith("LoopConfig.control_hz must be a finite number > 0, got ")


def test_scalar_checks_accept_good_values() -> None:
    require_positive("O", "a", 1e-12)
    require_positive("O", "a", np.float32(2.0))
    require_nonnegative("O", "a", 0)
    require_range("O", "a", 1.0, 1.0, 2.0)
    require_range("O", "a", 2, 1.0, 2.0)
    assert finite_number(np.int64(3), "n") == 3.0
    assert finite_number(np.array(2.5), "n") == 2.5  # a 0-d array is one number
    assert positive_number(0.5, "p") == 0.5


def test_scalar_checks_refuse() -> None:
    with pytest.raises(InvalidParameter, match=r"^O\.a must be a finite number >= 0, got -0\.1$"):
        require_nonnegative("O", "a", -0.1)
    require_nonnegative("O", "a", 0.0)
    with pytest.raises(InvalidParameter, match=r"^O\.a must be in \[1, 2\], got 2\.5$"):
        require_range("O", "a", 2.5, 1.0, 2.0)
    with pytest.raises(InvalidParameter, match=r"^O\.a must be in \[1, 2\], got 0\.5$"):
        require_range("O", "a", 0.5, 1.0, 2.0)
    with pytest.raises(InvalidParameter, match=r"^O\.a must be in"):
        require_range("O", "a", math.nan, 1.0, 2.0)
    for bad in (math.inf, math.nan, True, "1", 10**400):
        with pytest.raises(LayoutError, match="^x must be a finite number, got "):
            finite_number(bad, "x", LayoutError)
    with pytest.raises(InvalidParameter, match="^p must be a finite number > 0, got 0$"):
        positive_number(0, "p")


def test_finite_vector_passes_a_new_float_array() -> None:
    source = [1, 2, 3]
    out = finite_vector(source, 3, "p")
    assert out.dtype == float and out.flags.c_contiguous and out.tolist() == [1.0, 2.0, 3.0]
    given = np.array([1.0, 2.0, 3.0])
    assert finite_vector(given, 3, "p") is not given  # the caller's array is never aliased
    assert finite_vector(np.full(6, 1e308), 6, "f").tolist() == [1e308] * 6  # finite, though the sum overflows


def test_finite_vector_says_what_is_wrong() -> None:
    with pytest.raises(InvalidConfiguration, match=r"^f_m must be 6 numbers, got 'abc'$"):
        finite_vector("abc", 6, "f_m")
    with pytest.raises(InvalidConfiguration, match=r"^f_m must have shape \(6,\), got shape \(5,\)"):
        finite_vector(np.zeros(5), 6, "f_m")
    for entry in (math.nan, math.inf, -math.inf):
        with pytest.raises(InvalidConfiguration, match="^f_m has non-finite entries: "):
            finite_vector([0.0, 0.0, entry, 0.0, 0.0, 0.0], 6, "f_m")
    with pytest.raises(LayoutError, match="^layout camera.top.position"):
        finite_vector([0.0, 1.0], 3, "layout camera.top.position", LayoutError)


def test_finite_vector_bound_and_sign() -> None:
    assert finite_vector([1e6, -1e6], 2, "u", bound=1e6).tolist() == [1e6, -1e6]
    with pytest.raises(InvalidConfiguration, match=r"^u must be 2 finite numbers of magnitude <= 1e\+06, got "):
        finite_vector([0.0, -1.1e6], 2, "u", bound=1e6)
    with pytest.raises(InvalidConfiguration, match="magnitude <= 1e"):
        finite_vector(np.full(2, 1e308), 2, "u", bound=1e6)
    assert finite_vector([1.0, 2.0], 2, "a", positive=True).tolist() == [1.0, 2.0]
    with pytest.raises(InvalidParameter, match=r"^a must be 2 finite numbers > 0, got \[1\.0, 0\.0\]$"):
        finite_vector([1.0, 0.0], 2, "a", InvalidParameter, positive=True)
    with pytest.raises(InvalidParameter, match="> 0"):
        finite_vector([-1.0, 1.0], 2, "a", InvalidParameter, positive=True)


def test_matrices_and_rigid_transforms() -> None:
    assert finite_matrix(np.ones((2, 5)), 2, None, "M").shape == (2, 5)
    with pytest.raises(InvalidConfiguration, match="^M must be a finite 2x3 matrix of numbers"):
        finite_matrix(np.ones((3, 2)), 2, 3, "M")
    with pytest.raises(InvalidConfiguration, match="^M must be a finite nx3 matrix"):
        finite_matrix([[1.0, math.nan, 0.0]], None, 3, "M")
    c, s = math.cos(0.3), math.sin(0.3)
    T = np.array([[c, -s, 0, 1], [s, c, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1.0]])
    out = rigid_transform(T, "T")
    assert np.array_equal(out, T) and out is not T
    mirrored = T.copy()
    mirrored[:3, 2] *= -1  # det -1: a reflection, not a rotation
    sheared = T.copy()
    sheared[0, 1] += 0.1
    bottom = T.copy()
    bottom[3, 0] = 0.5
    for bad in (mirrored, sheared, bottom):
        with pytest.raises(InvalidConfiguration, match="^base_pose must be a rigid transform"):
            rigid_transform(bad, "base_pose")
    with pytest.raises(InvalidConfiguration, match="^base_pose must be a finite 4x4 matrix"):
        rigid_transform("eye", "base_pose")


def test_units_are_named_and_bools_are_not_numbers() -> None:
    with pytest.raises(InvalidParameter, match=r"^timeout must be a finite number > 0 \[s\], got True$"):
        positive_number(True, "timeout", unit="s")
    with pytest.raises(InvalidConfiguration, match=r"^dt must be a finite number > 0 \[s\], got -0\.01$"):
        positive_number(-0.01, "dt", InvalidConfiguration, unit="s")
    with pytest.raises(InvalidParameter, match=r"^open_timeout must be a finite number >= 0 \[s\], got -1$"):
        nonnegative_number(-1, "open_timeout", unit="s")
    with pytest.raises(InvalidParameter, match=r"^TankParams\.initial must be a finite number >= 0 \[J\], got nan$"):
        require_nonnegative("TankParams", "initial", math.nan, unit="J")
    with pytest.raises(InvalidParameter, match=r"^speed must be a finite number \[m/s\], got inf$"):
        finite_number(math.inf, "speed", unit="m/s")
    assert nonnegative_number(0, "open_timeout") == 0.0 and isinstance(nonnegative_number(0, "t"), float)
    with pytest.raises(InvalidParameter, match="got a 401-digit integer"):
        positive_number(10**400, "timeout")


def test_callers_refuse_by_name() -> None:
    """A few of the modules that use these checks: the field and its unit reach the user."""
    from hsc.tank import TankParams
    from hsc.trial import run_trial

    with pytest.raises(InvalidParameter, match=r"^TankParams\.capacity must be a finite number >= 0 \[J\]"):
        TankParams(capacity=-1.0)
    with pytest.raises(InvalidParameter, match=r"^timeout must be a finite number > 0 \[s\], got True$"):
        run_trial("SHR", timeout=True)  # type: ignore[arg-type]
