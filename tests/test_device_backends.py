"""The device backends ``hsc run --device`` finds (hsc.devices.backends), and adding one."""

from __future__ import annotations

import types

import extra_device
import pytest

from hsc.cli import main
from hsc.devices import backends
from hsc.devices.backends import DEVICE_BACKENDS, DeviceBackend, DeviceContext, build_backend
from hsc.devices.base import HapticDevice
from hsc.devices.profiles import device_profile
from hsc.errors import DeviceError, InvalidParameter
from hsc.ros2.run import device_names


def _context(**options: object) -> DeviceContext:
    return DeviceContext(device_profile("sigma.7"), options, connect_timeout=0.5)


@pytest.mark.parametrize("name", list(DEVICE_BACKENDS))
def test_every_backend_builds_a_haptic_device_without_opening_it(name: str) -> None:
    device = build_backend(name, _context())
    assert isinstance(device, HapticDevice)
    assert name in device_names()


def test_ros2_backend_takes_the_parameters_profile_and_its_options() -> None:
    device = build_backend("ros2", _context(twist_topic="/left/twist"))
    assert device.profile == device_profile("sigma.7")
    assert device.twist_topic == "/left/twist" and device.open_timeout == 0.5  # type: ignore[attr-defined]
    with pytest.raises(InvalidParameter, match=r"\[device\]: unknown key\(s\) speed"):
        build_backend("ros2", _context(speed=3))


def test_unknown_or_broken_backends_say_so() -> None:
    with pytest.raises(InvalidParameter, match="valid: ros2, forcedimension, spacemouse"):
        build_backend("falcon", _context())


def test_missing_module_or_factory(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(backends, "DEVICE_BACKENDS", types.MappingProxyType({
        "gone": DeviceBackend("hsc.devices.no_such_backend"), "bare": DeviceBackend("hsc.devices.base")}))
    with pytest.raises(DeviceError, match="the gone device backend is not available"):
        build_backend("gone", _context())
    with pytest.raises(DeviceError, match="has no from_run"):
        build_backend("bare", _context())


def test_a_new_backend_is_one_file_and_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """tests/extra_device.py plus its line in DEVICE_BACKENDS: ``hsc run --device resting`` drives the
    simulated arms with it, under the parameters' profile, and closes it."""
    monkeypatch.setattr(backends, "DEVICE_BACKENDS",
                        types.MappingProxyType({**DEVICE_BACKENDS, "resting": DeviceBackend("extra_device")}))
    extra_device.BUILT.clear()
    assert main(["run", "--robot", "sim", "--device", "resting", "--duration", "0.3", "--robot-timeout", "0.5"]) == 0
    (device,) = extra_device.BUILT
    assert device.opened and device.closed
    assert device.profile.name == "virtuose6d-desktop"  # the parameters' device
    assert len(device.wrenches) >= 2  # each tick's cue (real time: few on a loaded machine), the stop's zero
    assert not device.wrenches[-1].any()
