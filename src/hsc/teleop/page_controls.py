"""The controls all tabs share on ``hsc teleop``'s page: status, the line about arm A's joints at
a limit, session buttons and switches, the plots and B's image plane, the tuning sliders and the
parameter files.

GUI callbacks run on viser's worker pool and only go through the session's input methods
(:mod:`hsc.teleop.session_input`); a refused change is put back in the page and the reason shown.
The sliders' changes are coalesced (:class:`hsc.teleop.tuning_queue.TuningQueue`: the latest value
of each key wins, applied by one worker thread at most every 50 ms), so a flood of updates from a
tab cannot slow the control loop.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import viser

from hsc.conditions import ALL_CONDITIONS
from hsc.errors import HscError
from hsc.params import AUTONOMY_LEVEL_NAMES
from hsc.teleop.feature_view import feature_image
from hsc.teleop.geometry import NO_BLOCKS, block_text
from hsc.teleop.gui_values import GuiValues
from hsc.teleop.page_tabs import client_holder
from hsc.teleop.param_files import ParamFolder
from hsc.teleop.session import TeleopSession
from hsc.teleop.snapshot import Snapshot
from hsc.teleop.spacemouse import SpaceMouseInput
from hsc.teleop.tuning import TUNABLES, TuningResult
from hsc.teleop.tuning_queue import TuningQueue
from hsc.teleop.ws_coalesce import coalesce
from hsc.vision import CameraIntrinsics

__all__ = ["IMAGE_SIZE", "ControlPanel"]

IMAGE_SIZE = (160, 120)  # [px] image-plane picture
_log = logging.getLogger("hsc.teleop.app")  # the web app's one logger


class ControlPanel:
    """The shared controls (module docstring), built at construction.

    Args:
        server: the page's viser server.
        session: the session the controls drive.
        values: server-side GUI assignments (:class:`~hsc.teleop.gui_values.GuiValues`).
        params_folder, params_file: where the page saves and loads parameter files, and the
            default name shown.
        spacemouse: the optional SpaceMouse the checkbox opens and closes.
        hide_spheres: hides the sphere models when their checkbox is cleared.
        handle_changed: called when the ghost switch may have moved the handle to another holder.
    """

    def __init__(self, server: viser.ViserServer, session: TeleopSession, values: GuiValues, *,
                 params_folder: ParamFolder, params_file: str, spacemouse: SpaceMouseInput,
                 hide_spheres: Callable[[], None], handle_changed: Callable[[], None]) -> None:
        self.session = session
        self.params_folder = params_folder
        self.spacemouse = spacemouse
        self._values = values
        self._hide_spheres = hide_spheres
        self._handle_changed = handle_changed
        self._sliders: dict[str, Any] = {}
        self.tuning_queue = TuningQueue(session.apply_tuning, self._show_tuning)
        self._intrinsics = CameraIntrinsics()
        gui = server.gui
        self._status = gui.add_markdown("starting ...", order=0)
        self._message = gui.add_markdown("", order=1)
        self._blocks = gui.add_markdown(NO_BLOCKS, order=2)  # Snapshot.blocks (hsc.teleop.geometry.block_text)
        with gui.add_folder("Session", order=10):
            self._condition = gui.add_dropdown("condition", tuple(c.name for c in ALL_CONDITIONS),
                                               initial_value=session.condition.name,
                                               hint="S/T shared control or teleoperation, H haptic cues, R reactive B")
            self._condition.on_update(self._on_condition)
            self._autonomy = gui.add_dropdown("autonomy", AUTONOMY_LEVEL_NAMES, initial_value=session.autonomy,
                                              hint="what arm A's autonomy takes near the object (docs/control.md)")
            self._autonomy.on_update(self._on_autonomy)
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
            self._use_spacemouse.on_update(lambda e: self.set_spacemouse(self._use_spacemouse.value))
        with gui.add_folder("Plots", order=20):
            self._image = gui.add_image(np.zeros((IMAGE_SIZE[1], IMAGE_SIZE[0], 3), dtype=np.uint8),
                                        label="B image plane: feature (red), s_d (blue)", format="jpeg")
            empty = (np.zeros(2), np.zeros(2))
            self._plot_H = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "H [J]", "stroke": "red"}),
                                         title="H", aspect=2.5, scales={"x": {"time": False}})
            self._plot_d = gui.add_uplot(empty, ({"label": "t [s]"}, {"label": "d_min [m]", "stroke": "blue"}),
                                         title="d_min (A-B spheres)", aspect=2.5, scales={"x": {"time": False}})
        values_in_force = session.tuning.values()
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
                                            initial_value=float(min(max(values_in_force[tunable.key], tunable.low),
                                                                    tunable.high)),
                                            hint=tunable.key)
                    slider.on_update(self._tuning_callback(tunable.key, slider))
                    uuid = getattr(getattr(slider, "_impl", None), "uuid", None)  # viser's id of the element
                    if isinstance(uuid, str):
                        coalesce(uuid)  # a flood of its values: the latest wins (hsc.teleop.ws_coalesce)
                    self._sliders[tunable.key] = slider
            self._file = gui.add_text("parameter file", params_file,
                                      hint=f"a new NAME.toml, written into {params_folder.root}")
            save = gui.add_button("save parameters")
            save.on_click(self._on_save)
            load = gui.add_button("load parameters")
            load.on_click(self._on_load)
            download = gui.add_button("download parameters")
            download.on_click(self._on_download)

    # ------------------------------------------------------------------ what the page is told
    def say(self, text: str) -> None:
        """Show ``text`` in the message line of all tabs."""
        self._message.content = text

    def show_blocks(self, snap: Snapshot) -> None:
        """The line about arm A's joints at a limit (``Snapshot.blocks``), sent only when it changes:
        the display thread calls it with each scene update, so the text and the links' colours
        (:class:`~hsc.teleop.page_scene.SceneView`) come from the same snapshot."""
        text = block_text(snap.blocks)
        if self._blocks.content != text:
            self._blocks.content = text

    def show(self, snap: Snapshot, *, background: Callable[[], np.ndarray | None], overruns: int,
             heartbeat_rtt: float, heartbeat_error: str | None, loop_error: str | None) -> None:
        """The slow part of the display: plots, B's image plane (over ``background()``, B's camera
        picture if any), the status line, the line about arm A's joints at a limit, and the
        controls the session changed by itself."""
        t, H, d = self.session.history()
        if t.size >= 2:
            step = max(1, t.size // 400)
            self._plot_H.data = (t[::step], H[::step])
            self._plot_d.data = (t[::step], d[::step])
        x, y, Z, status = snap.feature
        self._image.image = feature_image(x, y, snap.feature_desired, self._intrinsics, *IMAGE_SIZE,
                                          background=background(),
                                          visible=status not in ("behind_camera", "none"))
        locked = "".join(n for n, k in zip(("vx", "vy", "vz", "wx", "wy", "wz"), snap.locked_axes, strict=True) if k)
        live = "LIVE" if snap.live else "stopped"
        rtt = f", heartbeat {1e3 * heartbeat_rtt:.1f} ms" if math.isfinite(heartbeat_rtt) else ""
        ghost = f" (ghost phase {snap.ghost_phase})" if snap.ghost else ""
        self._status.content = (
            f"**{snap.condition}** mode **{snap.mode}**{ghost} | input **{live}** "
            f"({snap.holder or 'nobody'} holds) | t = {snap.t:.1f} s\n\n"
            f"H = {snap.H:.4g} J, d_min = {snap.d_min:.3f} m, |f_m| = {np.linalg.norm(snap.f_m[:3]):.2f} N, "
            f"locked: {locked or 'none'}\n\n"
            f"u_m = [{', '.join(f'{v:+.3f}' for v in snap.u_m)}] | gripper "
            f"{'closed' if snap.gripper_closed else 'open'} | watchdog trips {snap.watchdog_trips}, "
            f"overruns {overruns}{rtt}")
        self._message.content = snap.message
        self.show_blocks(snap)
        for handle, value in ((self._ghost, snap.ghost), (self._spring, snap.spring),
                              (self._condition, snap.condition), (self._use_spacemouse, self.spacemouse.active),
                              (self._autonomy, self.session.autonomy)):
            if handle.value != value:  # changed by the command line, the session or a device
                self._values.assign(handle, value)
        if heartbeat_error:
            self._message.content = f"**heartbeat failing:** {heartbeat_error}"
        if loop_error:
            self._message.content = f"**control loop stopped:** {loop_error.splitlines()[-1]}"

    # ------------------------------------------------------------------ session controls
    def _on_condition(self, event: Any) -> None:
        if not self._values.from_page():
            return
        try:
            self.session.set_condition(self._condition.value)
        except HscError as exc:
            self._message.content = f"**refused:** {exc}"
            self._values.assign(self._condition, self.session.condition.name)

    def _on_autonomy(self, event: Any) -> None:
        if not self._values.from_page():
            return
        try:
            self.session.set_autonomy(self._autonomy.value)
        except HscError as exc:
            self._message.content = f"**refused:** {exc}"
            self._values.assign(self._autonomy, self.session.autonomy)

    def _on_ghost(self, event: Any) -> None:
        """Only a tab with the handle free or its own may start the ghost (session.set_ghost)."""
        if not self._values.from_page():
            return
        client = getattr(event, "client", None)
        who = client_holder(int(client.client_id)) if client is not None else "a tab"
        if not self.session.set_ghost(bool(self._ghost.value), who):
            self._message.content = f"**ghost refused:** the handle is held by {self.session.holder}"
            self._values.assign(self._ghost, self.session.ghost)
        self._handle_changed()

    def _on_spheres(self, event: Any) -> None:
        on = bool(self._show_spheres.value)
        self.session.set_show_spheres(on)
        if not on:
            self._hide_spheres()

    def set_spacemouse(self, on: bool) -> None:
        """Open (or close) the SpaceMouse; the page says why it is unavailable."""
        if on:
            ok, message = self.spacemouse.open()
            if ok:
                _log.info("SpaceMouse: %s", message)
            else:
                _log.warning("SpaceMouse unavailable: %s", message)
            if not ok and self._use_spacemouse.value:
                self._values.assign(self._use_spacemouse, False)  # its handler says "SpaceMouse closed"
            self._message.content = message if ok else f"**SpaceMouse unavailable:** {message}"  # ... so: after it
        else:
            self.spacemouse.close()
            self._message.content = "SpaceMouse closed"

    # ------------------------------------------------------------------ tuning and parameter files
    def _tuning_callback(self, key: str, slider: Any) -> Any:
        def on_update(event: Any) -> None:
            if not self._values.from_page():
                return
            self.tuning_queue.submit(key, slider.value)  # applied off this thread, the latest value wins

        return on_update

    def _show_tuning(self, results: list[TuningResult]) -> None:
        """One batch of the queue's results in the page: refused sliders put back, the last message shown."""
        for result in results:
            slider = self._sliders.get(result.key)
            if not result.ok and slider is not None and math.isfinite(result.value):
                self._values.assign(slider, result.value)
        last = results[-1]
        refused = [r for r in results if not r.ok]
        self._tuning_status.content = (f"set {last.message}" if not refused else f"**refused:** {refused[-1].message}")

    def close(self) -> None:
        """Stop the tuning worker (the app's stop)."""
        self.tuning_queue.stop()

    def apply_slider(self, key: str, value: object) -> bool:
        """One slider change at once, as the page's tuning worker applies it (:meth:`_show_tuning`, for
        programs and tests): validate through the session; on refusal put the slider back to the
        value in force and say why in the page. Returns whether it was accepted."""
        result = self.session.apply_tuning(key, value)
        slider = self._sliders.get(key)
        if result.ok:
            self._tuning_status.content = f"set {result.message}"
        else:
            self._tuning_status.content = f"**refused:** {result.message}"
            if slider is not None and math.isfinite(result.value):
                self._values.assign(slider, result.value)
        return result.ok

    def _sync_sliders(self) -> None:
        values = self.session.tuning.values()
        for key, slider in self._sliders.items():
            self._values.assign(slider, float(values[key]))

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
