"""The SpaceMouse backend against a stand-in of pyspacemouse (tests/standin_pyspacemouse.py): axes and
signs in the master frame, scale, dead band, buttons, axis locks, no force, errors, a lost device."""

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
import standin_pyspacemouse as standin

import hsc.devices.spacemouse as backend
from hsc.devices.base import HapticDevice
from hsc.devices.spacemouse import SpaceMouseDevice, axes_to_twist, normalised_axes
from hsc.errors import DeviceError, DeviceLost, DeviceUnavailable, InvalidConfiguration, InvalidParameter


@pytest.fixture
def package(monkeypatch):
    pkg = standin.StandInPySpaceMouse()
    standin.install(monkeypatch, pkg)
    monkeypatch.setattr(backend, "_hidapi_found", lambda: True)
    return pkg


def wait_for(condition, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.002)
    return False


def settled(device: SpaceMouseDevice, mouse: standin.StandInSpaceMouse):
    """A sample of a report that arrived after the test changed the scripted state."""
    changed = time.monotonic()
    assert wait_for(lambda: (device.read().header_stamp or -1.0) > changed)
    return device.read()


def test_is_a_rate_device_without_force(package):
    device = SpaceMouseDevice()
    assert isinstance(device, HapticDevice) and device.renders_force is False


def test_opens_in_the_hid_convention(package):
    with SpaceMouseDevice():
        pass
    assert package.opened_with["axis_convention"] is standin.AxisConvention.HID


# ---------------------------------------------------------------- axes, signs, scale
@pytest.mark.parametrize(("hid", "expected_unit"), [
    ({"y": -1.0}, [1, 0, 0, 0, 0, 0]),  # pushed away from the operator (HID -y) -> M +x
    ({"x": 1.0}, [0, -1, 0, 0, 0, 0]),  # pushed right (HID +x) -> M -y (y is left)
    ({"z": -1.0}, [0, 0, 1, 0, 0, 0]),  # lifted (HID -z, z down) -> M +z
    ({"yaw": -1.0}, [0, 0, 0, 0, 0, 1]),  # counter-clockwise from above (HID -Rz) -> about M +z
    ({"roll": 1.0}, [0, 0, 0, 0, -1, 0]),  # about HID +x (right) -> about M -y
    ({"pitch": 1.0}, [0, 0, 0, -1, 0, 0]),  # about HID +y (toward the operator) -> about M -x
])
def test_full_deflection_maps_to_the_master_frame(package, hid, expected_unit):
    mouse = package.device
    for axis, value in hid.items():
        setattr(mouse.state, axis, value)
    with SpaceMouseDevice(max_linear_rate=0.2, max_angular_rate=0.5, dead_band=0.1) as device:
        sample = device.read()
    scale = np.array([0.2] * 3 + [0.5] * 3)
    np.testing.assert_allclose(sample.twist, scale * np.array(expected_unit, dtype=float), atol=1e-12)
    np.testing.assert_allclose(sample.position, 0.0)
    np.testing.assert_allclose(sample.rotation, np.eye(3))


def test_dead_band_and_linear_scale():
    axes = np.array([0.05, -0.05, 0.55, 1.0, -2.0, 0.1])
    twist = axes_to_twist(axes, 0.1, 0.6, 0.1)
    expected = np.array([0.0, 0.0, 0.1 * 0.45 / 0.9, 0.6, -0.6, 0.0])
    np.testing.assert_allclose(twist, expected, atol=1e-12)
    assert np.all(axes_to_twist(np.full(6, 0.08), 0.1, 0.6, 0.08) == 0.0)  # at the band's edge: zero


def test_normalised_axes_clip_and_ignore_non_finite():
    np.testing.assert_allclose(normalised_axes(1.5, -3.0, math.nan, math.inf, -0.25, 0.5),
                               [1.0, -1.0, 0.0, 0.0, -0.25, 0.5])


def test_axis_locks_zero_the_masked_components(package):
    mouse = package.device
    mouse.state.y, mouse.state.z, mouse.state.yaw = -1.0, -1.0, -1.0  # +x, +z, +wz in M
    with SpaceMouseDevice(dead_band=0.0) as device:
        device.set_axis_locks([False, False, True, False, False, False])
        twist = device.read().twist
        assert twist[0] > 0 and twist[2] == 0.0 and twist[5] > 0
        device.set_axis_locks(np.zeros(6, dtype=bool))
        assert device.read().twist[2] > 0
        with pytest.raises(InvalidConfiguration, match="6 booleans"):
            device.set_axis_locks([True, False])


# ---------------------------------------------------------------- buttons
def test_left_button_toggles_the_gripper_right_button_is_a_held_clutch(package):
    mouse = package.device
    with SpaceMouseDevice() as device:
        sample = device.read()
        assert not sample.gripper and not sample.clutch
        mouse.state.buttons = [1, 0]
        assert settled(device, mouse).gripper
        assert settled(device, mouse).gripper  # still held: no second toggle
        mouse.state.buttons = [0, 0]
        assert settled(device, mouse).gripper  # released: stays closed
        mouse.state.buttons = [1, 0]
        assert not settled(device, mouse).gripper  # pressed again: opens
        mouse.state.buttons = [0, 1]
        sample = settled(device, mouse)
        assert sample.clutch and not sample.gripper
        mouse.state.buttons = [0, 0]
        assert not settled(device, mouse).clutch


def test_single_button_device_has_no_clutch(monkeypatch):
    pkg = standin.StandInPySpaceMouse(standin.StandInSpaceMouse(buttons=1))
    standin.install(monkeypatch, pkg)
    monkeypatch.setattr(backend, "_hidapi_found", lambda: True)
    pkg.device.state.buttons = [1]
    with SpaceMouseDevice() as device:
        sample = device.read()
    assert sample.gripper and not sample.clutch


# ---------------------------------------------------------------- no force output
def test_write_wrench_drops_a_good_wrench_and_refuses_a_bad_one(package):
    with SpaceMouseDevice() as device:
        device.write_wrench(np.ones(6))
        for bad in ([math.nan] * 6, [1.0, 2.0], "abc"):
            with pytest.raises(InvalidConfiguration) as info:
                device.write_wrench(bad)
            assert "\n" not in str(info.value)


# ---------------------------------------------------------------- thread, stamps, lost device
def test_reader_thread_stamps_samples(package):
    mouse = package.device
    with SpaceMouseDevice() as device:
        assert device.sample_age(time.monotonic()) < 0.5
        mouse.state.y = -1.0
        assert wait_for(lambda: device.read().twist[0] > 0)
        first = device.read().stamp
        assert wait_for(lambda: device.read().stamp > first)  # polled on, even at a constant state
        assert device.sample_age(time.monotonic()) < 0.1
    with pytest.raises(DeviceError, match="not open"):
        device.read()
    assert mouse.closed


def test_unplugged_device_is_lost(package):
    mouse = package.device
    with SpaceMouseDevice() as device:
        mouse.fail = True
        assert wait_for(lambda: device._failure is not None)
        with pytest.raises(DeviceLost, match="stopped answering"):
            device.read()


def test_disconnected_device_is_lost(package):
    mouse = package.device
    with SpaceMouseDevice() as device:
        mouse.closed = True  # pyspacemouse's ``connected`` turns False, reads return the old state
        assert wait_for(lambda: device._failure is not None)
        with pytest.raises(DeviceLost, match="disconnected"):
            device.read()


def test_every_pending_report_is_drained_at_each_poll(package):
    """50 reports wait when the device opens: the first poll processes them all (pyspacemouse reads
    one per call), so the sample is the newest report's and no backlog is left."""
    mouse = package.device
    mouse.streaming = False
    mouse.queue(49, y=-0.5)
    mouse.queue(1, y=-1.0)  # the newest: full deflection away from the operator
    with SpaceMouseDevice(dead_band=0.0, poll_hz=0.5) as device:  # the next poll is 2 s away
        assert mouse.pending == 0
        assert device.read().twist[0] == pytest.approx(device.max_linear_rate)


def test_no_report_within_the_timeout_is_a_zero_twist(package):
    """A wireless cap out of range: the reports stop, the last deflection must not stay."""
    mouse = package.device
    mouse.state.y = -1.0
    with SpaceMouseDevice(report_timeout=0.05) as device:
        assert wait_for(lambda: device.read().twist[0] > 0)
        last_report = device.read().header_stamp
        mouse.streaming = False  # no more reports; the state keeps its deflection
        time.sleep(0.02)
        assert wait_for(lambda: device.read().twist[0] == 0.0, 1.0)
        sample = device.read()
        assert np.all(sample.twist == 0.0) and device.sample_age(time.monotonic()) < 0.1  # still answering
        assert sample.header_stamp - last_report < 0.05  # the last report's arrival, not the poll's
        mouse.queue(1, y=-1.0)  # in range again
        assert wait_for(lambda: device.read().twist[0] > 0)


def test_unplug_is_detected_though_connected_stays_true(package):
    mouse = package.device
    with SpaceMouseDevice(unplug_check_hz=20.0) as device:
        mouse.unplug()  # reads return the old state, without an error; connected stays True
        assert mouse.connected
        assert wait_for(lambda: device._failure is not None, 1.0)
        with pytest.raises(DeviceLost, match="unplugged") as info:
            device.read()
        assert "\n" not in str(info.value)


def test_on_poll_gets_every_reading_in_master_axes_and_the_loss(package):
    mouse = package.device
    mouse.state.y, mouse.state.buttons = -0.6, [1, 0]
    readings = []
    with SpaceMouseDevice(on_poll=readings.append, gripper_button=None, clutch_button=None):
        assert wait_for(lambda: len(readings) > 5 and readings[-1].fresh)
        reading = readings[-1]
        np.testing.assert_allclose(reading.axes, [0.6, 0, 0, 0, 0, 0], atol=1e-12)  # HID -y -> M +x
        assert reading.buttons == (True, False) and reading.failure is None
        mouse.fail = True
        assert wait_for(lambda: readings[-1].failure is not None)
    assert "stopped answering" in readings[-1].failure
    with pytest.raises(InvalidParameter, match="on_poll"):
        SpaceMouseDevice(on_poll="x")


def test_from_run_takes_the_device_options(package):
    from hsc.devices.backends import DeviceContext, build_backend
    from hsc.devices.profiles import DEVICE_PROFILES

    def built(**options):
        return build_backend("spacemouse", DeviceContext(DEVICE_PROFILES["omega.6"], options, 1.0))

    device = built(max_linear_rate=0.2, clutch_button=None, gripper_button=1, report_timeout=0.5, device_index=1,
                   profile="touch")
    assert (device.max_linear_rate, device.clutch_button, device.gripper_button) == (0.2, None, 1)
    assert device.report_timeout == 0.5 and device.device_index == 1 and device.profile.name == "touch"
    for options, match in (({"colour": 1}, "unknown key"), ({"on_poll": 1}, "on_poll"),
                           ({"report_timeout": 0}, "report_timeout")):
        with pytest.raises(InvalidParameter, match=match) as info:
            built(**options)
        assert "\n" not in str(info.value)


# ---------------------------------------------------------------- missing pieces: one clear line
def _one_line(info) -> str:
    message = str(info.value)
    assert "\n" not in message
    return message


def test_missing_package_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyspacemouse", None)
    with pytest.raises(DeviceUnavailable) as info:
        SpaceMouseDevice().open()
    assert "pip install 'haptic-shared-control[spacemouse]'" in _one_line(info)


def test_missing_hidapi_names_the_system_package(package, monkeypatch):
    monkeypatch.setattr(backend, "_hidapi_found", lambda: False)
    monkeypatch.setattr(backend.sys, "platform", "linux")
    with pytest.raises(DeviceUnavailable) as info:
        SpaceMouseDevice().open()
    assert "libhidapi-hidraw0" in _one_line(info)


def test_hid_layer_error_names_the_system_package(monkeypatch):
    """What pyspacemouse raises when its HID layer has no hidapi behind it."""
    standin.install(monkeypatch, standin.StandInPySpaceMouse(
        open_error=RuntimeError("HID API is probably not installed. See the docs for details.")))
    monkeypatch.setattr(backend, "_hidapi_found", lambda: True)
    monkeypatch.setattr(backend.sys, "platform", "linux")
    with pytest.raises(DeviceUnavailable) as info:
        SpaceMouseDevice().open()
    assert "libhidapi-hidraw0" in _one_line(info)


def test_no_device(monkeypatch):
    standin.install(monkeypatch, standin.StandInPySpaceMouse(
        open_error=RuntimeError("No connected or supported devices found.")))
    monkeypatch.setattr(backend, "_hidapi_found", lambda: True)
    with pytest.raises(DeviceUnavailable) as info:
        SpaceMouseDevice().open()
    assert "no SpaceMouse found" in _one_line(info)


def test_old_pyspacemouse_without_axis_conventions(monkeypatch):
    standin.install(monkeypatch, standin.StandInPySpaceMouse(), with_conventions=False)
    monkeypatch.setattr(backend, "_hidapi_found", lambda: True)
    with pytest.raises(DeviceUnavailable) as info:
        SpaceMouseDevice().open()
    assert "2.1" in _one_line(info)


def test_hidapi_check_looks_up_the_library_the_hid_layer_loads(monkeypatch):
    """On Linux pyspacemouse's HID layer (easyhid) loads ``hidapi-hidraw``: the check looks up that name."""
    import ctypes.util

    monkeypatch.setattr(backend.sys, "platform", "linux")
    monkeypatch.setattr(ctypes.util, "find_library",
                        lambda name: "libhidapi-hidraw.so.0" if name == "hidapi-hidraw" else None)
    assert backend._hidapi_found()
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    assert not backend._hidapi_found()


# ---------------------------------------------------------------- the stand-in matches the real package
def _real_source(name: str) -> Path | None:
    try:
        spec = importlib.util.find_spec("pyspacemouse")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / name
    return path if path.is_file() else None


def test_standin_matches_the_real_package(monkeypatch):
    """Compare with the installed pyspacemouse's source (its import needs hidapi): ``open``'s
    parameters and defaults, the AxisConvention members, the SpaceMouseState fields, the device's
    read/close/connected."""
    monkeypatch.delitem(sys.modules, "pyspacemouse", raising=False)
    api, types_src, device_src = _real_source("api.py"), _real_source("types.py"), _real_source("device.py")
    if api is None or types_src is None or device_src is None:
        pytest.skip("pyspacemouse is not installed")
    functions = {n.name: n for n in ast.parse(api.read_text()).body if isinstance(n, ast.FunctionDef)}
    args = functions["open"].args
    real_params = [a.arg for a in args.args]
    real_defaults = [ast.literal_eval(d) for d in args.defaults]
    params = list(inspect.signature(standin.StandInPySpaceMouse().open).parameters.values())
    assert [p.name for p in params] == real_params
    assert [p.default for p in params if p.default is not inspect.Parameter.empty] == real_defaults
    classes = {n.name: n for n in ast.parse(types_src.read_text()).body if isinstance(n, ast.ClassDef)}
    members = [t.targets[0].id for t in classes["AxisConvention"].body if isinstance(t, ast.Assign)]
    assert members == [m.name for m in standin.AxisConvention]
    fields = [t.target.id for t in classes["SpaceMouseState"].body if isinstance(t, ast.AnnAssign)]
    assert fields == list(standin.SpaceMouseState.__dataclass_fields__)
    device_class = next(n for n in ast.parse(device_src.read_text()).body
                        if isinstance(n, ast.ClassDef) and n.name == "SpaceMouseDevice")
    methods = {n.name for n in device_class.body if isinstance(n, ast.FunctionDef)}
    assert {"read", "close", "connected", "name"} <= methods
    slots = next(n for n in device_class.body if isinstance(n, ast.Assign) and n.targets[0].id == "__slots__")
    assert "_device" in ast.literal_eval(slots.value)  # where the unplug check finds the HID handle
    read = next(n for n in device_class.body if isinstance(n, ast.FunctionDef) and n.name == "read")
    assert ast.unparse(read).count("self._device.read(") == 1  # one report per read(): hence the drain
    process = next(n for n in device_class.body if isinstance(n, ast.FunctionDef) and n.name == "_process")
    assert "self._state.t = high_acc_clock()" in ast.unparse(process)  # a report's arrival is a new t
    try:
        easyhid = importlib.util.find_spec("easyhid")
    except (ImportError, ValueError):
        easyhid = None
    if easyhid is not None and easyhid.origin:
        source = Path(easyhid.origin).with_name("easyhid.py").read_text()
        assert "def is_connected(self)" in source
