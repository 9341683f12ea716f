"""A haptic-device backend written outside hsc, as a user would: one file with a HapticDevice and
``from_run``. A handle nobody moves: it reports rest, and records every wrench it is asked to render."""

from __future__ import annotations

import time

import numpy as np

from hsc.devices.backends import DeviceContext
from hsc.devices.base import DeviceSample
from hsc.devices.profiles import DeviceProfile
from hsc.devices.saturation import saturate_wrench


class RestingHandle:
    renders_force = True

    def __init__(self, profile: DeviceProfile) -> None:
        self.profile = profile
        self.opened = self.closed = False
        self.wrenches: list[np.ndarray] = []

    def open(self) -> None:
        self.opened = True

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> RestingHandle:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self) -> DeviceSample:
        return DeviceSample(time.monotonic(), np.zeros(6))

    def write_wrench(self, wrench: np.ndarray) -> None:
        self.wrenches.append(saturate_wrench(wrench, self.profile))

    def set_axis_locks(self, mask: np.ndarray) -> None:
        pass

    def sample_age(self, now: float) -> float:
        return 0.0


BUILT: list[RestingHandle] = []  # what from_run built, for the test to look at


def from_run(context: DeviceContext) -> RestingHandle:
    BUILT.append(RestingHandle(context.profile))
    return BUILT[-1]
