"""``hsc run --device-option KEY=VALUE``: one keyword option of the device backend from the command
line, as the ``[device]`` table of ``--ros2-config`` gives them (the command line wins).

VALUE is read as a TOML value (``1``, ``true``, ``0.02``, ``"omega.6"``, ``[[1, 0, 0], [0, 1, 0],
[0, 0, 1]]``); what is not TOML is kept as text (``profile=omega.6``, a file name), and ``none``
is None (``gripper_button=none``: no gripper button).
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from typing import Any

from hsc.errors import InvalidParameter

__all__ = ["device_options"]


def _value(text: str) -> Any:
    if text.strip().lower() in ("none", "null"):
        return None
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def device_options(items: Iterable[str] | None, device: str = "") -> dict[str, Any]:
    """``["KEY=VALUE", ...]`` -> ``{KEY: value}``; InvalidParameter (one line) for an item without
    ``=``, a key that is not a name, a key given twice, or options for ``--device sim``."""
    options: dict[str, Any] = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise InvalidParameter(f"--device-option {item!r}: give KEY=VALUE (e.g. clutch_button=1)")
        if key in options:
            raise InvalidParameter(f"--device-option {key} is given twice")
        options[key] = _value(text)
    if options and device == "sim":
        raise InvalidParameter("--device-option is for a device backend (forcedimension, spacemouse, ros2); "
                               "--device sim, the simulated participant, takes none")
    return options
