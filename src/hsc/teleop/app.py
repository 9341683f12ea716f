"""The browser front end of ``hsc teleop``: viser scene and controls around a TeleopSession.

Only I/O lives here: the scene and GUI, the per-tab handle gizmos, the heartbeat of the tab that
holds the handle, and a display thread that pushes the latest snapshot to all tabs at
``push_hz`` (30 Hz by default; plots, status and the camera picture at ``slow_hz``). The control
loop runs in its own thread (:class:`hsc.teleop.loop.ControlLoop`) and never waits for a browser.

Threads: viser's event loop (gizmo callbacks, which only record input), viser's worker pool (GUI
callbacks), the control loop, the display thread, the heartbeat thread and, with a SpaceMouse,
its reader. Frames: the scene is the world frame (z up, metres); the master station (the gizmo,
the device workspace sphere, the device handle and the cue arrow) is drawn at
:data:`STATION_POSITION`, the device workspace enlarged ``mapping.station_scale`` times.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import viser

from hsc.conditions import ALL_CONDITIONS
from hsc.errors import HscError
from hsc.master import so3_exp
from hsc.teleop.access import AccessGuard, new_token, start_guarded_server
from hsc.teleop.feature_view import feature_image
from hsc.teleop.geometry import geom_poses, proximity_colours, scene_geoms
from hsc.teleop.loop import ControlLoop
from hsc.teleop.mapping import HandlePose, displacement_from_pose, matrix_to_quaternion
from hsc.teleop.param_files import ParamFolder
from hsc.teleop.session import GHOST, Snapshot, TeleopSession
from hsc.teleop.spacemouse import SPACEMOUSE, SpaceMouseInput
from hsc.teleop.tuning import TUNABLES
from hsc.vision import CameraIntrinsics

__all__ = ["CAMERA_LOOK_AT", "CAMERA_POSITION", "STATION_POSITION", "TeleopApp", "client_holder"]

STATION_POSITION = np.array([0.45, -1.00, 0.25])  # [m] world: rest pose of the gizmo (identity rotation)
CAMERA_POSITION = (1.05, -2.0, 1.15)  # [m] initial view of every tab
CAMERA_LOOK_AT = (0.1, -0.4, 0.3)
CUE_SCALE = 0.02  # [m/N] length of the cue arrow per newton
TORQUE_SCALE = 0.2  # [m/(N m)]
_HEARTBEAT_KEY = "hsc-teleop-heartbeat"
_log = logging.getLogger(__name__)
_IMAGE_SIZE = (160, 120)  # [px] image-plane picture


def client_holder(client_id: int) -> str:
    """Holder name of a browser tab."""
    return f"client-{client_id}"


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
        self._tabs: dict[int, _Tab] = {}
        self._tabs_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._sliders: dict[str, Any] = {}
        self._quiet = threading.local()  # set while the server itself assigns GUI values
        self.heartbeat_rtt = math.nan  # [s] last round trip of the holder's heartbeat
        self.heartbeat_error: str | None = None
        self.spacemouse = SpaceMouseInput(session)
        self._renderer: Any = None
        self._render_data: Any = None
        self._intrinsics = CameraIntrinsics()
        self._rest_R = np.eye(3)

    # ------------------------------------------------------------------ life cycle
    def start(self) -> TeleopApp:
        server = start_guarded_server(self.guard, port=self.port, label="hsc teleop", verbose=False)
        self.server = server
        self.port = server.get_port()
        server.scene.set_up_direction("+z")
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)  # shadows cost frames on CPU WebGL
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT
        self._build_scene(server)
        self._build_gui(server)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        self.session.tick()  # a first snapshot before anyone looks
        self.loop.start()
        for target, name in ((self._display_loop, "display"), (self._heartbeat_loop, "heartbeat")):
            thread = threading.Thread(target=target, name=f"hsc-teleop-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        if self.want_spacemouse:
            self._set_spacemouse(True)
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
        self.loop.stop()
        for thread in self._threads:
            thread.join(timeout=2.0)
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> TeleopApp:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ scene
    def _build_scene(self, server: viser.ViserServer) -> None:
        scene = server.scene
        scene.add_grid("/floor", width=4.0, height=4.0, cell_size=0.25, plane="xy", position=(0.0, 0.0, 0.0))
        model = self.session.model
        self._geoms = [g for g in scene_geoms(model) if g.kind != "plane"]
        self._geom_ids = np.array([g.geom for g in self._geoms], dtype=np.intp)
        data = self.session.copy_plant_data()
        positions, quats = geom_poses(data, self._geom_ids)
        self._geom_handles = []
        for spec, p, q in zip(self._geoms, positions, quats, strict=True):
            name = "/scene/" + spec.name.replace("/", "_")
            h: Any
            if spec.kind == "box":
                h = scene.add_box(name, dimensions=tuple(2 * spec.size), color=spec.rgb, position=p, wxyz=q)
            elif spec.kind == "cylinder":
                h = scene.add_cylinder(name, radius=float(spec.size[0]), height=float(2 * spec.size[1]),
                                       color=spec.rgb, position=p, wxyz=q)
            elif spec.kind == "capsule":
                h = scene.add_cylinder(name, radius=float(spec.size[0]),
                                       height=float(2 * (spec.size[1] + spec.size[0])), color=spec.rgb,
                                       position=p, wxyz=q)
            else:
                h = scene.add_icosphere(name, radius=float(spec.size[0]), color=spec.rgb, position=p, wxyz=q)
            self._geom_handles.append(h)
        self._tcp = scene.add_frame("/tcp", axes_length=0.08, axes_radius=0.004)
        # master station
        profile = self.session.profile
        scale = self.session.mapping.station_scale
        scene.add_icosphere("/station/workspace", radius=profile.workspace_radius * scale, color=(120, 160, 255),
                            opacity=0.12, position=STATION_POSITION)
        scene.add_label("/station/label", "master (drag the gizmo)", position=STATION_POSITION + [0, 0, 0.25])
        self._device_marker = scene.add_frame("/station/device", axes_length=0.07, axes_radius=0.005,
                                              position=STATION_POSITION)
        scene.add_icosphere("/station/device/ball", radius=0.018, color=(250, 250, 250))
        self._hand_marker = scene.add_frame("/station/hand", axes_length=0.05, axes_radius=0.002,
                                            position=STATION_POSITION)
        self._cue = scene.add_arrows("/station/cue", points=np.zeros((2, 2, 3)), colors=np.array(
            [[255, 60, 30], [200, 60, 220]]), shaft_radius=0.006, head_radius=0.016, head_length=0.03)
        # sphere models (hidden until asked)
        import trimesh

        ball = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        self._ball = (np.asarray(ball.vertices, dtype=np.float32), np.asarray(ball.faces, dtype=np.uint32))
        self._sphere_handles: dict[str, Any] = {}

    def _ensure_spheres(self, snap: Snapshot) -> None:
        assert self.server is not None
        for side, spheres in (("a", snap.spheres_a), ("b", snap.spheres_b)):
            if spheres is None:
                continue
            centres, radii, clearance = spheres
            colours = proximity_colours(clearance)
            handle = self._sphere_handles.get(side)
            if handle is None or len(handle.batched_positions) != len(centres):
                if handle is not None:
                    handle.remove()
                self._sphere_handles[side] = self.server.scene.add_batched_meshes_simple(
                    f"/spheres/{side}", self._ball[0], self._ball[1],
                    batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(centres), 1)),
                    batched_positions=centres, batched_scales=radii, batched_colors=colours, opacity=0.45,
                    lod="off", cast_shadow=False, receive_shadow=False)
            else:
                handle.batched_positions = centres
                handle.batched_colors = colours
                handle.visible = True

    # ------------------------------------------------------------------ GUI (shared by all tabs)
    def _build_gui(self, server: viser.ViserServer) -> None:
        gui = server.gui
        session = self.session
        self._status = gui.add_markdown("starting ...", order=0)
        self._message = gui.add_markdown("", order=1)
        with gui.add_folder("Session", order=10):
            self._condition = gui.add_dropdown("condition", tuple(c.name for c in ALL_CONDITIONS),
                                               initial_value=session.condition.name,
                                               hint="S/T shared control or teleoperation, H haptic cues, R reactive B")
            self._condition.on_update(self._on_condition)
            close = gui.add_button("close gripper")
            close.on_click(lambda e: session.set_gripper(True))
            opening = gui.add_button("open gripper")
            opening.on_click(lambda e: session.set_gripper(False))
            reset = gui.add_button("reset scene")
            reset.on_click(lambda e: session.request_reset())
            self._spring = gui.add_checkbox("spring (cue moves the handle)", False)
            self._spring.on_update(lambda e: session.set_spring(self._spring.value))
            self._show_spheres = gui.add_checkbox("sphere models by proximity", False)
            self._show_spheres.on_update(self._on_spheres)
            self._ghost = gui.add_checkbox("ghost (simulated operator drives)", session.ghost)
            self._ghost.on_update(self._on_ghost)
            self._use_spacemouse = gui.add_checkbox("SpaceMouse", False)
            self._use_spacemouse.on_update(lambda e: self._set_spacemouse(self._use_spacemouse.value))
        with gui.add_folder("Plots", order=20):
            self._image = gui.add_image(np.zeros((_IMAGE_SIZE[1], _IMAGE_SIZE[0], 3), dtype=np.uint8),
                                        label="B image plane: feature (red), s_d (blue)", format="jpeg")
            empty = (np.zeros(2), np.zeros(2))
            self._plot_H = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "H [J]", "stroke": "red"}),
                                         title="H", aspect=2.5, scales={"x": {"time": False}})
            self._plot_d = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "d_min [m]", "stroke": "blue"}),
                                         title="d_min (A-B spheres)", aspect=2.5, scales={"x": {"time": False}})
        values = session.tuning.values()
        folders: dict[str, Any] = {}
        with gui.add_folder("Tuning", order=30, expand_by_default=False):
            self._tuning_status = gui.add_markdown("Changes are validated; refused values are put back.")
            for tunable in TUNABLES:
                if tunable.folder not in folders:
                    folders[tunable.folder] = gui.add_folder(tunable.folder,
                                                             expand_by_default=tunable.folder == "gains")
                with folders[tunable.folder]:
                    slider = gui.add_slider(f"{tunable.label} [{tunable.unit}]" if tunable.unit else tunable.label,
                                            min=tunable.low, max=tunable.high, step=tunable.step,
                                            initial_value=float(min(max(values[tunable.key], tunable.low),
                                                                    tunable.high)),
                                            hint=tunable.key)
                    slider.on_update(self._tuning_callback(tunable.key, slider))
                    self._sliders[tunable.key] = slider
            self._file = gui.add_text("parameter file", self.params_file,
                                      hint=f"a new NAME.toml, written into {self.params_folder.root}")
            save = gui.add_button("save parameters")
            save.on_click(self._on_save)
            load = gui.add_button("load parameters")
            load.on_click(self._on_load)
            download = gui.add_button("download parameters")
            download.on_click(self._on_download)

    def _assign(self, handle: Any, value: Any) -> None:
        """Set a GUI value from the server without running our own handler for it."""
        self._quiet.on = True
        try:
            handle.value = value
        finally:
            self._quiet.on = False

    def _from_page(self, event: Any) -> bool:
        return not getattr(self._quiet, "on", False)

    def _on_condition(self, event: Any) -> None:
        if not self._from_page(event):
            return
        try:
            self.session.set_condition(self._condition.value)
        except HscError as exc:
            self._message.content = f"**refused:** {exc}"
            self._assign(self._condition, self.session.condition.name)

    def _on_ghost(self, event: Any) -> None:
        """Only a tab with the handle free or its own may start the ghost (session.set_ghost)."""
        if not self._from_page(event):
            return
        client = getattr(event, "client", None)
        who = client_holder(int(client.client_id)) if client is not None else "a tab"
        if not self.session.set_ghost(bool(self._ghost.value), who):
            self._message.content = f"**ghost refused:** the handle is held by {self.session.holder}"
            self._assign(self._ghost, self.session.ghost)
        self._refresh_tab_views()

    def _on_spheres(self, event: Any) -> None:
        on = bool(self._show_spheres.value)
        self.session.set_show_spheres(on)
        if not on:
            for handle in self._sphere_handles.values():
                handle.visible = False

    def _tuning_callback(self, key: str, slider: Any) -> Any:
        def on_update(event: Any) -> None:
            if not self._from_page(event):
                return
            self.apply_slider(key, slider.value)

        return on_update

    def apply_slider(self, key: str, value: object) -> bool:
        """The slider's server-side hook: validate through the session; on refusal put the slider
        back to the value in force and say why in the page. Returns whether it was accepted."""
        result = self.session.apply_tuning(key, value)
        slider = self._sliders.get(key)
        if result.ok:
            self._tuning_status.content = f"set {result.message}"
        else:
            self._tuning_status.content = f"**refused:** {result.message}"
            if slider is not None and math.isfinite(result.value):
                self._assign(slider, result.value)
        return result.ok

    def _sync_sliders(self) -> None:
        values = self.session.tuning.values()
        for key, slider in self._sliders.items():
            self._assign(slider, float(values[key]))

    def _on_save(self, event: Any) -> None:
        try:
            path = self.session.save_params_into(self.params_folder, self._file.value)
            self._tuning_status.content = f"saved `{path.name}` (use it with `hsc trial --params {path.name}`)"
        except (HscError, OSError) as exc:
            self._tuning_status.content = f"**not saved:** {exc}"

    def _on_load(self, event: Any) -> None:
        try:
            path = self.params_folder.readable(self._file.value)
            self.session.load_params(path)
            self._sync_sliders()
            self._tuning_status.content = f"loaded `{path.name}`"
        except (HscError, OSError) as exc:
            self._tuning_status.content = f"**not loaded:** {exc}"

    def _on_download(self, event: Any) -> None:
        if event.client is not None:
            event.client.send_file_download(Path(self._file.value or "params.toml").name,
                                            self.session.tuning.to_toml().encode())

    def _set_spacemouse(self, on: bool) -> None:
        if on:
            ok, message = self.spacemouse.open()
            self._message.content = message if ok else f"**SpaceMouse unavailable:** {message}"
            if ok:
                _log.info("SpaceMouse: %s", message)
            else:
                _log.warning("SpaceMouse unavailable: %s", message)
            if not ok and self._use_spacemouse.value:
                self._assign(self._use_spacemouse, False)
        else:
            self.spacemouse.close()
            self._message.content = "SpaceMouse closed"

    # ------------------------------------------------------------------ tabs and their handles
    def _on_connect(self, client: Any) -> None:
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
        self._refresh_tab_views()

    def _on_disconnect(self, client: Any) -> None:
        cid = int(client.client_id)
        with self._tabs_lock:
            self._tabs.pop(cid, None)
        self.session.disconnect(client_holder(cid))
        self._refresh_tab_views()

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
                self._refresh_tab_views()
            elif event.phase == "update":
                if self.session.arbiter.holds(who) and not tab.hold_numbers.value:
                    self._feed_gizmo(who, event.target.position, event.target.wxyz)
            else:  # "end": let go, the stick springs back to its rest pose
                tab.dragging = False
                if not tab.hold_numbers.value:
                    self.session.release(who)
                event.target.position = tuple(STATION_POSITION)
                event.target.wxyz = (1.0, 0.0, 0.0, 0.0)
                self._refresh_tab_views()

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
                self._assign(tab.hold_numbers, False)
        else:
            self.session.release(who)
        self._refresh_tab_views()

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

    def _refresh_tab_views(self) -> None:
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

    # ------------------------------------------------------------------ background loops
    def _heartbeat_loop(self) -> None:
        """Ask the holding tab's browser for a value, back to back: each answer is a sign of life."""
        while not self._stop.is_set():
            holder = self.session.holder
            cid = _client_id(holder)
            if cid is None or self.server is None:
                self._stop.wait(0.005)
                continue
            client = self.server.get_clients().get(cid)
            if client is None:
                self.session.disconnect(holder)  # type: ignore[arg-type]
                self._refresh_tab_views()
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
                    self._push_scene(snap)
                now = time.monotonic()
                if now - last_slow >= self.slow_period:
                    last_slow = now
                    self._push_slow(snap)
                if snap.holder != holder_seen:
                    holder_seen = snap.holder
                    self._refresh_tab_views()
            except Exception as exc:  # a display problem must not take the session down
                if self._stop.is_set():
                    return
                with contextlib.suppress(Exception):
                    self._message.content = f"display error: {type(exc).__name__}: {exc}"

    def _push_scene(self, snap: Snapshot) -> None:
        assert self.server is not None
        mats = snap.geom_xmat[self._geom_ids]
        positions = snap.geom_xpos[self._geom_ids]
        scale = self.session.mapping.station_scale
        with self.server.atomic():
            for spec, handle, p, m in zip(self._geoms, self._geom_handles, positions, mats, strict=True):
                if spec.moving:
                    handle.position = p
                    handle.wxyz = matrix_to_quaternion(m.reshape(3, 3))
            self._tcp.position = snap.T_world_tcp[:3, 3]
            self._tcp.wxyz = matrix_to_quaternion(snap.T_world_tcp[:3, :3])
            p_dev = STATION_POSITION + scale * snap.device.position
            self._device_marker.position = p_dev
            self._device_marker.wxyz = matrix_to_quaternion(so3_exp(snap.device.rotation))
            self._hand_marker.position = STATION_POSITION + scale * snap.setpoint.position
            self._hand_marker.wxyz = matrix_to_quaternion(so3_exp(snap.setpoint.rotation))
            cue = snap.f_m
            points = np.array([[p_dev, p_dev + CUE_SCALE * cue[:3]], [p_dev, p_dev + TORQUE_SCALE * cue[3:]]])
            self._cue.points = points.astype(np.float32)
            if snap.spheres_a is not None:
                self._ensure_spheres(snap)

    def _push_slow(self, snap: Snapshot) -> None:
        t, H, d = self.session.history()
        if t.size >= 2:
            step = max(1, t.size // 400)
            self._plot_H.data = (t[::step], H[::step])
            self._plot_d.data = (t[::step], d[::step])
        x, y, Z, status = snap.feature
        self._image.image = feature_image(x, y, snap.feature_desired, self._intrinsics, *_IMAGE_SIZE,
                                          background=self._camera_picture(),
                                          visible=status not in ("behind_camera", "none"))
        locked = "".join(n for n, k in zip(("vx", "vy", "vz", "wx", "wy", "wz"), snap.locked_axes, strict=True) if k)
        live = "LIVE" if snap.live else "stopped"
        rtt = f", heartbeat {1e3 * self.heartbeat_rtt:.1f} ms" if math.isfinite(self.heartbeat_rtt) else ""
        ghost = f" (ghost phase {snap.ghost_phase})" if snap.ghost else ""
        self._status.content = (
            f"**{snap.condition}** mode **{snap.mode}**{ghost} | input **{live}** "
            f"({snap.holder or 'nobody'} holds) | t = {snap.t:.1f} s\n\n"
            f"H = {snap.H:.4g} J, d_min = {snap.d_min:.3f} m, |f_m| = {np.linalg.norm(snap.f_m[:3]):.2f} N, "
            f"locked: {locked or 'none'}\n\n"
            f"u_m = [{', '.join(f'{v:+.3f}' for v in snap.u_m)}] | gripper "
            f"{'closed' if snap.gripper_closed else 'open'} | watchdog trips {snap.watchdog_trips}, "
            f"overruns {self.loop.overruns}{rtt}")
        self._message.content = snap.message
        for handle, value in ((self._ghost, snap.ghost), (self._spring, snap.spring),
                              (self._condition, snap.condition), (self._use_spacemouse, self.spacemouse.active)):
            if handle.value != value:  # changed by the command line, the session or a device
                self._assign(handle, value)
        if self.heartbeat_error:
            self._message.content = f"**heartbeat failing:** {self.heartbeat_error}"
        if self.loop.error:
            self._message.content = f"**control loop stopped:** {self.loop.error.splitlines()[-1]}"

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
                self._renderer = OffscreenRenderer(self.session.model, *_IMAGE_SIZE)
            self._render_data = self.session.copy_plant_data(self._render_data)
            return self._renderer.render(self._render_data, "B_camera")
        except Exception:  # rendering is optional: fall back to the drawn picture
            self.camera_image = False
            return None


def _client_id(holder: str | None) -> int | None:
    if holder is None or not holder.startswith("client-"):
        return None
    try:
        return int(holder.removeprefix("client-"))
    except ValueError:
        return None
