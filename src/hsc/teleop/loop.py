"""The real-time control thread: :meth:`TeleopSession.tick` at the control rate, independent of
the browser (which only reads snapshots at its own, lower rate).

Ticks are scheduled on a fixed grid of the monotonic clock (``t_k = t_0 + k T``); a tick that
starts late is counted as an overrun, and after more than :data:`MAX_BEHIND` periods of delay the
grid restarts from now (simulated time then falls behind the wall clock instead of the loop
trying to catch up in a burst).
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable

from hsc.teleop.session import TeleopSession
from hsc.teleop.snapshot import Snapshot
from hsc.validation import require_positive

__all__ = ["MAX_BEHIND", "ControlLoop"]

MAX_BEHIND = 5  # [periods] of lateness after which the schedule restarts


class ControlLoop:
    """Runs ``session.tick`` every ``period`` seconds (default: the session's control period)
    in a daemon thread. ``on_tick(snapshot)`` is called after every tick, in that thread.
    """

    def __init__(self, session: TeleopSession, period: float | None = None,
                 on_tick: Callable[[Snapshot], None] | None = None) -> None:
        self.session = session
        self.period = float(period) if period is not None else session.rates.control_dt
        require_positive("ControlLoop", "period", self.period)
        self.on_tick = on_tick
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.ticks = 0
        self.overruns = 0  # ticks started more than one period late
        self.resyncs = 0
        self.max_tick_time = 0.0  # [s] longest tick computation
        self.last_tick_time = 0.0  # [s]
        self.error: str | None = None  # traceback of an unexpected exception (the loop then stops)

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="hsc-teleop-control", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        T = self.period
        next_t = time.monotonic()
        while not self._stop.is_set():
            start = time.monotonic()
            if start - next_t > T:
                self.overruns += 1
            if start - next_t > MAX_BEHIND * T:
                self.resyncs += 1
                next_t = start
            try:
                snap = self.session.tick(start)
                if self.on_tick is not None:
                    self.on_tick(snap)
            except Exception:  # a bug: record it and stop ticking (the simulated arms then stand still)
                self.error = traceback.format_exc()
                self._stop.set()
                break
            elapsed = time.monotonic() - start
            self.last_tick_time = elapsed
            self.max_tick_time = max(self.max_tick_time, elapsed)
            self.ticks += 1
            next_t += T
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
