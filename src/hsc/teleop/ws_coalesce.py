"""The page's websocket messages coalesced before viser handles them: a flood of slider values from
a tab becomes its latest value per slider.

viser handles every incoming message on its event loop: it decodes it, updates the GUI element,
echoes the value to the other tabs and runs the element's update callbacks on its worker pool,
some tens of microseconds of interpreter time per message. 20,000 updates of one slider within a
second (a hostile or broken tab; a dragged slider sends one per pixel) kept the interpreter busy
for seconds and the control loop, which needs it too, fell behind.

:func:`coalescing_consumer` replaces viser's per-connection consumer (installed with the access
guard, :mod:`hsc.teleop.access`): it takes every message that has already arrived on the
connection (up to :data:`BATCH`), and of the value updates of the elements registered with
:func:`coalesce` (the tuning sliders) keeps only the last one per element, in its place among the
others. Every other message (buttons, the camera, the handle's gizmo) is handled as before, in its
order. While messages keep waiting after a batch (a flood), the consumer rests :data:`PAUSE`
before the next, which leaves the interpreter to the control loop and makes the sender wait. The
latest value wins, as if the dropped ones had been applied and overwritten; what the
page and the other tabs see is the same.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["BATCH", "coalesce", "coalesced_count", "coalescing_consumer", "merge"]

BATCH = 4096  # most messages taken off one connection at a time
PAUSE = 0.005  # [s] the consumer's rest after a batch while more messages wait: a flood's pace

_lock = threading.Lock()
_uuids: set[str] = set()
_dropped = [0]


def coalesce(uuid: str) -> None:
    """Let the value updates of the GUI element ``uuid`` be coalesced (the latest wins)."""
    with _lock:
        _uuids.add(uuid)


def coalesced_count() -> int:
    """Updates overtaken by a later one of the same element and never handled (since the start)."""
    return _dropped[0]


def _key(raw: bytes) -> str | None:
    """The element of a coalescable value update (its raw message, decoded by msgspec alone: a tenth
    of viser's full decoding, which only the kept messages get), else None."""
    import msgspec

    try:
        mapping = msgspec.msgpack.decode(raw)
    except msgspec.DecodeError:
        return None  # viser's own decoding says what is wrong
    if not isinstance(mapping, dict) or mapping.get("type") != "GuiUpdateMessage":
        return None
    uuid, updates = mapping.get("uuid"), mapping.get("updates")
    if isinstance(uuid, str) and uuid in _uuids and isinstance(updates, dict) and set(updates) == {"value"}:
        return uuid
    return None


def merge(raw: list[bytes]) -> list[bytes]:
    """The raw messages ``raw`` without the value updates a later one of the same registered element
    overtakes."""
    if len(raw) == 1:
        return raw
    last: dict[str, int] = {}
    keys = [_key(m) for m in raw]
    for i, key in enumerate(keys):
        if key is not None:
            last[key] = i
    kept = [m for i, (m, key) in enumerate(zip(raw, keys, strict=True)) if key is None or last[key] == i]
    _dropped[0] += len(raw) - len(kept)
    return kept


def coalescing_consumer() -> Callable[..., Any]:
    """viser's ``_message_consumer(websocket, handle_message, message_class)`` with :func:`merge` on
    what has arrived (a text frame, which viser's own refused with an assertion, is skipped)."""

    async def _message_consumer(websocket: Any, handle_message: Callable[[Any], None], message_class: Any) -> None:
        frames = getattr(getattr(websocket, "recv_messages", None), "frames", None)  # arrived, not yet taken
        while True:
            raw = [await websocket.recv()]
            while frames is not None and len(frames) and len(raw) < BATCH:
                raw.append(await websocket.recv())  # already there: returns without waiting
            for data in merge([r for r in raw if isinstance(r, bytes)]):
                handle_message(message_class.deserialize(data))
            if len(raw) > 1 and frames is not None and len(frames):
                # a flood: rest, so the interpreter goes to the control loop; meanwhile the messages wait in
                # the connection's buffer (then in the socket's: the sender slows down) and merge in bigger batches
                await asyncio.sleep(PAUSE)

    return _message_consumer
