"""Dead-man watchdog of the teleoperation input (pure: the caller passes the clock).

The input is *live* only while it is armed (someone holds the handle) and its last sign of
life (a handle update or a heartbeat answered by the holder's browser) is at most ``timeout``
seconds old. The control loop asks :meth:`Watchdog.live` once per tick and sends a zero master
twist from the first tick at which the answer is False: the input is zero at most ``timeout`` +
one control period after the last sign of life (docs/teleop.md, "Watchdog").
"""

from __future__ import annotations

import math
import threading

from hsc.validation import require_positive

__all__ = ["Watchdog"]


class Watchdog:
    """Times the holder's signs of life.

    Args:
        timeout: longest accepted silence [s] > 0.
    """

    def __init__(self, timeout: float) -> None:
        require_positive("Watchdog", "timeout", timeout)
        self.timeout = float(timeout)
        self._lock = threading.Lock()
        self._armed = False
        self._last = -math.inf  # [s] time of the last sign of life
        self._was_live = False
        self.trips = 0  # live -> not live transitions caused by silence (not by disarm)

    def arm(self, now: float) -> None:
        """Start watching (the handle was grabbed); counts as a sign of life."""
        with self._lock:
            self._armed = True
            self._last = float(now)

    def disarm(self) -> None:
        """Stop watching (released or disconnected): the input is not live."""
        with self._lock:
            self._armed = False
            self._was_live = False

    def feed(self, now: float) -> None:
        """A sign of life at ``now`` [s] (ignored while disarmed; time never runs back)."""
        with self._lock:
            if self._armed:
                self._last = max(self._last, float(now))

    @property
    def armed(self) -> bool:
        return self._armed

    def silence(self, now: float) -> float:
        """Seconds since the last sign of life (inf when never fed)."""
        return float(now) - self._last

    def live(self, now: float) -> bool:
        """True iff armed and the last sign of life is at most ``timeout`` old."""
        with self._lock:
            ok = self._armed and (float(now) - self._last) <= self.timeout + 1e-9  # float slack
            if self._was_live and not ok and self._armed:
                self.trips += 1
            self._was_live = ok
            return ok
