"""The real-time control thread of `hsc teleop` (hsc.teleop.loop): the fixed tick grid, overruns,
the restart of the grid after a long delay, and a failing tick that stops the loop.

The schedule tests run the loop's body on a scripted clock, so they check the exact tick times
without depending on the machine's load."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import pytest

import hsc.teleop.loop as loop_module
from hsc.errors import InvalidParameter
from hsc.teleop.loop import MAX_BEHIND, ControlLoop

T = 0.01  # [s] control period of the scripted session
T0 = 100.0  # [s] the scripted clock's start


class ScriptedClock:
    """A monotonic clock that moves only when a tick computes or the loop waits."""

    def __init__(self) -> None:
        self.t = T0

    def monotonic(self) -> float:
        return self.t


class ScriptedStop:
    """The loop's stop event on the scripted clock: waiting moves the clock on."""

    def __init__(self, clock: ScriptedClock) -> None:
        self.clock = clock
        self.flag = False

    def is_set(self) -> bool:
        return self.flag

    def set(self) -> None:
        self.flag = True

    def clear(self) -> None:
        self.flag = False

    def wait(self, delay: float) -> bool:
        self.clock.t += delay
        return self.flag


class ScriptedSession:
    """``tick(now)`` records when it started and computes for ``compute[k]`` seconds; the loop is
    stopped after the last one. ``fail_at``: the tick that raises."""

    def __init__(self, clock: ScriptedClock, compute: list[float], fail_at: int | None = None) -> None:
        self.rates = SimpleNamespace(control_dt=T)
        self.clock = clock
        self.compute = compute
        self.fail_at = fail_at
        self.starts: list[float] = []
        self.loop: ControlLoop | None = None

    def tick(self, now: float) -> tuple[str, int]:
        k = len(self.starts)
        self.starts.append(now)
        if k == self.fail_at:
            raise RuntimeError("tick failed on purpose")
        self.clock.t += self.compute[k]
        if k + 1 == len(self.compute):
            assert self.loop is not None
            self.loop._stop.set()
        return ("snapshot", k)


def _run(monkeypatch: pytest.MonkeyPatch, compute: list[float], fail_at: int | None = None,
         on_tick=None) -> tuple[ControlLoop, ScriptedSession]:
    clock = ScriptedClock()
    monkeypatch.setattr(loop_module, "time", SimpleNamespace(monotonic=clock.monotonic))
    session = ScriptedSession(clock, compute, fail_at)
    loop = ControlLoop(session, on_tick=on_tick)  # type: ignore[arg-type]
    loop._stop = ScriptedStop(clock)  # type: ignore[assignment]
    session.loop = loop
    loop._run()
    return loop, session


def test_ticks_on_time_follow_the_grid_and_report_each_snapshot(monkeypatch) -> None:
    seen: list[object] = []
    loop, session = _run(monkeypatch, [0.002] * 10, on_tick=seen.append)
    assert session.starts == pytest.approx([T0 + k * T for k in range(10)], abs=1e-9)
    assert loop.ticks == 10 and loop.overruns == 0 and loop.resyncs == 0
    assert seen == [("snapshot", k) for k in range(10)]
    assert loop.max_tick_time == pytest.approx(0.002) and loop.last_tick_time == pytest.approx(0.002)
    assert loop.error is None


def test_a_late_tick_is_an_overrun_and_the_grid_catches_up(monkeypatch) -> None:
    # tick 1 computes 2.5 periods: tick 2 starts 1.5 periods late (an overrun), tick 3 follows at
    # once (0.7 periods late: no overrun), and from tick 4 on the loop is back on the original grid
    loop, session = _run(monkeypatch, [0.002, 2.5 * T, 0.002, 0.002, 0.002, 0.002])
    assert loop.overruns == 1 and loop.resyncs == 0
    assert session.starts[2] == pytest.approx(T0 + 3.5 * T)
    assert session.starts[3] == pytest.approx(T0 + 3.7 * T)
    assert session.starts[4:] == pytest.approx([T0 + 4 * T, T0 + 5 * T])
    assert loop.max_tick_time == pytest.approx(2.5 * T)


def test_more_than_max_behind_periods_late_restarts_the_grid_from_now(monkeypatch) -> None:
    late = (MAX_BEHIND + 2) * T  # tick 1 computes this long
    loop, session = _run(monkeypatch, [0.002, late, 0.002, 0.002, 0.002])
    restart = T0 + T + late
    assert session.starts[2] == pytest.approx(restart)
    assert session.starts[3:] == pytest.approx([restart + T, restart + 2 * T])  # no burst to catch up
    assert loop.overruns == 1 and loop.resyncs == 1


def test_just_under_max_behind_periods_late_keeps_the_grid(monkeypatch) -> None:
    late = (MAX_BEHIND + 0.5) * T  # the next tick starts MAX_BEHIND - 0.5 periods late
    loop, _ = _run(monkeypatch, [0.002, late, 0.002, 0.002, 0.002, 0.002, 0.002, 0.002, 0.002])
    assert loop.overruns >= 1 and loop.resyncs == 0


def test_a_failing_tick_is_recorded_and_stops_the_loop(monkeypatch) -> None:
    loop, session = _run(monkeypatch, [0.002] * 10, fail_at=3)
    assert len(session.starts) == 4 and loop.ticks == 3
    assert loop.error is not None and "RuntimeError: tick failed on purpose" in loop.error
    assert "Traceback" in loop.error and loop._stop.is_set()


@pytest.mark.parametrize("period", [0.0, -0.01, math.nan, math.inf])
def test_the_period_must_be_a_positive_finite_number(period) -> None:
    session = SimpleNamespace(rates=SimpleNamespace(control_dt=T))
    with pytest.raises(InvalidParameter, match="period"):
        ControlLoop(session, period=period)  # type: ignore[arg-type]


def test_the_thread_starts_ticks_and_stops() -> None:
    ticks: list[float] = []
    session = SimpleNamespace(rates=SimpleNamespace(control_dt=0.002), tick=lambda now: ticks.append(now))
    loop = ControlLoop(session)  # type: ignore[arg-type]
    loop.start()
    loop.start()  # a second start while running is ignored (one thread)
    end = time.monotonic() + 5.0
    while len(ticks) < 5 and time.monotonic() < end:
        time.sleep(0.01)
    assert loop.running
    loop.stop()
    assert not loop.running and loop.ticks >= 5 and loop.error is None
    assert ticks == sorted(ticks)
