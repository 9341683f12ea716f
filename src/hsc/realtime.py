"""The process settings around a real-time loop (``hsc run``; docs/ros2.md, "Timing").

- :func:`frozen_gc`: ``gc.freeze()``: everything allocated up to the loop (the controller, its
  kernels, the middleware's objects) moves to the permanent generation, so the collector's rare
  full passes during the loop walk only what the loop itself made since, not the hundreds of
  thousands of objects of the libraries. The young generations are collected as usual. There is no
  full collection first: it takes 0.3-0.4 s here, long enough for the samples of a cell opened just
  before to go stale; what garbage exists then is kept, once. :func:`frozen_gc` undoes it when the
  loop ends.
- :func:`fifo_priority`: ``SCHED_FIFO`` at the given priority (1-99) for every thread of the
  process (the loop's and the middleware's), where the system permits it (root, or
  ``CAP_SYS_NICE``, or an ``rtprio`` limit in limits.conf); the previous policy is restored when
  the loop ends. A thread at ``SCHED_FIFO`` runs before every normal process on its core, so a
  loop that never waits would take that core: the paced loop waits at least a tenth of a period
  between two ticks, also when it is behind (hsc.ros2.pacing).

A setting the system refuses is not an error: it is said in one line and the loop runs without
it. ``mlockall`` was tried too and left out: on this machine (no swap) it changed nothing
measurable (docs/ros2.md, "Timing").
"""

from __future__ import annotations

import contextlib
import gc
import os
from collections.abc import Iterator

from hsc.errors import InvalidParameter

__all__ = ["check_priority", "fifo_priority", "frozen_gc", "loop_settings"]


@contextlib.contextmanager
def frozen_gc() -> Iterator[None]:
    """Freeze what exists, run the block, unfreeze (module docstring)."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def check_priority(priority: object) -> int:
    """``--rt-priority``: an integer in 0..99 (0: normal scheduling), else a one-line error."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 0 <= priority <= 99:
        raise InvalidParameter(f"--rt-priority must be an integer in 0..99 (0: normal scheduling), got {priority!r}")
    return priority


@contextlib.contextmanager
def loop_settings(priority: int = 0) -> Iterator[list[str]]:
    """:func:`frozen_gc` and :func:`fifo_priority` (``priority`` 0: none) together for the block,
    which gets the list of the lines saying what was refused."""
    notes: list[str] = []
    with frozen_gc(), fifo_priority(priority, notes):
        yield notes


@contextlib.contextmanager
def fifo_priority(priority: int, notes: list[str]) -> Iterator[None]:
    """Every thread of the process at ``SCHED_FIFO`` ``priority`` for the block (0: unchanged); a
    refusal appends one line to ``notes`` and changes nothing."""
    check_priority(priority)
    if priority == 0:
        yield
        return
    before: dict[int, tuple[int, int]] = {}
    try:
        for tid in _threads():
            try:
                before[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # the thread has ended meanwhile
                before.pop(tid, None)
    except (OSError, AttributeError) as exc:
        notes.append(f"SCHED_FIFO {priority} not permitted here ({exc.__class__.__name__}: "
                     f"{getattr(exc, 'strerror', None) or exc}); normal scheduling")
        _restore(before)
        yield
        return
    try:
        yield
    finally:
        _restore(before)


def _restore(before: dict[int, tuple[int, int]]) -> None:
    for tid, (policy, prio) in before.items():
        with contextlib.suppress(OSError):
            os.sched_setscheduler(tid, policy, os.sched_param(prio))
