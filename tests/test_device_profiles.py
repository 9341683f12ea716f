"""The device catalogue (hsc.devices.profiles): the registered profiles, lookup by name, validation."""

from __future__ import annotations

import math

import pytest

from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DEFAULT_DEVICE, DEVICE_PROFILES, DeviceProfile, device_profile
from hsc.errors import InvalidParameter


def test_registry_and_default_profile() -> None:
    assert DEFAULT_DEVICE == "virtuose6d-desktop"
    default = device_profile(DEFAULT_DEVICE)
    assert default == DeviceProfile()
    assert (default.max_force, default.max_torque, default.rate_hz) == (10.0, 1.0, 1000.0)
    assert set(DEVICE_PROFILES) == {"virtuose6d-desktop", "omega.6", "sigma.7", "lambda.7",
                                    "touch", "phantom-desktop"}
    assert device_profile("Sigma.7").max_torque == 0.2
    assert not device_profile("phantom-desktop").renders_torque
    assert device_profile("lambda.7").workspace_radius == 0.1125
    with pytest.raises(TypeError):
        DEVICE_PROFILES["mine"] = default  # type: ignore[index]


def test_unknown_device_lists_valid_names() -> None:
    with pytest.raises(InvalidParameter) as info:
        device_profile("falcon")
    for name in DEVICE_PROFILES:
        assert name in str(info.value)
    with pytest.raises(InvalidParameter):
        MasterDevice("falcon")


@pytest.mark.parametrize("kwargs", [
    dict(max_force=0.0), dict(max_torque=-0.1), dict(workspace_radius=math.nan),
    dict(rotation_limit=0.0), dict(rotation_limit=3.0), dict(wall_stiffness=-1.0),
    dict(wall_damping=-1.0), dict(rotation_wall_stiffness=0.0), dict(rate_hz=0.0),
    dict(name=""),
])
def test_invalid_profiles_raise(kwargs: dict) -> None:
    with pytest.raises(InvalidParameter, match="DeviceProfile"):
        DeviceProfile(**kwargs)



def test_profiles_module_stands_below_the_parameters() -> None:
    """The catalogue imports neither the parameters nor the simulated device (no import cycle)."""
    import ast
    import inspect

    import hsc.devices.profiles as profiles

    imported = {node.module for node in ast.walk(ast.parse(inspect.getsource(profiles)))
                if isinstance(node, ast.ImportFrom)}
    assert not imported & {"hsc.params", "hsc.devices.master_dynamics", "hsc.devices.sim_master"}


def test_wrist_rest_of_the_profiles() -> None:
    assert device_profile("omega.6").wrist_rest == pytest.approx((0.0, math.pi / 4, 0.0))
    assert device_profile("sigma.7").wrist_rest == (0.0, 0.0, 0.0)
    for bad in ((0.0, 0.0), (0.0, math.nan, 0.0), (0.0, 4.0, 0.0), ("a", 0.0, 0.0)):
        with pytest.raises(InvalidParameter, match="wrist_rest") as info:
            DeviceProfile(wrist_rest=bad)  # type: ignore[arg-type]
        assert "\n" not in str(info.value)
