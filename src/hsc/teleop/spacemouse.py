"""Optional SpaceMouse input of ``hsc teleop`` (3Dconnexion, through ``pyspacemouse``: extra
``haptic-shared-control[spacemouse]``), driven by the one SpaceMouse driver of hsc,
:class:`hsc.devices.spacemouse.SpaceMouseDevice`, the one ``hsc run --device spacemouse`` reads.

A SpaceMouse is itself a spring-centred 6-DoF rate device: each axis reads in [-1, 1] (in hsc's
master axes M: x away from the operator, y left, z up; the page's world axes). Its reading is
used as the hand set-point of the virtual handle, as a fraction of the device's workspace radius
and rotation limit (:mod:`hsc.teleop.mapping`), so it commands the same rate map as the page's
gizmo. Left button closes the gripper, right button opens it. It holds the handle (holder
``"spacemouse"``) while it is open, and each poll of the driver's reader thread is a sign of life
for the watchdog. The driver's rules apply: every pending HID report is drained at each poll, no
report within its ``report_timeout`` is a zero deflection (the stick recentres), and a read error
or an unplugged device stops the arm and releases the handle. When the package is missing or no
device opens, :meth:`SpaceMouseInput.open` returns ``(False, reason)`` and nothing else changes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hsc.devices.spacemouse import SpaceMouseDevice, SpaceMouseReading, normalised_axes
from hsc.errors import HscError
from hsc.teleop.mapping import HandlePose

if TYPE_CHECKING:
    from hsc.teleop.session import TeleopSession

__all__ = ["SPACEMOUSE", "SpaceMouseInput", "reading_to_displacement"]

SPACEMOUSE = "spacemouse"  # holder name
POLL_HZ = 250.0  # [Hz] the driver's polling rate here


def reading_to_displacement(x: float, y: float, z: float, roll: float, pitch: float, yaw: float,
                            workspace_radius: float, rotation_limit: float, station_scale: float) -> HandlePose:
    """Gizmo-equivalent displacement (scene metres, rad) of one reading (each axis in [-1, 1],
    clipped; non-finite axes read as 0: :func:`hsc.devices.spacemouse.normalised_axes`)."""
    axes = normalised_axes(x, y, z, roll, pitch, yaw)
    return HandlePose(axes[:3] * workspace_radius * station_scale, axes[3:] * rotation_limit)


class SpaceMouseInput:
    """Drives the session's handle with a :class:`SpaceMouseDevice` (its reader thread calls back)."""

    def __init__(self, session: TeleopSession, **device_options: Any) -> None:
        self.session = session
        self._options = {"poll_hz": POLL_HZ, **device_options}
        self._device: SpaceMouseDevice | None = None
        self._buttons_before: tuple[bool, ...] = ()
        self.error: str | None = None

    @property
    def active(self) -> bool:
        return self._device is not None

    def open(self) -> tuple[bool, str]:
        """Open the first SpaceMouse; (True, name) or (False, why not). Never raises."""
        if self._device is not None:
            return True, "SpaceMouse already open"
        if not self.session.grab(SPACEMOUSE):
            return False, f"the handle is held by {self.session.holder}; release it first"
        self._buttons_before = ()
        self.error = None
        device = SpaceMouseDevice(gripper_button=None, clutch_button=None, on_poll=self._on_poll,
                                  **self._options)
        try:
            device.open()
        except HscError as exc:
            self.session.release(SPACEMOUSE)
            return False, f"no SpaceMouse opened ({exc})"
        self._device = device
        return True, f"SpaceMouse {device.name} drives the handle".replace("  ", " ")

    def close(self) -> None:
        device, self._device = self._device, None
        if device is not None:
            device.close()
        self.session.release(SPACEMOUSE)

    def _on_poll(self, reading: SpaceMouseReading) -> None:
        """One poll of the driver (its reader thread): the handle, the buttons, or the loss."""
        session = self.session
        if reading.failure is not None:
            self.error = f"SpaceMouse read failed: {reading.failure}"
            session.drop_input(SPACEMOUSE, self.error)
            session.release(SPACEMOUSE)
            return
        profile = session.profile
        a = reading.axes
        displacement = reading_to_displacement(a[0], a[1], a[2], a[3], a[4], a[5], profile.workspace_radius,
                                               profile.rotation_limit, session.mapping.station_scale)
        session.update_handle(SPACEMOUSE, displacement, reading.stamp)
        buttons, before = reading.buttons, self._buttons_before
        if buttons != before:
            if len(buttons) > 0 and buttons[0] and not (before[:1] or (False,))[0]:
                session.set_gripper(True)
            if len(buttons) > 1 and buttons[1] and not (before[1:2] or (False,))[0]:
                session.set_gripper(False)
            self._buttons_before = buttons
