"""The browser's virtual handle as a haptic device (hsc.teleop.virtual_handle): u_m is the rate
map of the eq-2 handle's deflection while someone live holds it, nothing and an infinitely old
sample otherwise; the cue reaches the handle only scaled (the spring option); the hand pulls the
handle toward the set-point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DeviceProfile
from hsc.errors import InvalidConfiguration
from hsc.teleop.mapping import HandleMapping, HandlePose
from hsc.teleop.virtual_handle import VirtualHandle

PROFILE = DeviceProfile()
MAPPING = HandleMapping()
DT = 1e-3  # [s] device step


def _handle_at(position: np.ndarray, rotation: np.ndarray) -> VirtualHandle:
    device = MasterDevice(PROFILE)
    device.reset(position, rotation)  # [m], rotation vector [rad]
    return VirtualHandle(device, MAPPING)


def test_read_is_the_rate_map_of_the_deflection_only_while_live() -> None:
    p = np.array([0.6, -0.3, 0.2]) * PROFILE.workspace_radius
    r = np.array([0.0, 0.1, -0.4]) * PROFILE.rotation_limit
    handle = _handle_at(p, r)
    handle.at(12.5, live=True, gripper=True)
    sample = handle.read()
    expected = MAPPING.rate_twist(HandlePose(handle.device.position, handle.device.rotation_vector), PROFILE)
    assert np.any(expected != 0)
    assert np.array_equal(sample.twist, expected)
    assert sample.stamp == 12.5 and sample.gripper
    assert np.array_equal(sample.position, handle.device.position)
    assert handle.sample_age(13.0) == 0.0
    handle.at(12.6, live=False, gripper=False)
    sample = handle.read()
    assert np.array_equal(sample.twist, np.zeros(6)) and not sample.gripper
    assert handle.sample_age(12.6) == math.inf  # the closed loop counts the master as lost at once


def test_locked_axes_of_the_controller_are_zeroed_in_u_m() -> None:
    handle = _handle_at(np.array([0.5, 0.5, 0.5]) * PROFILE.workspace_radius, np.zeros(3))
    handle.at(0.0, live=True, gripper=False)
    free = handle.read().twist
    mask = np.array([True, False, True, False, False, False])
    handle.set_axis_locks(mask)
    locked = handle.read().twist
    assert np.all(locked[mask] == 0) and np.array_equal(locked[~mask], free[~mask])
    assert np.array_equal(handle.locked_axes, mask)
    with pytest.raises(InvalidConfiguration):
        handle.set_axis_locks([True, False])


def test_the_cue_is_clipped_to_the_profile_and_reaches_the_handle_only_scaled() -> None:
    handle = _handle_at(np.zeros(3), np.zeros(3))
    handle.write_wrench(np.array([10 * PROFILE.max_force, -1.0, 0.0, -10 * PROFILE.max_torque, 0.0, 0.0]))
    rendered = handle.advance(HandlePose.zero(), 10, DT, 0.0)  # no spring: nothing on the handle
    assert np.array_equal(rendered, np.zeros(6))
    assert np.allclose(handle.device.position, 0.0, atol=1e-12)
    rendered = handle.advance(HandlePose.zero(), 10, DT, 0.5)  # half faded in
    assert rendered == pytest.approx([0.5 * PROFILE.max_force, -0.5, 0, -0.5 * PROFILE.max_torque, 0, 0])
    assert handle.device.position[0] > 0  # the cue pushed the handle along +x
    handle.close()
    assert np.array_equal(handle.advance(HandlePose.zero(), 1, DT, 1.0), np.zeros(6))
    with pytest.raises(InvalidConfiguration):
        handle.write_wrench([math.nan] * 6)


def test_advance_pulls_the_handle_to_the_setpoint_and_unlocks_a_locked_device() -> None:
    handle = _handle_at(np.zeros(3), np.zeros(3))
    handle.device.lock_axes(np.array([True, True, True, False, False, False]))
    target = HandlePose(np.array([0.01, -0.02, 0.005]), np.array([0.0, 0.0, 0.1]))
    for _ in range(150):
        handle.advance(target, 10, DT, 0.0)
    assert not np.any(handle.device.locked_axes)  # a rate device is never locked mechanically
    assert np.allclose(handle.device.position, target.position, atol=1e-4)
    assert np.allclose(handle.device.rotation_vector, target.rotation, atol=1e-3)
