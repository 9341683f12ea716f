"""The hand on the handle (hsc.operator.hand and its kernel hsc.operator._hand_kernel): the impedance
f_h = K (x_e - x) + B (v_e - v) (rotation: K_r log(R_e R^T) + B_r (w_e - w)), the neuromuscular lag of
the equilibrium twist, the brace, the relaxation on locked axes, the yielding to a force, and the
compiled drive equal to the step-by-step coupling."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hsc
from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.master_dynamics import kernel_so3_exp as so3_exp
from hsc.devices.master_dynamics import kernel_so3_log as so3_log
from hsc.operator.hand import LOCK_RELAX_TIME, NEUROMUSCULAR_BANDWIDTH, Hand
from hsc.operator.subject import sample_subject
from hsc.tank import EnergyTank, TankParams

DT = 1e-3  # [s]


def _quiet_hand(device: MasterDevice) -> tuple[Hand, np.ndarray, np.ndarray]:
    """A tremor-free hand of subject 0 on ``device``, with its K and B (6,)."""
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0)
    hand = Hand(profile, np.random.default_rng(0))
    hand.reset(device.position, device.rotation)
    return hand, hand.stiffness, hand.damping


def test_wrench_is_the_impedance_to_the_equilibrium() -> None:
    """Equilibrium away from a handle at rest: f_h = K (x_e - x) and K_r log(R_e R^T), per axis."""
    device = MasterDevice()
    hand, K, _B = _quiet_hand(device)
    x_e = np.array([0.01, -0.02, 0.005])
    r_e = np.array([0.05, 0.0, -0.1])
    hand.reset(x_e, so3_exp(r_e))
    f = hand.wrench(device, DT)
    np.testing.assert_allclose(f[:3], K[:3] * (x_e - device.position), rtol=1e-12)
    np.testing.assert_allclose(f[3:], K[3:] * so3_log(so3_exp(r_e) @ device.rotation.T), rtol=1e-9)
    assert K[0] == hand.profile.stiffness and K[3] == hand.profile.rotational_stiffness


def test_equilibrium_follows_the_command_through_the_neuromuscular_lag() -> None:
    """v_e moves toward the commanded twist by 1 - exp(-dt omega) per step, x_e moves at v_e, and the
    damping term B (v_e - v) enters the wrench."""
    device = MasterDevice()
    hand, K, B = _quiet_hand(device)
    u = np.array([0.1, 0.0, -0.05, 0.0, 0.2, 0.0])
    hand.command(u)
    f = hand.wrench(device, DT)
    lag = 1.0 - math.exp(-DT * NEUROMUSCULAR_BANDWIDTH)
    np.testing.assert_allclose(hand.v_e, lag * u, rtol=1e-12)
    np.testing.assert_allclose(hand.x_e, DT * lag * u[:3], rtol=1e-12)
    np.testing.assert_allclose(f[:3], K[:3] * hand.x_e + B[:3] * hand.v_e[:3], rtol=1e-12)
    np.testing.assert_allclose(f[3:], K[3:] * so3_log(hand.R_e) + B[3:] * hand.v_e[3:], rtol=1e-9)
    for _ in range(2000):  # 2 s: the lag has settled
        hand.wrench(device, DT)
    np.testing.assert_allclose(hand.v_e, u, rtol=1e-6)


def test_brace_shifts_the_equilibrium_by_minus_f_over_k_over_its_duration() -> None:
    device = MasterDevice()
    hand, K, _ = _quiet_hand(device)
    wrench = np.array([2.0, -1.0, 0.5, 0.0, 0.0, 0.1])
    hand.brace(wrench, 0.1)
    for _ in range(50):  # half the duration
        hand.wrench(device, DT)
    np.testing.assert_allclose(hand.x_e, -0.5 * wrench[:3] / K[:3], rtol=1e-9)
    for _ in range(100):  # beyond it: the full shift, no more
        hand.wrench(device, DT)
    np.testing.assert_allclose(hand.x_e, -wrench[:3] / K[:3], rtol=1e-9)
    np.testing.assert_allclose(so3_log(hand.R_e), -wrench[3:] / K[3:], rtol=1e-6, atol=1e-12)


def test_equilibrium_relaxes_toward_the_handle_on_locked_axes_only() -> None:
    device = MasterDevice()
    device.lock_axes(np.array([True, False, False, False, False, False]))
    hand, _, _ = _quiet_hand(device)
    hand.reset(np.array([0.02, 0.02, 0.0]), np.eye(3))
    hand.wrench(device, DT)
    x_e = hand.x_e
    assert x_e[0] == pytest.approx(0.02 * (1.0 - DT / LOCK_RELAX_TIME), rel=1e-12)
    assert x_e[1] == 0.02  # a free axis keeps its equilibrium


def test_hand_yields_to_a_force() -> None:
    """A constant device wrench on a handle held by the hand (equilibrium fixed) deflects it by
    about f/K and tau/K_r in steady state: the operator yields to the cue."""
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0)
    device = MasterDevice()
    hand = Hand(profile, np.random.default_rng(0))
    hand.reset(device.position, device.rotation)
    f_m = np.array([3.0, -2.0, 1.0, 0.2, 0.0, -0.1])  # [N, N m]
    for _ in range(3000):
        device.step(f_m, hand.wrench(device, 1e-3), 1e-3)
    np.testing.assert_allclose(device.position, f_m[:3] / profile.stiffness, rtol=0.02)
    np.testing.assert_allclose(device.rotation_vector, f_m[3:] / profile.rotational_stiffness, rtol=0.05,
                               atol=1e-4)
    assert np.linalg.norm(device.twist) < 1e-4


def test_hand_drive_equals_the_step_by_step_coupling() -> None:
    """Hand.drive (one compiled call per control period) gives the same handle, hand state, mean
    wrenches and port work as master-rate calls of Hand.wrench and MasterDevice.step, with locked
    axes, a pending brace and the cue fading in; a non-finite cue is refused and changes nothing."""
    profile = sample_subject(2, 1)
    rng_seed, dt, ticks = 7, 1e-3, 10
    f_m = np.array([2.0, -1.0, 0.5, 0.1, -0.05, 0.02])
    mask = np.array([False, False, False, True, True, False])
    devices, hands = [MasterDevice(), MasterDevice()], []
    for device in devices:
        hand = Hand(profile, np.random.default_rng(rng_seed))
        hand.reset(device.position, device.rotation)
        hand.command(np.array([0.05, -0.02, 0.01, 0.0, 0.0, 0.3]))
        hand.brace(np.array([1.0, 0.0, -1.0, 0.0, 0.0, 0.05]), 0.05)
        device.lock_axes(mask)
        hands.append(hand)
    fade_from, fade_time = 0.004, 0.02
    for period in range(8):
        t0 = period * ticks * dt
        f_h_sum, f_m_sum, work = np.zeros(6), np.zeros(6), 0.0
        for k in range(ticks):
            fade = min(1.0, max(0.0, (t0 + (k + 1) * dt - fade_from) / fade_time))
            f_h = hands[0].wrench(devices[0], dt)
            step = devices[0].step(fade * f_m, f_h, dt)
            f_h_sum, f_m_sum, work = f_h_sum + f_h, f_m_sum + fade * f_m, work + step.human_work
        held = hands[1].drive(devices[1], f_m, ticks, dt, t0=t0, fade_from=fade_from, fade_time=fade_time)
        np.testing.assert_allclose(held.f_h_mean, f_h_sum / ticks, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(held.f_m_mean, f_m_sum / ticks, rtol=1e-12, atol=1e-12)
        assert held.human_work == pytest.approx(work, rel=1e-10, abs=1e-15)
    np.testing.assert_allclose(devices[1].pose, devices[0].pose, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(devices[1].twist, devices[0].twist, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(hands[1].x_e, hands[0].x_e, atol=1e-14)
    np.testing.assert_allclose(hands[1].R_e, hands[0].R_e, atol=1e-14)
    assert devices[1].time == pytest.approx(devices[0].time)
    assert np.linalg.norm(devices[0].position) > 1e-3  # the handle really moved
    before = (devices[1].pose, hands[1].x_e)
    with pytest.raises(hsc.InvalidConfiguration):
        hands[1].drive(devices[1], np.array([np.nan, 0, 0, 0, 0, 0]), ticks, dt)
    np.testing.assert_array_equal(devices[1].pose, before[0])
    np.testing.assert_array_equal(hands[1].x_e, before[1])


def test_hand_drive_diverging_mid_period_leaves_hand_device_and_tank_as_they_were() -> None:
    """The compiled drive writes the device's own state (MasterDevice.coupling): a period that
    diverges after some good ticks must leave handle, clock, hand and tank untouched."""
    device = MasterDevice()
    device.reset(position=[0.01, -0.02, 0.0], twist=[0.01, 0.0, 0.0, 0.0, 0.0, 0.1])
    hand = Hand(sample_subject(0, 0), np.random.default_rng(0))
    hand.reset(device.position, device.rotation)
    tank = EnergyTank()
    hand.drive(device, np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 10, DT, tank=tank)
    hand.command(np.array([3e8, 0.0, 0.0, 0.0, 0.0, 0.0]))  # [m/s] the handle diverges within a few ticks
    before = (device.pose, device.twist, device.time, hand.x_e, hand.v_e, hand.time, tank.state_vector().copy())
    with pytest.raises(hsc.InvalidConfiguration, match=r"diverged at tick [1-9] of 10"):
        hand.drive(device, np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 10, DT, tank=tank)
    after = (device.pose, device.twist, device.time, hand.x_e, hand.v_e, hand.time, tank.state_vector())
    for was, now in zip(before, after, strict=True):
        np.testing.assert_array_equal(now, was)




def test_hand_drive_reports_the_tank_as_it_ends_the_period() -> None:
    """HandDrive's tank fields are the tank's level, credit, draw and withheld work after the
    period and its smallest scale (here a strong cue into a nearly empty tank, so all differ)."""
    device = MasterDevice()
    hand = Hand(sample_subject(0, 0), np.random.default_rng(0))
    hand.reset(device.position, device.rotation)
    tank = EnergyTank(TankParams(initial=0.01))
    hand.command(np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0]))
    for _ in range(5):
        tank.start_period()
        held = hand.drive(device, np.array([4.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 10, DT, tank=tank)
    assert (held.tank_energy, held.tank_dissipated, held.tank_drawn, held.tank_withheld) == (
        tank.energy, tank.dissipated, tank.drawn, tank.withheld)
    assert held.tank_scale == tank.min_scale
    assert len({held.tank_energy, held.tank_dissipated, held.tank_drawn, held.tank_withheld}) == 4
