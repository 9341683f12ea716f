"""The plant's compiled per-period loops (hsc.sim.servo_ramp) against the NumPy forms they stand for,
bit for bit, and the plant's state snapshot and command checks built on them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import hsc
from hsc.errors import InvalidConfiguration
from hsc.sim import Plant, PlantState
from hsc.sim.servo_ramp import all_finite, ramp_acceleration, servo_rows, within_following_error


def test_servo_rows_hold_the_period_inputs_and_ramp_the_servo_columns() -> None:
    """Every row gets row 0's held inputs; the servo columns get the ramp's midpoint values, as the
    NumPy ``v_prev + (v - v_prev) * ramp[:, None]``, or ``v`` itself when held."""
    rng = np.random.default_rng(1)
    n_sub, n, width = 10, 5, 17
    ramp = (np.arange(n_sub) + 0.5) / n_sub
    target_at, feedforward_at = np.array([0, 2, 4, 9, 11]), np.array([1, 3, 5, 10, 12])
    v_prev, v = rng.uniform(-2.0, 2.0, (2, n))
    v[1] = -0.0
    for held in (False, True):
        rows = np.zeros((n_sub, width))
        rows[0] = rng.normal(size=width)
        expected = np.tile(rows[0], (n_sub, 1))
        commands = np.broadcast_to(v, (n_sub, n)) if held else v_prev + (v - v_prev) * ramp[:, None]
        expected[:, target_at] = expected[:, feedforward_at] = commands
        servo_rows(rows, v_prev, v, ramp, held, target_at, feedforward_at)
        assert rows.tobytes() == expected.tobytes()  # bit for bit, signed zeros included


def test_ramp_acceleration_is_numpys() -> None:
    """(v - v_prev) / T into the listed entries, the others untouched, bit for bit."""
    rng = np.random.default_rng(4)
    at = np.array([0, 1, 2, 5, 6, 7])
    v_prev, v = rng.uniform(-2.0, 2.0, (2, at.size))
    acceleration, expected = np.full(9, 7.0), np.full(9, 7.0)
    expected[at] = (v - v_prev) / 0.01
    ramp_acceleration(acceleration, at, v_prev, v, 0.01)
    assert acceleration.tobytes() == expected.tobytes()


def test_following_error_clamp_is_numpys() -> None:
    """q_ref within e of q, then within [q_min, q_max]: NumPy's nested minimum/maximum, equal bits,
    also on the bounds, and a NaN target stays NaN as NumPy keeps it."""
    rng = np.random.default_rng(2)
    n, e = 12, 0.02
    q_min, q_max = np.full(n, -1.0), np.full(n, 1.0)
    q_at, q_ref_at = np.arange(3, 3 + n), np.arange(n)[::-1].copy()
    for _ in range(200):
        q = rng.uniform(-1.1, 1.1, n + 5)
        q_ref = q[q_at][q_ref_at.argsort()] + rng.uniform(-0.05, 0.05, n)
        q_ref[rng.integers(n)] = rng.choice([np.nan, 1.0, -1.0, 0.0])
        expected = q_ref.copy()
        qq = q[q_at]
        expected[q_ref_at] = np.minimum(np.maximum(np.minimum(np.maximum(q_ref[q_ref_at], qq - e), qq + e), q_min),
                                        q_max)
        within_following_error(q_ref, q_ref_at, q, q_at, e, q_min, q_max)
        assert q_ref.tobytes() == expected.tobytes()


def test_all_finite() -> None:
    a, b = np.zeros(3), np.ones(4)
    assert all_finite(a, b)
    for bad in (np.nan, np.inf, -np.inf):
        for which in (0, 1):
            pair = [a.copy(), b.copy()]
            pair[which][1] = bad
            assert not all_finite(*pair)


def test_float_and_other_commands_step_alike(system: hsc.DualArmSystem) -> None:
    """Two finite float vectors and the same commands as lists or ints step to the same state; a
    non-finite float vector gets the arm's own message."""
    fast, generic = Plant(system), Plant(system)
    for plant in (fast, generic):
        plant.reset(*system.configuration("pregrasp"))
    qdot_a, qdot_b = np.array([0.1, -0.2, 0.0, 0.3, 0.0, -0.1]), np.array([0.0, 0.1, 0.0, 0.0, -0.2, 0.0])
    a, b = fast.step(qdot_a, qdot_b), generic.step(qdot_a.tolist(), qdot_b.tolist())
    assert a.q_a.tobytes() == b.q_a.tobytes() and a.q_ref_b.tobytes() == b.q_ref_b.tobytes()
    a, b = fast.step(np.zeros(6), np.zeros(6)), generic.step(np.zeros(6, dtype=int), [0] * 6)
    assert a.q_a.tobytes() == b.q_a.tobytes() and a.q_ref_b.tobytes() == b.q_ref_b.tobytes()
    with pytest.raises(InvalidConfiguration, match="qdot_b of arm 'B' has non-finite entries"):
        fast.step(np.zeros(6), np.array([0.0, 0.0, np.inf, 0.0, 0.0, 0.0]))
    with pytest.raises(InvalidConfiguration, match="qdot_a of arm 'A' must have shape"):
        fast.step(np.zeros(7), np.zeros(6))


def test_state_snapshot_is_a_frozen_plant_state(system: hsc.DualArmSystem) -> None:
    """The plant's snapshot (built by PlantState.from_fields) equals the dataclass built field by field,
    stays frozen, and from_fields refuses a missing or unknown field."""
    plant = Plant(system)
    state = plant.step(np.full(6, 0.1), np.zeros(6))
    values = {field.name: getattr(state, field.name) for field in dataclasses.fields(PlantState)}
    assert state == PlantState(**values)
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.cube_clearance = 0.0  # type: ignore[misc]
    with pytest.raises(TypeError, match="fields"):
        PlantState.from_fields({k: v for k, v in values.items() if k != "t"})
    with pytest.raises(TypeError, match="fields"):
        PlantState.from_fields({**values, "extra": 1})
