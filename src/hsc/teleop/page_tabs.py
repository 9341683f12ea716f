"""Each browser tab's own part of ``hsc teleop``'s page: its handle gizmo at the master station,
its "hold by numbers" controls, and whether it may drive (one holder at a time,
:class:`~hsc.teleop.arbiter.HandleArbiter`; the others see the handle read-only).

The gizmo callbacks run on viser's event loop and only record input in the session; they never
block.
"""

from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hsc.errors import HscError
from hsc.teleop.gui_values import GuiValues
from hsc.teleop.mapping import HandlePose, displacement_from_pose
from hsc.teleop.page_scene import CAMERA_LOOK_AT, CAMERA_POSITION, STATION_POSITION
from hsc.teleop.session import TeleopSession
from hsc.teleop.session_input import GHOST
from hsc.teleop.spacemouse import SPACEMOUSE

__all__ = ["TabHandles", "client_holder", "client_id_of"]


def client_holder(client_id: int) -> str:
    """Holder name of a browser tab."""
    return f"client-{client_id}"


def client_id_of(holder: str | None) -> int | None:
    """The client id of a tab's holder name (None for the ghost, the SpaceMouse or nobody)."""
    if holder is None or not holder.startswith("client-"):
        return None
    try:
        return int(holder.removeprefix("client-"))
    except ValueError:
        return None


@dataclass
class _Tab:
    """Per-tab (per-client) elements."""

    client: Any
    gizmo: Any
    status: Any
    hold_numbers: Any
    translation: Any
    rotation: Any
    dragging: bool = False
    locked_view: bool | None = None  # the gizmo's read-only state last sent
    lock: threading.Lock = field(default_factory=threading.Lock)


class TabHandles:
    """The connected tabs and their handles (module docstring); ``cid in tabs`` once a tab's
    handle is built."""

    def __init__(self, session: TeleopSession, values: GuiValues) -> None:
        self.session = session
        self._values = values
        self._tabs: dict[int, _Tab] = {}
        self._tabs_lock = threading.Lock()
        self._rest_R = np.eye(3)  # the gizmo's rest orientation in the world frame

    def __contains__(self, cid: object) -> bool:
        return cid in self._tabs

    def connect(self, client: Any) -> None:
        """A new tab: its view, its gizmo and its hold-by-numbers controls."""
        cid = int(client.client_id)
        client.camera.position = CAMERA_POSITION
        client.camera.look_at = CAMERA_LOOK_AT
        gizmo = client.scene.add_transform_controls("/station/handle", scale=0.28, position=STATION_POSITION,
                                                    depth_test=False, line_width=3.0)
        with client.gui.add_folder("This tab's handle", order=5):
            status = client.gui.add_markdown("drag the gizmo at the master station to drive arm A")
            hold = client.gui.add_checkbox("hold by numbers", False,
                                           hint="drive with the numbers below instead of the gizmo")
            translation = client.gui.add_vector3("deflection [m]", (0.0, 0.0, 0.0), step=0.005,
                                                 hint="device handle deflection, world axes (|.| <= 0.06 m)")
            rotation = client.gui.add_vector3("rotation [rad]", (0.0, 0.0, 0.0), step=0.05,
                                              hint="device handle rotation vector, world axes")
        tab = _Tab(client, gizmo, status, hold, translation, rotation)
        with self._tabs_lock:
            self._tabs[cid] = tab
        gizmo.on_update(self._gizmo_callback(cid))
        hold.on_update(lambda e: self._on_hold_numbers(cid))
        translation.on_update(lambda e: self._on_numbers(cid))
        rotation.on_update(lambda e: self._on_numbers(cid))
        self.refresh()

    def disconnect(self, client: Any) -> None:
        """A tab is gone: whatever it held is released."""
        cid = int(client.client_id)
        with self._tabs_lock:
            self._tabs.pop(cid, None)
        self.session.disconnect(client_holder(cid))
        self.refresh()

    def refresh(self) -> None:
        """Each tab's gizmo is draggable only while the handle is free or its own."""
        holder = self.session.holder
        with self._tabs_lock:
            tabs = list(self._tabs.items())
        for cid, tab in tabs:
            who = client_holder(cid)
            read_only = holder is not None and holder != who
            with tab.lock:
                if tab.locked_view != read_only:
                    tab.locked_view = read_only
                    with contextlib.suppress(Exception):
                        tab.gizmo.disable_axes = read_only
                        tab.gizmo.disable_sliders = read_only
                        tab.gizmo.disable_rotations = read_only
                        tab.gizmo.opacity = 0.35 if read_only else 1.0
            if holder == who:
                tab.status.content = "**you hold the handle** (release it to stop arm A)"
            elif holder == GHOST:
                tab.status.content = "read-only: the ghost operator drives"
            elif holder == SPACEMOUSE:
                tab.status.content = "read-only: the SpaceMouse drives"
            elif holder is not None:
                tab.status.content = f"read-only: the handle is held by another tab ({holder})"
            else:
                tab.status.content = "the handle is free: drag the gizmo at the master station"

    def _gizmo_callback(self, cid: int) -> Any:
        who = client_holder(cid)

        async def on_update(event: Any) -> None:  # on viser's event loop: only record, never block
            tab = self._tabs.get(cid)
            if tab is None:
                return
            if event.phase == "start":
                tab.dragging = True
                if not self.session.grab(who):
                    tab.status.content = f"**read-only:** the handle is held by {self.session.holder}"
                self.refresh()
            elif event.phase == "update":
                if self.session.arbiter.holds(who) and not tab.hold_numbers.value:
                    self._feed_gizmo(who, event.target.position, event.target.wxyz)
            else:  # "end": let go, the stick springs back to its rest pose
                tab.dragging = False
                if not tab.hold_numbers.value:
                    self.session.release(who)
                event.target.position = tuple(STATION_POSITION)
                event.target.wxyz = (1.0, 0.0, 0.0, 0.0)
                self.refresh()

        return on_update

    def _feed_gizmo(self, who: str, position: Any, wxyz: Any) -> None:
        try:
            displacement = displacement_from_pose(position, wxyz, STATION_POSITION, self._rest_R)
        except HscError as exc:
            self.session.drop_input(who, f"bad handle input from {who} ignored (stick recentred): {exc}")
            return
        self.session.update_handle(who, displacement)

    def _on_hold_numbers(self, cid: int) -> None:
        tab = self._tabs.get(cid)
        if tab is None:
            return
        who = client_holder(cid)
        if tab.hold_numbers.value:
            if self.session.grab(who):
                self._on_numbers(cid)
            else:
                tab.status.content = f"**read-only:** the handle is held by {self.session.holder}"
                self._values.assign(tab.hold_numbers, False)
        else:
            self.session.release(who)
        self.refresh()

    def _on_numbers(self, cid: int) -> None:
        tab = self._tabs.get(cid)
        if tab is None or not tab.hold_numbers.value:
            return
        who = client_holder(cid)
        scale = self.session.mapping.station_scale
        try:
            p = np.array(tab.translation.value, dtype=float) * scale  # device m -> scene m (as the gizmo)
            r = np.array(tab.rotation.value, dtype=float)
            self.session.update_handle(who, HandlePose(p, r))
        except (HscError, TypeError, ValueError) as exc:
            tab.status.content = f"**bad input ignored (arm stopped):** {exc}"
