"""Simulated haptic master (hsc.devices.master_dynamics): eq 2 dynamics, passivity, walls, saturation, locks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsc.devices.master_dynamics import MasterDevice, MasterParams
from hsc.devices.master_dynamics import kernel_so3_exp as so3_exp
from hsc.devices.master_dynamics import kernel_so3_log as so3_log
from hsc.devices.profiles import DEVICE_PROFILES
from hsc.errors import InvalidConfiguration, InvalidParameter

SMALL_WRENCH = np.array([0.02, -0.01, 0.015, 1e-4, -2e-4, 5e-5])  # [N, N m] stays inside


def test_velocity_converges_to_force_over_damping() -> None:
    device = MasterDevice()
    trajectory = device.run(np.zeros(6), SMALL_WRENCH, duration=2.0)
    expected = SMALL_WRENCH / device.params.damping_diagonal()
    np.testing.assert_allclose(trajectory.twist[-1], expected, rtol=1e-3)
    assert trajectory.time[-1] == pytest.approx(2.0)
    assert len(trajectory.time) == 2001


@pytest.mark.parametrize("axis", range(6))
def test_velocity_converges_per_axis(axis: int) -> None:
    params = MasterParams(mass=0.5, inertia=0.004, damping_linear=3.0, damping_angular=0.05)
    device = MasterDevice("sigma.7", params)
    f_h = np.zeros(6)
    f_h[axis] = SMALL_WRENCH[axis]
    trajectory = device.run(np.zeros(6), f_h, duration=3.0)
    expected = f_h / params.damping_diagonal()
    np.testing.assert_allclose(trajectory.twist[-1], expected, rtol=1e-3, atol=1e-12)


def _smooth_human(t: float, device: MasterDevice) -> np.ndarray:
    del device
    phases = np.arange(6)
    amplitude = np.array([0.2, 0.15, 0.2, 3e-3, 2e-3, 2.5e-3])
    return amplitude * np.sin(2 * math.pi * (0.7 + 0.3 * phases) * t + phases)


def test_device_is_passive_in_free_space() -> None:
    """With f_m = 0: KE(T) - KE(0) <= integral u^T f_h dt (eq 2 with B_m > 0)."""
    device = MasterDevice()
    trajectory = device.run(np.zeros(6), _smooth_human, duration=3.0)
    assert np.max(np.linalg.norm(trajectory.pose[:, :3], axis=1)) < device.profile.workspace_radius
    delta_ke = trajectory.kinetic_energy - trajectory.kinetic_energy[0]
    assert np.all(delta_ke <= trajectory.human_work + 1e-12)
    assert trajectory.human_work[-1] - delta_ke[-1] > 1e-6  # friction dissipated something


def test_device_is_passive_with_walls() -> None:
    """Pushing into the walls: KE + wall energy grows by at most the human work."""
    device = MasterDevice()
    f_h = np.array([6.0, -4.0, 3.0, 0.3, 0.2, -0.1])
    e0 = device.kinetic_energy() + device.potential_energy()
    work = 0.0
    for _ in range(3000):
        work += device.step(np.zeros(6), f_h).human_work
        stored = device.kinetic_energy() + device.potential_energy() - e0
        assert stored <= work * (1 + 1e-3) + 1e-9
    assert np.linalg.norm(device.position) > device.profile.workspace_radius


def test_free_motion_decays() -> None:
    device = MasterDevice()
    device.reset(twist=[0.1, 0.0, -0.05, 0.2, 0.1, 0.0])
    energies = device.run(np.zeros(6), np.zeros(6), duration=1.0).kinetic_energy
    assert np.all(np.diff(energies) <= 0)
    assert energies[-1] < 1e-3 * energies[0]


def test_momentum_and_kinetic_energy() -> None:
    params = MasterParams(mass=0.4, inertia=0.003)
    device = MasterDevice(params=params)
    u = np.array([0.1, -0.2, 0.05, 0.3, 0.0, -0.1])
    device.reset(twist=u)
    p_m = device.momentum()
    np.testing.assert_allclose(p_m, device.mass_matrix() @ u)
    assert device.kinetic_energy() == pytest.approx(0.5 * p_m @ np.linalg.solve(
        device.mass_matrix(), p_m))


@pytest.mark.parametrize("name", list(DEVICE_PROFILES))
def test_workspace_wall_holds_the_handle(name: str) -> None:
    device = MasterDevice(name)
    prof = device.profile
    f = prof.max_force
    direction = np.array([1.0, 2.0, -1.0]) / math.sqrt(6.0)
    trajectory = device.run(np.zeros(6), np.concatenate([f * direction, np.zeros(3)]), 3.0)
    radius = np.linalg.norm(trajectory.pose[:, :3], axis=1)
    # settles where the wall spring balances the push
    assert radius[-1] == pytest.approx(prof.workspace_radius + f / prof.wall_stiffness, rel=1e-3)
    # energy bound on the overshoot: k d^2 / 2 <= f (R + d)
    k, R = prof.wall_stiffness, prof.workspace_radius
    bound = (f + math.sqrt(f * f + 2 * k * f * R)) / k
    assert radius.max() <= R + bound


def test_rotation_wall_holds_the_handle() -> None:
    device = MasterDevice()
    prof = device.profile
    torque = 0.5
    trajectory = device.run(np.zeros(6), np.array([0, 0, 0, 0, torque, 0.0]), 3.0)
    angle = np.linalg.norm(trajectory.pose[:, 3:], axis=1)
    expected = prof.rotation_limit + torque / prof.rotation_wall_stiffness
    assert angle[-1] == pytest.approx(expected, rel=1e-3)
    assert angle.max() < math.pi - 0.5


def test_walls_never_pull() -> None:
    device = MasterDevice()
    device.reset(position=[0.07, 0.0, 0.0], twist=[-3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert np.all(device.wall_wrench() == 0.0)  # leaving fast: damping would pull, clamped
    device.reset(position=[0.07, 0.0, 0.0])
    assert device.wall_wrench()[0] == pytest.approx(-0.01 * device.profile.wall_stiffness)


def test_control_force_is_saturated_in_step() -> None:
    device = MasterDevice()
    result = device.step(np.array([100.0, 0, 0, 0, 0, -5.0]), np.zeros(6))
    np.testing.assert_allclose(result.rendered_wrench, [10.0, 0, 0, 0, 0, -1.0])


def test_lock_holds_locked_components() -> None:
    device = MasterDevice()
    device.reset(position=[0.01, -0.005, 0.0])
    mask = np.array([False, True, False, True, True, False])
    device.lock_axes(mask)
    f_h = np.array([0.03, 3.0, 0.02, 0.05, -0.04, 2e-4])
    trajectory = device.run(np.zeros(6), f_h, duration=2.0)
    displacement = trajectory.pose[-1] - trajectory.pose[0]
    prof = device.profile
    assert abs(displacement[1]) <= 1.01 * 3.0 / prof.wall_stiffness
    assert np.all(np.abs(displacement[3:5]) <= 1.01 * 0.05 / prof.rotation_wall_stiffness)
    assert abs(displacement[0]) > 0.02  # free axes move
    assert abs(trajectory.twist[-1, 1]) < 1e-6
    lock = device.locking_wrench()
    np.testing.assert_allclose(lock[mask], -f_h[mask], rtol=1e-3)
    assert np.all(lock[~mask] == 0.0)
    assert device.step(np.zeros(6), f_h).lock_wrench[1] == pytest.approx(-3.0, rel=1e-3)
    device.unlock()
    assert not device.locked_axes.any() and np.all(device.locking_wrench() == 0.0)


def test_stiff_lock_is_tighter_and_stays_stable() -> None:
    device = MasterDevice()
    device.lock_axes(np.array([True] * 3 + [False] * 3), stiffness=2e5, damping=200.0)
    trajectory = device.run(np.zeros(6), np.array([5.0, -5.0, 5.0, 0, 0, 0]), duration=0.5)
    assert np.all(np.isfinite(trajectory.pose))
    assert np.max(np.abs(trajectory.pose[:, :3])) < 2 * 5.0 / 2e5


def test_lock_rejects_bad_input() -> None:
    device = MasterDevice()
    with pytest.raises(InvalidParameter):
        device.lock_axes(np.array([1, 0, 0, 0, 0, 0]))
    with pytest.raises(InvalidParameter):
        device.lock_axes(np.ones(5, dtype=bool))
    with pytest.raises(InvalidParameter):
        device.lock_axes(np.ones(6, dtype=bool), stiffness=-1.0)
    with pytest.raises(InvalidParameter):
        device.lock_axes(np.ones(6, dtype=bool), damping=math.nan)
    with pytest.raises(InvalidParameter, match="no torque"):
        MasterDevice("omega.6").lock_axes(np.array([False] * 3 + [True] * 3))


@pytest.mark.parametrize("bad", [
    dict(f_m=[math.nan, 0, 0, 0, 0, 0]), dict(f_h=[0, 0, math.inf, 0, 0, 0]),
    dict(f_h=np.zeros(3)), dict(dt=0.0), dict(dt=-1e-3), dict(dt=math.nan), dict(f_m="force"),
])
def test_step_rejects_bad_input_and_keeps_state(bad: dict) -> None:
    device = MasterDevice()
    device.reset(position=[0.01, 0, 0], twist=[0.1, 0, 0, 0, 0, 0])
    before = (device.position, device.twist, device.time)
    args = dict(f_m=np.zeros(6), f_h=np.zeros(6), dt=1e-3) | bad
    with pytest.raises(InvalidConfiguration):
        device.step(**args)
    np.testing.assert_array_equal(device.position, before[0])
    np.testing.assert_array_equal(device.twist, before[1])
    assert device.time == before[2]


def test_huge_force_never_produces_nan() -> None:
    device = MasterDevice()
    for _ in range(50):
        try:
            result = device.step(np.zeros(6), np.full(6, 1e300))
        except InvalidConfiguration:
            break
        assert np.all(np.isfinite(result.pose)) and np.all(np.isfinite(result.twist))
    assert np.all(np.isfinite(device.position)) and np.all(np.isfinite(device.twist))


def test_long_step_is_substepped_stably() -> None:
    device = MasterDevice("lambda.7")
    device.reset(position=[0.15, 0.0, 0.0])
    for _ in range(20):
        device.step(np.zeros(6), np.zeros(6), dt=0.1)
    assert np.linalg.norm(device.position) <= device.profile.workspace_radius + 1e-3
    assert np.all(np.isfinite(device.twist))


def test_rotation_stays_orthonormal() -> None:
    device = MasterDevice()
    device.run(np.zeros(6), _smooth_human, duration=2.0)
    R = device.rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(-1.0, 1.0)] * 3), st.floats(0.0, math.pi - 1e-9))
def test_so3_log_inverts_exp(axis: tuple[float, float, float], angle: float) -> None:
    n = np.array(axis)
    if np.linalg.norm(n) < 1e-3:
        n = np.array([0.0, 0.0, 1.0])
    r = angle * n / np.linalg.norm(n)
    np.testing.assert_allclose(so3_exp(so3_log(so3_exp(r))), so3_exp(r), atol=1e-9)
    if angle < math.pi - 1e-6:
        np.testing.assert_allclose(so3_log(so3_exp(r)), r, atol=1e-8)


@pytest.mark.parametrize("kwargs", [dict(mass=0.0), dict(inertia=-1.0),
                                    dict(damping_linear=math.inf), dict(damping_angular=0.0)])
def test_invalid_master_params_raise(kwargs: dict) -> None:
    with pytest.raises(InvalidParameter, match="MasterParams"):
        MasterParams(**kwargs)


def test_reset_validates() -> None:
    device = MasterDevice()
    device.reset(rotation=[0.0, 0.0, 0.3])
    np.testing.assert_allclose(device.rotation_vector, [0.0, 0.0, 0.3])
    with pytest.raises(InvalidConfiguration):
        device.reset(rotation=2 * np.eye(3))
    with pytest.raises(InvalidConfiguration):
        device.reset(position=[0.0, math.nan, 0.0])
    with pytest.raises(InvalidConfiguration):
        device.run(np.zeros(6), np.zeros(6), duration=0.0)


# --- the compiled step against a plain NumPy re-implementation of the integration scheme ---------

def _reference_step(device: MasterDevice, f_m: np.ndarray, f_h: np.ndarray, dt: float,
                    lock: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
                    ) -> tuple[np.ndarray, ...]:
    """One MasterDevice.step written out with NumPy from the module docstring: explicit lock and
    walls, per-axis saturation, u1 = (M u0 + h f) / (M + h B), x1 = x0 (+) h u1, one Newton
    re-orthonormalisation. ``lock`` = (mask, K, D, anchor position, anchor rotation) or None."""
    prof, par = device.profile, device.params
    M, B = par.mass_diagonal(), par.damping_diagonal()
    cap = np.array([prof.max_force] * 3 + [prof.max_torque] * 3)
    p, R, u = device.position, device.rotation, device.twist
    n_sub = max(1, math.ceil(dt / device.max_substep() - 1e-9))
    h = dt / n_sub
    human = control = 0.0
    lock_w = np.zeros(6)
    for _ in range(n_sub):
        if lock is not None:
            mask, K, D, p0, R0 = lock
            error = np.concatenate([p - p0, so3_log(R @ R0.T)])
            lock_w = np.where(mask, -(K * error + D * u), 0.0)
        rendered = np.clip(f_m + lock_w, -cap, cap)
        wall = np.zeros(6)
        r = np.linalg.norm(p)
        if r > prof.workspace_radius:
            n = p / r
            wall[:3] = -max(0.0, prof.wall_stiffness * (r - prof.workspace_radius) + prof.wall_damping * n @ u[:3]) * n
        if 0.5 * (np.trace(R) - 1.0) < math.cos(prof.rotation_limit):  # angle > rotation_limit
            rv = so3_log(R)
            angle = np.linalg.norm(rv)
            n = rv / angle
            wall[3:] = -max(0.0, prof.rotation_wall_stiffness * (angle - prof.rotation_limit)
                            + prof.rotation_wall_damping * n @ u[3:]) * n
        u = (M * u + h * (rendered + wall + f_h)) / (M + h * B)
        p = p + h * u[:3]
        R = so3_exp(h * u[3:]) @ R
        R = R @ (1.5 * np.eye(3) - 0.5 * R.T @ R)
        human += h * f_h @ u
        control += h * rendered @ u
    return p, R, u, rendered, lock_w, wall, np.array(human), np.array(control)


@pytest.mark.parametrize("name", list(DEVICE_PROFILES))
def test_compiled_step_matches_numpy_reference(name: str) -> None:
    rng = np.random.default_rng(list(DEVICE_PROFILES).index(name))
    worst = 0.0
    for episode in range(6):
        device = MasterDevice(name)
        axis = rng.normal(size=3)
        device.reset(position=rng.uniform(-0.07, 0.07, 3),
                     rotation=axis / np.linalg.norm(axis) * rng.uniform(0.0, 3.0),
                     twist=rng.normal(size=6) * 0.3)
        lock = None
        if episode % 2 == 1:
            mask = rng.random(6) < 0.5
            if not device.profile.renders_torque:
                mask[3:] = False
            K, D = rng.uniform(50.0, 3000.0, 6), rng.uniform(0.0, 20.0, 6)
            K[3:] *= 1e-3
            D[3:] *= 1e-3
            device.lock_axes(mask, K, D)
            lock = (mask, K, D, device.position, device.rotation)
        for _ in range(150):
            f_m = rng.normal(size=6) * rng.choice([0.1, 5.0, 50.0])
            f_h = rng.normal(size=6) * rng.choice([0.1, 3.0, 20.0])
            dt = float(rng.choice([1e-3, 1e-3, 5e-4, 0.02]))
            expected = _reference_step(device, f_m, f_h, dt, lock)
            result = device.step(f_m, f_h, dt)
            got = (device.position, device.rotation, device.twist, result.rendered_wrench,
                   result.lock_wrench, result.wall_wrench, np.array(result.human_work),
                   np.array(result.control_work))
            for g, e in zip(got, expected, strict=True):
                worst = max(worst, float(np.max(np.abs(g - e))) / (1.0 + float(np.max(np.abs(e)))))
            np.testing.assert_array_equal(result.twist, device.twist)
            np.testing.assert_allclose(result.pose[:3], device.position, rtol=0, atol=0)
            np.testing.assert_allclose(result.pose[3:], so3_log(device.rotation), rtol=0, atol=1e-12)
    assert worst < 1e-12, worst


def test_compiled_pose_log_matches_so3_log_near_pi() -> None:
    device = MasterDevice()
    rng = np.random.default_rng(3)
    for angle in [0.0, 1e-9, 1e-7, 0.3, 2.49, 2.51, 3.0, math.pi - 1e-7, math.pi]:
        axis = rng.normal(size=3)
        device.reset(rotation=so3_exp(angle * axis / np.linalg.norm(axis)))
        np.testing.assert_allclose(device.pose[3:], so3_log(device.rotation), rtol=0, atol=1e-12)
        np.testing.assert_allclose(device.rotation_vector, so3_log(device.rotation), rtol=0, atol=0)


def test_step_results_do_not_alias_the_state() -> None:
    device = MasterDevice()
    result = device.step(np.zeros(6), SMALL_WRENCH)
    twist, position = device.twist, device.position
    for array in (result.pose, result.twist, result.rendered_wrench, result.lock_wrench, result.wall_wrench):
        array[:] = 123.0
    np.testing.assert_array_equal(device.twist, twist)
    np.testing.assert_array_equal(device.position, position)


def test_step_accepts_lists_and_views() -> None:
    a, b = MasterDevice(), MasterDevice()
    wrench = np.zeros((2, 6))
    wrench[1] = SMALL_WRENCH
    ra = a.step([0.0] * 6, list(SMALL_WRENCH))
    rb = b.step(wrench[0], wrench[:, 0:6][1])  # row views: contiguous float64
    np.testing.assert_array_equal(ra.twist, rb.twist)
    strided = np.zeros(12)
    strided[::2] = SMALL_WRENCH
    np.testing.assert_array_equal(MasterDevice().step(np.zeros(6), strided[::2]).twist, ra.twist)
    with pytest.raises(InvalidConfiguration, match="f_h"):
        a.step(np.zeros(6), np.array([0.0, 0.0, math.nan, 0.0, 0.0, 0.0]))
    with pytest.raises(InvalidConfiguration, match="f_m"):
        a.step(np.array([math.inf, 0.0, 0.0, 0.0, 0.0, 0.0]), np.zeros(6), dt=-1.0)


def test_compiled_potential_energy_matches_numpy() -> None:
    rng = np.random.default_rng(11)
    for name in DEVICE_PROFILES:
        device = MasterDevice(name)
        prof = device.profile
        for episode in range(20):
            axis = rng.normal(size=3)
            device.reset(position=rng.uniform(-0.1, 0.1, 3), rotation=axis / np.linalg.norm(axis) * rng.uniform(0, 3))
            lock = None
            if episode % 2:
                mask = rng.random(6) < 0.6
                if not prof.renders_torque:
                    mask[3:] = False
                K = rng.uniform(10.0, 1000.0, 6)
                device.lock_axes(mask, K)
                lock = (mask, K, device.position, device.rotation)
                device.step(np.zeros(6), rng.normal(size=6), 0.05)
            p, R = device.position, device.rotation
            expected = (0.5 * prof.wall_stiffness * max(0.0, np.linalg.norm(p) - prof.workspace_radius) ** 2
                        + 0.5 * prof.rotation_wall_stiffness
                        * max(0.0, np.linalg.norm(so3_log(R)) - prof.rotation_limit) ** 2)
            if lock is not None:
                mask, K, p0, R0 = lock
                error = np.concatenate([p - p0, so3_log(R @ R0.T)]) * mask
                expected += 0.5 * float(K @ error**2)
            assert device.potential_energy() == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_coupling_is_the_device_state_and_the_clock_moves_on_separately() -> None:
    """A compiled coupling gets the device's own state and parameters (written in place by the
    kernel, only on success: hsc.operator.hand tests that), the substeps and the clock;
    advance_clock moves only the clock."""
    from hsc.devices import _master_dynamics_kernel as mk

    device = MasterDevice()
    device.reset(position=[0.01, 0.0, 0.0])
    device.lock_axes(np.array([False, True, False, False, False, False]))
    coupled = device.coupling(1e-3)
    assert coupled.state.shape == (mk.STATE_SIZE,) and coupled.params.shape == (mk.PRM_SIZE,)
    assert (coupled.n_sub, coupled.h) == device.substeps(1e-3) and coupled.time == device.time
    assert coupled.params[mk.P_LOCK_MASK + 1] == 1.0 and coupled.params[mk.P_ANY_LOCK] == 1.0
    np.testing.assert_array_equal(coupled.state[mk.X_POSITION:mk.X_POSITION + 3], [0.01, 0.0, 0.0])
    coupled.state[mk.X_POSITION] = 0.02
    coupled.state[mk.X_TWIST + 2] = 0.1
    np.testing.assert_array_equal(device.position, [0.02, 0.0, 0.0])  # the state written in place is the device's
    np.testing.assert_array_equal(device.twist, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    t0 = device.time
    device.advance_clock(0.005)
    assert device.time == pytest.approx(t0 + 0.005)
    np.testing.assert_array_equal(device.position, [0.02, 0.0, 0.0])


def test_locks_are_compares_every_axis_of_any_mask() -> None:
    """locks_are: True exactly for the locked axes, for a bool array (the per-tick fast path) and for
    other masks (lists, ints, other shapes: the general comparison)."""
    device = MasterDevice()
    locked = np.array([False, True, False, True, True, False])
    assert device.locks_are(np.zeros(6, dtype=bool)) and device.locks_are([False] * 6)
    device.lock_axes(locked)
    assert device.locks_are(locked.copy()) and device.locks_are(locked.tolist())
    assert device.locks_are(locked.astype(int))
    for axis in range(6):
        other = locked.copy()
        other[axis] = not other[axis]
        assert not device.locks_are(other), axis
    assert not device.locks_are(np.zeros(7, dtype=bool)) and not device.locks_are(np.zeros(6, dtype=bool))
    device.unlock()
    assert device.locks_are(np.zeros(6, dtype=bool)) and not device.locks_are(locked)
