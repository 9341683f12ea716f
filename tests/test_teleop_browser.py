"""`hsc teleop` through a real browser (chromium driven by Playwright): the page, the handle, the watchdog.

Skipped when Playwright or chromium is missing (``HSC_CHROMIUM`` names another chromium binary).
One server and one browser serve the whole module; each test opens its own tab(s).

The page draws with WebGL, which a headless chromium without a GPU only offers through SwiftShader
(software); chromium means to require ``--enable-unsafe-swiftshader`` for it (Playwright passes it
too; named here so the tests do not depend on that), and :func:`_open` fails at once, with a clear
message, if the page has no WebGL. Software WebGL on a
loaded 2-core machine renders the page at 1-3 frames/s, and the viser client handles server
messages once per frame: every wait on the page is therefore a wait for a state with a deadline
of tens of seconds, never a fixed sleep.
"""

from __future__ import annotations

import io
import os
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = os.environ.get("HSC_CHROMIUM", "/usr/bin/chromium")
if not Path(CHROMIUM).exists():
    pytest.skip(f"no chromium at {CHROMIUM} (set HSC_CHROMIUM or install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")
pytest.importorskip("viser", reason="the viser package is not installed")

from hsc.params import SystemParams  # noqa: E402
from hsc.teleop.app import CAMERA_POSITION, STATION_POSITION, TeleopApp, client_holder  # noqa: E402
from hsc.teleop.config import TeleopConfig  # noqa: E402
from hsc.teleop.mapping import quaternion_to_matrix  # noqa: E402
from hsc.teleop.session import TeleopSession  # noqa: E402

VIEWPORT = {"width": 960, "height": 640}
SMALL_VIEWPORT = {"width": 720, "height": 480}
# software WebGL on a loaded machine answers at 1-3 frames/s, so the heartbeat round trip reaches
# 0.5 s: the longest timeout `hsc teleop` accepts keeps the tests free of spurious stops
# (docs/teleop.md, "Watchdog"); the stalled-tab test still bounds the detection by it
TIMEOUT = 2.0
# [s] deadline of a state the page must reach (a click answered, a tab loaded): generous, since a
# loaded software renderer takes seconds per round trip; a broken behaviour still fails, only later
PAGE = 60.0
LAUNCH_ARGS = [
    "--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
    # WebGL in software (SwiftShader through ANGLE), the only WebGL of a GPU-less machine
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(condition: Callable[[], object], timeout: float, what: str, period: float = 0.01) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture(scope="module")
def app(system, tmp_path_factory) -> Iterator[TeleopApp]:
    session = TeleopSession(TeleopConfig(condition="THR", watchdog_timeout=TIMEOUT), system=system)
    params_dir = tmp_path_factory.mktemp("teleop_params")
    # 5 scene updates per second: the software renderer draws fewer than that anyway
    teleop = TeleopApp(session, port=_free_port(), params_dir=params_dir, params_file="tuned.toml", push_hz=5.0)
    teleop.start()
    yield teleop
    teleop.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        yield b
        b.close()


@pytest.fixture()
def fresh(app: TeleopApp) -> TeleopApp:
    """Nobody holds the handle, the scene is at home."""
    holder = app.session.holder
    if holder is not None:
        app.session.release(holder)
    app.session.request_reset()
    _wait(lambda: app.session.snapshot() is not None and app.session.snapshot().message == "reset", PAGE, "reset")
    return app


def _open(browser: object, app: TeleopApp, viewport: dict[str, int] = VIEWPORT) -> tuple[object, int]:
    """A new tab on the app; returns (page, its client id) once its GUI is up."""
    before = set(app.server.get_clients())
    page = browser.new_page(viewport=viewport)  # type: ignore[attr-defined]
    page.set_default_timeout(PAGE * 1000)  # every click and fill: the page answers once per frame
    page.goto(app.url, timeout=PAGE * 1000)
    webgl = page.evaluate("() => !!document.createElement('canvas').getContext('webgl2')")
    assert webgl, f"chromium gives the page no WebGL (launch flags {LAUNCH_ARGS})"
    page.get_by_text("hold by numbers").wait_for(timeout=2 * PAGE * 1000)  # the first load compiles shaders
    _wait(lambda: set(app.server.get_clients()) - before, PAGE, "the tab to connect")
    cid = max(set(app.server.get_clients()) - before)
    _wait(lambda: cid in app.tabs, PAGE, "the tab's handle")
    return page, cid


@pytest.fixture(scope="module")
def main_tab(app: TeleopApp, browser: object) -> Iterator[tuple[object, int]]:
    """One tab shared by the tests that need not close theirs (a tab takes seconds to load)."""
    page, cid = _open(browser, app)
    yield page, cid
    page.close()


def _row_inputs(page: object, label: str) -> object:
    """The inputs of the GUI row labelled ``label``."""
    lab = page.locator("label", has_text=label).first  # type: ignore[attr-defined]
    return lab.locator("xpath=ancestor::div[contains(@style,'width')][1]/..").locator("input")


def _ticks_later(app: TeleopApp, n: int) -> object:
    start = app.session.snapshot().tick
    _wait(lambda: app.session.snapshot().tick >= start + n, 5.0, f"{n} control ticks")
    return app.session.snapshot()


def _hold_by_numbers(page: object, app: TeleopApp, cid: int, deflection: tuple[float, float, float]) -> None:
    _row_inputs(page, "hold by numbers").first.click()
    _wait(lambda: app.session.holder == client_holder(cid), PAGE, "the tab to hold the handle")
    boxes = _row_inputs(page, "deflection [m]")
    for i, value in enumerate(deflection):
        if value:
            boxes.nth(i).fill(str(value))
            boxes.nth(i).press("Enter")


def test_page_shows_the_scene(fresh: TeleopApp, main_tab: tuple[object, int], tmp_path: Path) -> None:
    import imageio.v3 as iio

    page, _ = main_tab
    shot = tmp_path / "teleop.png"

    def arms_drawn() -> tuple[float, int, int]:
        """(contrast, arm A pixels, arm B pixels) of the 3D view in a fresh screenshot."""
        page.screenshot(path=str(shot))
        img = iio.imread(io.BytesIO(shot.read_bytes()))[..., :3].astype(int)
        assert img.shape[:2] == (VIEWPORT["height"], VIEWPORT["width"])
        view = img[:, : int(0.6 * VIEWPORT["width"])]  # the 3D view (the panel is on the right)
        r, g, b = view[..., 0], view[..., 1], view[..., 2]
        orange = (r > 180) & (g > 90) & (g < 170) & (b < 90)  # arm A's links
        blue = (b > 150) & (r < 110) & (g < 150)  # arm B's links
        return float(view.std()), int(orange.sum()), int(blue.sum())

    # the first frames of a software renderer may still be empty: wait for the drawn scene
    end = time.monotonic() + PAGE
    contrast, orange, blue = arms_drawn()
    while not (contrast > 20.0 and orange > 300 and blue > 300) and time.monotonic() < end:
        contrast, orange, blue = arms_drawn()
    assert contrast > 20.0, f"the screenshot is blank: {shot}"
    assert orange > 300 and blue > 300, f"arms not visible in {shot} ({orange} and {blue} px)"
    print(f"screenshot: {shot}")


def test_dragging_the_gizmo_moves_the_gripper(fresh: TeleopApp, main_tab: tuple[object, int]) -> None:
    session = fresh.session
    page, cid = main_tab
    client = fresh.server.get_clients()[cid]
    _wait(lambda: np.allclose(client.camera.position, CAMERA_POSITION, atol=1e-3) and client.camera.image_width > 0,
          PAGE, "the tab's camera")
    cam = client.camera
    R_world_cam = quaternion_to_matrix(cam.wxyz)  # OpenCV camera axes: x right, y down, z forward
    focal = 0.5 * cam.image_height / np.tan(0.5 * cam.fov)  # [px]

    def pixel(p_world: np.ndarray) -> tuple[float, float]:
        p = R_world_cam.T @ (p_world - cam.position)
        return cam.image_width / 2 + focal * p[0] / p[2], cam.image_height / 2 + focal * p[1] / p[2]

    start, end = pixel(STATION_POSITION + [0.17, 0.0, 0.0]), pixel(STATION_POSITION + [0.30, 0.0, 0.0])
    x0 = session.snapshot().T_world_tcp[0, 3]
    page.mouse.move(*start)
    page.mouse.down()
    for i in range(1, 16):
        page.mouse.move(start[0] + (end[0] - start[0]) * i / 15, start[1] + (end[1] - start[1]) * i / 15)
        page.wait_for_timeout(20)
    _wait(lambda: session.holder == client_holder(cid), PAGE, "the drag to grab the handle")
    _wait(lambda: session.snapshot().u_m[0] > 0.02, PAGE, "a +x master twist from the drag")
    # hold the stick out until the gripper has gone 2 cm along +x (about 1 s at the drag's rate)
    _wait(lambda: session.snapshot().T_world_tcp[0, 3] - x0 > 0.02, PAGE, "the gripper to move along +x")
    page.mouse.up()
    _wait(lambda: session.holder is None, PAGE, "the release")
    snap = _ticks_later(fresh, 2)
    assert np.all(snap.u_m == 0) and np.all(snap.qdot_a_cmd == 0)


def test_a_stalled_tab_trips_the_watchdog(fresh: TeleopApp, main_tab: tuple[object, int]) -> None:
    session = fresh.session
    page, cid = main_tab
    _hold_by_numbers(page, fresh, cid, (0.04, 0.0, 0.0))
    _wait(lambda: (snap := session.snapshot()).live and snap.u_m[0] > 0, PAGE, "live input")
    trips = session.watchdog.trips
    cdp = page.context.new_cdp_session(page)
    paused_at: list[float] = []
    cdp.on("Debugger.paused", lambda _event: paused_at.append(time.monotonic()))
    cdp.send("Debugger.enable")
    try:
        # the page's JavaScript stops at its next statement (the next frame, seconds away on a loaded
        # machine): no heartbeat answers from then on, so the stall is timed from the paused event
        cdp.send("Debugger.pause")
        end = time.monotonic() + PAGE
        while not paused_at and time.monotonic() < end:
            page.wait_for_timeout(10)  # lets Playwright deliver the event; runs nothing in the page
        assert paused_at, "the page's JavaScript never paused"
        _wait(lambda: not session.snapshot().live, TIMEOUT + 5.0, "the watchdog")
        # the stop comes TIMEOUT after the page's last answer (a frame or more before the paused
        # event reaches us, on a loaded machine), so it is timed from that answer to the stopped
        # tick (its wall clock: this thread may run late); 1 s covers a loaded machine's late ticks,
        # a watchdog waiting twice its timeout still fails
        snap = session.snapshot()
        now = time.monotonic()
        silence = session.watchdog.silence(now) - (now - snap.wall)
        assert np.all(snap.u_m == 0) and np.all(snap.qdot_a_cmd == 0)
        assert session.holder == client_holder(cid) and session.watchdog.trips == trips + 1
        assert TIMEOUT <= silence <= TIMEOUT + 1.0, f"the arm stopped {silence:.2f} s after the last sign of life"
    finally:
        if paused_at:
            cdp.send("Debugger.resume")
        cdp.send("Debugger.disable")
        cdp.detach()
    _wait(lambda: session.snapshot().live, PAGE, "the input to come back after the stall")
    _row_inputs(page, "hold by numbers").first.click()  # let go
    _wait(lambda: session.holder is None, PAGE, "the release")


def test_invalid_slider_value_is_refused_in_the_page(fresh: TeleopApp, main_tab: tuple[object, int]) -> None:
    session = fresh.session
    page, _ = main_tab
    page.get_by_text("Tuning").first.click()  # open the folder
    box = _row_inputs(page, "k_M (eqs 15-17)").nth(1)
    box.wait_for(timeout=PAGE * 1000)
    old = session.tuning.params.control.k_M
    box.fill("0")
    box.press("Enter")
    page.get_by_text("refused").first.wait_for(timeout=PAGE * 1000)
    _wait(lambda: box.input_value() == f"{old:g}", PAGE, "the slider to revert")
    assert session.tuning.params.control.k_M == old
    box.fill("1.5")
    box.press("Enter")
    _wait(lambda: session.tuning.params.control.k_M == 1.5, PAGE, "a valid value to be accepted")
    # the hook the slider calls, directly: refused, slider put back
    assert not fresh.apply_slider("control.d_th", 0.01)
    assert fresh.controls._sliders["control.d_th"].value == session.tuning.params.control.d_th
    page.get_by_text("save parameters").click()
    saved = fresh.params_dir / "tuned.toml"
    _wait(saved.exists, PAGE, "the parameter file")
    assert SystemParams.load(saved).control.k_M == 1.5
    assert fresh.apply_slider("control.k_M", old)


def test_a_second_tab_is_read_only_and_closing_the_holding_tab_stops_the_arms(
        fresh: TeleopApp, main_tab: tuple[object, int], browser: object) -> None:
    session = fresh.session
    first, cid1 = main_tab
    second, cid2 = _open(browser, fresh, SMALL_VIEWPORT)  # software WebGL: a small canvas renders faster
    _hold_by_numbers(first, fresh, cid1, (0.0, 0.0, 0.0))
    _row_inputs(second, "hold by numbers").first.click()
    second.get_by_text("read-only").first.wait_for(timeout=PAGE * 1000)
    _wait(lambda: not _row_inputs(second, "hold by numbers").first.is_checked(), PAGE, "the refused checkbox")
    assert session.holder == client_holder(cid1)
    # the ghost switch is no way around the single holder: ticking it in the second tab is refused
    _row_inputs(second, "ghost (simulated operator drives)").first.click()
    second.get_by_text("ghost refused").first.wait_for(timeout=PAGE * 1000)
    _wait(lambda: not _row_inputs(second, "ghost (simulated operator drives)").first.is_checked(), PAGE,
          "the refused ghost checkbox")
    assert session.holder == client_holder(cid1) and not session.ghost
    _row_inputs(first, "hold by numbers").first.click()  # the first tab lets go
    _wait(lambda: session.holder is None, PAGE, "the first tab's release")
    # now the second tab takes the free handle, drives arm A up, and is closed while driving
    z0 = session.snapshot().T_world_tcp[2, 3]
    _hold_by_numbers(second, fresh, cid2, (0.0, 0.0, 0.04))
    _wait(lambda: session.snapshot().T_world_tcp[2, 3] - z0 > 0.02, PAGE, "the gripper to rise")
    # the same condition, read from one snapshot and given a moment: a loaded browser's heartbeat can
    # arrive a little late, and the two separate snapshots of the former check could straddle that gap
    _wait(lambda: (snap := session.snapshot()).live and snap.u_m[2] > 0, PAGE, "the second tab's live drive")
    second.close()
    _wait(lambda: session.holder is None, PAGE, "the disconnect")
    snap = _ticks_later(fresh, 2)
    assert not snap.live and np.all(snap.u_m == 0) and np.all(snap.qdot_a_cmd == 0)
    _wait(lambda: np.abs(session.snapshot().qdot_a).max() < 0.02, 5.0, "arm A to stand still")
