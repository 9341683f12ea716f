"""Slider changes coalesced off the control loop's path: the latest value of each key wins.

A tab can send thousands of slider updates a second (a dragged slider sends one per pixel; a
hostile tab, 20,000 in a second). Applying each where it arrives, on viser's worker pool, validated
every one under the session's lock (about 0.5 ms each) and rebuilt the controller at the next
tick: the pool's threads held the lock and the interpreter while the control loop waited, and
the loop fell behind (126 late ticks, simulated time 1.6 s in 10.2 s of wall time).

:meth:`TuningQueue.submit` only records the value (a dict entry under a small lock) and wakes one
worker thread. The worker takes what has accumulated, applies the latest value of each key
through the session (validation, revert on refusal), reports the results once for the batch, and
then waits at least ``interval`` (:data:`INTERVAL`, 50 ms) before the next batch. So however many
updates arrive, at most one validation per key and one controller rebuild reach the loop per
interval; the values that were overtaken are counted (``coalesced``) and never applied.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from hsc.teleop.tuning import TuningResult

__all__ = ["INTERVAL", "TuningQueue"]

INTERVAL = 0.05  # [s] least time between two batches of applied changes


class TuningQueue:
    """``TuningQueue(apply, on_results=None, interval=INTERVAL)``: ``apply(key, value)`` validates and
    applies one change (:meth:`hsc.teleop.session_input.SessionInput.apply_tuning`); ``on_results(results)``
    gets each batch's results, in the worker thread. :meth:`start` the worker, :meth:`stop` it."""

    def __init__(self, apply: Callable[[str, object], TuningResult],
                 on_results: Callable[[list[TuningResult]], None] | None = None, interval: float = INTERVAL) -> None:
        self._apply = apply
        self._on_results = on_results
        self.interval = float(interval)
        self._lock = threading.Lock()
        self._pending: dict[str, object] = {}
        self._busy = False
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._idle = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self.submitted = 0  # values submitted
        self.applied = 0  # values applied (the latest of each key per batch)
        self.batches = 0
        self.error: str | None = None  # an unexpected exception of a batch (the worker goes on)

    @property
    def coalesced(self) -> int:
        """Values overtaken by a later one of the same key before they were applied."""
        with self._lock:
            return self.submitted - self.applied - len(self._pending)

    def submit(self, key: str, value: object) -> None:
        """Record ``value`` for ``key`` (replacing one not yet applied) and wake the worker. Cheap: any thread."""
        with self._lock:
            self._pending.pop(key, None)  # re-inserted last: the batch applies keys in the order last changed
            self._pending[key] = value
            self.submitted += 1
        self._wake.set()

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="hsc-teleop-tuning", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until every submitted value is applied (or overtaken); whether that happened in time."""
        with self._idle:
            return self._idle.wait_for(lambda: not self._pending and not self._busy, timeout)

    def run_batch(self) -> list[TuningResult]:
        """Apply what is pending now (the worker's step; also callable without a worker)."""
        with self._lock:
            batch, self._pending = self._pending, {}
            self._busy = bool(batch)
        try:
            results = [self._apply(key, value) for key, value in batch.items()]
            if results and self._on_results is not None:
                self._on_results(results)
            return results
        finally:
            with self._idle:
                self.applied += len(batch)
                self.batches += bool(batch)
                self._busy = False
                self._idle.notify_all()

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            if self._stop.is_set():
                break
            try:
                self.run_batch()
            except Exception as exc:  # a bug in a handler: say so, keep serving the sliders
                self.error = f"{type(exc).__name__}: {exc}"
            self._stop.wait(self.interval)
