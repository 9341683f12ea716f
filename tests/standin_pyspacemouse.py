"""STAND-IN for the ``pyspacemouse`` package (not the real package, no device behind it).

It has what hsc's SpaceMouse backend uses: ``open`` with the real function's parameter names, order
and defaults, ``AxisConvention`` with the real member names, and a device whose ``read()`` returns a
state with the real ``SpaceMouseState`` fields (a test compares these with the installed package's
source). The test scripts the device's state in the HID convention the backend asks for, and the
HID reports: as the real package, each ``read()`` processes at most one pending report and stamps
``state.t`` with its arrival; with no report pending it returns the state unchanged. ``streaming``
(on by default) makes every read find a new report of the current state, as a cap that keeps
sending; ``queue`` adds reports; ``unplug`` removes the device under the HID handle, which the
package's ``connected`` does not see.
:func:`install` puts it into ``sys.modules`` as ``pyspacemouse``.
"""

from __future__ import annotations

import enum
import importlib.machinery
import sys
import threading
import time
import types
from dataclasses import dataclass, field
from typing import Any


class AxisConvention(str, enum.Enum):  # noqa: UP042 - as the real package declares it
    LEGACY = "legacy"
    HID = "hid"
    HID_Z_UP = "hid_z_up"
    ROS = "ros"
    UNITY = "unity"


@dataclass
class SpaceMouseState:
    t: float = -1.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    buttons: list[int] = field(default_factory=list)


class StandInHIDDevice:
    """easyhid's HIDDevice under the package's device: ``is_connected`` is False once unplugged."""

    def __init__(self) -> None:
        self.plugged = True

    def is_connected(self) -> bool:
        return self.plugged


class StandInSpaceMouse:
    """A scripted SpaceMouse: ``state`` is what the next report carries (HID axes)."""

    def __init__(self, buttons: int = 2) -> None:
        self.name = "SpaceMouse Compact"
        self.state = SpaceMouseState(buttons=[0] * buttons)
        self.fail = False
        self.streaming = True
        self.stream_period = 0.002  # [s] a streaming cap sends a report at most this often
        self._last_stream = -1.0
        self.reads = 0
        self.closed = False
        self._device = StandInHIDDevice()  # the real device's slot holding its HID handle
        self._pending: list[dict[str, Any]] = []
        self._seen = SpaceMouseState(buttons=[0] * buttons)  # the package's state: the reports processed
        self._lock = threading.Lock()

    @property
    def connected(self) -> bool:  # as the real package: True while it holds a handle, unplugged or not
        return not self.closed

    @property
    def pending(self) -> int:
        with self._lock:
            return len(self._pending)

    def queue(self, count: int = 1, **fields: Any) -> None:
        """``count`` reports carrying the current state with ``fields`` changed."""
        with self._lock:
            self._pending += [dict(fields) for _ in range(count)]

    def unplug(self) -> None:
        self._device.plugged = False

    def read(self) -> SpaceMouseState:
        with self._lock:
            self.reads += 1
            if self.fail:
                raise OSError("read error")  # what the HID layer raises for a failed read
            report = None
            if self._device.plugged:
                if self._pending:
                    report = self._pending.pop(0)
                elif self.streaming and time.perf_counter() - self._last_stream >= self.stream_period:
                    report = {}
                    self._last_stream = time.perf_counter()
            if report is not None:
                for name, value in report.items():
                    setattr(self.state, name, value)
                s = self.state
                self._seen = SpaceMouseState(time.perf_counter(), s.x, s.y, s.z, s.roll, s.pitch, s.yaw,
                                             list(s.buttons))
            seen = self._seen
            return SpaceMouseState(seen.t, seen.x, seen.y, seen.z, seen.roll, seen.pitch, seen.yaw,
                                   list(seen.buttons))

    def close(self) -> None:
        self.closed = True


class StandInPySpaceMouse:
    """The package: ``open`` returns ``device`` (or raises ``open_error``) and records its arguments."""

    def __init__(self, device: StandInSpaceMouse | None = None, open_error: Exception | None = None) -> None:
        self.device = StandInSpaceMouse() if device is None else device
        self.open_error = open_error
        self.opened_with: dict[str, Any] | None = None

    def open(self, callback=None, dof_callback=None, dof_callbacks=None, button_callback=None,  # noqa: ANN001
             button_callbacks=None, nonblocking=True, device=None, device_index=0, device_spec=None,
             axis_convention=None) -> StandInSpaceMouse:
        self.opened_with = {"nonblocking": nonblocking, "device": device, "device_index": device_index,
                            "axis_convention": axis_convention, "device_spec": device_spec}
        if self.open_error is not None:
            raise self.open_error
        return self.device


def install(monkeypatch: Any, package: StandInPySpaceMouse, with_conventions: bool = True) -> types.ModuleType:
    module = types.ModuleType("pyspacemouse")
    module.__spec__ = importlib.machinery.ModuleSpec("pyspacemouse", None)
    module.open = package.open  # type: ignore[attr-defined]
    module.SpaceMouseState = SpaceMouseState  # type: ignore[attr-defined]
    if with_conventions:
        module.AxisConvention = AxisConvention  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "pyspacemouse", module)
    return module
