"""Section III on the real closed loop: SharedController + simulated master device + arms as
integrators. With k_M equal to the operator gain of each mode, inequality (20),
V(t) - V(0) <= int u_m^T f_h dt, holds along random trajectories in all three modes; with a
mismatched k_M the passivity monitor flags the energy surplus.

Assumptions of the paper's analysis are met by construction: primary tasks at steady state
(B's target on its optical axis, the cube on A's approach axis in the near phase), no velocity
scaling and no force saturation (a device profile with high caps)."""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import numpy as np
import pytest

import hsc
from hsc.control.status import ControlStatus, Mode
from hsc.devices.master_dynamics import MasterDevice, MasterParams
from hsc.devices.profiles import DeviceProfile
from hsc.operator import Hand, sample_subject
from hsc.passivity import PassivityMonitor, master_port_energy
from hsc.tank import EnergyTank, TankParams

DT = 1e-3  # [s] controller and device both at 1 kHz
DURATION = 0.3  # [s]
TRAJECTORIES = 50
UNSATURATED = DeviceProfile(name="unsaturated", max_force=1e4, max_torque=1e3, workspace_radius=1.0,
                            rotation_limit=2.5)
# a handle held firmly by a hand (tense grasp: high damping), so the
# cue-driven motion stays within the arms' velocity limits
HELD = MasterParams(mass=0.5, inertia=0.005, damping_linear=40.0, damping_angular=2.0)
SCALED = ControlStatus.A_VELOCITY_SCALED | ControlStatus.B_VELOCITY_SCALED | ControlStatus.FORCE_SATURATED


def start_state(system, mode, rng):
    """(q_a, q_b, cube, target_b, condition) for a trajectory in ``mode``. A starts at least 15 %
    of every joint range from its limits and 0.2 m from B: closer, the cue alone drives the arms
    to their velocity limits, which the analysis excludes."""
    base = system.configuration("home")[0]
    while True:
        q_a = base + rng.normal(0, 0.1, 6)
        q_b = system.configuration("home")[1] + rng.normal(0, 0.05, 6)
        margins = system.cost.evaluate_q(q_a, q_b).margins
        if margins["joint_limits_a"] > 0.15 and margins["collision_ab"] > 0.2:
            break
    T_a, T_b = system.arm_a.tool_pose(q_a), system.arm_b.tool_pose(q_b)
    target_b = T_b[:3, 3] + 0.3 * T_b[:3, 2]  # on B's optical axis: s = s_d
    if mode is Mode.NEAR:
        cube = T_a[:3, 3] + 0.15 * T_a[:3, 2]  # on A's approach axis: p = p_d, d = 0.15 m
    else:
        cube = np.array([2.0, -2.0, 0.3])  # far away: the far phase throughout
    return q_a, q_b, cube, target_b, ("THR" if mode is Mode.TELEOP else "SHR")


def human_force(rng, scale=1.0):
    """Random smooth wrench; near the object the orbit directions n3, n4 turn 1 m/s into 1/d
    rad/s, so the near-phase runs use a smaller ``scale`` to stay inside the velocity limits."""
    amplitude = scale * np.concatenate([rng.uniform(0.5, 3.0, 3), rng.uniform(0.05, 0.3, 3)])  # [N], [N m]
    omega = rng.uniform(2.0, 15.0, 6)  # [rad/s]
    phase = rng.uniform(0, 2 * np.pi, 6)
    return lambda t: amplitude * np.sin(omega * t + phase)


def run(system, mode, rng, k_M=None, f_h=None, start=None, handle=HELD, duration=DURATION, allow_scaling=False):
    q_a, q_b, cube, target_b, condition = start or start_state(system, mode, rng)
    if k_M is not None:
        system = hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment,
                                   system.params.with_overrides({"control.k_M": k_M}))
    controller = hsc.SharedController(system, hsc.Condition.parse(condition), device=UNSATURATED)
    device = MasterDevice(UNSATURATED, handle)
    monitor = PassivityMonitor(tolerance=2e-3)
    f_h = f_h or human_force(rng, 0.3 if mode is Mode.NEAR else 1.0)
    flags = ControlStatus.OK
    locked = np.zeros(6, dtype=bool)
    t = 0.0
    for _ in range(round(duration / DT)):
        cmd = controller.step(hsc.Observation(q_a, q_b, cube, target_b), device.twist)
        assert cmd.mode is mode
        flags |= cmd.status
        monitor.update(t, device.kinetic_energy() + device.potential_energy() + cmd.cost.value)
        if not np.array_equal(cmd.locked_axes, locked):
            locked = cmd.locked_axes
            device.lock_axes(locked)
        step = device.step(cmd.master_force, f_h(t), DT)
        monitor.add_work(step.human_work)
        q_a, q_b, t = q_a + DT * cmd.qdot_a, q_b + DT * cmd.qdot_b, t + DT
    e = system.cost.evaluate_q(q_a, q_b)
    monitor.update(t, device.kinetic_energy() + device.potential_energy() + e.value)
    assert allow_scaling or not (flags & SCALED), flags.describe()
    return monitor


@pytest.mark.parametrize("mode", [Mode.TELEOP, Mode.NEAR, Mode.FAR])
def test_inequality_20_holds_with_matched_gains(system, mode):
    rng = np.random.default_rng({Mode.TELEOP: 1, Mode.NEAR: 2, Mode.FAR: 3}[mode])
    worst = -np.inf
    for _ in range(TRAJECTORIES):
        monitor = run(system, mode, rng)
        worst = max(worst, monitor.max_surplus)
        assert not monitor.violated, monitor.verdict
    print(f"{mode.value}: worst surplus {worst:.2e} J over {TRAJECTORIES} trajectories")


@pytest.mark.parametrize("mode", [Mode.TELEOP, Mode.NEAR, Mode.FAR])
def test_monitor_flags_mismatched_force_gain(system, mode):
    """A cue stronger than the slave's gain (k_M = 4 k) on a free handle (f_h = 0, the device's
    own light damping): the cue accelerates the master with energy the slave's H never gave
    up, V rises above V(0) and the monitor flags it. The same start with matched gains is not
    flagged. (A heavily damped handle can hide such a surplus: the monitor sees net energy.)"""
    rng = np.random.default_rng(10)
    flagged, surpluses = 0, []
    for _ in range(5):
        start = start_state(system, mode, rng)
        k_M = system.params.control.k_M
        free = MasterParams(mass=2.0, inertia=0.2, damping_linear=1.0, damping_angular=0.01)  # heavy, light damping
        kwargs = {"f_h": lambda t: np.zeros(6), "start": start, "handle": free, "duration": 0.05}
        matched = run(system, mode, rng, **kwargs)
        strong = run(system, mode, rng, k_M=4 * k_M, allow_scaling=True, **kwargs)  # scaling only adds surplus
        assert not matched.violated, matched.verdict
        flagged += strong.violated
        surpluses.append(strong.max_surplus)
    print(f"{mode.value}: k_M = 4 k, max surpluses {np.round(surpluses, 4)} J")
    assert flagged >= 4


# --------------------------------------------------------------------------- the handle at its default damping
# The tests above hold the handle with a 40 N s/m damper. Here it has the device's default friction
# (MasterParams(): 0.3 kg, 2 N s/m) and is held by the simulated operator's hand (hsc.operator.Hand, a
# spring-damper to a moving equilibrium, as in the trials); f_h is the hand's wrench. The slaves are
# the paper's ideal velocity-controlled integrators: where this version of the controller has joint
# rate limits, they are switched off (a slave lagging its law breaks eqs 21-23 like velocity scaling).
HAND_TICK = 1e-3  # [s] hand and device


@pytest.fixture(scope="module")
def ideal(system) -> hsc.DualArmSystem:
    """The paper system with ideal slaves (no joint rate limits where the controller has them)."""
    params = system.params
    if hasattr(params.control, "limit_joint_rates"):
        params = params.with_overrides({"control.limit_joint_rates": False})
    return hsc.paper_system(params)


def make_controller(system, condition, device, control_dt):
    kwargs = {"device": device}
    if "control_period" in inspect.signature(hsc.SharedController).parameters:
        kwargs["control_period"] = control_dt
    return hsc.SharedController(system, hsc.Condition.parse(condition), **kwargs)


@dataclass
class HeldRun:
    full: PassivityMonitor  # V of eq 18: KE + PE(device) + H
    port: PassivityMonitor  # V at the master port: KE + PE(device) + tank level (0 without a tank)
    flags: ControlStatus
    lowest_level: float  # [J] smallest tank level after any device tick (inf without a tank)
    modes: set


def run_held(system, condition, start, control_dt, duration, hand_twist, tank=None, subject=0, seed=0,
             device_profile=None):
    """Real controller every control_dt, hand + device every HAND_TICK, arms integrated; returns both
    energy balances. ``hand_twist(t, felt)`` is the hand's commanded equilibrium twist (6,)."""
    q_a, q_b, cube, target_b = start
    controller = make_controller(system, condition, device_profile or system.params.device_profile(), control_dt)
    device = MasterDevice(controller.device, MasterParams())
    hand = Hand(sample_subject(subject, seed), np.random.default_rng(seed))
    hand.reset(device.position, device.rotation)
    ticks = max(1, round(control_dt / HAND_TICK))
    full, port = PassivityMonitor(tolerance=0.05), PassivityMonitor(tolerance=0.05)
    flags, locked, felt, lowest, modes = ControlStatus.OK, np.zeros(6, dtype=bool), np.zeros(6), np.inf, set()

    def level():
        return tank.energy if tank is not None and tank.params.enabled else 0.0

    steps = round(duration / control_dt)
    for k in range(steps + 1):
        t = k * control_dt
        cmd = controller.step(hsc.Observation(q_a, q_b, cube, target_b), device.twist)
        stored = device.kinetic_energy() + device.potential_energy()
        full.update(t, stored + cmd.cost.value)
        port.update(t, master_port_energy(device.kinetic_energy(), device.potential_energy(), level()))
        if k == steps:
            break
        flags |= cmd.status
        modes.add(cmd.mode)
        if not np.array_equal(cmd.locked_axes, locked):
            locked = cmd.locked_axes
            if np.any(locked):
                device.lock_axes(locked)
            else:
                device.unlock()
        hand.command(hand_twist(t, felt))
        for _ in range(ticks):  # one device tick per call: the tank level is seen after every tick
            held = hand.drive(device, cmd.master_force, 1, control_dt / ticks, tank=tank)
            full.add_work(held.human_work)
            port.add_work(held.human_work)
            if tank is not None:
                lowest = min(lowest, held.tank_energy)
        felt = held.f_m_mean
        q_a, q_b = q_a + control_dt * cmd.qdot_a, q_b + control_dt * cmd.qdot_b
    return HeldRun(full, port, flags, lowest, modes)


def wandering_hand(rng, amplitude):
    """A hand moving the handle about: smooth random equilibrium twist, ``amplitude`` [m/s] (x3 in rad/s)."""
    a = amplitude * np.array([1.0, 1.0, 1.0, 3.0, 3.0, 3.0]) * rng.uniform(0.5, 1.0, 6)
    w, phase = rng.uniform(1.0, 6.0, 6), rng.uniform(0.0, 2 * np.pi, 6)
    return lambda t, felt: a * np.sin(w * t + phase)


@pytest.mark.parametrize("control_dt", [1e-3, 1e-2], ids=["1kHz", "100Hz"])
@pytest.mark.parametrize("mode", [Mode.TELEOP, Mode.NEAR, Mode.FAR])
def test_inequality_20_holds_at_the_default_handle_damping(ideal, mode, control_dt):
    """Matched gains, the light default handle held by a hand, the device's own force caps: eq 20 holds
    along every trajectory without velocity scaling or saturation, controller at 1 kHz (the paper's
    continuous-time setting) and at the trials' 100 Hz with the 1 kHz device (the sampled cue)."""
    rng = np.random.default_rng({Mode.TELEOP: 41, Mode.NEAR: 42, Mode.FAR: 43}[mode])
    tolerance = 2e-3 if control_dt == 1e-3 else 1e-2  # [J]: the 100 Hz cue is held over 10 device ticks
    checked, worst = 0, 0.0
    for subject in range(8):
        q_a, q_b, cube, target_b, condition = start_state(ideal, mode, rng)
        amplitude = 0.01 if mode is Mode.NEAR else 0.03
        result = run_held(ideal, condition, (q_a, q_b, cube, target_b), control_dt, 1.0,
                          wandering_hand(rng, amplitude), subject=subject)
        assert result.modes == {mode}
        if result.flags & SCALED:
            continue
        checked += 1
        worst = max(worst, result.full.max_surplus)
        assert result.full.max_surplus <= tolerance, (subject, result.full.verdict)
    print(f"{mode.value} at {1 / control_dt:.0f} Hz: worst surplus {worst:.2e} J over {checked} trajectories")
    assert checked >= 6


# --------------------------------------------------------------------------- the energy tank in closed loop
def pregrasp_start(system, far_cube=True):
    """A close to B (pregrasp, 1 cm from B's spheres): with the default barrier H is ~14 J and the cue
    sits at the device's caps."""
    q_a, q_b = system.configuration("pregrasp")
    T_b = system.arm_b.tool_pose(q_b)
    cube = system.arm_a.tool_pose(q_a)[:3, 3] + np.array([1.5, -1.5, 0.0])
    return q_a, q_b, cube, T_b[:3, 3] + 0.3 * T_b[:3, 2]


def yielding_hand(compliance=0.01):
    """An operator who lets the cue guide the hand: the equilibrium moves along the felt cue at
    ``compliance`` [m/(s N)] (torques through a 0.3 m lever), as the simulated participant's cue
    yielding does (docs/human-model.md)."""
    scale = compliance * np.array([1.0, 1.0, 1.0, 1 / 0.09, 1 / 0.09, 1 / 0.09])
    return lambda t, felt: scale * felt


@pytest.mark.parametrize("condition", ["THR", "SHR"])
def test_tank_restores_eq_20_at_the_master_port(ideal, condition):
    """Near B the saturated cue pushes a yielding hand away: the cue's work on the master port comes
    out of H (the full storage of eq 18 stays passive), but through the port it is net energy
    into the operator's hand (0.45-0.6 J in 2 s). With the tank off the port's eq 20 fails by that
    much; with it on the port balance holds, the level never goes below zero after any device tick,
    and the cue's net work stays within the initial level plus the damping credit (in THR the tank
    runs dry and withholds part of the cue)."""
    start = pregrasp_start(ideal)
    off = run_held(ideal, condition, start, 0.01, 2.0, yielding_hand(), tank=EnergyTank(TankParams(enabled=False)))
    tank = EnergyTank()
    on = run_held(ideal, condition, start, 0.01, 2.0, yielding_hand(), tank=tank)
    print(f"{condition}: port surplus without tank {off.port.max_surplus:.3f} J, with {on.port.max_surplus:.2e} J; "
          f"full-loop {off.full.max_surplus:.2e} / {on.full.max_surplus:.2e} J; lowest level {on.lowest_level:.4f} J, "
          f"withheld {tank.withheld:.3f} J")
    assert off.port.max_surplus > 0.3  # [J] the cue alone injects energy through the port
    assert on.port.max_surplus <= 1e-3  # the 0.05 J target, with room to spare
    assert not on.port.violated
    assert on.lowest_level >= 0.0
    if condition == "THR":
        assert tank.withheld > 0.1  # the tank did act
    assert tank.drawn <= tank.params.initial + tank.dissipated + 1e-9
    assert tank.energy == pytest.approx(tank.params.initial + tank.dissipated - tank.drawn - tank.spilled, abs=1e-9)


def test_tank_holds_eq_20_across_mode_switches_and_saturation(ideal):
    """Shared control with the cube on A's approach axis at d_th: the hand drives the gripper back
    and forth across the near/far switch (axis locks engage and release), next to B with the cue at
    its caps; the tank keeps the port balance and its level never below zero."""
    q_a, q_b, _, target_b = pregrasp_start(ideal)
    T_a = ideal.arm_a.tool_pose(q_a)
    cube = T_a[:3, 3] + (ideal.params.control.d_th - 0.005) * T_a[:3, 2]

    def back_and_forth(t, felt):
        twist = 0.002 * felt * np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
        twist[2] += 0.08 * math.cos(2 * math.pi * 0.5 * t)  # v_z: along the approach axis (n1), +-2.5 cm
        return twist

    tank = EnergyTank()
    run = run_held(ideal, "SHR", (q_a, q_b, cube, target_b), 0.01, 3.0, back_and_forth, tank=tank)
    assert run.modes == {Mode.NEAR, Mode.FAR}
    assert ControlStatus.FORCE_SATURATED in run.flags
    assert run.lowest_level >= 0.0
    assert run.port.max_surplus <= 1e-3, run.port.verdict
    print(f"switching: port surplus {run.port.max_surplus:.2e} J, full-loop {run.full.max_surplus:.3f} J, "
          f"lowest level {run.lowest_level:.4f} J, withheld {tank.withheld:.3f} J")
