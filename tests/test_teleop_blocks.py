"""`hsc teleop` shows arm A's joints at a limit (``Command.blocks``): the session carries them in
its snapshot, the page writes one line per joint and colours the link the joint moves, red while
the joint blocks a commanded direction, yellow while the autonomy yields to it, and puts the
model colour back once the joint leaves the limit.

The session is driven into the limits through its real input (a held handle), and the page's
scene and controls are built on a real viser server in this process (no browser: the state
checked is the one the server sends to every tab).
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viser package is not installed")

import viser  # noqa: E402

from hsc.control.joint_limit_yield import JointBlock  # noqa: E402
from hsc.teleop.config import TeleopConfig  # noqa: E402
from hsc.teleop.geometry import (  # noqa: E402
    BLOCKED_RGB,
    NO_BLOCKS,
    YIELDED_RGB,
    block_colours,
    block_text,
    joint_link_geoms,
    scene_geoms,
)
from hsc.teleop.gui_values import GuiValues  # noqa: E402
from hsc.teleop.mapping import HandlePose  # noqa: E402
from hsc.teleop.page_controls import ControlPanel  # noqa: E402
from hsc.teleop.page_scene import SceneView  # noqa: E402
from hsc.teleop.param_files import ParamFolder  # noqa: E402
from hsc.teleop.session import TeleopSession  # noqa: E402
from hsc.teleop.snapshot import Snapshot  # noqa: E402
from hsc.teleop.spacemouse import SpaceMouseInput  # noqa: E402

WHO = "client-1"
UP = HandlePose(np.array([0.0, 0.0, 0.18]), np.zeros(3))  # full deflection: v_z = +0.1 m/s
DOWN = HandlePose(np.array([0.0, 0.0, -0.18]), np.zeros(3))


def test_block_text_and_colours() -> None:
    blocking = JointBlock(4, "joint5", "upper", ("v_z",), False)
    yielding = JointBlock(2, "joint3", "upper", (), True)
    assert block_text(()) == NO_BLOCKS
    assert block_text((blocking, yielding)) == (
        "**arm A joint 5 (joint5) at its upper limit blocks the commanded v_z**\n\n"
        "arm A joint 3 (joint3) at its upper limit: the autonomous part of the law yields to it")
    assert block_colours((blocking, yielding)) == {4: BLOCKED_RGB, 2: YIELDED_RGB}
    assert block_colours(()) == {}
    # a joint named twice (should it be) is red as soon as one of its entries blocks a direction
    assert block_colours((JointBlock(4, "joint5", "upper", (), True), blocking)) == {4: BLOCKED_RGB}


def test_each_joint_colours_the_link_it_moves(paper_session: TeleopSession) -> None:
    model = paper_session.model
    links = joint_link_geoms(model, paper_session.plant.scene.arm_a.qpos)
    assert len(links) == 6
    for k, geoms in enumerate(links):
        assert geoms.size >= 1
        assert {model.geom(int(g)).name.rsplit("/", 1)[0] for g in geoms} == {f"A/link{k + 1}"}
    # the colours of a joint at a limit stand apart from the link's own colour and from each other
    for rgb in (BLOCKED_RGB, YIELDED_RGB):
        for geoms in links:
            own = 255 * model.geom_rgba[geoms, :3]
            assert np.linalg.norm(own - np.array(rgb), axis=1).min() > 80
    assert np.linalg.norm(np.subtract(BLOCKED_RGB, YIELDED_RGB)) > 80
    drawn = {g.geom for g in scene_geoms(model)}
    assert all(int(g) in drawn for geoms in links for g in geoms)  # the page draws every one of them


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def paper_session() -> TeleopSession:
    """The session ``hsc teleop`` runs (the paper's scene with the study's parameters)."""
    return TeleopSession(TeleopConfig(condition="T", watchdog_timeout=0.05))


@pytest.fixture(scope="module")
def page(paper_session: TeleopSession, tmp_path_factory: pytest.TempPathFactory) -> Iterator[
        tuple[SceneView, ControlPanel]]:
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        scene = SceneView(server, paper_session)
        panel = ControlPanel(server, paper_session, GuiValues(),
                             params_folder=ParamFolder(Path(tmp_path_factory.mktemp("p")) / "params"),
                             params_file="tuned.toml", spacemouse=SpaceMouseInput(paper_session),
                             hide_spheres=scene.hide_spheres, handle_changed=lambda: None)
        yield scene, panel
    finally:
        server.stop()


def _drive_until(s: TeleopSession, displacement: HandlePose, t: float, ticks: int,
                 done: object) -> tuple[float, Snapshot]:
    """Hold the handle at ``displacement`` until ``done(snapshot)`` or ``ticks`` ticks."""
    snap = s.snapshot()
    for _ in range(ticks):
        t += s.rates.control_dt
        s.update_handle(WHO, displacement, t)
        snap = s.tick(t)
        if done(snap):  # type: ignore[operator]
            break
    assert snap is not None
    return t, snap


def _display(page: tuple[SceneView, ControlPanel], snap: Snapshot) -> None:
    """What the display thread does with a new snapshot (hsc.teleop.app)."""
    scene, panel = page
    scene.push(snap)
    panel.show_blocks(snap)


def _model_colours(s: TeleopSession) -> list[list[tuple[int, int, int]]]:
    rgba = s.model.geom_rgba
    return [[tuple(int(round(255 * float(c))) for c in rgba[int(g)][:3]) for g in geoms]  # type: ignore[misc]
            for geoms in joint_link_geoms(s.model, s.plant.scene.arm_a.qpos)]


def test_a_blocking_joint_is_shown_in_red_and_its_colour_comes_back(
        paper_session: TeleopSession, page: tuple[SceneView, ControlPanel]) -> None:
    s = paper_session
    s.set_condition("T")
    s.request_reset()
    scene, panel = page
    normal = _model_colours(s)
    snap = s.tick(0.0)
    _display(page, snap)
    assert snap.blocks == () and panel._blocks.content == NO_BLOCKS
    assert [scene.link_colours(j) for j in range(6)] == normal
    assert s.grab(WHO, 0.0)
    # eq 8 straight up from home: the wrist (joint 5) reaches its upper limit and blocks v_z
    t, snap = _drive_until(s, UP, 0.0, 400, lambda snap: bool(snap.blocks))
    assert [(b.joint, b.limit, b.directions, b.autonomy_yielded) for b in snap.blocks] == [
        (4, "upper", ("v_z",), False)]
    _display(page, snap)
    assert panel._blocks.content == "**arm A joint 5 (joint5) at its upper limit blocks the commanded v_z**"
    assert scene.link_colours(4) == [BLOCKED_RGB] * len(normal[4])
    assert [scene.link_colours(j) for j in range(6) if j != 4] == [c for j, c in enumerate(normal) if j != 4]
    # let go: nothing is commanded, nothing blocked, the wrist is drawn as before
    s.release(WHO)
    snap = s.tick(t + s.rates.control_dt)
    assert snap.blocks == ()
    _display(page, snap)
    assert panel._blocks.content == NO_BLOCKS
    assert [scene.link_colours(j) for j in range(6)] == normal


def test_a_joint_the_autonomy_yields_to_is_shown_in_yellow(
        paper_session: TeleopSession, page: tuple[SceneView, ControlPanel]) -> None:
    s = paper_session
    s.set_condition("S")
    s.request_reset()
    scene, panel = page
    normal = _model_colours(s)
    t = 10.0
    s.tick(t)
    assert s.grab(WHO, t)
    # shared control (far phase) straight down from home: the elbow (joint 3) nears its upper
    # limit, and the autonomy yields so the descent goes on
    t, snap = _drive_until(s, DOWN, t, 500,
                           lambda snap: any(b.autonomy_yielded and not b.directions for b in snap.blocks))
    yielded = [b for b in snap.blocks if b.autonomy_yielded and not b.directions]
    assert yielded and yielded[0].joint == 2
    _display(page, snap)
    assert yielded[0].describe() in panel._blocks.content
    assert "the autonomous part of the law yields to it" in panel._blocks.content
    expected = block_colours(snap.blocks)
    for j in range(6):
        assert scene.link_colours(j) == ([expected[j]] * len(normal[j]) if j in expected else normal[j])
    assert scene.link_colours(2) == [YIELDED_RGB] * len(normal[2])
    # back up, away from the limit: once no joint is at a limit the arm is drawn as before
    t, snap = _drive_until(s, UP, t, 300, lambda snap: not snap.blocks)
    assert snap.blocks == ()
    _display(page, snap)
    assert [scene.link_colours(j) for j in range(6)] == normal and panel._blocks.content == NO_BLOCKS
    s.release(WHO)
    s.request_reset()
    s.set_condition("T")
