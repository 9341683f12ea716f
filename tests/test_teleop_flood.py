"""A flood of slider updates from an authenticated tab does not stall the control loop: 20,000
updates over the page's websocket within about a second are coalesced (the latest value wins) before
viser handles them and again off the loop's path (hsc.teleop.ws_coalesce, hsc.teleop.tuning_queue);
the loop's ticks over the flood are compared with a quiet window of the same length."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest

from hsc.teleop import TeleopConfig, TeleopSession

FLOOD = 20_000
KEY = "control.k_M"


@pytest.fixture(scope="module")
def app(system, tmp_path_factory) -> Iterator[object]:
    pytest.importorskip("viser")
    from hsc.teleop.app import TeleopApp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    session = TeleopSession(TeleopConfig(condition="THR"), system=system)
    teleop = TeleopApp(session, port=port, camera_image=False, params_dir=tmp_path_factory.mktemp("p") / "params")
    teleop.start()
    yield teleop
    teleop.stop()


# The tab, in a process of its own as a browser is: it registers as viser registers a browser (on
# its first camera message), waits for the word to go, sends the updates as fast as it can, and
# says how long the sending took.
TAB = r"""
import sys, time
import msgspec, viser
from viser import _messages
from websockets.sync.client import connect

url, origin, uuid, n = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
ws = connect(url, origin=origin, subprotocols=[f"viser-v{viser.__version__}"], open_timeout=10, max_size=None,
             max_queue=None)
camera = _messages.ViewerCameraMessage(wxyz=(1.0, 0.0, 0.0, 0.0), position=(1.0, 1.0, 1.0), fov=1.0, near=0.01,
                                       far=100.0, image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0),
                                       up_direction=(0.0, 0.0, 1.0))
ws.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
frames = [msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid,
                                  "updates": {"value": 1.0 if k % 2 else 1.5}}) for k in range(n)]
frames.append(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": 1.25}}))
print("ready", flush=True)
sys.stdin.readline()
start = time.monotonic()
for frame in frames:
    ws.send(frame)
print(f"sent {time.monotonic() - start:.3f}", flush=True)
sys.stdin.readline()
ws.close()
"""


WINDOW = 3.0  # [s] of wall time the loop is watched, from the flood's first update


def _counts(app) -> tuple[int, int, float]:
    return app.loop.ticks, app.loop.overruns, app.session.snapshot().t


def _window(app, seconds: float = WINDOW) -> dict[str, float]:
    """The loop's ticks, late ticks and simulated seconds over ``seconds`` of wall time."""
    ticks, late, t = _counts(app)
    time.sleep(seconds)
    return _since(app, ticks, late, t)


def _since(app, ticks: int, late: int, t: float) -> dict[str, float]:
    now_ticks, now_late, now_t = _counts(app)
    return {"ticks": now_ticks - ticks, "late": now_late - late, "simulated_s": round(now_t - t, 3)}


def flood(app, n: int = FLOOD) -> dict[str, object]:
    """A tab sends ``n`` updates of one slider as the page would (GuiUpdateMessage over the websocket,
    as fast as it can), alternating two valid values, then 1.25. The loop's numbers over WINDOW from the
    first update, beside a quiet window of the same length just before, and when 1.25 was in force."""
    import subprocess
    import sys

    uuid = app.controls._sliders[KEY]._impl.uuid
    tab = subprocess.Popen([sys.executable, "-c", TAB, f"ws://127.0.0.1:{app.port}/{app.token}",
                            f"http://127.0.0.1:{app.port}", uuid, str(n)], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True)
    try:
        assert tab.stdout is not None and tab.stdin is not None
        assert tab.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 10.0
        while not app.server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert app.server.get_clients(), "the tab did not register"
        time.sleep(0.5)  # the tab's set-up messages
        quiet = _window(app)
        before, start = _counts(app), time.monotonic()
        tab.stdin.write("go\n")
        tab.stdin.flush()
        sent = float(tab.stdout.readline().split()[1])
        in_force = None
        while time.monotonic() - start < WINDOW:
            if in_force is None and app.session.tuning.value(KEY) == 1.25:
                in_force = time.monotonic() - start
            time.sleep(0.005)
        flooded = _since(app, *before)
        tab.stdin.write("done\n")
        tab.stdin.flush()
    finally:
        tab.wait(10)
    return {"quiet": quiet, "flood": flooded, "sent_s": sent, "in_force_s": in_force,
            "final": app.session.tuning.value(KEY), "submitted": app.controls.tuning_queue.submitted}


def test_a_flood_of_slider_updates_does_not_slow_the_loop(app) -> None:
    from hsc.teleop.ws_coalesce import coalesced_count

    dropped = coalesced_count()
    result = flood(app)
    print(result)
    quiet, flooded = result["quiet"], result["flood"]
    assert result["final"] == 1.25 and result["in_force_s"] is not None  # the latest value wins, within the window
    assert coalesced_count() - dropped > FLOOD // 2  # most were overtaken, never handled
    # the loop keeps ticking: before the coalescing it stood still for the whole window (37 ticks in the 14 s
    # the page took to work through the flood, simulated time 0.37 s). What is left is the websocket's own
    # reading of 20,000 frames in the interpreter the loop shares (docs/teleop.md, "A flood of updates"):
    # a few tenths of a second here, more on a loaded machine, hence the margins
    assert flooded["ticks"] >= 0.4 * quiet["ticks"], result
    assert flooded["simulated_s"] >= 0.4 * quiet["simulated_s"], result


def test_the_queue_applies_the_latest_value_of_each_key() -> None:
    from hsc.teleop.tuning import TuningResult
    from hsc.teleop.tuning_queue import TuningQueue

    applied: list[tuple[str, object]] = []
    batches: list[list[TuningResult]] = []

    def apply(key: str, value: object) -> TuningResult:
        applied.append((key, value))
        return TuningResult(value != -1, key, 0.0, "")

    queue = TuningQueue(apply, batches.append)
    for k in range(1000):
        queue.submit("a", k)
        queue.submit("b", -k)
    queue.submit("a", 1000)
    assert queue.run_batch() and applied == [("b", -999), ("a", 1000)]  # the order each was last changed
    assert queue.coalesced == 1999 and len(batches) == 1
    queue.start()
    try:
        queue.submit("a", -1)
        assert queue.flush(5.0) and applied[-1] == ("a", -1) and not batches[-1][0].ok
    finally:
        queue.stop()


def test_merge_keeps_the_last_update_of_each_registered_slider() -> None:
    import msgspec

    from hsc.teleop.ws_coalesce import coalesce, merge

    coalesce("slider-1")

    def update(uuid: str, value: object, key: str = "value") -> bytes:
        return msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {key: value}})

    camera = msgspec.msgpack.encode({"type": "ViewerCameraMessage"})
    raw = [update("slider-1", 1.0), update("button", True), camera, update("slider-1", 2.0), update("button", True),
           update("slider-1", 3.0, "disabled"), b"\xc1"]  # the last: not msgpack, left to viser
    assert merge(raw) == raw[1:]
    assert merge([update("slider-1", 1.0)]) == [update("slider-1", 1.0)]
