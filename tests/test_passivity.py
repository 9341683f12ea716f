"""Passivity analysis (hsc.passivity): storage function (eq 18), port-Hamiltonian forms of the
three modalities (eqs 21-23), closed-loop energy balance (eq 20) and the online monitor."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from hsc.devices.master_dynamics import MasterDevice, MasterParams
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.operator import Hand, sample_subject
from hsc.passivity import (
    PassivityMonitor,
    PortHamiltonianForm,
    energy_gradient,
    master_port_energy,
    shared_far_form,
    shared_near_form,
    stored_energy,
    teleoperation_form,
)
from hsc.tank import EnergyTank, TankParams

KINDS = ("teleoperation", "near", "far")
S_SEL = np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])  # eq 14
Z_SEL = np.diag([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])  # eq 14
SKEW_TOL = 1e-12


# --------------------------------------------------------------------------- random ingredients
def _orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(n, n)))
    return Q * np.sign(np.diag(R))


def random_slave_map(rng: np.random.Generator, n_a: int) -> np.ndarray:
    """A_a (n_a, 6): J_A^-1 of a well-conditioned square J_A (singular values in [0.5, 2]), or the
    damped inverse J_A^T (J_A J_A^T + lambda^2 I)^-1 of a random 6 x n_a Jacobian."""
    if n_a == 6:
        J_A = _orthogonal(rng, 6) @ np.diag(rng.uniform(0.5, 2.0, 6)) @ _orthogonal(rng, 6).T
        return np.linalg.inv(J_A)
    J_A = rng.normal(size=(6, n_a))
    return J_A.T @ np.linalg.inv(J_A @ J_A.T + 0.05**2 * np.eye(6))


def skew3(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def pointing_task(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p, d, L_p) of eqs 9-10 for a random pointing direction p and distance d [m]."""
    p = rng.normal(size=3)
    p /= np.linalg.norm(p)
    d = float(rng.uniform(0.05, 0.5))
    P_p = np.eye(3) - np.outer(p, p)
    L_p = np.hstack([-P_p / d, skew3(p)])
    return p, np.array(d), L_p


def null_space_basis(p: np.ndarray, d: float) -> np.ndarray:
    """N (6, 4) of eq 12."""
    P_p = np.eye(3) - np.outer(p, p)
    e_x, e_y = np.eye(3)[0], np.eye(3)[1]
    zero = np.zeros(3)
    n1 = np.concatenate([p, zero])
    n2 = np.concatenate([zero, p])
    n3 = np.concatenate([-skew3(p) @ e_y, -P_p @ e_y / d])
    n4 = np.concatenate([skew3(p) @ e_x, P_p @ e_x / d])
    return np.column_stack([n1, n2, n3, n4])


def random_selection(rng: np.random.Generator) -> np.ndarray:
    """Lambda (4, 6): four distinct rows of I_6 (eq 11)."""
    return np.eye(6)[np.sort(rng.choice(6, size=4, replace=False))]


def random_projector(rng: np.random.Generator, n_b: int) -> np.ndarray:
    """P_b = k_B2 (I - X^+ X) with X a random 2 x n_b 'L_s J_B' (eq 7), or a random PSD matrix."""
    k_B2 = float(rng.uniform(0.5, 2.0))
    if n_b >= 3:
        X = rng.normal(size=(2, n_b))
        return k_B2 * (np.eye(n_b) - np.linalg.pinv(X) @ X)
    Y = rng.normal(size=(n_b, n_b))
    return k_B2 * Y @ Y.T / max(n_b, 1)


@dataclass
class Ingredients:
    kind: str
    A_a: np.ndarray
    B_m: np.ndarray
    P_b: np.ndarray
    k: float
    N: np.ndarray
    Lambda: np.ndarray
    k_A2: float

    @property
    def n_a(self) -> int:
        return int(self.A_a.shape[0])


def random_ingredients(rng: np.random.Generator, kind: str, n_a: int = 6, n_b: int = 6,
                       eq12: bool = True) -> Ingredients:
    if eq12:
        p, d, _ = pointing_task(rng)
        N = null_space_basis(p, float(d))
    else:
        N = rng.normal(size=(6, 4))
    return Ingredients(kind, random_slave_map(rng, n_a), np.diag(rng.uniform(0.1, 2.0, 6)),
                       random_projector(rng, n_b), float(rng.uniform(0.5, 2.0)), N, random_selection(rng),
                       float(rng.uniform(0.1, 1.0)))


def build(ing: Ingredients, A_a: np.ndarray | None = None) -> PortHamiltonianForm:
    A = ing.A_a if A_a is None else A_a
    if ing.kind == "teleoperation":
        return teleoperation_form(A, ing.B_m, ing.P_b, ing.k)
    if ing.kind == "near":
        return shared_near_form(A, ing.N, ing.Lambda, ing.B_m, ing.P_b, ing.k)
    return shared_far_form(A, S_SEL, Z_SEL, ing.B_m, ing.P_b, ing.k, ing.k_A2)


def mismatched(form: PortHamiltonianForm, n_a: int, k: float, k_M: float) -> PortHamiltonianForm:
    """The closed loop when the force cue uses k_M instead of k: the (1,2) block (eqs 15-17)
    is scaled by k_M / k, the slave's (2,1) block is unchanged."""
    J = np.array(form.J)
    J[:6, 6:6 + n_a] *= k_M / k
    return PortHamiltonianForm(J, form.R, form.g)


# --------------------------------------------------------------------------- structure
def test_null_space_basis_of_eq12_spans_the_pointing_task_null_space() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        p, d, L_p = pointing_task(rng)
        N = null_space_basis(p, float(d))
        np.testing.assert_allclose(L_p @ N, 0.0, atol=1e-12)
        assert np.linalg.matrix_rank(N) == 4


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("n_a", "n_b"), [(6, 6), (7, 5), (4, 9), (6, 0)])
def test_forms_are_skew_and_dissipative_and_mismatch_breaks_skew(kind: str, n_a: int, n_b: int) -> None:
    rng = np.random.default_rng(KINDS.index(kind) * 1000 + n_a * 10 + n_b)
    worst_skew = worst_eig = 0.0
    for trial in range(100):
        ing = random_ingredients(rng, kind, n_a, n_b, eq12=trial % 2 == 0)
        form = build(ing)
        assert form.dim == 6 + n_a + n_b and form.input_dim == 6
        worst_skew = max(worst_skew, form.skew_error())
        worst_eig = min(worst_eig, form.min_dissipation_eigenvalue())
        assert form.check()
        k_M = ing.k * float(rng.choice([0.5, 2.0, 1.3]))
        bad = mismatched(form, n_a, ing.k, k_M)
        # the (1,2) block becomes -k_M X^T while the (2,1) block stays k X: J + J^T = (k - k_M) X^T
        block21 = form.J[6:6 + n_a, :6]
        expected = abs(k_M - ing.k) / ing.k * float(np.max(np.abs(block21)))
        assert bad.skew_error() == pytest.approx(expected, rel=1e-9)
        assert bad.skew_error() > 1e3 * SKEW_TOL
        assert not bad.check()
        assert bad.min_dissipation_eigenvalue() == form.min_dissipation_eigenvalue()
    assert worst_skew <= SKEW_TOL
    assert worst_eig >= -1e-12


@pytest.mark.parametrize("kind", KINDS)
def test_forms_reproduce_the_closed_loop_equations(kind: str) -> None:
    """x_dot of the PHS equals eq 2 (master) with the cues of eqs 15-17, the slave controllers of
    eqs 8 / 11 / 13 (primary tasks at steady state) and B's null-space action of eq 7."""
    rng = np.random.default_rng(7)
    for _ in range(30):
        ing = random_ingredients(rng, kind, 6, 6)
        form = build(ing)
        M = rng.uniform(0.1, 1.0, 6)
        p_m = rng.normal(size=6)
        gA, gB, f_h = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
        grad = energy_gradient(p_m, M, gA, gB)
        u_m = p_m / M
        A = ing.A_a
        if kind == "teleoperation":
            f_m = -ing.k * A.T @ gA  # eq 15
            qA_dot = A @ (ing.k * u_m)  # eq 8
        elif kind == "near":
            f_m = -ing.k * ing.Lambda.T @ ing.N.T @ A.T @ gA  # eq 16
            qA_dot = A @ (ing.k * ing.N @ ing.Lambda @ u_m)  # eq 11 with p = p_d
        else:
            f_m = -ing.k * S_SEL @ A.T @ gA  # eq 17
            qA_dot = A @ (ing.k * S_SEL @ u_m - ing.k_A2 * Z_SEL @ A.T @ gA)  # eq 13
        expected = np.concatenate([-ing.B_m @ u_m + f_m + f_h, qA_dot, -ing.P_b @ gB])
        np.testing.assert_allclose(form.xdot(grad, f_h), expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(form.output(grad), u_m, rtol=1e-15)
        assert form.supplied_power(grad, f_h) == pytest.approx(float(u_m @ f_h), rel=1e-12)
        assert form.dissipated_power(grad) == pytest.approx(float(grad @ form.R @ grad), rel=1e-12)
        assert form.dissipated_power(grad) >= 0.0
        # the interconnection does no work: dV/dt = supplied - dissipated (eq 20)
        dV = float(grad @ form.xdot(grad, f_h))
        assert dV == pytest.approx(form.supplied_power(grad, f_h) - form.dissipated_power(grad), abs=1e-12)


def test_asymmetric_selection_or_indefinite_autonomous_gain_fails_the_check() -> None:
    rng = np.random.default_rng(3)
    ing = random_ingredients(rng, "far")
    S = S_SEL.copy()
    S[0, 4] = 0.3  # no longer symmetric: controller k A_a S vs cue -k S A_a^T do not match
    form = shared_far_form(ing.A_a, S, Z_SEL, ing.B_m, ing.P_b, ing.k, ing.k_A2)
    assert form.skew_error() > 1e-3
    assert not form.check()
    form = shared_far_form(ing.A_a, S_SEL, -Z_SEL, ing.B_m, ing.P_b, ing.k, ing.k_A2)
    assert form.skew_error() <= SKEW_TOL
    assert form.min_dissipation_eigenvalue() < -1e-3
    assert not form.check()
    bad_damping = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -0.1])
    assert not teleoperation_form(ing.A_a, bad_damping, ing.P_b, ing.k).check()


def test_builder_validation() -> None:
    rng = np.random.default_rng(4)
    ing = random_ingredients(rng, "teleoperation")
    with pytest.raises(InvalidParameter):
        teleoperation_form(ing.A_a, ing.B_m, ing.P_b, 0.0)
    with pytest.raises(InvalidParameter):
        teleoperation_form(ing.A_a, ing.B_m, ing.P_b, math.nan)
    with pytest.raises(InvalidParameter):
        shared_far_form(ing.A_a, S_SEL, Z_SEL, ing.B_m, ing.P_b, 1.0, -0.1)
    with pytest.raises(InvalidConfiguration):
        teleoperation_form(ing.A_a[:, :5], ing.B_m, ing.P_b, 1.0)
    with pytest.raises(InvalidConfiguration):
        teleoperation_form(ing.A_a, ing.B_m, ing.P_b[:, :4], 1.0)
    bad = ing.A_a.copy()
    bad[0, 0] = math.nan
    with pytest.raises(InvalidConfiguration):
        teleoperation_form(bad, ing.B_m, ing.P_b, 1.0)
    with pytest.raises(InvalidConfiguration):
        shared_near_form(ing.A_a, ing.N, ing.Lambda[:3], ing.B_m, ing.P_b, 1.0)
    # B_m may be given as its diagonal
    diagonal = teleoperation_form(ing.A_a, np.diag(ing.B_m), ing.P_b, 1.0)
    np.testing.assert_array_equal(diagonal.R, teleoperation_form(ing.A_a, ing.B_m, ing.P_b, 1.0).R)
    form = teleoperation_form(ing.A_a, ing.B_m, ing.P_b, 1.0)
    with pytest.raises(InvalidConfiguration):
        form.xdot(np.zeros(5), np.zeros(6))
    with pytest.raises(InvalidConfiguration):
        form.xdot(np.zeros(form.dim), np.zeros(3))
    with pytest.raises(InvalidConfiguration):
        form.xdot(np.full(form.dim, math.nan), np.zeros(6))
    with pytest.raises(InvalidConfiguration):
        PortHamiltonianForm(np.zeros((3, 4)), np.zeros((3, 3)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="read-only"):
        form.J[0, 0] = 1.0


def test_stored_energy_matches_the_master_and_eq18() -> None:
    rng = np.random.default_rng(5)
    params = MasterParams(mass=0.4, inertia=0.003)
    device = MasterDevice(params=params)
    twist = rng.normal(size=6) * 0.05
    device.reset(twist=twist)
    H = 0.37
    energy = stored_energy(device.momentum(), device.mass_matrix(), H)
    assert energy == pytest.approx(device.kinetic_energy() + H, rel=1e-14)
    assert stored_energy(device.momentum(), params.mass_diagonal(), H) == pytest.approx(energy, rel=1e-14)
    # full symmetric M_m: 1/2 p^T M^-1 p, and dV/dp_m = M^-1 p = u_m (finite differences)
    X = rng.normal(size=(6, 6))
    M = X @ X.T + 0.5 * np.eye(6)
    p = rng.normal(size=6)
    assert stored_energy(p, M, 0.0) == pytest.approx(0.5 * p @ np.linalg.solve(M, p), rel=1e-12)
    grad = energy_gradient(p, M, np.ones(2), np.zeros(0))
    h = 1e-6
    fd = [(stored_energy(p + h * e, M, 0.0) - stored_energy(p - h * e, M, 0.0)) / (2 * h) for e in np.eye(6)]
    np.testing.assert_allclose(grad[:6], fd, rtol=1e-6, atol=1e-8)
    np.testing.assert_array_equal(grad[6:], np.ones(2))
    with pytest.raises(InvalidParameter):
        stored_energy(p, -np.eye(6), 0.0)
    with pytest.raises(InvalidParameter):
        stored_energy(p, np.ones(6) * np.array([1, 1, 1, 1, 1, 0]), 0.0)
    with pytest.raises(InvalidConfiguration):
        stored_energy(np.full(6, math.nan), M, 0.0)
    with pytest.raises(InvalidConfiguration):
        stored_energy(p, M, math.nan)
    with pytest.raises(InvalidConfiguration):
        stored_energy(p[:5], M, 0.0)


# --------------------------------------------------------------------------- closed-loop simulation
class QuadraticBarrierCost:
    """A smooth H(q_A, q_B) per trajectory (K of them), q = [q_A, q_B] (n,) [rad]:

    ``sum kappa (q - c)^2 / 2 + rho sum (1/(L - q) + 1/(L + q) - 2/L) + rho_c exp(-|D|^2 / sigma^2)``
    with ``D = q_A[:m] - q_B[:m]`` (m = min(n_a, n_b)): joint-limit-like barriers at |q| = L and a
    mixed A-B term like h_C.
    """

    L = 2.0  # [rad]
    rho = 0.02  # [J rad]
    rho_c = 0.3  # [J]
    sigma = 0.7  # [rad]

    def __init__(self, rng: np.random.Generator, K: int, n_a: int, n_b: int) -> None:
        self.n_a, self.n_b = n_a, n_b
        self.m = min(n_a, n_b)
        self.kappa = rng.uniform(0.2, 1.0, (K, n_a + n_b))  # [J/rad^2]
        self.c = rng.uniform(-0.5, 0.5, (K, n_a + n_b))  # [rad]

    def _difference(self, q: np.ndarray) -> np.ndarray:
        return q[:, :self.m] - q[:, self.n_a:self.n_a + self.m]

    def value(self, q: np.ndarray) -> np.ndarray:
        L = self.L
        barrier = self.rho * np.sum(1.0 / (L - q) + 1.0 / (L + q) - 2.0 / L, axis=1)
        D = self._difference(q)
        mixed = self.rho_c * np.exp(-np.sum(D * D, axis=1) / self.sigma**2)
        return np.asarray(0.5 * np.sum(self.kappa * (q - self.c) ** 2, axis=1) + barrier + mixed)

    def grad(self, q: np.ndarray) -> np.ndarray:
        L = self.L
        grad = self.kappa * (q - self.c) + self.rho * (1.0 / (L - q) ** 2 - 1.0 / (L + q) ** 2)
        D = self._difference(q)
        coupling = (self.rho_c * np.exp(-np.sum(D * D, axis=1) / self.sigma**2))[:, None] * (-2.0 * D / self.sigma**2)
        grad[:, :self.m] += coupling
        grad[:, self.n_a:self.n_a + self.m] -= coupling
        return np.asarray(grad)


class SmoothForce:
    """f_h(t) (K, 6) [N, N m]: three random sinusoids per component."""

    def __init__(self, rng: np.random.Generator, K: int, scale: float = 0.5) -> None:
        self.a = rng.normal(0.0, scale, (K, 6, 3))
        self.w = rng.uniform(1.0, 15.0, (K, 6, 3))  # [rad/s]
        self.phi = rng.uniform(0.0, 2 * np.pi, (K, 6, 3))

    def __call__(self, t: float) -> np.ndarray:
        return np.asarray(np.sum(self.a * np.sin(self.w * t + self.phi), axis=2))


def zero_force(K: int) -> Callable[[float], np.ndarray]:
    return lambda t: np.zeros((K, 6))


@dataclass
class Trajectories:
    t: np.ndarray  # (S,) [s]
    V: np.ndarray  # (S, K) [J]
    W: np.ndarray  # (S, K) int u_m^T f_h [J]
    D: np.ndarray  # (S, K) int dV^T R dV [J]
    E: np.ndarray  # (S, K) int dV^T J dV [J] (zero for a skew J)
    u: np.ndarray  # (S, K, 6) u_m [m/s, rad/s]
    f: np.ndarray  # (S, K, 6) f_h [N, N m]


def simulate(forms: list[PortHamiltonianForm], M: np.ndarray, cost: QuadraticBarrierCost, x0: np.ndarray,
             force: Callable[[float], np.ndarray], T: float, dt: float) -> Trajectories:
    """RK4 of x_dot = (J - R) dV/dx + g f_h for K trajectories at once, with the supplied work W,
    the dissipated energy D and the interconnection work E integrated alongside."""
    J = np.stack([f.J for f in forms])
    R = np.stack([f.R for f in forms])
    G = np.stack([f.g for f in forms])
    drift = J - R
    K, n = x0.shape

    def grad_V(x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[:, :6] / M, cost.grad(x[:, 6:])], axis=1)

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        g = grad_V(z[:, :n])
        f_h = force(t)
        x_dot = np.einsum("kij,kj->ki", drift, g) + np.einsum("kij,kj->ki", G, f_h)
        y = np.einsum("kij,ki->kj", G, g)
        extra = np.stack([np.sum(y * f_h, axis=1), np.einsum("ki,kij,kj->k", g, R, g),
                          np.einsum("ki,kij,kj->k", g, J, g)], axis=1)
        return np.concatenate([x_dot, extra], axis=1)

    def energy(x: np.ndarray) -> np.ndarray:
        return np.asarray(0.5 * np.sum(x[:, :6] ** 2 / M, axis=1) + cost.value(x[:, 6:]))

    steps = round(T / dt)
    z = np.concatenate([x0, np.zeros((K, 3))], axis=1)
    ts, Vs, Ws, Ds, Es, us, fs = [], [], [], [], [], [], []

    def record(t: float, z: np.ndarray) -> None:
        ts.append(t)
        Vs.append(energy(z[:, :n]))
        Ws.append(z[:, n].copy())
        Ds.append(z[:, n + 1].copy())
        Es.append(z[:, n + 2].copy())
        us.append(z[:, :6] / M)
        fs.append(force(t))

    record(0.0, z)
    for i in range(steps):
        t = i * dt
        k1 = rhs(t, z)
        k2 = rhs(t + dt / 2, z + dt / 2 * k1)
        k3 = rhs(t + dt / 2, z + dt / 2 * k2)
        k4 = rhs(t + dt, z + dt * k3)
        z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        record((i + 1) * dt, z)
    return Trajectories(np.array(ts), np.array(Vs), np.array(Ws), np.array(Ds), np.array(Es), np.array(us),
                        np.array(fs))


def random_batch(rng: np.random.Generator, kind: str, K: int, n_a: int = 6, n_b: int = 6
                 ) -> tuple[list[Ingredients], list[PortHamiltonianForm], np.ndarray, QuadraticBarrierCost, np.ndarray]:
    ingredients = [random_ingredients(rng, kind, n_a, n_b, eq12=i % 2 == 0) for i in range(K)]
    forms = [build(ing) for ing in ingredients]
    M = rng.uniform(0.1, 1.0, (K, 6))  # diag M_m [kg | kg m^2]
    cost = QuadraticBarrierCost(rng, K, n_a, n_b)
    q0 = rng.uniform(-1.0, 1.0, (K, n_a + n_b))
    p0 = M * rng.normal(0.0, 0.5, (K, 6))
    return ingredients, forms, M, cost, np.concatenate([p0, q0], axis=1)


def monitor_trajectory(traj: Trajectories, k: int, every: int, tolerance: float) -> PassivityMonitor:
    monitor = PassivityMonitor(tolerance=tolerance)
    for i in range(0, len(traj.t), every):
        monitor.update(float(traj.t[i]), float(traj.V[i, k]), traj.u[i, k], traj.f[i, k])
    return monitor


T_SIM = 0.5  # [s]
DT_SIM = 1e-4  # [s]


def test_cost_gradient_is_analytic() -> None:
    rng = np.random.default_rng(11)
    cost = QuadraticBarrierCost(rng, 4, 6, 5)
    q = rng.uniform(-1.5, 1.5, (4, 11))
    h = 1e-6
    fd = np.stack([(cost.value(q + h * e) - cost.value(q - h * e)) / (2 * h) for e in np.eye(11)], axis=1)
    np.testing.assert_allclose(cost.grad(q), fd, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("kind", KINDS)
def test_closed_loop_satisfies_eq20_along_random_trajectories(kind: str) -> None:
    rng = np.random.default_rng({"teleoperation": 21, "near": 22, "far": 23}[kind])
    K = 50
    _, forms, M, cost, x0 = random_batch(rng, kind, K)
    traj = simulate(forms, M, cost, x0, SmoothForce(rng, K), T_SIM, DT_SIM)
    assert np.all(np.isfinite(traj.V))
    # stored_energy agrees with the simulator's V
    assert stored_energy(x0[0, :6], M[0], float(cost.value(x0[:1, 6:])[0])) == pytest.approx(traj.V[0, 0])
    surplus = traj.V - traj.V[0] - traj.W  # (S, K): must stay <= 0 (inequality 20) at all times
    assert np.max(surplus) <= 1e-9
    # equality in eq 20: V(t) - V(0) = W(t) - int dV^T R dV, to RK4 accuracy
    balance = traj.V - traj.V[0] - traj.W + traj.D
    assert np.max(np.abs(balance)) <= 1e-9
    assert np.max(np.abs(traj.E)) <= 1e-12  # the interconnection does no work
    assert np.all(np.diff(traj.D, axis=0) >= -1e-15)  # dissipation only removes energy
    assert np.max(traj.D[-1]) > 1e-3  # ... and did so noticeably (non-trivial trajectories)
    assert np.max(np.abs(traj.W[-1])) > 1e-3  # the human did work
    # the online monitor (trapezoidal rule on 1 kHz samples) agrees
    for k in range(K):
        monitor = monitor_trajectory(traj, k, every=10, tolerance=1e-6)
        assert not monitor.violated, monitor.verdict
        assert monitor.verdict == "passive"
        assert monitor.work == pytest.approx(traj.W[-1, k], abs=1e-5)


@pytest.mark.parametrize(("n_a", "n_b"), [(7, 5), (4, 9)])
@pytest.mark.parametrize("kind", KINDS)
def test_closed_loop_eq20_other_dimensions(kind: str, n_a: int, n_b: int) -> None:
    rng = np.random.default_rng(n_a * 100 + n_b)
    K = 10
    _, forms, M, cost, x0 = random_batch(rng, kind, K, n_a, n_b)
    traj = simulate(forms, M, cost, x0, SmoothForce(rng, K), 0.2, DT_SIM)
    assert np.max(traj.V - traj.V[0] - traj.W) <= 1e-9
    assert np.max(np.abs(traj.V - traj.V[0] - traj.W + traj.D)) <= 1e-9


@pytest.mark.parametrize("kind", KINDS)
def test_closed_loop_eq20_with_state_dependent_jacobian(kind: str) -> None:
    """A_a(q_A) = (G0 + 0.25 diag(sin q_A))^-1 recomputed at every RK4 stage: J(x), R(x) vary
    along the trajectory and the energy balance still holds."""
    rng = np.random.default_rng({"teleoperation": 31, "near": 32, "far": 33}[kind])
    T, dt = 0.2, 1e-4
    for _ in range(3):
        ing = random_ingredients(rng, kind)
        G0 = _orthogonal(rng, 6) @ np.diag(rng.uniform(1.0, 2.0, 6)) @ _orthogonal(rng, 6).T
        M = rng.uniform(0.1, 1.0, 6)
        cost = QuadraticBarrierCost(rng, 1, 6, 6)
        force = SmoothForce(rng, 1)
        x = np.concatenate([M * rng.normal(0.0, 0.5, 6), rng.uniform(-1.0, 1.0, 12)])

        def rhs(t: float, z: np.ndarray, ing: Ingredients = ing, G0: np.ndarray = G0, M: np.ndarray = M,
                cost: QuadraticBarrierCost = cost, force: SmoothForce = force) -> np.ndarray:
            A_a = np.linalg.inv(G0 + 0.25 * np.diag(np.sin(z[6:12])))
            form = build(ing, A_a)
            grad = energy_gradient(z[:6], M, *np.split(cost.grad(z[None, 6:18])[0], [6]))
            f_h = force(t)[0]
            return np.concatenate([form.xdot(grad, f_h),
                                   [form.supplied_power(grad, f_h), form.dissipated_power(grad)]])

        def energy(z: np.ndarray, M: np.ndarray = M, cost: QuadraticBarrierCost = cost) -> float:
            return stored_energy(z[:6], M, float(cost.value(z[None, 6:18])[0]))

        z = np.concatenate([x, [0.0, 0.0]])
        V0 = energy(z)
        worst = -math.inf
        for i in range(round(T / dt)):
            t = i * dt
            k1 = rhs(t, z)
            k2 = rhs(t + dt / 2, z + dt / 2 * k1)
            k3 = rhs(t + dt / 2, z + dt / 2 * k2)
            k4 = rhs(t + dt, z + dt * k3)
            z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            worst = max(worst, energy(z) - V0 - z[18])
        assert worst <= 1e-9
        assert abs(energy(z) - V0 - z[18] + z[19]) <= 1e-9
        assert z[19] > 1e-4


# --------------------------------------------------------------------------- mismatched gains
def near_constraint_batch(rng: np.random.Generator, kind: str, K: int
                          ) -> tuple[list[Ingredients], np.ndarray, QuadraticBarrierCost, np.ndarray]:
    """Master at rest, q_A close to its barriers (large grad_qA H), B idle (k_B2 = 0), light
    master damping: the cue will push the handle away from the constraint."""
    ingredients = []
    for _ in range(K):
        ing = random_ingredients(rng, kind)
        ing.P_b = np.zeros((6, 6))
        ing.B_m = np.diag(rng.uniform(0.05, 0.3, 6))
        ing.k = float(rng.uniform(1.0, 2.0))
        ing.k_A2 = 1e-3  # weak autonomous orientation (its dissipation is there from t = 0)
        ingredients.append(ing)
    M = rng.uniform(0.2, 1.0, (K, 6))
    cost = QuadraticBarrierCost(rng, K, 6, 6)
    q_A = rng.choice([-1.0, 1.0], (K, 6)) * rng.uniform(1.6, 1.8, (K, 6))
    q_B = rng.uniform(-0.3, 0.3, (K, 6))
    return ingredients, M, cost, np.concatenate([np.zeros((K, 6)), q_A, q_B], axis=1)


@pytest.mark.parametrize("kind", KINDS)
def test_mismatched_cue_gain_injects_energy(kind: str) -> None:
    """k_M = 2 k_A, f_h = 0, master at rest near a constraint: V rises above V(0) and the monitor
    flags it; the same initial states with matched gains stay passive."""
    rng = np.random.default_rng({"teleoperation": 41, "near": 42, "far": 43}[kind])
    K = 10
    ingredients, M, cost, x0 = near_constraint_batch(rng, kind, K)
    matched = [build(ing) for ing in ingredients]
    bad = [mismatched(form, 6, ing.k, 2.0 * ing.k) for form, ing in zip(matched, ingredients, strict=True)]
    T = 0.2
    traj = simulate(bad, M, cost, x0, zero_force(K), T, DT_SIM)
    assert np.all(traj.W == 0.0)
    # the surplus is the work of the non-skew interconnection (eq 20 with J + J^T != 0), to RK4
    # accuracy (lower than in the passive runs: the pumped energy drives q_A deep into the barriers)
    assert np.max(np.abs(traj.V - traj.V[0] + traj.D - traj.E)) <= 1e-6
    assert np.all(traj.E[-1] > 0.0)
    assert np.all(np.max(traj.V - traj.V[0], axis=0) > 1e-4)  # V grows above V(0) in every one
    for k in range(K):
        monitor = monitor_trajectory(traj, k, every=10, tolerance=1e-6)
        assert monitor.violated
        assert monitor.verdict.startswith("energy surplus of ")
        assert monitor.max_surplus == pytest.approx(np.max(traj.V[::10, k] - traj.V[0, k]), rel=1e-9)
        assert 0.0 < monitor.violation_time < T  # type: ignore[operator]
    good = simulate(matched, M, cost, x0, zero_force(K), T, DT_SIM)
    assert np.max(good.V - good.V[0]) <= 1e-9
    for k in range(K):
        assert not monitor_trajectory(good, k, every=10, tolerance=1e-6).violated


def test_mismatched_gains_flag_some_random_trajectories() -> None:
    """k_M = 2 k_A from random states with random human forces: the interconnection injects energy
    (E > 0) in most trajectories, but the monitor only sees the net surplus V - V(0) - W = E - D, so
    it flags only those where the injection beats the dissipation (seed 51: 2/50 in
    teleoperation, 13/50 near, 0/50 far, where k_A2 A_a Z A_a^T dissipates a lot)."""
    rng = np.random.default_rng(51)
    K = 50
    flagged = {}
    for kind in KINDS:
        ingredients, forms, M, cost, x0 = random_batch(rng, kind, K)
        bad = [mismatched(form, 6, ing.k, 2.0 * ing.k) for form, ing in zip(forms, ingredients, strict=True)]
        traj = simulate(bad, M, cost, x0, SmoothForce(rng, K), 0.3, DT_SIM)
        assert np.sum(traj.E[-1] > 1e-3) >= K // 2, kind
        np.testing.assert_allclose(traj.V - traj.V[0] - traj.W, traj.E - traj.D, atol=1e-6)
        monitors = [monitor_trajectory(traj, k, every=10, tolerance=1e-6) for k in range(K)]
        flagged[kind] = sum(m.violated for m in monitors)
        for k, monitor in enumerate(monitors):
            surplus = traj.V[::10, k] - traj.V[0, k] - traj.W[::10, k]
            assert monitor.violated == bool(np.max(surplus) > 1e-6 + 1e-5), (kind, k)  # 1e-5: quadrature
    assert flagged["teleoperation"] + flagged["near"] + flagged["far"] >= 1
    assert flagged["near"] >= 1


# --------------------------------------------------------------------------- monitor
def _linear_power_samples(n: int = 1000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t = k ms, u_m = [t, 0...], f_h = [2, 0...]: P = 2 t, W = t^2 exactly (trapezoid is exact)."""
    t = np.arange(n + 1) * 1e-3
    u = np.zeros((n + 1, 6))
    u[:, 0] = t
    f = np.zeros((n + 1, 6))
    f[:, 0] = 2.0
    return t, u, f


def test_monitor_passive_sequence() -> None:
    t, u, f = _linear_power_samples()
    monitor = PassivityMonitor(tolerance=1e-12)
    for ti, ui, fi in zip(t, u, f, strict=True):
        surplus = monitor.update(float(ti), 1.0 + ti**2 - 0.1 * ti, ui, fi)  # dissipates 0.1 W
        assert surplus <= 1e-12
    assert not monitor.violated
    assert monitor.verdict == "passive"
    assert monitor.violation_time is None and monitor.violation_surplus is None
    assert monitor.work == pytest.approx(1.0, rel=1e-12)
    assert monitor.surplus == pytest.approx(-0.1, rel=1e-9)
    assert monitor.max_surplus <= 1e-12
    assert monitor.samples == 1001 and monitor.initial_energy == 1.0 and monitor.start_time == 0.0
    assert monitor.time == pytest.approx(1.0)


def test_monitor_flags_injected_energy_at_the_right_time() -> None:
    t, u, f = _linear_power_samples()
    monitor = PassivityMonitor(tolerance=1e-3)
    for i, (ti, ui, fi) in enumerate(zip(t, u, f, strict=True)):
        jump = 0.01 if i >= 500 else 0.0  # 10 mJ appear from nowhere at t = 0.5 s
        monitor.update(float(ti), 1.0 + ti**2 + jump, ui, fi)
    assert monitor.violated
    assert monitor.violation_time == pytest.approx(0.5, abs=1e-12)
    assert monitor.violation_surplus == pytest.approx(0.01, rel=1e-9)
    assert monitor.verdict == "energy surplus of 0.01 J at t = 0.5 s"
    # gradual injection: 0.02 t^2 J extra crosses a 1 mJ tolerance at t = sqrt(0.05) = 0.2236 s
    monitor = PassivityMonitor(tolerance=1e-3)
    for ti, ui, fi in zip(t, u, f, strict=True):
        monitor.update(float(ti), 1.0 + 1.02 * ti**2, ui, fi)
    assert monitor.violation_time == pytest.approx(0.224, abs=1e-12)
    assert monitor.max_surplus == pytest.approx(0.02, rel=1e-9)
    assert monitor.max_surplus_time == pytest.approx(1.0)
    assert monitor.verdict.startswith("energy surplus of 0.00100") and "(max 0.02 J at t = 1 s)" in monitor.verdict


def test_monitor_rules() -> None:
    t, u, f = _linear_power_samples(100)
    works = {}
    for rule in ("trapezoid", "left", "right"):
        monitor = PassivityMonitor(rule=rule)
        for ti, ui, fi in zip(t, u, f, strict=True):
            monitor.update(float(ti), 0.0, ui, fi)
        works[rule] = monitor.work
    h, T = 1e-3, 0.1
    assert works["trapezoid"] == pytest.approx(T**2, rel=1e-12)
    assert works["left"] == pytest.approx(T**2 - h * T, rel=1e-9)
    assert works["right"] == pytest.approx(T**2 + h * T, rel=1e-9)


def test_monitor_with_master_step_work() -> None:
    """The discrete master (semi-implicit Euler) satisfies KE1 - KE0 <= human_work exactly in
    free space: fed with MasterStep.human_work the monitor sees no surplus; rule="right" with the
    post-step twist reproduces the same work."""
    rng = np.random.default_rng(61)
    device = MasterDevice()
    by_work = PassivityMonitor(tolerance=1e-12)
    by_samples = PassivityMonitor(tolerance=1e-12, rule="right")
    by_work.update(0.0, device.kinetic_energy())
    by_samples.update(0.0, device.kinetic_energy())
    a, w = rng.normal(0.0, 0.05, 6), rng.uniform(2.0, 10.0, 6)
    for _ in range(500):
        f_h = a * np.sin(w * device.time)
        step = device.step(np.zeros(6), f_h)
        by_work.add_work(step.human_work)
        by_work.update(device.time, device.kinetic_energy())
        by_samples.update(device.time, device.kinetic_energy(), step.twist, f_h)
    assert float(np.linalg.norm(device.position)) < device.profile.workspace_radius  # never hit a wall
    for monitor in (by_work, by_samples):
        assert not monitor.violated
        assert monitor.max_surplus <= 1e-12
    assert by_samples.work == pytest.approx(by_work.work, rel=1e-12)
    assert by_work.surplus < -1e-6  # friction dissipated something


def test_monitor_validation_and_reset() -> None:
    with pytest.raises(InvalidParameter):
        PassivityMonitor(tolerance=-1e-3)
    with pytest.raises(InvalidParameter):
        PassivityMonitor(tolerance=math.nan)
    with pytest.raises(InvalidParameter):
        PassivityMonitor(rule="simpson")  # type: ignore[arg-type]
    monitor = PassivityMonitor()
    with pytest.raises(InvalidConfiguration):
        monitor.add_work(1.0)  # no reference yet
    with pytest.raises(InvalidConfiguration):
        monitor.update(0.0, math.nan)
    with pytest.raises(InvalidConfiguration):
        monitor.update(math.nan, 0.0)
    monitor.update(0.0, 1.0, np.zeros(6), np.zeros(6))
    with pytest.raises(InvalidConfiguration):
        monitor.update(0.1, 1.0, np.full(6, math.nan), np.zeros(6))
    with pytest.raises(InvalidConfiguration):
        monitor.update(0.1, 1.0, np.zeros(6), np.array([0, 0, 0, 0, 0, math.inf]))
    with pytest.raises(InvalidConfiguration):
        monitor.update(0.1, 1.0, np.zeros(6), None)
    with pytest.raises(InvalidConfiguration):
        monitor.update(0.1, 1.0, np.zeros(6), np.zeros(5))
    with pytest.raises(InvalidConfiguration):
        monitor.add_work(math.nan)
    monitor.update(0.2, 1.0)
    with pytest.raises(InvalidConfiguration):
        monitor.update(0.1, 1.0)  # backwards
    monitor.add_work(0.5)
    with pytest.raises(InvalidConfiguration):
        monitor.update(0.3, 1.0, np.zeros(6), np.zeros(6))  # both work sources in one interval
    monitor.update(0.3, 1.4)
    assert monitor.work == 0.5 and monitor.surplus == pytest.approx(-0.1)
    monitor.update(0.4, 2.0)
    assert monitor.violated and monitor.violation_time == pytest.approx(0.4)
    monitor.reset()
    assert not monitor.violated and monitor.samples == 0 and monitor.work == 0.0
    assert monitor.verdict == "passive"
    monitor.update(np.float64(1.0), np.float32(2.0))
    assert monitor.initial_energy == 2.0 and monitor.start_time == 1.0


def test_monitor_is_cheap() -> None:
    monitor = PassivityMonitor()
    u, f = np.ones(6), np.ones(6)
    n = 20_000
    start = time.perf_counter()
    for i in range(n):
        monitor.update(i * 1e-3, 0.0, u, f)
    per_call = (time.perf_counter() - start) / n
    assert per_call < 1e-4  # [s]: far below a 1 kHz period


def test_monitor_summary_is_numbers() -> None:
    t, u, f = _linear_power_samples(100)
    monitor = PassivityMonitor(tolerance=1e-3)
    for i, (ti, ui, fi) in enumerate(zip(t, u, f, strict=True)):
        monitor.update(float(ti), 1.0 + ti**2 + (0.01 if i >= 50 else 0.0), ui, fi)
    summary = monitor.summary()
    assert all(isinstance(value, float) for value in summary.values())
    assert summary["violated"] == 1.0
    assert summary["violation_time"] == pytest.approx(0.05)
    assert summary["max_surplus"] == pytest.approx(monitor.max_surplus)
    assert summary["final_surplus"] == pytest.approx(0.01)
    assert summary["work"] == pytest.approx(0.01, rel=1e-9)
    assert summary["duration"] == pytest.approx(0.1)
    quiet = PassivityMonitor()
    quiet.update(0.0, 1.0)
    quiet.update(1.0, 0.5)
    summary = quiet.summary()
    assert summary["violated"] == 0.0 and math.isnan(summary["violation_time"])
    assert summary["final_surplus"] == pytest.approx(-0.5) and summary["max_surplus"] == 0.0


# --------------------------------------------------------------------------- the energy tank (hsc.tank)
def test_tank_never_goes_below_its_floor_and_books_every_joule() -> None:
    """Random cues and twists at a real device's loop rate: the level stays >= the threshold, the
    books balance (level = initial + dissipated - drawn - spilled), scaling only touches samples that
    draw, and a sample that does not draw passes unchanged."""
    rng = np.random.default_rng(71)
    damping = np.array([2.0, 2.0, 2.0, 0.02, 0.02, 0.02])
    tank = EnergyTank(TankParams(initial=0.2, capacity=0.4, threshold=0.01), damping=damping)
    drawn = 0.0
    for _ in range(20_000):
        f = rng.normal(0.0, 5.0, 6)
        u = rng.normal(0.0, 0.2, 6)
        dt = 0.01
        before = tank.energy
        out = tank.render(f, u, dt)
        harvest = dt * float(damping @ (u * u))
        draw = dt * float(f @ u)
        assert tank.energy >= 0.01 - 1e-12
        if draw <= harvest or before + harvest - draw >= 0.01:
            np.testing.assert_array_equal(out, f)  # passes unchanged
        else:
            assert 0.0 <= tank.scale < 1.0
            np.testing.assert_allclose(out, tank.scale * f)
            assert tank.energy == pytest.approx(0.01, abs=1e-12)  # scaled to land on the floor
        drawn += dt * float(out @ u)
    assert tank.drawn == pytest.approx(drawn, rel=1e-12)
    assert tank.energy == pytest.approx(0.2 + tank.dissipated - tank.drawn - tank.spilled, abs=1e-9)
    assert tank.scaled_samples > 100 and tank.withheld > 0.0 and tank.spilled > 0.0
    assert tank.energy <= 0.4
    summary = tank.summary()
    assert summary["tank_energy"] == tank.energy and summary["tank_withheld"] == tank.withheld


def test_tank_books_a_late_correction_and_refuses_until_refilled() -> None:
    tank = EnergyTank(TankParams(initial=0.1, capacity=1.0, threshold=0.01))
    tank.book(0.2)  # the held force did 0.2 J more than the sampled twist said
    assert tank.energy == pytest.approx(-0.1) and tank.drawn == pytest.approx(0.2)
    f, u = np.array([5.0, 0, 0, 0, 0, 0]), np.array([0.1, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(tank.render(f, u, 0.01), np.zeros(6))  # drawing: refused
    np.testing.assert_array_equal(tank.render(f, -u, 0.01), f)  # against the cue: rendered, refills
    assert tank.energy == pytest.approx(-0.1 + 0.005)
    with pytest.raises(InvalidConfiguration):
        tank.book(math.nan)


def test_tank_disabled_renders_the_cue_and_still_accounts() -> None:
    tank = EnergyTank(TankParams(enabled=False))
    f, u = np.array([5.0, 0, 0, 0, 0, 0]), np.array([1.0, 0, 0, 0, 0, 0])
    for _ in range(100):
        np.testing.assert_array_equal(tank.render(f, u, 0.01), f)
    assert tank.energy == pytest.approx(0.5 - 5.0)  # what the cue would have drawn: 5 J
    assert tank.scaled_samples == 0


def test_tank_validation() -> None:
    with pytest.raises(InvalidParameter):
        TankParams(initial=-0.1)
    with pytest.raises(InvalidParameter):
        TankParams(initial=2.0, capacity=1.0)
    with pytest.raises(InvalidParameter):
        TankParams(threshold=0.6, initial=0.5)
    with pytest.raises(InvalidParameter):
        TankParams(capacity=0.0, initial=0.0, threshold=0.0)
    with pytest.raises(InvalidParameter):
        TankParams(enabled=1)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameter):
        EnergyTank(damping=-np.ones(6))
    tank = EnergyTank()
    with pytest.raises(InvalidConfiguration):
        tank.render(np.zeros(5), np.zeros(6), 0.01)
    with pytest.raises(InvalidConfiguration):
        tank.render(np.full(6, math.nan), np.zeros(6), 0.01)
    with pytest.raises(InvalidConfiguration):
        tank.render(np.zeros(6), np.zeros(6), 0.0)


def test_tank_in_the_device_loop_is_exact() -> None:
    """Hand + device at 1 kHz through the compiled loop (Hand.drive): with a tank that never runs dry
    the device moves exactly as without one and the tank's books are the device's own work (cue
    work and viscous loss summed per substep); eq 20 at the master port, storage KE + tank level,
    holds to rounding in free space at every tick."""
    profile = sample_subject(3, 0)
    rich = EnergyTank(TankParams(initial=50.0, capacity=100.0))
    devices = [MasterDevice(), MasterDevice()]
    hands = []
    for device in devices:
        hand = Hand(profile, np.random.default_rng(5))
        hand.reset(device.position, device.rotation)
        hand.command(np.array([0.02, -0.01, 0.01, 0.1, 0.0, -0.1]))
        hands.append(hand)
    rng = np.random.default_rng(6)
    monitor = PassivityMonitor(tolerance=1e-9)
    monitor.update(0.0, master_port_energy(devices[1].kinetic_energy(), 0.0, rich.energy))
    cue_work = 0.0
    for period in range(50):
        f_m = rng.normal(0.0, 2.0, 6) * np.array([1, 1, 1, 0.05, 0.05, 0.05])
        plain = hands[0].drive(devices[0], f_m, 10, 1e-3)
        held = hands[1].drive(devices[1], f_m, 10, 1e-3, tank=rich)
        np.testing.assert_array_equal(devices[1].twist, devices[0].twist)
        np.testing.assert_array_equal(held.f_m_mean, plain.f_m_mean)
        assert held.tank_scale == 1.0 and math.isnan(plain.tank_energy)
        cue_work += held.cue_work
        monitor.add_work(held.human_work)
        monitor.update(0.01 * (period + 1), master_port_energy(devices[1].kinetic_energy(), 0.0, held.tank_energy))
    assert float(np.linalg.norm(devices[1].position)) < devices[1].profile.workspace_radius
    assert rich.drawn == pytest.approx(cue_work, rel=1e-12)
    assert held.tank_drawn == rich.drawn and held.tank_dissipated == rich.dissipated > 0.0
    assert not monitor.violated, monitor.verdict
    # the same cue through a tank that starts nearly empty: scaled, the books still balance
    poor = EnergyTank(TankParams(initial=0.01, capacity=0.05, threshold=0.005))
    lowest = math.inf
    for _ in range(200):
        held = hands[1].drive(devices[1], np.array([8.0, 0, 0, 0, 0, 0]), 1, 1e-3, tank=poor)
        lowest = min(lowest, held.tank_energy)
    assert lowest >= 0.005 - 1e-12
    assert poor.withheld > 0.0 and poor.scaled_samples > 0
    assert poor.energy == pytest.approx(0.01 + poor.dissipated - poor.drawn - poor.spilled, abs=1e-12)
