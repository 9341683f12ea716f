"""``hsc run --device-option KEY=VALUE`` (hsc.devices.options): parsed as TOML values, merged over
the --ros2-config [device] table and handed to the backend's from_run; bad items in one line."""

from __future__ import annotations

import argparse

import pytest

from hsc.devices.options import device_options
from hsc.errors import InvalidParameter


def test_values_are_toml_or_text():
    options = device_options(["device_index=1", "clutch_button=0", "gripper_button=none", "auto_init=true",
                              "watchdog=0.01", "profile=sigma.7", 'name="omega.6"',
                              "R_M_device=[[1,0,0],[0,1,0],[0,0,1]]", "sdk_library=lib/libdrd.so.3"])
    assert options == {"device_index": 1, "clutch_button": 0, "gripper_button": None, "auto_init": True,
                       "watchdog": 0.01, "profile": "sigma.7", "name": "omega.6",
                       "R_M_device": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "sdk_library": "lib/libdrd.so.3"}
    assert device_options(None) == {} and device_options([], "sim") == {}


@pytest.mark.parametrize("items, match", [(["clutch_button"], "KEY=VALUE"), (["=1"], "KEY=VALUE"),
                                          (["a b=1"], "KEY=VALUE"), (["x=1", "x=2"], "twice")])
def test_bad_items_are_one_line(items, match):
    with pytest.raises(InvalidParameter, match=match) as info:
        device_options(items, "forcedimension")
    assert "\n" not in str(info.value)


def test_the_simulated_participant_takes_none():
    with pytest.raises(InvalidParameter, match="device sim"):
        device_options(["clutch_button=1"], "sim")


def test_hsc_run_parses_repeated_device_options():
    from hsc.cli.ros2 import add_parsers

    parser = argparse.ArgumentParser()
    add_parsers(parser.add_subparsers())
    args = parser.parse_args(["run", "--device", "forcedimension", "--device-option", "clutch_button=1",
                              "--device-option", "device_index=0"])
    assert device_options(args.device_option, args.device) == {"clutch_button": 1, "device_index": 0}
    assert parser.parse_args(["run"]).device_option == []
