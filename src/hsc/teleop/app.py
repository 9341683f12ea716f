"""The browser front end of ``hsc teleop``: the viser server and page around a TeleopSession.

Only I/O lives here and in the page's parts: the scene (:mod:`~hsc.teleop.page_scene`), the
controls all tabs share (:mod:`~hsc.teleop.page_controls`), each tab's handle
(:mod:`~hsc.teleop.page_tabs`), and the access checks in front of the server
(:mod:`~hsc.teleop.access`). This module wires them, serves the page, and runs the heartbeat of
the tab that holds the handle and a display thread that pushes the latest snapshot to all tabs
at ``push_hz`` (30 Hz by default, with the line and the colours of arm A's joints at a limit;
plots, status and the camera picture at ``slow_hz``). The
control loop runs in its own thread (:class:`hsc.teleop.loop.ControlLoop`) and never waits for a
browser.

Threads: viser's event loop (gizmo callbacks, which only record input), viser's worker pool (GUI
callbacks), the control loop, the display thread, the heartbeat thread and, with a SpaceMouse,
its reader.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import viser

from hsc.teleop.access import AccessGuard, new_token, start_guarded_server
from hsc.teleop.gui_values import GuiValues
from hsc.teleop.loop import ControlLoop
from hsc.teleop.page_controls import IMAGE_SIZE, ControlPanel
from hsc.teleop.page_scene import CAMERA_LOOK_AT, CAMERA_POSITION, STATION_POSITION, SceneView
from hsc.teleop.page_tabs import TabHandles, client_holder, client_id_of
from hsc.teleop.param_files import ParamFolder
from hsc.teleop.session import TeleopSession
from hsc.teleop.spacemouse import SpaceMouseInput

# the page's names where users found them, with the app
__all__ = ["CAMERA_LOOK_AT", "CAMERA_POSITION", "STATION_POSITION", "TeleopApp", "client_holder"]

_HEARTBEAT_KEY = "hsc-teleop-heartbeat"


class TeleopApp:
    """The web app (module docstring). ``start()`` serves the page and starts the loops.

    Args:
        session: the simulation and its input/safety logic.
        host, port: where to serve (``hsc teleop`` refuses other hosts than loopback unless asked).
        token: the access token (hsc.teleop.access): a fresh one by default; None serves without
            one (loopback only). Origin and Host are checked in every case.
        params_dir: folder the page saves parameter files into (only new files or files this
            session wrote, hsc.teleop.param_files) and loads them from.
        params_file: default file name shown in the page.
        push_hz: scene updates per second; slow_hz: status, plots and picture.
        camera_image: draw B's rendered camera image (None: when offscreen OpenGL works).
        spacemouse: try to open a SpaceMouse at start (the page has a checkbox too).
    """

    def __init__(self, session: TeleopSession, host: str = "127.0.0.1", port: int = 8080, *,
                 token: str | None | bool = True, params_dir: str | Path = "params",
                 params_file: str = "teleop_params.toml", push_hz: float = 30.0, slow_hz: float = 5.0,
                 camera_image: bool | None = None, spacemouse: bool = False) -> None:
        self.session = session
        self.host, self.port = host, int(port)
        self.guard = AccessGuard(host, new_token() if token is True else (token or None))
        self.params_dir = Path(params_dir)
        self.params_folder = ParamFolder(self.params_dir)
        self.params_file = params_file
        self.push_period = 1.0 / float(push_hz)
        self.slow_period = 1.0 / float(slow_hz)
        self.camera_image = camera_image
        self.want_spacemouse = spacemouse
        self.loop = ControlLoop(session)
        self.server: viser.ViserServer | None = None
        self.values = GuiValues()
        self.tabs = TabHandles(session, self.values)
        self.scene: SceneView | None = None
        self.controls: ControlPanel | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.heartbeat_rtt = math.nan  # [s] last round trip of the holder's heartbeat
        self.heartbeat_error: str | None = None
        self.spacemouse = SpaceMouseInput(session)
        self._renderer: Any = None
        self._render_data: Any = None

    # ------------------------------------------------------------------ life cycle
    def start(self) -> TeleopApp:
        server = start_guarded_server(self.guard, port=self.port, label="hsc teleop", verbose=False)
        self.server = server
        self.port = server.get_port()
        server.scene.set_up_direction("+z")
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)  # shadows cost frames on CPU WebGL
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT
        scene = self.scene = SceneView(server, self.session)
        self.controls = ControlPanel(server, self.session, self.values, params_folder=self.params_folder,
                                     params_file=self.params_file, spacemouse=self.spacemouse,
                                     hide_spheres=scene.hide_spheres, handle_changed=self.tabs.refresh)
        self.controls.tuning_queue.start()
        server.on_client_connect(self.tabs.connect)
        server.on_client_disconnect(self.tabs.disconnect)
        self.session.tick()  # a first snapshot before anyone looks
        self.loop.start()
        for target, name in ((self._display_loop, "display"), (self._heartbeat_loop, "heartbeat")):
            thread = threading.Thread(target=target, name=f"hsc-teleop-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        if self.want_spacemouse:
            self.controls.set_spacemouse(True)
        return self

    @property
    def url(self) -> str:
        """The page's address, with the access token: the only URL the server answers."""
        return self.guard.url()

    @property
    def token(self) -> str | None:
        return self.guard.token

    def stop(self) -> None:
        self._stop.set()
        self.spacemouse.close()
        if self.controls is not None:
            self.controls.close()
        self.loop.stop()
        for thread in self._threads:
            thread.join(timeout=2.0)
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> TeleopApp:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def apply_slider(self, key: str, value: object) -> bool:
        """A tuning slider's change as the page makes it (:meth:`ControlPanel.apply_slider`)."""
        assert self.controls is not None, "start() the app first"
        return self.controls.apply_slider(key, value)

    # ------------------------------------------------------------------ background loops
    def _heartbeat_loop(self) -> None:
        """Ask the holding tab's browser for a value, back to back: each answer is a sign of life."""
        while not self._stop.is_set():
            holder = self.session.holder
            cid = client_id_of(holder)
            if cid is None or self.server is None:
                self._stop.wait(0.005)
                continue
            client = self.server.get_clients().get(cid)
            if client is None:
                self.session.disconnect(holder)  # type: ignore[arg-type]
                self.tabs.refresh()
                continue
            start = time.monotonic()
            try:
                client.local_storage.get_item(_HEARTBEAT_KEY, timeout=0.5)
            except (RuntimeError, TimeoutError):
                self._stop.wait(0.002)
                continue  # no answer: no sign of life, the watchdog stops the arm by itself
            except Exception as exc:  # anything else: report it, never spin
                self.heartbeat_error = f"{type(exc).__name__}: {exc}"
                self._stop.wait(0.05)
                continue
            self.heartbeat_rtt = time.monotonic() - start
            self.session.heartbeat(holder)  # type: ignore[arg-type]
            self._stop.wait(0.002)

    def _display_loop(self) -> None:
        try:
            self._display()
        finally:  # the camera renderer's OpenGL context belongs to this thread
            if self._renderer is not None:
                with contextlib.suppress(Exception):
                    self._renderer.close()
                self._renderer = None

    def _display(self) -> None:
        assert self.scene is not None and self.controls is not None
        scene, controls = self.scene, self.controls
        last_slow = 0.0
        last_tick = -1
        holder_seen: str | None = None
        while not self._stop.wait(self.push_period):
            snap = self.session.snapshot()
            if snap is None or self.server is None:
                continue
            try:
                if snap.tick != last_tick:
                    last_tick = snap.tick
                    scene.push(snap)
                    controls.show_blocks(snap)  # the text beside the links coloured by push
                now = time.monotonic()
                if now - last_slow >= self.slow_period:
                    last_slow = now
                    controls.show(snap, background=self._camera_picture, overruns=self.loop.overruns,
                                  heartbeat_rtt=self.heartbeat_rtt, heartbeat_error=self.heartbeat_error,
                                  loop_error=self.loop.error)
                if snap.holder != holder_seen:
                    holder_seen = snap.holder
                    self.tabs.refresh()
            except Exception as exc:  # a display problem must not take the session down
                if self._stop.is_set():
                    return
                with contextlib.suppress(Exception):
                    controls.say(f"display error: {type(exc).__name__}: {exc}")

    def _camera_picture(self) -> np.ndarray | None:
        """B's camera image (160x120) when offscreen rendering works and is wanted, else None."""
        if self.camera_image is False:
            return None
        try:
            if self._renderer is None:
                from hsc.sim.render import OffscreenRenderer, renderer_available

                ok, _ = renderer_available()
                if not ok:
                    self.camera_image = False
                    return None
                self._renderer = OffscreenRenderer(self.session.model, *IMAGE_SIZE)
            self._render_data = self.session.copy_plant_data(self._render_data)
            return self._renderer.render(self._render_data, "B_camera")
        except Exception:  # rendering is optional: fall back to the drawn picture
            self.camera_image = False
            return None
