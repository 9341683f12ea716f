"""Optional SpaceMouse backend (3Dconnexion, through the ``pyspacemouse`` package: extra
``haptic-shared-control[spacemouse]``).

A SpaceMouse is itself a spring-centred 6-DoF rate device: each axis reads in [-1, 1]. Its
reading is used as the hand set-point of the virtual handle, as a fraction of the device's
workspace radius and rotation limit (:mod:`hsc.teleop.mapping`), so it commands the same rate
map as the page's gizmo. Left button closes the gripper, right button opens it. It holds the
handle (holder ``"spacemouse"``) while it is open and each successful read is a sign of life for
the watchdog; a read error or an unplugged device stops the arm. When the package is missing or
no device opens, :meth:`SpaceMouseInput.open` returns ``(False, reason)`` and nothing else changes.
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import TYPE_CHECKING, Any

from hsc.devices.spacemouse import normalised_axes
from hsc.teleop.mapping import HandlePose

if TYPE_CHECKING:
    from hsc.teleop.session import TeleopSession

__all__ = ["SPACEMOUSE", "SpaceMouseInput", "reading_to_displacement"]

SPACEMOUSE = "spacemouse"  # holder name
READ_PERIOD = 0.004  # [s] polling period of the device


def reading_to_displacement(x: float, y: float, z: float, roll: float, pitch: float, yaw: float,
                            workspace_radius: float, rotation_limit: float, station_scale: float) -> HandlePose:
    """Gizmo-equivalent displacement (scene metres, rad) of one reading (each axis in [-1, 1],
    clipped; non-finite axes read as 0: :func:`hsc.devices.spacemouse.normalised_axes`)."""
    axes = normalised_axes(x, y, z, roll, pitch, yaw)
    return HandlePose(axes[:3] * workspace_radius * station_scale, axes[3:] * rotation_limit)


class SpaceMouseInput:
    """Reads a SpaceMouse in a thread and drives the session's handle with it."""

    def __init__(self, session: TeleopSession) -> None:
        self.session = session
        self._device: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.error: str | None = None

    @property
    def active(self) -> bool:
        return self._device is not None

    def open(self) -> tuple[bool, str]:
        """Open the first SpaceMouse; (True, name) or (False, why not). Never raises."""
        if self._device is not None:
            return True, "SpaceMouse already open"
        try:
            import pyspacemouse
        except Exception as exc:  # ImportError, or a missing HID library at import time
            return False, (f"pyspacemouse is not usable ({type(exc).__name__}: {exc}); "
                           "install the extra: pip install 'haptic-shared-control[spacemouse]'")
        try:
            device = pyspacemouse.open()
        except Exception as exc:  # no device, no permission, no HID backend
            return False, f"no SpaceMouse opened ({type(exc).__name__}: {exc})"
        if device is None:
            return False, "no SpaceMouse found"
        if not self.session.grab(SPACEMOUSE):
            _close(device)
            return False, f"the handle is held by {self.session.holder}; release it first"
        self._device = device
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="hsc-teleop-spacemouse", daemon=True)
        self._thread.start()
        return True, f"SpaceMouse {getattr(device, 'name', '')} drives the handle".replace("  ", " ")

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._device is not None:
            _close(self._device)
            self._device = None
        self.session.release(SPACEMOUSE)

    def _run(self) -> None:
        session = self.session
        buttons_before: tuple[int, ...] = ()
        while not self._stop.is_set():
            try:
                state = self._device.read()
                if not getattr(self._device, "connected", True):
                    raise RuntimeError("device disconnected")
            except Exception as exc:
                self.error = f"SpaceMouse read failed: {exc}"
                session.drop_input(SPACEMOUSE, self.error)
                break
            profile = session.profile
            displacement = reading_to_displacement(state.x, state.y, state.z, state.roll, state.pitch, state.yaw,
                                                   profile.workspace_radius, profile.rotation_limit,
                                                   session.mapping.station_scale)
            session.update_handle(SPACEMOUSE, displacement, time.monotonic())
            buttons = tuple(int(b) for b in getattr(state, "buttons", ()) or ())
            if buttons != buttons_before:
                if len(buttons) > 0 and buttons[0] and not (buttons_before[:1] or (0,))[0]:
                    session.set_gripper(True)
                if len(buttons) > 1 and buttons[1] and not (buttons_before[1:2] or (0,))[0]:
                    session.set_gripper(False)
                buttons_before = buttons
            self._stop.wait(READ_PERIOD)
        session.release(SPACEMOUSE)


def _close(device: Any) -> None:
    with contextlib.suppress(Exception):  # best effort: the device may already be gone
        device.close()
