"""The haptic-device backends ``hsc run --device NAME`` can build, by name.

A backend is one file of this package: a class implementing :class:`hsc.devices.base.HapticDevice`
and a module-level ``from_run(context: DeviceContext) -> HapticDevice`` that builds it (not opens
it) from what ``hsc run`` knows. It is offered by one line in :data:`DEVICE_BACKENDS`. A module is
imported only when its backend is chosen, so a missing vendor library costs the others nothing.
("sim", the simulated participant, is not listed: it is the simulated cell's own device.)
"""

from __future__ import annotations

import importlib
import inspect
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hsc.devices.base import HapticDevice
from hsc.devices.profiles import DeviceProfile
from hsc.errors import DeviceError, InvalidParameter

__all__ = ["DEVICE_BACKENDS", "DeviceBackend", "DeviceContext", "build_backend", "keyword_options"]


@dataclass(frozen=True)
class DeviceBackend:
    """Where a backend lives: its module (with ``from_run``), and whether it needs the run's ROS 2 node."""

    module: str
    needs_ros: bool = False


@dataclass(frozen=True)
class DeviceContext:
    """What ``hsc run`` hands a backend's ``from_run``."""

    profile: DeviceProfile  # the parameters' device profile (SystemParams.device, with its force cap)
    options: Mapping[str, Any]  # the [device] table of --ros2-config: keyword arguments of the backend
    connect_timeout: float  # [s] --connect-timeout: how long open() may wait for the device
    ros_node: Any = None  # the run's one ROS 2 node (hsc.ros2.node.RosNode) when the backend needs_ros


DEVICE_BACKENDS: Mapping[str, DeviceBackend] = types.MappingProxyType({
    "ros2": DeviceBackend("hsc.devices.ros2_device", needs_ros=True),
    "forcedimension": DeviceBackend("hsc.devices.forcedimension"),
    "spacemouse": DeviceBackend("hsc.devices.spacemouse"),
})


def build_backend(name: str, context: DeviceContext) -> HapticDevice:
    """The device of backend ``name`` built by its module's ``from_run`` (not yet opened).

    Raises:
        InvalidParameter: an unknown name (the valid ones listed) or bad options.
        DeviceError: the backend's module cannot be imported (a missing extra).
    """
    if name not in DEVICE_BACKENDS:
        raise InvalidParameter(f"unknown device backend {name!r}; valid: {', '.join(DEVICE_BACKENDS)}")
    try:
        module = importlib.import_module(DEVICE_BACKENDS[name].module)
    except ImportError as exc:
        raise DeviceError(f"the {name} device backend is not available ({exc})") from exc
    from_run: Callable[[DeviceContext], HapticDevice] | None = getattr(module, "from_run", None)
    if from_run is None:
        raise DeviceError(f"the {name} device backend ({module.__name__}) has no from_run(context)")
    return from_run(context)


def keyword_options(cls: Any, section: str, options: Mapping[str, Any], *args: Any, **fixed: Any) -> Any:
    """``cls(*args, **fixed, **options)`` once every key of ``options`` (a --ros2-config table) is a
    keyword of ``cls``; else InvalidParameter naming the section, the unknown keys and the valid ones."""
    allowed = set(inspect.signature(cls).parameters) - set(fixed) - {"node", "clock", "arm", "profile"}
    bad = sorted(set(options) - allowed)
    if bad:
        raise InvalidParameter(f"--ros2-config [{section}]: unknown key(s) {', '.join(bad)}; "
                               f"valid: {', '.join(sorted(allowed))}")
    return cls(*args, **fixed, **options)
