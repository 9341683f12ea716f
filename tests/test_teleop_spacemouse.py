"""``hsc teleop``'s SpaceMouse input on the one SpaceMouse driver (hsc.devices.spacemouse), against the
pyspacemouse stand-in: it drives the handle in master axes, its buttons close and open the gripper,
no report recentres the stick, a lost device releases the handle, a failed open changes nothing."""

from __future__ import annotations

import time

import pytest
import standin_pyspacemouse as standin

import hsc.devices.spacemouse as backend
from hsc.teleop.config import TeleopConfig
from hsc.teleop.session import TeleopSession
from hsc.teleop.spacemouse import SPACEMOUSE, SpaceMouseInput


@pytest.fixture
def package(monkeypatch):
    pkg = standin.StandInPySpaceMouse()
    standin.install(monkeypatch, pkg)
    monkeypatch.setattr(backend, "_hidapi_found", lambda: True)
    return pkg


def session(system) -> TeleopSession:
    return TeleopSession(TeleopConfig(condition="THR", watchdog_timeout=0.05), system=system)


def ticks(s: TeleopSession, count: int):
    snap = None
    for _ in range(count):
        time.sleep(0.01)
        snap = s.tick()
    return snap


def test_the_spacemouse_drives_the_handle_through_the_one_driver(system, package):
    mouse = package.device
    mouse.state.y, mouse.state.buttons = -0.6, [1, 0]  # pushed away from the operator, left button
    s = session(system)
    spacemouse = SpaceMouseInput(s)
    ok, message = spacemouse.open()
    assert ok and "drives the handle" in message and s.holder == SPACEMOUSE
    assert isinstance(spacemouse._device, backend.SpaceMouseDevice)  # not a second reader of its own
    snap = ticks(s, 30)
    assert snap.live and snap.u_m[0] > 0 and snap.gripper_closed  # +x in M, the gripper closed
    mouse.state.buttons = [0, 1]
    snap = ticks(s, 20)
    assert not snap.gripper_closed  # right button opens it
    mouse.streaming = False  # the cap out of range: no more reports
    snap = ticks(s, 100)
    assert abs(snap.u_m[0]) < 1e-3 and s.holder == SPACEMOUSE  # the stick recentred, still held
    spacemouse.close()
    assert s.holder is None and mouse.closed


def test_a_lost_spacemouse_releases_the_handle(system, package):
    s = session(system)
    spacemouse = SpaceMouseInput(s)
    assert spacemouse.open()[0]
    package.device.unplug()
    end = time.monotonic() + 2.0
    while s.holder is not None and time.monotonic() < end:
        time.sleep(0.01)
    assert s.holder is None and "unplugged" in spacemouse.error
    spacemouse.close()


def test_a_failed_open_changes_nothing(system, monkeypatch):
    standin.install(monkeypatch, standin.StandInPySpaceMouse(
        open_error=RuntimeError("No connected or supported devices found.")))
    monkeypatch.setattr(backend, "_hidapi_found", lambda: True)
    s = session(system)
    ok, message = SpaceMouseInput(s).open()
    assert not ok and "no SpaceMouse found" in message and "\n" not in message and s.holder is None
