"""The controls all tabs share on the `hsc teleop` page, without a browser
(hsc.teleop.page_controls): refused changes are put back in the page with the reason and without
running the page's handler again, the session's own changes show in the controls, and the status
line says what the loop and the heartbeat do.

The controls are built on stand-ins of viser's GUI objects (only what the module uses); the
session's input side is the real one (:class:`~hsc.teleop.session_input.SessionInput`). The
real page in a browser: test_teleop_browser.py."""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viser package is not installed")

from hsc.conditions import Condition  # noqa: E402
from hsc.control.joint_limit_yield import JointBlock  # noqa: E402
from hsc.params import SystemParams  # noqa: E402
from hsc.teleop.gui_values import GuiValues  # noqa: E402
from hsc.teleop.mapping import HandlePose  # noqa: E402
from hsc.teleop.page_controls import IMAGE_SIZE, ControlPanel  # noqa: E402
from hsc.teleop.param_files import ParamFolder  # noqa: E402
from hsc.teleop.session_input import SessionInput  # noqa: E402
from hsc.teleop.snapshot import Snapshot  # noqa: E402
from hsc.teleop.tuning import Tuning  # noqa: E402


class Control:
    """A GUI control: ``value`` runs the handler on each change of it, at once, as viser does
    (a value the server assigns too)."""

    def __init__(self, value: Any = None) -> None:
        self._value = value
        self.handler: Any = None
        self.content = ""
        self.image: Any = None
        self.data: Any = None

    @property
    def value(self) -> Any:
        return self._value

    @value.setter
    def value(self, new: Any) -> None:
        if new == self._value:  # as viser: no change, no handler
            return
        self._value = new
        if self.handler is not None:
            self.handler(SimpleNamespace(target=self, client=None))

    def on_update(self, handler: Any) -> None:
        self.handler = handler

    on_click = on_update

    def click(self) -> None:
        self.handler(SimpleNamespace(target=self, client=None))


class Gui:
    def __init__(self) -> None:
        self.by_label: dict[str, Control] = {}
        self.markdowns: list[Control] = []

    def add_folder(self, label: str, **_: Any) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()

    def add_markdown(self, text: str, **_: Any) -> Control:
        control = Control()
        control.content = text
        self.markdowns.append(control)
        return control

    def _add(self, label: str, value: Any = None) -> Control:
        control = self.by_label[label] = Control(value)
        return control

    def add_dropdown(self, label: str, options: tuple[str, ...], initial_value: str, **_: Any) -> Control:
        return self._add(label, initial_value)

    def add_button(self, label: str, **_: Any) -> Control:
        return self._add(label)

    def add_checkbox(self, label: str, initial: bool, **_: Any) -> Control:
        return self._add(label, initial)

    def add_image(self, image: np.ndarray, label: str, **_: Any) -> Control:
        return self._add(label)

    def add_uplot(self, data: Any, series: Any, title: str, **_: Any) -> Control:
        return self._add(title)

    def add_slider(self, label: str, min: float, max: float, step: float, initial_value: float,
                   hint: str) -> Control:
        return self._add(hint, initial_value)  # by its parameter key

    def add_text(self, label: str, initial: str, **_: Any) -> Control:
        return self._add(label, initial)


class NoSpaceMouse:
    active = False

    def open(self) -> tuple[bool, str]:
        return False, "no SpaceMouse found"

    def close(self) -> None:
        pass


@pytest.fixture()
def page(tmp_path: Path) -> SimpleNamespace:
    session = SessionInput(Condition.parse("SHR"), Tuning(SystemParams()), watchdog_timeout=0.25)
    t = np.linspace(0.0, 9.99, 1000)
    session.history = lambda: (t, 2.0 * t, 0.1 + 0 * t)  # type: ignore[attr-defined]
    gui = Gui()
    hidden: list[bool] = []
    changed: list[bool] = []
    panel = ControlPanel(SimpleNamespace(gui=gui), session, GuiValues(),  # type: ignore[arg-type]
                         params_folder=ParamFolder(tmp_path / "params"), params_file="tuned.toml",
                         spacemouse=NoSpaceMouse(),  # type: ignore[arg-type]
                         hide_spheres=lambda: hidden.append(True), handle_changed=lambda: changed.append(True))
    status, message, blocks, tuning_status = gui.markdowns
    return SimpleNamespace(session=session, gui=gui, panel=panel, controls=gui.by_label, status=status,
                           message=message, blocks=blocks, tuning_status=tuning_status, hidden=hidden,
                           changed=changed)


def _runs_of(control: Control, values: GuiValues) -> list[bool]:
    """Record, for each run of ``control``'s handler, whether it counted as a change in the page."""
    runs: list[bool] = []
    handler = control.handler
    control.on_update(lambda e: (runs.append(values.from_page()), handler(e)))
    return runs


def test_a_refused_slider_value_is_put_back_with_the_reason(page: SimpleNamespace) -> None:
    slider = page.controls["control.d_th"]
    before = page.session.tuning.value("control.d_th")
    runs = _runs_of(slider, page.panel._values)
    slider.value = -1.0  # typed into the page
    page.panel.tuning_queue.run_batch()  # the tuning worker's step (hsc.teleop.tuning_queue)
    assert slider.value == before and page.session.tuning.value("control.d_th") == before
    assert page.tuning_status.content.startswith("**refused:**")
    assert runs == [True, False]  # putting it back did not run the change again
    assert not page.session._pending_rebuild
    new = 0.5 * page.session.tuning.value("control.k_M")
    assert page.panel.apply_slider("control.k_M", new)
    assert page.session.tuning.value("control.k_M") == pytest.approx(new) and page.session._pending_rebuild
    assert page.tuning_status.content.startswith("set ")


def test_session_buttons_reach_the_session(page: SimpleNamespace) -> None:
    page.controls["close gripper"].click()
    assert page.session._gripper_closed
    page.controls["open gripper"].click()
    assert not page.session._gripper_closed
    page.controls["reset scene"].click()
    assert page.session._pending_reset
    page.controls["spring (cue moves the handle)"].value = True
    assert page.session.spring
    page.controls["sphere models by proximity"].value = True
    assert page.session._show_spheres and not page.hidden
    page.controls["sphere models by proximity"].value = False
    assert not page.session._show_spheres and page.hidden == [True]


def test_condition_changes_and_a_refused_name_is_put_back(page: SimpleNamespace) -> None:
    dropdown = page.controls["condition"]
    dropdown.value = "TH"
    assert page.session.condition.name == "TH" and page.session._pending_rebuild
    dropdown.value = "XYZ"  # a hand-made message to the server
    assert dropdown.value == "TH" and page.message.content.startswith("**refused:**")


def test_the_ghost_is_refused_while_another_holds_the_handle(page: SimpleNamespace) -> None:
    checkbox = page.controls["ghost (simulated operator drives)"]
    assert page.session.grab("client-1")
    checkbox.value = True  # from a tab that does not hold the handle
    assert not page.session.ghost and checkbox.value is False and page.session.holder == "client-1"
    assert page.message.content == "**ghost refused:** the handle is held by client-1"
    assert page.changed  # the tabs' read-only views are refreshed
    page.session.release("client-1")
    checkbox.value = True
    assert page.session.ghost and page.session.holder == "ghost"


def test_parameter_files_save_load_and_refusals(page: SimpleNamespace, tmp_path: Path) -> None:
    name_box, slider = page.controls["parameter file"], page.controls["control.k_M"]
    k_m = page.session.tuning.value("control.k_M")
    name_box.value = "mine.toml"
    page.controls["save parameters"].click()
    assert (tmp_path / "params" / "mine.toml").is_file()
    assert page.tuning_status.content.startswith("saved `mine.toml`")
    slider.value = 0.5 * k_m
    page.panel.tuning_queue.run_batch()  # the tuning worker's step (hsc.teleop.tuning_queue)
    assert page.session.tuning.value("control.k_M") == pytest.approx(0.5 * k_m)
    page.controls["load parameters"].click()
    assert page.session.tuning.value("control.k_M") == pytest.approx(k_m)
    assert slider.value == pytest.approx(k_m)  # the sliders follow the loaded file
    assert page.tuning_status.content == "loaded `mine.toml`"
    name_box.value = "../outside.toml"
    page.controls["save parameters"].click()
    assert page.tuning_status.content.startswith("**not saved:**") and not (tmp_path / "outside.toml").exists()
    name_box.value = "missing.toml"
    page.controls["load parameters"].click()
    assert page.tuning_status.content.startswith("**not loaded:**")


def test_an_unavailable_spacemouse_is_reported_and_unticked(page: SimpleNamespace) -> None:
    checkbox = page.controls["SpaceMouse"]
    checkbox.value = True
    assert checkbox.value is False
    assert page.message.content == "**SpaceMouse unavailable:** no SpaceMouse found"


def _snapshot(**changes: Any) -> Snapshot:
    fields = dict(
        tick=3, t=1.25, wall=0.0, q_a=np.zeros(6), q_b=np.zeros(6), qdot_a=np.zeros(6), qdot_a_cmd=np.zeros(6),
        qdot_b_cmd=np.zeros(6), T_world_tcp=np.eye(4), T_world_cube=np.eye(4), geom_xpos=np.zeros((1, 3)),
        geom_xmat=np.zeros((1, 9)), u_m=np.array([0.1, 0, 0, 0, 0, -0.2]), f_m=np.array([3.0, 4.0, 0, 0, 0, 0]),
        f_applied=np.zeros(6), device=HandlePose.zero(), setpoint=HandlePose.zero(), mode="approach",
        status=(), locked_axes=np.array([True, False, False, False, False, True]), H=0.5, d_min=0.125,
        feature=(0.01, -0.02, 0.8, "visible"), feature_desired=(0.0, 0.0), holder="client-2", live=True,
        watchdog_trips=1, condition="SHR", gripper_closed=False, spring=False, ghost=False, ghost_phase=None,
        message="client-2 holds the handle")
    fields.update(changes)
    return Snapshot(**fields)


def test_show_draws_the_status_plots_and_picture(page: SimpleNamespace) -> None:
    pictures: list[bool] = []

    def background() -> None:
        pictures.append(True)
        return None

    page.panel.show(_snapshot(), background=background, overruns=4, heartbeat_rtt=0.0312, heartbeat_error=None,
                    loop_error=None)
    status = page.status.content
    assert "**SHR** mode **approach** | input **LIVE** (client-2 holds) | t = 1.2 s" in status
    assert "H = 0.5 J, d_min = 0.125 m, |f_m| = 5.00 N, locked: vxwz" in status
    assert "u_m = [+0.100, +0.000, +0.000, +0.000, +0.000, -0.200]" in status
    assert "watchdog trips 1, overruns 4, heartbeat 31.2 ms" in status
    assert page.message.content == "client-2 holds the handle"
    t_plot, h_plot = page.controls["H"].data
    assert len(t_plot) == 500 and h_plot == pytest.approx(2.0 * t_plot)  # at most ~400 points, every 2nd
    assert pictures == [True] and page.controls["B image plane: feature (red), s_d (blue)"].image.shape == (
        IMAGE_SIZE[1], IMAGE_SIZE[0], 3)
    page.panel.show(_snapshot(live=False), background=background, overruns=4, heartbeat_rtt=math.nan,
                    heartbeat_error="TimeoutError: late", loop_error="Traceback ...\nRuntimeError: boom")
    assert "input **stopped**" in page.status.content and "heartbeat" not in page.status.content
    assert page.message.content == "**control loop stopped:** RuntimeError: boom"  # the worst news last


def test_show_follows_the_session_without_running_the_handlers(page: SimpleNamespace) -> None:
    ghost, spring, condition = (page.controls[k] for k in (
        "ghost (simulated operator drives)", "spring (cue moves the handle)", "condition"))
    values = page.panel._values
    runs = [_runs_of(c, values) for c in (ghost, spring, condition)]
    page.panel.show(_snapshot(ghost=True, ghost_phase="reach", spring=True, condition="TH", holder="ghost"),
                    background=lambda: None, overruns=0, heartbeat_rtt=math.nan, heartbeat_error=None,
                    loop_error=None)
    assert ghost.value is True and spring.value is True and condition.value == "TH"
    assert runs == [[False], [False], [False]]
    assert page.session.condition.name == "SHR" and not page.session.ghost  # nothing sent back to the session
    assert " (ghost phase reach)" in page.status.content
    page.panel.say("display error: boom")
    assert page.message.content == "display error: boom"


def test_the_joints_at_a_limit_are_one_line_each_and_the_line_clears(page: SimpleNamespace) -> None:
    assert page.blocks.content == "arm A: no joint at a limit"  # from the start
    blocks = (JointBlock(4, "joint5", "upper", ("v_z", "w_y"), False), JointBlock(1, "joint2", "lower", (), True))
    page.panel.show(_snapshot(blocks=blocks), background=lambda: None, overruns=0, heartbeat_rtt=math.nan,
                    heartbeat_error=None, loop_error=None)
    assert page.blocks.content.split("\n\n") == [
        "**arm A joint 5 (joint5) at its upper limit blocks the commanded v_z, w_y**",
        "arm A joint 2 (joint2) at its lower limit: the autonomous part of the law yields to it"]
    page.panel.show_blocks(_snapshot())  # the display thread's fast path: the block ended
    assert page.blocks.content == "arm A: no joint at a limit"
