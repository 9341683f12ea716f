"""Wrench saturation at a device's limits (hsc.devices.saturation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsc.devices.profiles import DeviceProfile, device_profile
from hsc.devices.saturation import clipped_wrench, saturate_wrench, wrench_caps
from hsc.errors import InvalidConfiguration


def test_saturation_clamps_per_axis() -> None:
    prof = device_profile("sigma.7")
    wrench = np.array([20.0, -3.0, -50.0, 0.5, -0.1, -1.0])
    clamped = saturate_wrench(wrench, prof)
    np.testing.assert_allclose(clamped, [12.0, -3.0, -12.0, 0.2, -0.1, -0.2])
    assert wrench[0] == 20.0  # input untouched
    np.testing.assert_allclose(saturate_wrench([math.inf, 0, 0, 0, 0, -math.inf], prof),
                               [12.0, 0, 0, 0, 0, -0.2])
    assert np.all(saturate_wrench(wrench, device_profile("touch"))[3:] == 0.0)
    with pytest.raises(InvalidConfiguration):
        saturate_wrench([math.nan, 0, 0, 0, 0, 0], prof)
    with pytest.raises(InvalidConfiguration):
        saturate_wrench(np.zeros(5), prof)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=6, max_size=6))
def test_saturation_property(values: list[float]) -> None:
    prof = DeviceProfile()
    clamped = saturate_wrench(np.array(values), prof)
    assert np.all(np.abs(clamped[:3]) <= prof.max_force)
    assert np.all(np.abs(clamped[3:]) <= prof.max_torque)
    inside = np.abs(values) <= np.array([prof.max_force] * 3 + [prof.max_torque] * 3)
    np.testing.assert_array_equal(clamped[inside], np.array(values)[inside])


def test_wrench_caps_are_the_profile_limits_per_axis() -> None:
    np.testing.assert_array_equal(wrench_caps(device_profile("sigma.7")), [12.0, 12.0, 12.0, 0.2, 0.2, 0.2])
    np.testing.assert_array_equal(wrench_caps(device_profile("touch")), [3.3, 3.3, 3.3, 0.0, 0.0, 0.0])


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=6, max_size=6))
def test_clipped_wrench_agrees_with_saturate_wrench(values: list[float]) -> None:
    """The backends' fast write path clamps bit for bit as saturate_wrench does."""
    prof = device_profile("lambda.7")
    np.testing.assert_array_equal(clipped_wrench(values, prof.max_force, prof.max_torque),
                                  saturate_wrench(values, prof))


def test_clipped_wrench_refuses_what_cannot_be_rendered() -> None:
    with pytest.raises(InvalidConfiguration, match="master wrench"):
        clipped_wrench([math.inf, 0, 0, 0, 0, 0], 10.0, 1.0)
    with pytest.raises(InvalidConfiguration, match="cue"):
        clipped_wrench([0, 0, math.nan, 0, 0, 0], 10.0, 1.0, what="cue")
    with pytest.raises(InvalidConfiguration):
        clipped_wrench(np.zeros(3), 10.0, 1.0)


# ---------------------------------------------------------------- the total cap at a device's rating
def test_rated_wrench_caps_the_force_norm_with_its_direction():
    from hsc.devices.saturation import rated_wrench

    omega = device_profile("omega.6")  # 12 N, no torque
    w = rated_wrench([12.0, 12.0, 12.0, 1.0, 0.0, 0.0], omega)  # per axis within 12 N: 20.8 N in norm
    assert np.linalg.norm(w[:3]) == pytest.approx(12.0)
    np.testing.assert_allclose(w[:3], 12.0 / np.sqrt(3) * np.ones(3))
    np.testing.assert_allclose(w[3:], 0.0)
    small = rated_wrench([3.0, -4.0, 0.0, 0.0, 0.0, 0.0], omega)  # 5 N: untouched
    np.testing.assert_allclose(small, [3.0, -4.0, 0.0, 0.0, 0.0, 0.0])
    sigma = device_profile("sigma.7")  # 0.2 N m
    t = rated_wrench([0.0, 0.0, 0.0, 0.2, -0.2, 0.0], sigma)
    assert np.linalg.norm(t[3:]) == pytest.approx(0.2)
    np.testing.assert_allclose(t[3:], [0.2 / np.sqrt(2), -0.2 / np.sqrt(2), 0.0])


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0, 0, 0], [0, 0, np.inf, 0, 0, 0], [1.0, 2.0]])
def test_rated_wrench_refuses_what_it_cannot_render(bad):
    from hsc.devices.saturation import rated_wrench

    with pytest.raises(InvalidConfiguration) as info:
        rated_wrench(bad, device_profile("omega.6"))
    assert "\n" not in str(info.value)
