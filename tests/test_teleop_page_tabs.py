"""Each tab's part of the `hsc teleop` page without a browser (hsc.teleop.page_tabs,
hsc.teleop.gui_values): the tab that grabs the handle drives, every other tab's gizmo turns
read-only and says who holds it, letting go recentres the stick, and a refused "hold by
numbers" is put back without running the page's handler.

The tabs are driven through stand-ins of viser's client objects (only the attributes the module
uses); the session's input side is the real one (:class:`~hsc.teleop.session_input.SessionInput`).
The real page in a browser: test_teleop_browser.py."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viser package is not installed")

from hsc.conditions import Condition  # noqa: E402
from hsc.params import SystemParams  # noqa: E402
from hsc.teleop.gui_values import GuiValues  # noqa: E402
from hsc.teleop.mapping import HandleMapping  # noqa: E402
from hsc.teleop.page_scene import CAMERA_POSITION, STATION_POSITION  # noqa: E402
from hsc.teleop.page_tabs import TabHandles, client_holder, client_id_of  # noqa: E402
from hsc.teleop.session_input import GHOST, SessionInput  # noqa: E402
from hsc.teleop.spacemouse import SPACEMOUSE  # noqa: E402
from hsc.teleop.tuning import Tuning  # noqa: E402


class Control:
    """A GUI control: ``value`` and the handler viser would run on each change of it."""

    def __init__(self, value: Any = None) -> None:
        self._value = value
        self.handler: Any = None
        self.content = ""

    @property
    def value(self) -> Any:
        return self._value

    @value.setter
    def value(self, new: Any) -> None:
        self._value = new
        if self.handler is not None:
            self.handler(SimpleNamespace(target=self))

    def on_update(self, handler: Any) -> None:
        self.handler = handler


class Gizmo(Control):
    disable_axes = disable_sliders = disable_rotations = False
    opacity = 1.0


class Gui:
    def __init__(self) -> None:
        self.controls: dict[str, Control] = {}

    def add_folder(self, label: str, **_: Any) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()

    def add_markdown(self, text: str, **_: Any) -> Control:
        control = Control()
        control.content = text
        return control

    def _add(self, label: str, value: Any) -> Control:
        control = self.controls[label] = Control(value)
        return control

    def add_checkbox(self, label: str, value: bool, **_: Any) -> Control:
        return self._add(label, value)

    def add_vector3(self, label: str, value: tuple[float, float, float], **_: Any) -> Control:
        return self._add(label, value)


class Client:
    def __init__(self, client_id: int) -> None:
        self.client_id = client_id
        self.camera = SimpleNamespace(position=None, look_at=None)
        self.gui = Gui()
        self.gizmo = Gizmo()
        self.scene = SimpleNamespace(add_transform_controls=lambda *a, **k: self.gizmo)

    def drag(self, phase: str, position: Any = STATION_POSITION, wxyz: Any = (1.0, 0.0, 0.0, 0.0)) -> Any:
        """One gizmo event of this tab; returns the event's target (the gizmo's pose as sent back)."""
        target = SimpleNamespace(position=tuple(position), wxyz=tuple(wxyz))
        asyncio.run(self.gizmo.handler(SimpleNamespace(phase=phase, target=target)))
        return target

    @property
    def status(self) -> str:
        return self._status.content


def _session() -> SessionInput:
    session = SessionInput(Condition.parse("SHR"), Tuning(SystemParams()), watchdog_timeout=0.25)
    session.mapping = HandleMapping()  # type: ignore[attr-defined]
    return session


def _connect(tabs: TabHandles, cid: int) -> Client:
    client = Client(cid)
    tabs.connect(client)
    client._status = tabs._tabs[cid].status  # type: ignore[attr-defined]
    return client


def test_holder_names_of_tabs() -> None:
    assert client_holder(12) == "client-12" and client_id_of("client-12") == 12
    for other in (None, GHOST, SPACEMOUSE, "client-x", "tab-3"):
        assert client_id_of(other) is None


def test_the_grabbing_tab_drives_and_the_others_are_read_only() -> None:
    session = _session()
    tabs = TabHandles(session, GuiValues())
    one, two = _connect(tabs, 1), _connect(tabs, 2)
    assert 1 in tabs and 2 in tabs and 3 not in tabs
    assert one.camera.position == CAMERA_POSITION
    assert "free" in one.status and not one.gizmo.disable_axes

    one.drag("start")
    assert session.holder == "client-1"
    assert "you hold the handle" in one.status and not one.gizmo.disable_axes and one.gizmo.opacity == 1.0
    assert two.gizmo.disable_axes and two.gizmo.disable_rotations and two.gizmo.opacity == 0.35
    assert "another tab (client-1)" in two.status

    one.drag("update", STATION_POSITION + np.array([0.05, 0.0, 0.0]))
    assert session._displacement.position == pytest.approx([0.05, 0.0, 0.0])
    two.drag("start")  # refused: the handle stays with tab 1
    assert session.holder == "client-1" and "read-only" in two.status and "client-1" in two.status
    two.drag("update", STATION_POSITION + np.array([0.0, 0.05, 0.0]))  # a read-only tab's drag changes nothing
    assert session._displacement.position == pytest.approx([0.05, 0.0, 0.0])
    message = session.message
    two.drag("update", STATION_POSITION, (float("nan"), 0.0, 0.0, 0.0))  # nor does its garbage
    assert session.message == message

    target = one.drag("end", STATION_POSITION + np.array([0.05, 0.0, 0.0]))
    assert session.holder is None and np.allclose(target.position, STATION_POSITION)  # the stick springs back
    assert target.wxyz == (1.0, 0.0, 0.0, 0.0)
    assert not two.gizmo.disable_axes and "free" in two.status


def test_a_refused_hold_by_numbers_is_put_back_without_running_its_handler() -> None:
    session = _session()
    values = GuiValues()
    tabs = TabHandles(session, values)
    one, two = _connect(tabs, 1), _connect(tabs, 2)
    one.drag("start")
    runs: list[bool] = []
    checkbox = two.gui.controls["hold by numbers"]
    handler = checkbox.handler
    checkbox.on_update(lambda e: (runs.append(values.from_page()), handler(e)))
    checkbox.value = True  # the page ticks it
    assert checkbox.value is False and session.holder == "client-1"
    assert runs == [True, False]  # the server's own reset ran the handler as not from the page
    assert "read-only" in two.status and "client-1" in two.status


def test_hold_by_numbers_drives_with_the_typed_deflection_and_refuses_bad_numbers() -> None:
    session = _session()
    tabs = TabHandles(session, GuiValues())
    tab = _connect(tabs, 4)
    tab.gui.controls["deflection [m]"].value = (0.01, 0.0, -0.02)
    tab.gui.controls["hold by numbers"].value = True
    assert session.holder == "client-4"
    scale = session.mapping.station_scale  # type: ignore[attr-defined]
    assert session._displacement.position == pytest.approx([0.01 * scale, 0.0, -0.02 * scale])
    tab.gui.controls["rotation [rad]"].value = (float("nan"), 0.0, 0.0)
    assert "bad input ignored" in tab.status
    assert np.array_equal(session._displacement.position, np.zeros(3))  # the stick recentred
    tab.drag("end")  # letting go of the gizmo keeps a hold by numbers
    assert session.holder == "client-4"
    tab.gui.controls["hold by numbers"].value = False
    assert session.holder is None


def test_a_closed_tab_releases_the_handle_and_other_holders_are_named() -> None:
    session = _session()
    tabs = TabHandles(session, GuiValues())
    one, two = _connect(tabs, 1), _connect(tabs, 2)
    one.drag("start")
    tabs.disconnect(one)
    assert session.holder is None and 1 not in tabs and "free" in two.status
    assert session.set_ghost(True)
    tabs.refresh()
    assert "ghost operator drives" in two.status and two.gizmo.disable_axes
    session.set_ghost(False)
    assert session.grab(SPACEMOUSE)
    tabs.refresh()
    assert "SpaceMouse drives" in two.status


def test_gui_values_tell_the_servers_assignments_from_the_pages_per_thread() -> None:
    values = GuiValues()
    control = Control(0)
    seen: list[bool] = []
    inside, release = threading.Event(), threading.Event()

    def handler(event: Any) -> None:
        seen.append(values.from_page())
        inside.set()
        release.wait(5.0)

    control.on_update(handler)
    control.value = 1  # a change in the page
    assert seen == [True]
    inside.clear()
    worker = threading.Thread(target=values.assign, args=(control, 2))
    worker.start()
    assert inside.wait(5.0)
    assert values.from_page()  # another thread (another callback) is not quieted
    release.set()
    worker.join(5.0)
    assert seen == [True, False] and control.value == 2 and values.from_page()

    class Broken:
        @property
        def value(self) -> int:
            return 0

        @value.setter
        def value(self, new: int) -> None:
            raise RuntimeError("the page is gone")

    with pytest.raises(RuntimeError):
        values.assign(Broken(), 3)
    assert values.from_page()  # a failed assignment does not leave the handlers muted
