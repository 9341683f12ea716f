"""GUI values the server sets itself, told apart from the page's own changes.

viser runs a control's update handler for every change of its value, the server's too. The
server sets values (a refused slider put back, the ghost checkbox following the session, ...)
through :meth:`GuiValues.assign`, and a handler asks :meth:`GuiValues.from_page` to act only on
what a person changed in the page.
"""

from __future__ import annotations

import threading
from typing import Any

__all__ = ["GuiValues"]


class GuiValues:
    """Server-side assignment of GUI values without running our own handlers (module docstring)."""

    def __init__(self) -> None:
        self._quiet = threading.local()  # set while the server itself assigns a value, per thread

    def assign(self, handle: Any, value: Any) -> None:
        """Set ``handle.value`` from the server without running our own handler for it."""
        self._quiet.on = True
        try:
            handle.value = value
        finally:
            self._quiet.on = False

    def from_page(self) -> bool:
        """Whether the change being handled came from the page (not from :meth:`assign`)."""
        return not getattr(self._quiet, "on", False)
