"""The Force Dimension backend against a stand-in of its bindings (tests/standin_forcedimension.py):
frames, units, signs, saturation, buttons, gravity compensation, errors, a lost device, the servo.
No device was available: these tests check the mapping, not the hardware."""

from __future__ import annotations

import ast
import importlib.util
import inspect
import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import standin_forcedimension as standin

from hsc.devices.base import HapticDevice
from hsc.devices.forcedimension import ForceDimensionDevice
from hsc.devices.profiles import DEVICE_PROFILES
from hsc.errors import DeviceError, DeviceLost, DeviceUnavailable, InvalidConfiguration
from hsc.geometry import so3_exp


@pytest.fixture
def dhd(monkeypatch):
    device = standin.StandInDHD()
    standin.install(monkeypatch, device)
    return device


def opened(**kwargs) -> ForceDimensionDevice:
    kwargs.setdefault("servo", False)
    device = ForceDimensionDevice(**kwargs)
    device.open()
    return device


def test_is_a_haptic_device(dhd):
    assert isinstance(ForceDimensionDevice(), HapticDevice)


# ---------------------------------------------------------------- frames, units, signs (read)
def test_position_and_velocity_map_device_axes_to_master_axes(dhd):
    """D: x toward the operator, y right, z up; M: x away from the operator, y left, z up."""
    device = opened()
    dhd.position = [0.01, 0.02, 0.03]  # [m]: 1 cm toward the operator, 2 cm right, 3 cm up
    dhd.linear_velocity = [0.1, -0.2, 0.3]  # [m/s]
    dhd.angular_velocity = [0.5, 0.0, -0.7]  # [rad/s]
    sample = device.read()
    np.testing.assert_allclose(sample.position, [-0.01, -0.02, 0.03])
    np.testing.assert_allclose(sample.twist, [-0.1, 0.2, 0.3, -0.5, 0.0, -0.7])
    device.close()


def test_rotation_is_the_wrist_turn_expressed_in_master_axes(dhd):
    device = opened()
    dhd.frame = so3_exp(np.array([0.0, 0.0, 0.3])).tolist()  # turned 0.3 rad about device z (up)
    np.testing.assert_allclose(device.read().rotation, so3_exp(np.array([0.0, 0.0, 0.3])), atol=1e-12)
    dhd.frame = so3_exp(np.array([0.2, 0.0, 0.0])).tolist()  # about device x (toward the operator)
    np.testing.assert_allclose(device.read().rotation, so3_exp(np.array([-0.2, 0.0, 0.0])), atol=1e-12)
    device.close()


def test_wrist_rest_frame_is_removed(dhd):
    rest = so3_exp(np.array([0.0, math.pi / 4, 0.0]))  # an omega.6 reports its wrist turned about y
    device = opened(R_wrist_zero=rest)
    dhd.frame = rest.tolist()
    np.testing.assert_allclose(device.read().rotation, np.eye(3), atol=1e-12)
    device.close()


def test_custom_axis_mapping(dhd):
    device = opened(R_M_device=np.eye(3))  # M = D
    dhd.position = [0.01, 0.02, 0.03]
    np.testing.assert_allclose(device.read().position, [0.01, 0.02, 0.03])
    with pytest.raises(InvalidConfiguration, match="R_M_device"):
        ForceDimensionDevice(R_M_device=np.diag([1.0, 1.0, -1.0]))  # a reflection


def test_non_symmetric_axis_mapping_reads_with_R_and_writes_with_R_transposed(dhd):
    R = so3_exp(np.array([0.0, 0.0, math.pi / 2]))  # p_M = R p_D: device x appears along M y
    device = opened(R_M_device=R)
    dhd.position = [0.01, 0.0, 0.0]  # along device x
    np.testing.assert_allclose(device.read().position, R @ [0.01, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(device.read().position, [0.0, 0.01, 0.0], atol=1e-15)
    dhd.frame = so3_exp(np.array([0.2, 0.0, 0.0])).tolist()  # about device x -> about M y
    np.testing.assert_allclose(device.read().rotation, so3_exp(np.array([0.0, 0.2, 0.0])), atol=1e-12)
    device.write_wrench([0.0, 3.0, 0.0, 0.0, 0.0, 0.0])  # along M y = device x
    assert dhd.forces[-1][0] == pytest.approx([3.0, 0.0, 0.0], abs=1e-12)
    device.close()


def test_device_without_wrist_reads_position_only(monkeypatch):
    dhd = standin.StandInDHD(device_type=standin.FALCON, name="Falcon", wrist=False)
    standin.install(monkeypatch, dhd)
    profile = DEVICE_PROFILES["touch"]  # any no-torque profile
    device = opened(profile=profile)
    dhd.position = [0.0, 0.01, 0.0]
    dhd.angular_velocity = [9.0, 9.0, 9.0]  # must not be read
    sample = device.read()
    np.testing.assert_allclose(sample.position, [0.0, -0.01, 0.0])
    np.testing.assert_allclose(sample.rotation, np.eye(3))
    np.testing.assert_allclose(sample.twist[3:], 0.0)
    assert dhd.called("getPosition") and not dhd.called("getPositionAndOrientationFrame")
    assert not dhd.called("getAngularVelocityRad")
    device.close()


def test_velocity_estimator_timeout_reads_as_zero(dhd):
    device = opened()
    dhd.velocity_timeout = True
    dhd.linear_velocity = [1.0, 1.0, 1.0]
    np.testing.assert_allclose(device.read().twist, 0.0)
    device.close()


# ---------------------------------------------------------------- wrench (write)
def test_force_along_master_x_reaches_the_bindings_along_minus_device_x(dhd):
    device = opened()
    device.write_wrench([2.0, -3.0, 4.0, 0.0, 0.0, 0.0])  # [N] in M
    f, t, device_id = dhd.forces[-1]
    assert f == pytest.approx([-2.0, 3.0, 4.0]) and t == pytest.approx([0.0, 0.0, 0.0])
    assert device_id == 0
    device.close()


def test_force_saturates_per_axis_at_the_profile(dhd):
    device = opened(profile="omega.6")  # 12 N, no torque
    device.write_wrench([50.0, -50.0, 5.0, 1.0, -1.0, 1.0])
    f, t, _ = dhd.forces[-1]
    assert f == pytest.approx([-12.0, 12.0, 5.0])
    assert t == pytest.approx([0.0, 0.0, 0.0])  # the omega.6 renders no torque
    device.close()


def test_sigma7_renders_torque_in_device_axes(monkeypatch):
    dhd = standin.StandInDHD(device_type=standin.SIGMA7_RIGHT, name="sigma.7", active_wrist=True)
    standin.install(monkeypatch, dhd)
    device = opened(profile="sigma.7")  # 0.2 N m
    device.write_wrench([0.0, 0.0, 0.0, 0.1, 0.5, -0.05])
    _, t, _ = dhd.forces[-1]
    assert t == pytest.approx([-0.1, -0.2, -0.05])
    device.close()


def test_auto_profile_follows_the_device_type(monkeypatch):
    dhd = standin.StandInDHD(device_type=standin.SIGMA7_RIGHT, name="sigma.7", active_wrist=True)
    standin.install(monkeypatch, dhd)
    device = opened(profile="auto")
    assert device.profile.name == "sigma.7" and device.profile.renders_torque
    device.close()


def test_torque_profile_on_a_passive_wrist_is_refused(dhd):
    with pytest.raises(InvalidConfiguration, match="no active wrist"):
        opened(profile="sigma.7")  # the stand-in is an omega.6
    assert dhd.called("close")


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0, 0, 0], [np.inf, 0, 0, 0, 0, 0], [1.0, 2.0, 3.0],
                                 np.zeros((2, 6)), "abc"])
def test_bad_wrench_is_refused_before_the_device(dhd, bad):
    device = opened()
    before = len(dhd.forces)
    with pytest.raises(InvalidConfiguration) as info:
        device.write_wrench(bad)
    assert "\n" not in str(info.value) and "wrench" in str(info.value)
    assert len(dhd.forces) == before
    device.close()


def test_close_zeroes_force_disables_it_and_closes(dhd):
    device = opened()
    device.write_wrench([1.0, 0, 0, 0, 0, 0])
    device.close()
    assert dhd.forces[-1][:2] == ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert dhd.called("enableForce")[-1] == (False, 0) and dhd.called("close") == [(0,)]
    with pytest.raises(DeviceError, match="not open"):
        device.read()


# ---------------------------------------------------------------- gravity compensation, buttons
def test_open_enables_gravity_compensation_and_forces(dhd):
    device = opened()
    assert dhd.called("setGravityCompensation") == [(True, 0)]
    assert dhd.called("enableForce") == [(True, 0)]
    names = [name for name, _ in dhd.calls]
    assert names.index("setGravityCompensation") < names.index("enableForce")
    device.close()


def test_gripper_button_toggles_and_clutch_button_is_held(dhd):
    device = opened(gripper_button=0, clutch_button=1)
    assert not device.read().gripper and not device.read().clutch
    dhd.buttons = 0b01  # gripper button pressed
    assert device.read().gripper
    assert device.read().gripper  # still held: no second toggle
    dhd.buttons = 0b00  # released: stays closed (toggle)
    assert device.read().gripper
    dhd.buttons = 0b01  # pressed again: opens
    assert not device.read().gripper
    dhd.buttons = 0b10  # clutch held
    sample = device.read()
    assert sample.clutch and not sample.gripper
    dhd.buttons = 0
    assert not device.read().clutch
    device.close()


def test_gripper_button_held_mode_and_other_indices(dhd):
    device = opened(gripper_button=3, clutch_button=None, gripper_toggle=False)
    dhd.buttons = 1 << 3
    assert device.read().gripper
    dhd.buttons = 0b111  # other buttons: nothing
    sample = device.read()
    assert not sample.gripper and not sample.clutch
    device.close()


# ---------------------------------------------------------------- errors
def test_missing_bindings_name_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "forcedimension_core", None)
    with pytest.raises(DeviceUnavailable) as info:
        ForceDimensionDevice().open()
    assert "pip install 'haptic-shared-control[forcedimension]'" in str(info.value) and "\n" not in str(info.value)


def test_missing_vendor_library_names_the_sdk(monkeypatch, tmp_path):
    """The real bindings raise ImportError at import when libdrd is missing. Where they are installed
    (and the vendor library is not, as here) the real package is used; otherwise a package that fails
    the same way."""
    for name in [m for m in sys.modules if m == "forcedimension_core" or m.startswith("forcedimension_core.")]:
        monkeypatch.delitem(sys.modules, name)
    if importlib.util.find_spec("forcedimension_core") is None:
        package = tmp_path / "forcedimension_core"
        package.mkdir()
        (package / "__init__.py").write_text("raise ImportError('There were problems loading libdrd.')\n")
        monkeypatch.syspath_prepend(str(tmp_path))
    else:
        try:
            import forcedimension_core  # noqa: F401
        except ImportError:
            pass
        else:
            pytest.skip("the vendor library is installed here")
        for name in [m for m in sys.modules if m == "forcedimension_core" or m.startswith("forcedimension_core.")]:
            monkeypatch.delitem(sys.modules, name)
    with pytest.raises(DeviceUnavailable) as info:
        ForceDimensionDevice().open()
    message = str(info.value)
    assert "libdrd" in message and "Force Dimension SDK" in message and "\n" not in message


def test_no_device_found(monkeypatch):
    standin.install(monkeypatch, standin.StandInDHD(count=0))
    with pytest.raises(DeviceUnavailable, match="no Force Dimension device found") as info:
        ForceDimensionDevice().open()
    assert "\n" not in str(info.value)


def test_device_that_does_not_open(monkeypatch):
    dhd = standin.StandInDHD()
    dhd.open_result = -1
    standin.install(monkeypatch, dhd)
    with pytest.raises(DeviceUnavailable, match="did not open"):
        ForceDimensionDevice().open()


def test_unknown_device_type_needs_a_profile(monkeypatch):
    standin.install(monkeypatch, standin.StandInDHD(device_type=standin.FALCON, name="Falcon", wrist=False))
    with pytest.raises(DeviceUnavailable, match="no built-in profile .*Falcon"):
        ForceDimensionDevice(profile="auto").open()


def test_failed_read_after_open_is_a_lost_device(dhd):
    device = opened()
    dhd.fail_reads = True
    with pytest.raises(DeviceLost, match="stopped answering"):
        device.read()
    with pytest.raises(DeviceLost):
        device.write_wrench(np.zeros(6))
    device.close()


@pytest.mark.parametrize("flag", ["fail_position", "fail_velocity"])
def test_each_failed_read_is_a_lost_device(dhd, flag):
    device = opened()
    setattr(dhd, flag, True)
    with pytest.raises(DeviceLost, match="position" if flag == "fail_position" else "velocity"):
        device.read()
    device.close()


@pytest.mark.parametrize("servo", [False, True])
def test_a_device_that_cannot_be_read_does_not_open(dhd, servo):
    dhd.fail_position = True
    with pytest.raises(DeviceUnavailable, match="could not be read"):
        ForceDimensionDevice(servo=servo).open()
    assert dhd.called("close")


# ---------------------------------------------------------------- servo thread
def wait_for(condition, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.002)
    return False


def test_servo_refreshes_the_held_wrench_and_stamps_samples(dhd):
    device = ForceDimensionDevice(servo=True, wrench_timeout=5.0)
    device.open()
    try:
        assert device.sample_age(time.monotonic()) < 0.5  # a sample exists once open() returns
        device.write_wrench([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        n = len(dhd.forces)
        assert wait_for(lambda: len(dhd.forces) > n + 20)  # sent again and again, not once
        assert dhd.forces[-1][0] == pytest.approx([-1.0, 0.0, 0.0])
        dhd.position = [0.02, 0.0, 0.0]
        assert wait_for(lambda: device.read().position[0] == pytest.approx(-0.02))
        assert device.sample_age(time.monotonic()) < 0.1
        dhd.buttons = 0b1  # a short press between two reads toggles the gripper
        assert wait_for(lambda: len(dhd.called("getButtonMask")) > 0 and device.read().gripper)
    finally:
        device.close()
    assert dhd.forces[-1][:2] == ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_servo_drops_a_stale_wrench(dhd):
    device = ForceDimensionDevice(servo=True, wrench_timeout=0.02)
    device.open()
    try:
        device.write_wrench([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        assert wait_for(lambda: dhd.forces[-1][0][0] == pytest.approx(-5.0), 1.0)
        assert wait_for(lambda: dhd.forces[-1][0] == [0.0, 0.0, 0.0], 1.0)  # no new wrench: zero
    finally:
        device.close()


def test_servo_reports_a_lost_device(dhd):
    device = ForceDimensionDevice(servo=True)
    device.open()
    try:
        dhd.fail_reads = True
        assert wait_for(lambda: device._failure is not None)
        with pytest.raises(DeviceLost, match="stopped answering"):
            device.read()
        stamp = device._sample.stamp
        time.sleep(0.02)
        assert device._sample.stamp == stamp  # the servo stopped: the age grows
    finally:
        device.close()


# ---------------------------------------------------------------- the stand-in matches the real bindings
def _real_dhd_source() -> Path | None:
    try:
        spec = importlib.util.find_spec("forcedimension_core")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "dhd" / "__init__.py"
    return path if path.is_file() else None


def test_standin_has_the_real_bindings_names_and_signatures(monkeypatch):
    """Read the installed bindings' source (importing them needs the vendor library) and compare each
    function the backend calls: name, parameter names, order and defaults."""
    for name in [m for m in sys.modules if m == "forcedimension_core" or m.startswith("forcedimension_core.")]:
        monkeypatch.delitem(sys.modules, name)
    source = _real_dhd_source()
    if source is None:
        pytest.skip("forcedimension-core is not installed")
    real = {node.name: node for node in ast.parse(source.read_text()).body if isinstance(node, ast.FunctionDef)}
    fake = standin.StandInDHD()
    for name in standin.API:
        assert name in real, f"forcedimension_core.dhd has no {name}"
        args = real[name].args
        names = [a.arg for a in args.args]
        defaults = [ast.literal_eval(d) if isinstance(d, ast.Constant | ast.UnaryOp) else ast.unparse(d)
                    for d in args.defaults]
        params = list(inspect.signature(getattr(fake, name)).parameters.values())
        assert [p.name for p in params] == names, name
        fake_defaults = [p.default for p in params if p.default is not inspect.Parameter.empty]
        assert fake_defaults == defaults, name


def test_backend_calls_only_standin_functions():
    """Every ``dhd.X`` the backend calls is one of the stand-in's (so the comparison above covers it)."""
    import hsc.devices.forcedimension as backend

    tree = ast.parse(Path(backend.__file__).read_text())
    used = {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name | ast.Attribute)
            and (getattr(node.value, "id", None) == "dhd" or getattr(node.value, "attr", None) == "_dhd")}
    assert used and used <= set(standin.API), used - set(standin.API)
