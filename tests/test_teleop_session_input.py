"""What the threads tell a teleoperation session (hsc.teleop.session_input), without a plant:
one holder at a time, signs of life only from the holder, bad input that stops the arm instead
of moving it, the ghost's takeover rules, and changes kept for the next tick.

The same rules through the whole session (plant and controller): test_teleop_units.py and
test_teleop_security.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsc.conditions import Condition
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.params import SystemParams
from hsc.teleop.mapping import HandlePose
from hsc.teleop.param_files import ParamFolder
from hsc.teleop.session_input import GHOST, SessionInput
from hsc.teleop.tuning import Tuning

TIMEOUT = 0.25  # [s]


@pytest.fixture()
def inputs() -> SessionInput:
    return SessionInput(Condition.parse("SHR"), Tuning(SystemParams()), TIMEOUT)


def _pose(x: float) -> HandlePose:
    return HandlePose(np.array([x, 0.0, 0.0]), np.zeros(3))


def _centred(inputs: SessionInput) -> bool:
    return not np.any(inputs._displacement.position) and not np.any(inputs._displacement.rotation)


def test_one_holder_at_a_time_and_only_the_holder_moves_the_handle(inputs: SessionInput) -> None:
    assert inputs.holder is None and not inputs.watchdog.live(0.0)
    assert inputs.grab("tab-1", now=1.0)
    assert inputs.holder == "tab-1" and inputs.watchdog.live(1.0) and inputs._grab_time == 1.0
    assert not inputs.grab("tab-2", now=1.1)
    assert "held by tab-1" in inputs.message
    assert not inputs.update_handle("tab-2", _pose(0.05), now=1.1)  # ignored
    assert _centred(inputs)
    assert inputs.update_handle("tab-1", _pose(0.05), now=1.2)
    assert inputs._displacement.position == pytest.approx([0.05, 0, 0])
    assert not inputs.release("tab-2") and inputs.holder == "tab-1"
    assert inputs.release("tab-1")
    assert inputs.holder is None and _centred(inputs)  # the stick recentres
    assert not inputs.watchdog.live(1.2)


def test_a_grab_of_the_holder_keeps_its_handle_where_it_is(inputs: SessionInput) -> None:
    inputs.grab("tab-1", now=0.0)
    inputs.update_handle("tab-1", _pose(0.02), now=0.1)
    assert inputs.grab("tab-1", now=0.2)  # a second grab of the same tab
    assert inputs._displacement.position == pytest.approx([0.02, 0, 0]) and inputs._grab_time == 0.0


def test_only_the_holders_signs_of_life_feed_the_watchdog(inputs: SessionInput) -> None:
    inputs.grab("tab-1", now=0.0)
    inputs.heartbeat("tab-2", now=0.2)  # another tab's answer is no sign of life of the holder
    assert not inputs.watchdog.live(0.3)
    inputs.heartbeat("tab-1", now=0.3)
    assert inputs.watchdog.live(0.3 + 0.9 * TIMEOUT) and not inputs.watchdog.live(0.3 + 1.1 * TIMEOUT)
    inputs.update_handle("tab-1", _pose(0.01), now=1.0)  # a handle update is one too
    assert inputs.watchdog.live(1.0 + 0.9 * TIMEOUT)


@pytest.mark.parametrize("bad", [
    HandlePose(np.array([math.nan, 0.0, 0.0]), np.zeros(3)),
    HandlePose(np.zeros(3), np.array([0.0, math.inf, 0.0])),
    HandlePose(np.zeros(2), np.zeros(3)),
    HandlePose("abc", np.zeros(3)),  # type: ignore[arg-type]
])
def test_bad_input_stops_the_arm_and_does_not_feed_the_watchdog(inputs: SessionInput, bad: HandlePose) -> None:
    inputs.grab("tab-1", now=0.0)
    inputs.update_handle("tab-1", _pose(0.05), now=0.1)
    with pytest.raises(InvalidConfiguration):
        inputs.update_handle("tab-1", bad, now=0.2)
    assert _centred(inputs)
    assert not inputs.watchdog.live(0.1 + 1.1 * TIMEOUT)  # fed at 0.1 for the last time


def test_dropped_input_recentres_only_the_holders_stick(inputs: SessionInput) -> None:
    inputs.grab("tab-1", now=0.0)
    inputs.update_handle("tab-1", _pose(0.05), now=0.0)
    inputs.drop_input("tab-2", "garbage from tab-2")
    assert inputs._displacement.position == pytest.approx([0.05, 0, 0])
    inputs.drop_input("tab-1", "garbage from tab-1")
    assert _centred(inputs) and inputs.message == "garbage from tab-1"


def test_the_ghost_takes_a_free_handle_and_no_tab_takes_it_from_another(inputs: SessionInput) -> None:
    inputs.grab("tab-1", now=0.0)
    assert not inputs.set_ghost(True, who="tab-2")  # would take the handle from tab-1
    assert inputs.holder == "tab-1" and not inputs.ghost and not inputs._pending_rebuild
    assert inputs.set_ghost(True, who="tab-1")  # its own handle: allowed
    assert inputs.holder == GHOST and inputs.ghost and inputs._pending_rebuild
    assert "took the handle from tab-1" in inputs.message
    assert not inputs.release(GHOST) and inputs.holder == GHOST  # only unticking the ghost frees it
    assert not inputs.update_handle(GHOST, _pose(0.05))
    assert not inputs.grab("tab-2")
    assert inputs.set_ghost(False)
    assert inputs.holder is None and not inputs.ghost
    assert inputs.set_ghost(True)  # the program itself (hsc teleop --ghost) starts it
    assert inputs.set_ghost(True, who="tab-9")  # no change asked: nothing refused


def test_changes_wait_for_the_next_tick(inputs: SessionInput, tmp_path) -> None:
    assert inputs.set_condition("SHR") == Condition.parse("SHR") and not inputs._pending_rebuild
    assert inputs.set_condition("TH").name == "TH" and inputs._pending_rebuild
    assert inputs.condition.name == "TH"
    with pytest.raises(InvalidParameter):
        inputs.set_condition("XYZ")
    inputs._pending_rebuild = False
    inputs.request_reset()
    assert inputs._pending_reset and not inputs._pending_rebuild
    assert not inputs.apply_tuning("control.d_th", -1.0).ok and not inputs._pending_rebuild
    result = inputs.apply_tuning("control.k_M", 0.5 * inputs.tuning.value("control.k_M"))
    assert result.ok and inputs._pending_rebuild and inputs.message == result.message
    inputs._pending_rebuild = False
    folder = ParamFolder(tmp_path / "params")
    path = inputs.save_params_into(folder, "mine.toml")
    assert path.is_file() and inputs.message == "saved mine.toml"
    inputs.load_params(path)
    assert inputs._pending_rebuild and inputs.message == "loaded mine.toml"


def test_the_autonomy_level_is_a_parameter_change_for_the_next_tick(inputs: SessionInput) -> None:
    assert inputs.autonomy == "pointing"
    assert inputs.set_autonomy("pointing") == "pointing" and not inputs._pending_rebuild
    assert inputs.set_autonomy(" Pointing+Roll ") == "pointing+roll" and inputs._pending_rebuild
    assert inputs.tuning.params.control.autonomy == "pointing+roll" and inputs.message == "autonomy pointing+roll"
    inputs._pending_rebuild = False
    with pytest.raises(InvalidParameter, match="unknown autonomy level 'full'; valid: none, pointing"):
        inputs.set_autonomy("full")
    assert not inputs._pending_rebuild and inputs.autonomy == "pointing+roll"


def test_buttons_and_a_closed_tab(inputs: SessionInput) -> None:
    inputs.set_gripper(True)
    inputs.set_spring(True)
    inputs.set_show_spheres(True)
    assert inputs._gripper_closed and inputs.spring and inputs._show_spheres
    inputs.grab("tab-1")
    inputs.disconnect("tab-2")  # not the holder: nothing happens
    assert inputs.holder == "tab-1"
    inputs.disconnect("tab-1")
    assert inputs.holder is None and "tab-1 disconnected" in inputs.message
    assert inputs.profile is inputs.tuning.profile
