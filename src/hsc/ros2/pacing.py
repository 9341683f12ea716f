"""When ``hsc run``'s ticks happen over ROS 2: the pacer of :meth:`hsc.loop.ClosedLoop.run_realtime`.

:class:`RosPacer` takes the spinning of the run's node (:meth:`hsc.ros2.node.RosNode.take_spinning`):
between two ticks the loop's own thread waits for messages and runs their callbacks with rclpy's
events executor, so no executor thread competes with a tick for the interpreter lock, and no
message is taken in the middle of a tick. The ticks keep a grid of the control period on the
monotonic clock, and with a trigger (``--tick``, docs/ros2.md, "Timing") that grid is locked to
the trigger's newest samples:

- ``device`` (the default with a ROS 2 device): the device's twists. Each tick's slot moves
  towards :data:`LOCK_AFTER` (0.5 ms; at most a quarter of the twists' median interval) after the
  arrival of a twist, by 0.3 of the phase error and at most :data:`LOCK_STEP` of a period per tick,
  so the command period changes by at most 2 % from one tick to the next and the device's own jitter
  is smoothed away. A step of the operator's hand then reaches the arm half a millisecond and one
  tick after its twist arrived (when the twists come faster than the ticks, up to one twist interval
  more), instead of waiting up to a period for a grid of its own. Without twists (a device that is
  lost: the loop then stops arm A itself) the grid goes on where it was;
- ``robot``: arm A's joint states, in the same way (the robot's cycle paces the loop);
- ``timer``: the grid alone, the messages still taken between ticks.

Until eight intervals of the trigger are known the grid is the timer's. The last
:data:`GUARD` before a slot is slept through, not spun, so a message arriving then does not delay the
tick (it is taken after it). A tick that starts more than :data:`STALE` late (the process stalled)
first takes every message already there, so that it reads the newest sample of every stream; so
does the first tick. The loop waits at least :data:`MIN_IDLE` of a period between two ticks, also
when it is behind, so that a loop at ``SCHED_FIFO`` leaves its core to others.
"""

from __future__ import annotations

import statistics
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from hsc.errors import HscError, InvalidParameter
from hsc.ros2.node import RosNode

__all__ = ["TICKS", "RosPacer", "resolve_tick", "run_pacer"]

TICKS = ("device", "robot", "timer")
MIN_INTERVALS = 8  # trigger intervals known before the grid locks to the trigger
MAX_SPIN = 0.05  # [s] longest single wait, so a stop request is seen soon
MAX_DRAIN = 200  # callbacks run at most before a tick that takes what is there
LOCK_AFTER = 0.5e-3  # [s] where a locked slot sits after a trigger sample's arrival (at most a quarter interval)
LOCK_GAIN = 0.3  # of the phase error corrected per tick
LOCK_STEP = 0.02  # [periods] the most a slot moves per tick
GUARD = 0.25e-3  # [s] before a slot: slept, not spun
STALE = 1e-3  # [s] a tick this late first takes every message already there
MIN_IDLE = 0.1  # [periods] the least wait between two ticks


class RosPacer:
    """``RosPacer(node, period, sources=(), clock=time.monotonic, executor="events", sleep=time.sleep)``,
    a :class:`hsc.loop.Pacer`.

    ``sources``: the backends whose newest samples the grid locks to (their ``read().stamp`` is the
    arrival time; none: the timer alone). ``triggered`` says whether the last tick was locked.
    :meth:`close` gives the spinning back to the node.
    """

    def __init__(self, node: RosNode, period: float, sources: Sequence[Any] = (),
                 clock: Callable[[], float] = time.monotonic, executor: str = "events",
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not period > 0:
            raise InvalidParameter(f"the pacer's period must be > 0 [s], got {period!r}")
        self.period = float(period)
        self.sources = tuple(sources)
        self.clock = clock
        self.sleep = sleep
        self.triggered = False
        self._node = node
        self._seen = [self._stamp(s) for s in self.sources]
        self._arrivals: deque[float] = deque(maxlen=33)
        self._first = True
        self._spin = node.take_spinning(executor)

    @staticmethod
    def _stamp(source: Any) -> float | None:
        try:
            return float(source.read().stamp)
        except HscError:  # nothing received yet, or a message that does not fit (the tick reports it)
            return None

    def _new_samples(self) -> None:
        """Note the arrival of each source's newest sample not seen before."""
        for i, source in enumerate(self.sources):
            stamp = self._stamp(source)
            if stamp is not None and stamp != self._seen[i]:
                self._seen[i] = stamp
                self._arrivals.append(stamp)

    def interval(self) -> float | None:
        """[s] the trigger's median sample interval, None until :data:`MIN_INTERVALS` are known."""
        a = self._arrivals
        if len(a) <= MIN_INTERVALS:
            return None
        return statistics.median(b - c for b, c in zip(list(a)[1:], a, strict=False))

    def _locked(self, slot: float) -> tuple[float, bool]:
        """``slot`` moved towards LOCK_AFTER past a trigger sample's arrival (module docstring), and
        whether the tick before it was locked already (its phase error under a quarter interval)."""
        interval = self.interval()
        previous = slot - self.period
        before = [a for a in self._arrivals if a <= previous]
        if interval is None or not before or not interval > 0:
            return slot, False
        after = min(LOCK_AFTER, 0.25 * interval)
        error = (previous - before[-1] - after + 0.5 * interval) % interval - 0.5 * interval
        step = max(-LOCK_STEP * self.period, min(LOCK_STEP * self.period, LOCK_GAIN * error))
        return slot - step, abs(error) < 0.25 * interval

    def wait(self, slot: float, stop_event: threading.Event) -> float:
        """Until the tick due at about ``slot`` may start (module docstring); the slot it takes."""
        locked = False
        if self.sources:
            self._new_samples()  # what came during the tick
            slot, locked = self._locked(slot)
        clock, spin = self.clock, self._spin
        deadline = max(slot, clock() + MIN_IDLE * self.period)
        while not stop_event.is_set():
            left = deadline - clock()
            if left < 1e-6:  # due (a microsecond early at most: no wait is that short)
                if self._first or clock() - slot > STALE:
                    self._first = False
                    self._drain()
                self.triggered = locked
                return slot
            if left <= GUARD + 1e-6:
                self.sleep(left)
                continue
            spin(min(left - GUARD, MAX_SPIN))
            if self.sources:
                self._new_samples()
        return slot

    def _drain(self) -> None:
        """Run the callbacks of the messages already there."""
        for _ in range(MAX_DRAIN):
            if not self._spin(0.0):
                return

    def close(self) -> None:
        self._node.give_back_spinning()


def resolve_tick(tick: str | None, robot: str, device: str) -> str:
    """``hsc run --tick`` checked against ``--robot``/``--device`` (one-line error); None gives the
    default: ``device`` with a ROS 2 device, else ``robot`` with ROS 2 arms, else ``timer``."""
    if tick is None:
        return "device" if device == "ros2" else "robot" if robot == "ros2" else "timer"
    if tick not in TICKS:
        raise InvalidParameter(f"--tick must be one of {', '.join(TICKS)}, got {tick!r}")
    if tick == "device" and device != "ros2":
        raise InvalidParameter(f"--tick device needs a ROS 2 device (--device ros2), not --device {device}; "
                               "use --tick robot or timer")
    if tick == "robot" and robot != "ros2":
        raise InvalidParameter("--tick robot needs ROS 2 arms (--robot ros2); use --tick device or timer")
    return tick


def run_pacer(tick: str, node: RosNode | None, period: float, robot_a: Any, device: Any) -> RosPacer | None:
    """The pacer of ``hsc run`` for a tick :func:`resolve_tick` gave: None without a ROS 2 node
    (the loop's own timer), else a :class:`RosPacer` on the node, triggered by ``device`` or
    ``robot_a`` (their backends, already open) or by none (``timer``)."""
    if node is None:
        return None
    sources = {"device": (device,), "robot": (robot_a,)}.get(tick, ())
    return RosPacer(node, period, sources)
