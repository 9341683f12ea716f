"""The Force Dimension backend and its native servo against a stand-in of the SDK library
(tests/native/standin_libdrd.c, built here with the C compiler): frames, units, signs, the caps,
the watchdog, the status and calibration checks, buttons, errors, a lost device, the options of
hsc run. No device was available: these tests check the mapping and the rules, not the hardware."""

from __future__ import annotations

import ast
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import standin_libdrd as standin

from hsc.devices.backends import DeviceContext, build_backend
from hsc.devices.base import HapticDevice
from hsc.devices.forcedimension import ForceDimensionDevice
from hsc.devices.profiles import DEVICE_PROFILES
from hsc.devices.servo import SDK_SOURCE
from hsc.errors import DeviceError, DeviceLost, DeviceUnavailable, InvalidConfiguration, InvalidParameter
from hsc.geometry import so3_exp

REST = so3_exp(np.array([0.0, math.pi / 4, 0.0]))  # what the stand-in omega.6 reports at rest


@pytest.fixture(scope="session")
def sdk_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fdsdk")
    return folder, standin.build(folder)


@pytest.fixture
def sdk(sdk_folder):
    device = standin.StandInSDK(sdk_folder[1])
    yield device
    device.reset()


@pytest.fixture
def lines():
    return []


def make(sdk, lines=None, **kwargs) -> ForceDimensionDevice:
    kwargs.setdefault("sdk_library", sdk.path)
    kwargs.setdefault("on_status", (lines if lines is not None else []).append)
    return ForceDimensionDevice(**kwargs)


def opened(sdk, lines=None, **kwargs) -> ForceDimensionDevice:
    device = make(sdk, lines, **kwargs)
    device.open()
    return device


def wait_for(condition, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.002)
    return condition()


def last_sent(sdk) -> list[float]:
    return sdk.forces()[-1][1]


def test_is_a_haptic_device(sdk):
    assert isinstance(make(sdk), HapticDevice)


# ---------------------------------------------------------------- frames, units, signs (read)
def test_position_and_velocity_map_device_axes_to_master_axes(sdk):
    """D: x toward the operator, y right, z up; M: x away from the operator, y left, z up."""
    device = opened(sdk)
    try:
        sdk.set_pose([0.01, 0.02, 0.03], REST)  # [m]: 1 cm toward the operator, 2 cm right, 3 cm up
        sdk.set_velocity([0.1, -0.2, 0.3], [0.5, 0.0, -0.7])
        assert wait_for(lambda: device.read().position[2] == pytest.approx(0.03))
        sample = device.read()
        np.testing.assert_allclose(sample.position, [-0.01, -0.02, 0.03])
        np.testing.assert_allclose(sample.twist, [-0.1, 0.2, 0.3, -0.5, 0.0, -0.7])
        np.testing.assert_allclose(sample.rotation, np.eye(3), atol=1e-12)  # the omega.6's rest frame removed
        assert abs(time.monotonic() - sample.stamp) < 0.5  # stamped on the loop's clock
    finally:
        device.close()


def test_rotation_is_the_wrist_turn_expressed_in_master_axes(sdk):
    device = opened(sdk, R_wrist_zero=np.eye(3))
    try:
        sdk.set_pose(R=so3_exp(np.array([0.0, 0.0, 0.3])))  # turned 0.3 rad about device z (up)
        assert wait_for(lambda: np.allclose(device.read().rotation, so3_exp(np.array([0.0, 0.0, 0.3])), atol=1e-12))
        sdk.set_pose(R=so3_exp(np.array([0.2, 0.0, 0.0])))  # about device x (toward the operator)
        assert wait_for(lambda: np.allclose(device.read().rotation, so3_exp(np.array([-0.2, 0.0, 0.0])), atol=1e-12))
    finally:
        device.close()


def test_the_omega6_profile_carries_its_wrist_offset(sdk):
    assert DEVICE_PROFILES["omega.6"].wrist_rest == pytest.approx((0.0, math.pi / 4, 0.0))
    np.testing.assert_allclose(make(sdk).R_wrist_zero, REST, atol=1e-15)
    np.testing.assert_allclose(make(sdk, profile="sigma.7").R_wrist_zero, np.eye(3))
    turned = REST @ so3_exp(np.array([0.0, 0.0, 0.1]))  # the handle turned 0.1 rad about its own z from rest
    device = opened(sdk)
    try:
        sdk.set_pose(R=turned)
        assert wait_for(lambda: not np.allclose(device.read().rotation, np.eye(3)))
        R = device.R_M_device
        np.testing.assert_allclose(device.read().rotation, R @ (turned @ REST.T) @ R.T, atol=1e-12)
    finally:
        device.close()


def test_custom_and_non_symmetric_axis_mapping(sdk):
    R = so3_exp(np.array([0.0, 0.0, math.pi / 2]))  # p_M = R p_D: device x appears along M y
    device = opened(sdk, R_M_device=R.tolist(), R_wrist_zero=np.eye(3))
    try:
        sdk.set_pose([0.01, 0.0, 0.0], so3_exp(np.array([0.2, 0.0, 0.0])))
        assert wait_for(lambda: device.read().position[1] == pytest.approx(0.01))
        np.testing.assert_allclose(device.read().position, [0.0, 0.01, 0.0], atol=1e-15)
        np.testing.assert_allclose(device.read().rotation, so3_exp(np.array([0.0, 0.2, 0.0])), atol=1e-12)
        device.write_wrench([0.0, 3.0, 0.0, 0.0, 0.0, 0.0])  # along M y = device x
        assert wait_for(lambda: last_sent(sdk)[:3] == pytest.approx([3.0, 0.0, 0.0], abs=1e-12))
    finally:
        device.close()
    for bad in (np.diag([1.0, 1.0, -1.0]), "abc", [[1, 0], [0, 1]]):
        with pytest.raises(InvalidConfiguration, match="R_M_device"):
            make(sdk, R_M_device=bad)
    with pytest.raises(InvalidConfiguration, match="R_wrist_zero"):
        make(sdk, R_wrist_zero=np.full((3, 3), np.nan))


def test_device_without_wrist_reads_position_only(sdk):
    sdk.set_device(standin.FALCON, "Falcon", wrist=False)
    device = opened(sdk, profile=DEVICE_PROFILES["touch"])  # any no-torque profile
    try:
        sdk.set_pose([0.0, 0.01, 0.0], so3_exp(np.array([0.3, 0.0, 0.0])))  # the frame must not be read
        sdk.set_velocity([0.0, 0.0, 0.0], [9.0, 9.0, 9.0])
        assert wait_for(lambda: device.read().position[1] == pytest.approx(-0.01))
        sample = device.read()
        np.testing.assert_allclose(sample.rotation, np.eye(3))
        np.testing.assert_allclose(sample.twist[3:], 0.0)
    finally:
        device.close()


def test_velocity_estimator_timeout_reads_as_zero(sdk):
    device = opened(sdk)
    try:
        sdk.set_velocity([1.0, 1.0, 1.0])
        assert wait_for(lambda: device.read().twist[2] == pytest.approx(1.0))
        sdk.set_failures(velocity_timeout=True)
        assert wait_for(lambda: np.allclose(device.read().twist, 0.0))
        time.sleep(0.01)
        device.read()  # not a lost device
    finally:
        device.close()


# ---------------------------------------------------------------- wrench (write) and the caps
def test_force_along_master_x_reaches_the_device_along_minus_device_x(sdk):
    device = opened(sdk, wrench_timeout=5.0)
    try:
        device.write_wrench([2.0, -3.0, 4.0, 0.0, 0.0, 0.0])  # [N] in M
        assert wait_for(lambda: last_sent(sdk) == pytest.approx([-2.0, 3.0, 4.0, 0.0, 0.0, 0.0]))
        n = sdk.force_count()
        assert wait_for(lambda: sdk.force_count() > n + 20)  # sent again and again, not once
        assert last_sent(sdk) == pytest.approx([-2.0, 3.0, 4.0, 0.0, 0.0, 0.0])
    finally:
        device.close()


def test_force_is_capped_in_norm_at_the_rating_with_its_direction(sdk):
    """An omega.6 is rated 12 N: the per-axis 12 N cap alone would send 20.8 N along a diagonal."""
    device = opened(sdk, wrench_timeout=5.0)
    try:
        device.write_wrench([50.0, -50.0, 50.0, 1.0, -1.0, 1.0])
        assert wait_for(lambda: abs(last_sent(sdk)[0]) > 1.0)
        sent = np.array(last_sent(sdk))
        assert np.linalg.norm(sent[:3]) == pytest.approx(12.0)
        np.testing.assert_allclose(sent[:3], 12.0 / math.sqrt(3) * np.array([-1.0, 1.0, 1.0]))
        np.testing.assert_allclose(sent[3:], 0.0)  # the omega.6 renders no torque
        np.testing.assert_allclose(device.held_wrench_device, sent)
    finally:
        device.close()


def test_the_servo_caps_what_it_sends_whatever_it_holds(sdk):
    """The native servo's own cap (after the backend's): a held 30 N reaches the device as 12 N, a
    held NaN as zero (never a NaN command)."""
    device = opened(sdk, wrench_timeout=5.0)
    try:
        servo = device._servo
        servo.set_wrench(np.array([30.0, 0.0, 40.0, 0.0, 0.0, 0.0]), time.monotonic())
        assert wait_for(lambda: abs(last_sent(sdk)[2]) > 1.0)
        assert last_sent(sdk) == pytest.approx([12.0 * 0.6, 0.0, 12.0 * 0.8, 0.0, 0.0, 0.0])
        assert device.servo_sample().capped
        servo.set_wrench(np.array([np.nan, 1.0, 1.0, 0.0, 0.0, 0.0]), time.monotonic())
        assert wait_for(lambda: last_sent(sdk) == [0.0] * 6)
        assert all(math.isfinite(x) for _, f in sdk.forces() for x in f)
    finally:
        device.close()


def test_the_sdk_caps_are_set_at_the_rating(sdk):
    device = opened(sdk)
    settings = sdk.settings()
    device.close()
    assert settings["max_force"] == pytest.approx(12.0)
    assert settings["max_torque"] == -1.0  # an omega.6 renders no torque: not set
    sdk.reset()
    sdk.set_device(standin.SIGMA7_RIGHT, "sigma.7", active_wrist=True)
    device = opened(sdk, profile="sigma.7")
    settings = sdk.settings()
    device.close()
    assert settings["max_force"] == pytest.approx(12.0) and settings["max_torque"] == pytest.approx(0.2)


def test_sigma7_renders_torque_in_device_axes_capped_in_norm(sdk):
    sdk.set_device(standin.SIGMA7_RIGHT, "sigma.7", active_wrist=True)
    device = opened(sdk, profile="sigma.7", wrench_timeout=5.0)  # 0.2 N m
    try:
        device.write_wrench([0.0, 0.0, 0.0, 0.1, 0.0, -0.05])
        assert wait_for(lambda: last_sent(sdk)[3:] == pytest.approx([-0.1, 0.0, -0.05]))
        device.write_wrench([0.0, 0.0, 0.0, 0.2, 0.2, 0.0])  # within the per-axis cap, 0.28 N m in norm
        assert wait_for(lambda: abs(last_sent(sdk)[4]) > 0.12)
        assert last_sent(sdk)[3:] == pytest.approx([-0.2 / math.sqrt(2), -0.2 / math.sqrt(2), 0.0])
    finally:
        device.close()


def test_auto_profile_follows_the_device_type(sdk):
    sdk.set_device(standin.SIGMA7_RIGHT, "sigma.7", active_wrist=True)
    device = opened(sdk, profile="auto")
    assert device.profile.name == "sigma.7" and device.profile.renders_torque
    device.close()


def test_torque_profile_on_a_passive_wrist_is_refused(sdk):
    with pytest.raises(InvalidConfiguration, match="no active wrist"):
        opened(sdk, profile="sigma.7")  # the stand-in is an omega.6
    settings = sdk.settings()
    assert settings["close_calls"] == 1 and settings["enable_calls"] == 1 and settings["forces_on"] == 0  # close's off
    assert all(f == [0.0] * 6 for _, f in sdk.forces())


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0, 0, 0], [np.inf, 0, 0, 0, 0, 0], [1.0, 2.0, 3.0],
                                 np.zeros((2, 6)), "abc"])
def test_bad_wrench_is_refused_before_the_device(sdk, bad):
    device = opened(sdk, wrench_timeout=5.0)
    try:
        device.write_wrench([1.0, 0, 0, 0, 0, 0])
        with pytest.raises(InvalidConfiguration) as info:
            device.write_wrench(bad)
        assert "\n" not in str(info.value) and "wrench" in str(info.value)
        np.testing.assert_allclose(device.held_wrench_device, [-1.0, 0, 0, 0, 0, 0])
    finally:
        device.close()


def test_a_stale_wrench_is_replaced_by_zero(sdk):
    device = opened(sdk, wrench_timeout=0.02)
    try:
        device.write_wrench([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        assert wait_for(lambda: last_sent(sdk)[0] == pytest.approx(-5.0), 1.0)
        assert wait_for(lambda: last_sent(sdk) == [0.0] * 6, 1.0)  # no new wrench: zero
        assert not device.servo_sample().wrench_fresh
    finally:
        device.close()


def test_close_zeroes_force_disables_it_and_closes(sdk):
    device = opened(sdk, wrench_timeout=5.0)
    device.write_wrench([1.0, 0, 0, 0, 0, 0])
    assert wait_for(lambda: last_sent(sdk)[0] == pytest.approx(-1.0))
    device.close()
    settings = sdk.settings()
    assert last_sent(sdk) == [0.0] * 6 and settings["forces_on"] == 0 and settings["close_calls"] == 1
    with pytest.raises(DeviceError, match="not open"):
        device.read()


# ---------------------------------------------------------------- the device's own safety
def test_open_sets_gravity_compensation_the_watchdog_and_forces(sdk):
    device = opened(sdk)
    settings = sdk.settings()
    device.close()
    assert settings["gravity"] == 1 and settings["forces_on"] == 1
    assert settings["watchdog"] == 160  # 20 ms in steps of 125 us
    sdk.reset()
    device = opened(sdk, gravity_compensation=False, watchdog=0.005)
    settings = sdk.settings()
    device.close()
    assert settings["gravity"] == 0 and settings["watchdog"] == 40


@pytest.mark.parametrize("bad", [-0.001, 0.00005, 0.04, math.nan, "1", True])
def test_watchdog_out_of_the_firmware_range_is_refused(sdk, bad):
    with pytest.raises(InvalidParameter, match="watchdog") as info:
        make(sdk, watchdog=bad)
    assert "\n" not in str(info.value)


def test_a_device_refusing_the_watchdog_does_not_open(sdk):
    sdk.set_failures(watchdog=True)
    with pytest.raises(DeviceUnavailable, match="watchdog=0") as info:
        opened(sdk)
    assert "\n" not in str(info.value) and sdk.settings()["forces_on"] == 0
    opened(sdk, watchdog=0).close()  # without one, on purpose


def test_the_firmware_watchdog_zeroes_the_force_when_the_host_stops(sdk, lines):
    """The servo stalls 50 ms once (a host that stops): the stand-in's firmware finds the gap longer
    than the watchdog and disables forces; the status reports it in one line."""
    device = opened(sdk, lines, wrench_timeout=5.0)
    try:
        device.write_wrench([3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        assert wait_for(lambda: sdk.rendered()[0] == pytest.approx(-3.0))
        device._servo.stall_once(0.05)
        assert wait_for(lambda: sdk.settings()["watchdog_trips"] == 1)
        assert wait_for(lambda: device.read() is not None and not device.status.forces_on)
        assert sdk.rendered() == [0.0] * 6
        assert device.status.force_off_cause == standin.FORCEOFF_WATCHDOG
        assert len(lines) == 1 and "firmware watchdog" in lines[0] and "\n" not in lines[0]
    finally:
        device.close()


def test_without_the_watchdog_a_stopped_host_leaves_the_force_on(sdk, lines):
    device = opened(sdk, lines, wrench_timeout=5.0, watchdog=0)
    try:
        device.write_wrench([3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        assert wait_for(lambda: sdk.rendered()[0] == pytest.approx(-3.0))
        device._servo.stall_once(0.05)
        time.sleep(0.1)
        device.read()
        assert sdk.settings()["watchdog_trips"] == 0 and device.status.forces_on and not lines
    finally:
        device.close()


def test_force_and_brake_status_are_checked_every_tick_and_reported_once(sdk, lines):
    device = opened(sdk, lines)
    try:
        assert device.status.rendering and not lines
        n = sdk.settings()["status_calls"]
        assert wait_for(lambda: sdk.settings()["status_calls"] > n + 20)  # read every servo tick
        sdk.set_brake(True, standin.FORCEOFF_VELOCITY)  # the velocity threshold engaged the brake
        assert wait_for(lambda: device.read() is not None and device.status.brake_on)
        for _ in range(5):
            device.read()
        assert len(lines) == 1 and "brake engaged" in lines[0] and "velocity threshold" in lines[0]
        sdk.set_brake(False)
        sdk.lib.dhdEnableForce(True, 0)  # the operator pressed the force button
        assert wait_for(lambda: device.read() is not None and device.status.rendering)
        assert len(lines) == 2 and "forces are on" in lines[1]
        sdk.force_off(standin.FORCEOFF_BUTTON)
        assert wait_for(lambda: device.read() is not None and not device.status.forces_on)
        assert len(lines) == 3 and "force button" in lines[2]
    finally:
        device.close()


def test_an_uncalibrated_device_renders_no_force(sdk):
    sdk.set_calibration(False)
    with pytest.raises(DeviceUnavailable, match="not calibrated") as info:
        opened(sdk)
    message = str(info.value)
    assert "\n" not in message and "autoinit" in message and "auto_init" in message
    settings = sdk.settings()
    assert settings["enable_calls"] == 1 and settings["forces_on"] == 0  # close's off only
    assert all(f == [0.0] * 6 for _, f in sdk.forces())
    assert settings["auto_inits"] == 0  # never moved on its own unless asked


def test_auto_init_calibrates_then_renders(sdk):
    sdk.set_calibration(False)
    device = opened(sdk, auto_init=True)
    settings = sdk.settings()
    device.close()
    assert settings["auto_inits"] == 1 and settings["calibrated"] == 1 and settings["forces_on"] == 1
    sdk.reset()
    sdk.set_calibration(False, auto_init_fails=True)
    with pytest.raises(DeviceUnavailable, match="automatic calibration"):
        opened(sdk, auto_init=True)


# ---------------------------------------------------------------- buttons
def test_gripper_button_toggles_and_clutch_button_is_held(sdk):
    device = opened(sdk, gripper_button=0, clutch_button=1)
    try:
        def state():
            time.sleep(0.01)  # a few servo ticks
            sample = device.read()
            return sample.gripper, sample.clutch

        assert state() == (False, False)
        sdk.set_buttons(0b01)
        assert state() == (True, False)
        assert state() == (True, False)  # still held: no second toggle
        sdk.set_buttons(0b00)
        assert state() == (True, False)  # released: stays closed
        sdk.set_buttons(0b01)
        assert state() == (False, False)  # pressed again: opens
        sdk.set_buttons(0b10)
        assert state() == (False, True)
        sdk.set_buttons(0)
        assert state() == (False, False)
    finally:
        device.close()


def test_a_short_press_between_two_reads_toggles_the_gripper(sdk):
    device = opened(sdk)
    try:
        sdk.set_buttons(0b1)
        time.sleep(0.01)
        sdk.set_buttons(0)
        time.sleep(0.01)
        assert device.read().gripper
    finally:
        device.close()


def test_gripper_button_held_mode_and_other_indices(sdk):
    device = opened(sdk, gripper_button=3, clutch_button=None, gripper_toggle=False)
    try:
        sdk.set_buttons(1 << 3)
        assert wait_for(lambda: device.read().gripper)
        sdk.set_buttons(0b111)  # other buttons: nothing
        assert wait_for(lambda: not device.read().gripper)
        assert not device.read().clutch
    finally:
        device.close()


# ---------------------------------------------------------------- errors
def test_missing_sdk_library_is_one_line(sdk, tmp_path):
    with pytest.raises(DeviceUnavailable, match="does not exist") as info:
        make(sdk, sdk_library=str(tmp_path / "libdrd.so")).open()
    assert "\n" not in str(info.value)
    other = tmp_path / "libother.so"
    (tmp_path / "other.c").write_text("int other(void) { return 0; }\n")
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(other), str(tmp_path / "other.c")], check=True)
    with pytest.raises(DeviceUnavailable, match="is not the Force Dimension SDK") as info:
        make(sdk, sdk_library=str(other)).open()
    assert "\n" not in str(info.value)


def test_no_device_found(sdk):
    sdk.set_device(count=0)
    with pytest.raises(DeviceUnavailable, match="no Force Dimension device found") as info:
        opened(sdk)
    assert "\n" not in str(info.value)


def test_device_that_does_not_open(sdk):
    sdk.set_device(open_result=-1)
    with pytest.raises(DeviceUnavailable, match="did not open .*communication error"):
        opened(sdk)


def test_unknown_device_type_needs_a_profile(sdk):
    sdk.set_device(standin.FALCON, "Falcon", wrist=False)
    with pytest.raises(DeviceUnavailable, match="no built-in profile .*Falcon"):
        opened(sdk, profile="auto")


def test_failed_read_after_open_is_a_lost_device(sdk):
    device = opened(sdk)
    try:
        sdk.set_failures(reads=True)
        with pytest.raises(DeviceLost, match="reading the position failed .communication error"):
            wait_for(lambda: device.read() is None)
        with pytest.raises(DeviceLost):
            device.write_wrench(np.zeros(6))
        age = device.sample_age(time.monotonic())
        time.sleep(0.02)
        assert device.sample_age(time.monotonic()) > age  # the servo stopped: the age grows
    finally:
        device.close()


@pytest.mark.parametrize("flag", ["position", "velocity"])
def test_each_failed_read_is_a_lost_device(sdk, flag):
    device = opened(sdk)
    try:
        sdk.set_failures(**{flag: True})
        with pytest.raises(DeviceLost, match=flag):
            wait_for(lambda: device.read() is None)
        assert last_sent(sdk) == [0.0] * 6  # the servo's last word
    finally:
        device.close()


def test_a_device_that_cannot_be_read_does_not_open(sdk):
    sdk.set_failures(position=True)
    with pytest.raises(DeviceUnavailable, match="could not be read") as info:
        opened(sdk)
    assert "\n" not in str(info.value) and sdk.settings()["close_calls"] == 1


def test_bad_options_are_one_line(sdk):
    for kwargs, match in (({"device_index": -1}, "device_index"), ({"gripper_button": 40}, "gripper_button"),
                          ({"gripper_button": 1, "clutch_button": 1}, "must differ"),
                          ({"wrench_timeout": 0}, "wrench_timeout"), ({"auto_init": "yes"}, "auto_init"),
                          ({"profile": "nope"}, "unknown haptic device"), ({"sdk_library": ""}, "sdk_library")):
        with pytest.raises(InvalidParameter, match=match) as info:
            make(sdk, **kwargs)
        assert "\n" not in str(info.value)


# ---------------------------------------------------------------- hsc run's options
def context(**options):
    return DeviceContext(DEVICE_PROFILES["virtuose6d-desktop"], options, 1.0)


def test_from_run_takes_every_device_option(sdk):
    R = so3_exp(np.array([0.0, 0.0, math.pi / 2]))
    device = build_backend("forcedimension", context(
        device_index=0, gripper_button=2, clutch_button=0, R_M_device=R.tolist(), R_wrist_zero=np.eye(3).tolist(),
        profile="omega.6", watchdog=0.01, sdk_library=sdk.path, wrench_timeout=0.2))
    assert isinstance(device, ForceDimensionDevice)
    assert (device.device_index, device.gripper_button, device.clutch_button) == (0, 2, 0)
    np.testing.assert_allclose(device.R_M_device, R)
    np.testing.assert_allclose(device.R_wrist_zero, np.eye(3))
    assert device.profile.name == "omega.6" and device.watchdog == 0.01
    sdk.set_buttons(0b1)
    device.open()
    try:
        assert wait_for(lambda: device.read().clutch)
        assert sdk.settings()["watchdog"] == 80
    finally:
        device.close()
    default = build_backend("forcedimension", context())
    assert default.profile.name == "omega.6" and default.device_index is None


@pytest.mark.parametrize("options, match", [({"colour": "red"}, "unknown key.*colour"),
                                            ({"profile": "auto"}, "profile auto"),
                                            ({"profile": 3}, "profile must be a name"),
                                            ({"on_status": "x"}, "on_status"),
                                            ({"clutch_button": "one"}, "clutch_button")])
def test_from_run_refuses_bad_options_in_one_line(options, match):
    with pytest.raises(InvalidParameter, match=match) as info:
        build_backend("forcedimension", context(**options))
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------- the stand-in and the servo match the SDK
def _bindings_root() -> Path | None:
    import importlib.util

    try:
        spec = importlib.util.find_spec("forcedimension_core")
    except (ImportError, ValueError):
        return None
    return Path(next(iter(spec.submodule_search_locations))) if spec and spec.submodule_search_locations else None


_CTYPES = {"c_int": "int", "c_byte": "char", "c_bool": "bool", "c_ubyte": "unsigned char", "c_uint": "unsigned int",
           "c_double": "double", "c_double_ptr": "double *", "c_int_ptr": "int *", "c_char_p": "const char *",
           "None": "void"}


def test_the_servo_calls_the_sdk_with_the_bindings_signatures():
    """Each SDK function of fdservo.c's table has the parameter and return types the
    forcedimension-core bindings declare for the vendor's library."""
    root = _bindings_root()
    if root is None:
        pytest.skip("forcedimension-core is not installed")
    declared: dict[str, dict[str, object]] = {}
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Attribute):
                target = node.targets[0]
                if target.attr in ("argtypes", "restype") and isinstance(target.value, ast.Attribute):
                    value = node.value
                    types = ([ast.unparse(e) for e in value.elts] if isinstance(value, ast.List)
                             else ast.unparse(value))
                    declared.setdefault(target.value.attr, {})[target.attr] = types
    table = re.findall(r"X\(([^,]+), (\w+), \(([^)]*)\)\)", SDK_SOURCE.read_text())
    assert len(table) >= 20
    for ret, name, args in table:
        assert name in declared, f"the bindings do not bind {name}"
        params = [] if args.strip() == "void" else [a.strip() for a in args.split(",")]
        assert [_CTYPES[t] for t in declared[name]["argtypes"]] == params, name
        assert _CTYPES[declared[name]["restype"]] == ret.strip(), name


def test_the_real_bindings_load_the_standin(sdk_folder):
    """The stand-in exports every symbol the real bindings bind: they import it (found through
    FDSDK, as the vendor's library) and read the scripted omega.6."""
    if _bindings_root() is None:
        pytest.skip("forcedimension-core is not installed")
    code = ("import forcedimension_core.dhd as dhd, forcedimension_core.drd as drd;"
            "i = drd.open(); print(dhd.getDeviceCount(), i, dhd.getSystemName(i), drd.isInitialized(i))")
    env = {**os.environ, "FDSDK": str(sdk_folder[0])}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["1", "0", "omega.6", "True"]


# ---------------------------------------------------------------- hsc run with the stand-in
def test_hsc_run_serves_the_standin_through_the_native_servo(sdk_folder, tmp_path):
    """``hsc run --robot sim --device forcedimension`` for 2 s: every force the stand-in received is
    finite and within the omega.6's 12 N; the options reach the backend from the command line and
    from --ros2-config [device] (a bad one is one line and exit 2)."""
    log = tmp_path / "forces.bin"
    config = tmp_path / "devices.toml"
    config.write_text(f'[device]\nsdk_library = "{sdk_folder[1]}"\nclutch_button = 1\n')
    env = {**os.environ, "HSC_STANDIN_FD_LOG": str(log)}
    command = [sys.executable, "-m", "hsc.cli", "run", "--robot", "sim", "--device", "forcedimension",
               "--condition", "SHR", "--ros2-config", str(config), "--robot-timeout", "5"]  # a slow start under load
    result = subprocess.run([*command, "--duration", "2", "--device-option", "gripper_button=0"],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr
    records = np.fromfile(log).reshape(-1, 7)
    assert len(records) > 1000  # served at about 1 kHz for 2 s
    assert np.all(np.isfinite(records)) and np.all(np.linalg.norm(records[:, 1:4], axis=1) <= 12.0 + 1e-9)
    bad = subprocess.run([*command, "--duration", "1", "--device-option", "clutch_button=1",
                          "--device-option", "profile=auto"], capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2 and "profile auto" in bad.stderr and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_a_servo_refused_real_time_scheduling_says_so(sdk_folder):
    """Without the privilege (no CAP_SYS_NICE, an rtprio limit of 0) the servo runs with normal
    scheduling, device.realtime is False and one line says what to give the user."""
    import shutil

    if shutil.which("setpriv") is None or not sys.platform.startswith("linux"):
        pytest.skip("setpriv is not available")
    code = ("import sys; from hsc.devices.forcedimension import ForceDimensionDevice; lines = [];"
            f"d = ForceDimensionDevice(sdk_library={str(sdk_folder[1])!r}, on_status=lines.append); d.open();"
            "r = d.realtime; d.close(); print(r, len(lines), lines[0] if lines else '')")
    result = subprocess.run(["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice", "--", "bash", "-c",
                             f'ulimit -r 0 && exec "{sys.executable}" -c "$0"', code],
                            capture_output=True, text=True, timeout=120)
    if result.returncode != 0 and "setpriv" in result.stderr:
        pytest.skip(f"setpriv cannot drop the capability here ({result.stderr.strip()})")
    assert result.returncode == 0, result.stderr
    realtime, count, line = result.stdout.strip().split(" ", 2)
    assert realtime == "False" and count == "1" and "without real-time scheduling" in line
