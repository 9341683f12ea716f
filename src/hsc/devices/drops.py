"""Incoming messages a ROS 2 backend drops: counted, flagged, and logged at a bounded rate.

A backend checks every sample it receives (a twist, a point, a joint state) against the bounds the
controller itself enforces (:data:`hsc.control.guard.INPUT_BOUND` for twists and points,
:data:`hsc.validation.JOINT_BOUND` for joint positions), so that no finite but absurd value reaches
the controller, which would refuse it and end the run. A message that fails is dropped, never
fatal: the sample in force stays the previous one, whose age keeps growing, so a stream of only bad
messages ages out and counts as a lost device (zero twist and cue, arm A stopped) or a lost robot
(both arms stopped), as a silent stream does.

:class:`Drops` keeps the count (``count``), why the last was dropped (``last``), whether the newest
message of the stream was dropped (``dropping``, the status flag; cleared by the next good one) and
logs one warning line at most every :data:`LOG_INTERVAL` seconds with the number dropped since the
previous line, so a flood of bad messages cannot flood the log.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

__all__ = ["LOG_INTERVAL", "Drops", "ReportsDrops"]

LOG_INTERVAL = 1.0  # [s] at most one log line per backend this often


class Drops:
    """``Drops(logger, clock=time.monotonic, interval=LOG_INTERVAL)``: the dropped messages of one backend."""

    def __init__(self, logger: logging.Logger, clock: Callable[[], float] = time.monotonic,
                 interval: float = LOG_INTERVAL) -> None:
        self.logger = logger
        self.interval = float(interval)
        self._clock = clock
        self._lock = threading.Lock()
        self.count = 0  # messages dropped since the start
        self.last: str | None = None  # why the last one was dropped
        self.dropping = False  # the newest message was dropped (the status flag)
        self.logged_lines = 0
        self._logged_at = -math.inf
        self._logged_count = 0

    def drop(self, why: str) -> None:
        """Count one dropped message; log ``why`` unless a line went out less than ``interval`` ago."""
        with self._lock:
            self.count += 1
            self.last = why
            self.dropping = True
            now = self._clock()
            if now - self._logged_at < self.interval:
                return
            since = self.count - self._logged_count
            self._logged_at, self._logged_count = now, self.count
            self.logged_lines += 1
        self.logger.warning("%s; %d message%s dropped since the last such line, %d in all", why, since,
                            "" if since == 1 else "s", self.count)

    def accept(self) -> None:
        """The newest message was good: the flag goes down (the count stays)."""
        self.dropping = False


class ReportsDrops:
    """What a backend with a :class:`Drops` (``self.drops``) says of its dropped messages."""

    drops: Drops

    @property
    def rejection(self) -> str | None:
        """Why the last dropped message was dropped, or None."""
        return self.drops.last

    @property
    def rejected_count(self) -> int:
        """Messages dropped since the start."""
        return self.drops.count

    @property
    def dropping(self) -> bool:
        """Whether the newest message was dropped (the status flag; a good one clears it)."""
        return self.drops.dropping
