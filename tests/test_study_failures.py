"""Why a trial failed (hsc.study.failures): the commanded hold at a joint limit, its gaps, the cause of a
loop of back-offs, on series built here with known answers."""

from __future__ import annotations

import numpy as np

from hsc.control.status import ControlStatus
from hsc.study.failures import HOLD_GAP, NEAR_LIMIT, classify, diagnose

Q_MIN = np.full(6, -2.0)
Q_MAX = np.full(6, 2.0)
DT = 0.01


def _series(duration: float = 20.0) -> dict[str, np.ndarray]:
    n = int(round(duration / DT))
    return {"t": np.arange(n) * DT, "q_a": np.zeros((n, 6)), "status": np.zeros(n, dtype=np.int64),
            "u_m": np.zeros((n, 6)), "clutch": np.zeros(n, dtype=bool), "collisions": np.zeros(n, dtype=np.int64),
            "phase": np.array(["APPROACH"] * n, dtype=object)}


def _hold(s: dict, joint: int, start: float, end: float, *, command: bool = True, braked: bool = True) -> None:
    k = (s["t"] >= start) & (s["t"] < end)
    s["q_a"][k, joint] = Q_MAX[joint] - NEAR_LIMIT / 2
    if command:
        s["u_m"][k, 2] = 0.05
    if braked:
        s["status"][k] |= int(ControlStatus.A_POSITION_BRAKED)


def test_a_commanded_hold_at_a_limit_is_measured_and_is_the_cause() -> None:
    s = _series()
    _hold(s, 4, 3.0, 9.5)
    d = diagnose(s, Q_MIN, Q_MAX)
    joint, limit, start, length = d.hold
    assert (joint, limit) == (4, "upper") and abs(start - 3.0) < 1e-9 and abs(length - 6.49) < 0.011
    assert abs(d.near_limit_time[4][0] - 6.5) < 0.011 and d.near_limit_time[4][1] == "upper"
    assert classify(d) == "joint limit"


def test_no_command_or_no_braking_is_no_hold() -> None:
    for kwargs in ({"command": False}, {"braked": False}):
        s = _series()
        _hold(s, 4, 3.0, 9.5, **kwargs)
        d = diagnose(s, Q_MIN, Q_MAX)
        assert d.hold_time == 0.0 and d.near_limit_time[4][0] > 6.0
        assert classify(d) == "slow"
    s = _series()
    _hold(s, 4, 3.0, 9.5)
    s["clutch"][:] = True  # clutched: the operator commands nothing
    assert diagnose(s, Q_MIN, Q_MAX).hold_time == 0.0


def test_short_breaks_are_bridged_and_leaving_the_limit_ends_the_hold() -> None:
    s = _series()
    _hold(s, 1, 2.0, 9.0)
    pause = (s["t"] >= 5.0) & (s["t"] < 5.0 + 0.6 * HOLD_GAP)
    s["u_m"][pause] = 0.0  # a decision's pause: bridged
    assert abs(diagnose(s, Q_MIN, Q_MAX).hold_time - 6.99) < 0.011
    s["u_m"][(s["t"] >= 5.0) & (s["t"] < 5.0 + 2 * HOLD_GAP)] = 0.0  # a longer break: two holds
    assert diagnose(s, Q_MIN, Q_MAX).hold_time < 4.0
    s = _series()
    _hold(s, 1, 2.0, 9.0)
    s["q_a"][(s["t"] >= 5.0) & (s["t"] < 5.2), 1] = 0.0  # the joint leaves its limit: the hold ends there
    assert diagnose(s, Q_MIN, Q_MAX).hold_time < 4.0


def test_the_first_block_names_the_cause_of_a_loop_of_back_offs() -> None:
    s = _series(60.0)
    for start in (10.0, 20.0, 30.0):  # three back-offs
        s["phase"][(s["t"] >= start) & (s["t"] < start + 2.0)] = "BACK_OFF"
    s["q_a"][(s["t"] >= 9.0) & (s["t"] < 11.0), 4] = Q_MAX[4] - 0.01  # the wrist at its limit at the first
    d = diagnose(s, Q_MIN, Q_MAX)
    assert d.back_offs == 3 and abs(d.first_back_off - 10.0) < 1e-9 and d.at_limit_then == ((4, "upper"),)
    assert classify(d) == "joint 5 upper limit, then a loop of back-offs"
    s["collisions"][s["t"] >= 8.0] = 1  # a collision before it takes precedence
    d = diagnose(s, Q_MIN, Q_MAX)
    assert d.collisions == 1 and abs(d.first_collision - 8.0) < 1e-9
    assert classify(d) == "collision, then a loop of back-offs"
    s["collisions"][:] = 0
    s["collisions"][s["t"] >= 40.0] = 1  # a collision after the loop began: the limit is still the cause
    assert classify(diagnose(s, Q_MIN, Q_MAX)) == "joint 5 upper limit, then a loop of back-offs"
