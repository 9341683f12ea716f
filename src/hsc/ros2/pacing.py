"""When ``hsc run``'s ticks happen over ROS 2: the pacer of :meth:`hsc.loop.ClosedLoop.run_realtime`.

:class:`RosPacer` takes the spinning of the run's node (:meth:`hsc.ros2.node.RosNode.take_spinning`):
between two ticks the loop's own thread waits for messages and runs their callbacks with rclpy's
events executor, so no executor thread competes with a tick for the interpreter lock, and no
message is taken in the middle of a tick. What starts a tick (``--tick``, docs/ros2.md, "Timing"):

- ``device`` (the default with a ROS 2 device): a new twist of the device. Ticks follow the
  device's samples, decimated to the control rate: the tick due at slot ``s`` starts on the first
  twist that arrives at ``s - w`` or later, ``w`` half the twist's median interval (at most half a
  period), and the grid goes on from that twist. Without such a twist by ``s + w`` (a device that
  is late, or lost: the loop then stops arm A itself) the tick runs on the timer at ``s + w``, on
  the grid. A step of the operator's hand thus reaches the arm one transport hop and one tick after
  the driver sent it, instead of waiting up to a period for a sleeping timer;
- ``robot``: a new joint state of arm A, in the same way (the robot's cycle paces the loop);
- ``timer``: a fixed grid of the monotonic clock, the messages still taken between ticks.

Until eight intervals of the trigger are known the ticks run on the timer. Before every tick the
messages already there are taken too, so that the tick reads the newest sample of every stream,
also after a stall of the process.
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
MIN_INTERVALS = 8  # trigger intervals known before a sample may start a tick
MAX_SPIN = 0.05  # [s] longest single wait, so a stop request is seen soon
MAX_DRAIN = 200  # callbacks run at most before a triggered tick


class RosPacer:
    """``RosPacer(node, period, sources=(), clock=time.monotonic, executor="events")``, a
    :class:`hsc.loop.Pacer`.

    ``sources``: the backends whose new samples start a tick (their ``read().stamp`` changes; none:
    the timer alone). :meth:`close` gives the spinning back to the node.
    """

    def __init__(self, node: RosNode, period: float, sources: Sequence[Any] = (),
                 clock: Callable[[], float] = time.monotonic, executor: str = "events") -> None:
        if not period > 0:
            raise InvalidParameter(f"the pacer's period must be > 0 [s], got {period!r}")
        self.period = float(period)
        self.sources = tuple(sources)
        self.clock = clock
        self.triggered = False
        self._node = node
        self._seen = [self._stamp(s) for s in self.sources]
        self._arrivals: deque[float] = deque(maxlen=33)
        self._spin = node.take_spinning(executor)

    @staticmethod
    def _stamp(source: Any) -> float | None:
        try:
            return float(source.read().stamp)
        except HscError:  # nothing received yet, or a message that does not fit (the tick reports it)
            return None

    def _new_sample(self) -> float | None:
        """The arrival time of the newest sample not seen before, or None."""
        newest = None
        for i, source in enumerate(self.sources):
            stamp = self._stamp(source)
            if stamp is not None and stamp != self._seen[i]:
                self._seen[i] = stamp
                self._arrivals.append(stamp)
                newest = stamp if newest is None else max(newest, stamp)
        return newest

    def window(self) -> float:
        """[s] ``w``: half the trigger's median sample interval, at most half a period; 0 (timer
        ticks) until :data:`MIN_INTERVALS` intervals are known."""
        a = self._arrivals
        if len(a) <= MIN_INTERVALS:
            return 0.0
        median = statistics.median(b - c for b, c in zip(list(a)[1:], a, strict=False))
        return min(0.5 * median, 0.5 * self.period)

    def wait(self, slot: float, stop_event: threading.Event) -> float:
        """Until the tick due at ``slot`` may start (module docstring); the slot it takes."""
        w = self.window() if self.sources else 0.0
        opens, deadline = slot - w, slot + w
        self.triggered = False
        clock, spin = self.clock, self._spin
        while True:
            if self.sources:
                arrival = self._new_sample()
                if arrival is not None and w > 0 and arrival >= opens:
                    self.triggered = True
                    self._drain()
                    return arrival
            now = clock()
            if now >= deadline or stop_event.is_set():
                self._drain()
                return slot
            spin(min(deadline - now, MAX_SPIN))

    def _drain(self) -> None:
        """Run the callbacks of the messages already there, so that the tick reads the newest
        sample of every stream (after a stall of the process, not just the trigger's)."""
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
