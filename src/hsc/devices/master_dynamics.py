"""The simulated 6-DoF haptic master (paper eq 2): its handle dynamics, end-stop walls and axis locks.

The master is the gravity-compensated mechanical system of eq 2,

    M_m u_m_dot + C_m u_m + B_m u_m = f_m + f_h,

with a constant diagonal inertia ``M_m = diag(m I3, i I3)`` and viscous friction
``B_m = diag(b I3, b_rot I3)``. The translational part then has no Coriolis term. For the
rotational part expressed in the handle frame, ``C_m u_m`` would be the gyroscopic term
``omega x (I omega)``; this model uses an *isotropic* rotational inertia ``I = i I3``, for which
that term vanishes, so ``C_m = 0`` and the dynamics hold in any frame. The paper's momentum
``p_m = M_m u_m`` and kinetic energy ``p_m^T M_m^-1 p_m / 2`` (eq 18) are exposed.

Frames and units: everything is in the device's workspace frame W (fixed to the device base,
origin at the workspace centre). ``position_W_handle`` (3,) [m]; ``R_W_handle`` (3, 3) is the
handle orientation relative to its centred orientation; the twist ``u_m = [v, omega]`` (6,)
[m/s, rad/s] has both parts in W. Wrenches are ``[force (3,) [N], torque (3,) [N m]]`` in W.

Besides ``f_m`` and ``f_h`` the handle feels

- stiff spring-damper walls modelling the mechanical end stops: the workspace sphere of
  ``workspace_radius`` and a cone of ``rotation_limit`` around the centred orientation. They push
  only inwards along the outward normal, only while penetrating, and are passive (their stored
  energy is ``k depth^2 / 2``). They are mechanical, so not limited by the actuators;
- an optional software lock of twist components (footnote 1 of the paper): a spring-damper
  holding the locked components at the pose where the lock began. Being rendered by the
  actuators, ``f_m + lock`` is saturated per axis at the profile's ``max_force``/``max_torque``.

Integration is semi-implicit (symplectic) Euler with the viscous friction ``B_m`` taken
implicitly: ``u1 = (M u0 + h f(x0, u0)) / (M + h B)``, then ``x1 = x0 (+) h u1``. With the port
power evaluated at ``u1`` this gives the discrete passivity inequality
``KE1 - KE0 <= h (f_m + f_h)^T u1`` exactly (in free space). A step longer than the walls' and
locks' stability bound is split into equal substeps. The substep loop runs compiled
(:mod:`hsc.devices._master_dynamics_kernel`, which declares the state and parameter layouts); the
NumPy helpers below (walls, locks) evaluate the same expressions for the state queries. A compiled
hand coupled to the device (:meth:`MasterDevice.coupling`) updates the device's state in place, and
only when all its steps succeeded. Limits: the device's
:class:`~hsc.devices.profiles.DeviceProfile`; its HapticDevice seam: :mod:`hsc.devices.sim_master`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hsc.devices import _master_dynamics_kernel as _mk
from hsc.devices.profiles import DEFAULT_DEVICE, DeviceProfile, device_profile
from hsc.devices.saturation import wrench_caps
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.validation import finite_vector, require_positive

__all__ = ["MAX_STATE", "MAX_SUBSTEPS", "KernelCoupling", "MasterDevice", "MasterParams", "MasterStep",
           "MasterTrajectory", "kernel_so3_exp", "kernel_so3_log"]

MAX_SUBSTEPS = 10_000  # per call of MasterDevice.step
MAX_STATE = 1.0e6  # [m, m/s, rad/s] a step that would exceed this raises (divergence guard)
_STABILITY_FRACTION = 0.25  # substep length as a fraction of the explicit stability bound


def _kernel_ready(value: object) -> bool:
    """A contiguous float64 (6,) array, which the step kernel takes as it is (it checks finiteness)."""
    return (type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (6,)
            and value.flags.c_contiguous)


@dataclass(frozen=True)
class MasterParams:
    """Inertia and friction of the simulated master (M_m, B_m of eq 2)."""

    mass: float = 0.3  # [kg] translational, apparent mass of the handle
    inertia: float = 0.002  # [kg m^2] rotational, isotropic
    damping_linear: float = 2.0  # [N s/m]
    damping_angular: float = 0.02  # [N m s/rad]

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "damping_linear", "damping_angular"):
            require_positive("MasterParams", name, getattr(self, name))

    def mass_diagonal(self) -> np.ndarray:
        """Diagonal of M_m (6,) [kg, kg m^2]."""
        return np.array([self.mass] * 3 + [self.inertia] * 3)

    def damping_diagonal(self) -> np.ndarray:
        """Diagonal of B_m (6,) [N s/m, N m s/rad]."""
        return np.array([self.damping_linear] * 3 + [self.damping_angular] * 3)


def kernel_so3_exp(r: np.ndarray) -> np.ndarray:
    """:func:`hsc.geometry.so3_exp` bit for bit as the compiled device loop computes it, for models
    coupled to that loop (the participant's hand: its trials stay bit-identical)."""
    E = np.empty(9)
    _mk.so3_exp_flat(float(r[0]), float(r[1]), float(r[2]), E)
    return E.reshape(3, 3)


def kernel_so3_log(R: np.ndarray) -> np.ndarray:
    """:func:`hsc.geometry.so3_log` bit for bit as the compiled device loop computes it (see
    :func:`kernel_so3_exp`): atan2 of the skew and symmetric parts, near pi the axis from (1 - cos t) n n^T."""
    out = np.empty(3)
    _mk.so3_log_flat(np.ascontiguousarray(R, dtype=float).reshape(9), out, 0)
    return out


class KernelCoupling(NamedTuple):
    """A device's kernel state for compiled code coupling a hand to eq 2 (layouts in
    hsc.devices._master_dynamics_kernel): the device's own arrays (:meth:`MasterDevice.coupling`)."""

    state: np.ndarray  # (STATE_SIZE,) written in place, only after every step succeeded
    params: np.ndarray  # (PRM_SIZE,) locks, walls, caps; read only
    n_sub: int  # substeps per device step of dt
    h: float  # [s] substep length
    time: float  # [s] the device clock


class MasterStep(NamedTuple):
    """What one :meth:`MasterDevice.step` did. Wrenches (6,) in W [N, N m], work [J]."""

    pose: np.ndarray  # (6,) new position [m] + rotation vector [rad]
    twist: np.ndarray  # (6,) new u_m [m/s, rad/s]
    rendered_wrench: np.ndarray  # saturated f_m + lock, as applied (last substep)
    lock_wrench: np.ndarray  # unsaturated lock wrench (last substep)
    wall_wrench: np.ndarray  # workspace / rotation walls (last substep)
    human_work: float  # sum of h f_h^T u over the substeps
    control_work: float  # sum of h rendered^T u over the substeps


class MasterTrajectory(NamedTuple):
    """Samples of :meth:`MasterDevice.run`, N + 1 rows including the initial state."""

    time: np.ndarray  # (N+1,) [s]
    pose: np.ndarray  # (N+1, 6) [m, rad]
    twist: np.ndarray  # (N+1, 6) [m/s, rad/s]
    human_work: np.ndarray  # (N+1,) cumulative work of f_h [J]
    kinetic_energy: np.ndarray  # (N+1,) [J]


WrenchSource = np.ndarray | Callable[[float, "MasterDevice"], np.ndarray]


class MasterDevice:
    """Gravity-compensated 6-DoF mass-damper handle (eq 2) with end-stop walls and axis locks."""

    def __init__(self, profile: DeviceProfile | str = DEFAULT_DEVICE,
                 params: MasterParams | None = None) -> None:
        self._profile = device_profile(profile) if isinstance(profile, str) else profile
        if not isinstance(self._profile, DeviceProfile):
            raise InvalidParameter(f"profile must be a DeviceProfile or a device name, "
                                   f"got {profile!r}")
        self._params = MasterParams() if params is None else params
        if not isinstance(self._params, MasterParams):
            raise InvalidParameter(f"params must be a MasterParams, got {params!r}")
        self._M = self.params.mass_diagonal()  # (6,)
        self._B = self.params.damping_diagonal()  # (6,)
        self._lock_mask = np.zeros(6, dtype=bool)
        self._lock_K = np.zeros(6)  # [N/m | N m/rad]
        self._lock_D = np.zeros(6)  # [N s/m | N m s/rad]
        self._anchor_p = np.zeros(3)
        self._anchor_R = np.eye(3)
        self._x = np.zeros(_mk.STATE_SIZE)  # state: position (3,), R row-major (9,), twist (6,)
        self._default_dt = self._profile.dt
        self._locks_changed()
        self.reset()

    @property
    def profile(self) -> DeviceProfile:
        """The device's limits (fixed for the device's life)."""
        return self._profile

    @property
    def params(self) -> MasterParams:
        """M_m and B_m of eq 2 (fixed for the device's life)."""
        return self._params

    # ----------------------------------------------------------------- state
    def reset(self, position: np.ndarray | None = None, rotation: np.ndarray | None = None,
              twist: np.ndarray | None = None) -> None:
        """Set the state (default: centred, at rest). ``rotation``: (3, 3) matrix or (3,) vector.

        Locks are released.
        """
        p = np.zeros(3) if position is None else finite_vector(position, 3, "position")
        if rotation is None:
            R = np.eye(3)
        elif np.ndim(rotation) == 1:
            R = kernel_so3_exp(finite_vector(rotation, 3, "rotation vector"))
        else:
            R = np.array(rotation, dtype=float)
            if (R.shape != (3, 3) or not np.all(np.isfinite(R))
                    or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0):
                raise InvalidConfiguration("rotation must be a proper 3x3 rotation matrix")
        u = np.zeros(6) if twist is None else finite_vector(twist, 6, "twist")
        self._x = np.concatenate([p, R.ravel(), u])
        self.time = 0.0  # [s]
        self.unlock()

    # views of the state vector (the step kernel's layout)
    @property
    def _p(self) -> np.ndarray:
        return self._x[_mk.X_POSITION:_mk.X_POSITION + 3]

    @property
    def _R(self) -> np.ndarray:
        return self._x[_mk.X_ROTATION:_mk.X_ROTATION + 9].reshape(3, 3)

    @property
    def _u(self) -> np.ndarray:
        return self._x[_mk.X_TWIST:_mk.X_TWIST + 6]

    @property
    def position(self) -> np.ndarray:
        """position_W_handle (3,) [m] relative to the workspace centre."""
        return self._p.copy()

    @property
    def rotation(self) -> np.ndarray:
        """R_W_handle (3, 3) relative to the centred orientation."""
        return self._R.copy()

    @property
    def rotation_vector(self) -> np.ndarray:
        """Rotation vector (3,) [rad] of R_W_handle."""
        return kernel_so3_log(self._R)

    @property
    def pose(self) -> np.ndarray:
        """x_m (6,): position [m] and rotation vector [rad] (note d/dt of the latter != omega)."""
        pose = np.empty(6)
        pose[:3] = self._p
        _mk.so3_log_flat(self._x[_mk.X_ROTATION:_mk.X_ROTATION + 9], pose, 3)  # kernel_so3_log
        return pose

    @property
    def twist(self) -> np.ndarray:
        """u_m (6,) [m/s, rad/s] in W."""
        return self._u.copy()

    def mass_matrix(self) -> np.ndarray:
        """M_m (6, 6) [kg, kg m^2]."""
        return np.diag(self._M)

    def momentum(self) -> np.ndarray:
        """p_m = M_m u_m (6,) [kg m/s, kg m^2/s] (eq 18)."""
        return self._M * self._u

    def kinetic_energy(self) -> float:
        """p_m^T M_m^-1 p_m / 2 = u^T M_m u / 2 [J] (first term of eq 18; M_m diagonal)."""
        u = self._u
        return 0.5 * float((u * self._M).dot(u))  # ndarray.dot: @ without the ufunc dispatch

    def potential_energy(self) -> float:
        """Energy [J] stored in the walls and lock springs (rotational lock: small-angle):

        ``k_wall depth^2 / 2 + k_rot angle_depth^2 / 2 + sum_i K_i e_i^2 / 2`` over the locked
        components of the lock error ``e = [p - p0, log(R R0^T)]`` (compiled)."""
        return float(_mk.potential_energy(self._x, self._prm))

    # ----------------------------------------------------------------- locks
    def lock_axes(self, mask: np.ndarray, stiffness: float | np.ndarray | None = None,
                  damping: float | np.ndarray | None = None) -> None:
        """Lock twist components (footnote 1) at the current pose with a spring-damper.

        Args:
            mask: (6,) bool, True = locked ([vx vy vz wx wy wz] in W).
            stiffness: scalar or (6,) [N/m | N m/rad]; default the profile's wall stiffnesses.
            damping: scalar or (6,) [N s/m | N m s/rad]; default the profile's wall dampings.

        Raises:
            InvalidParameter: bad mask/gains, or rotational axes on a device without torque.
        """
        m = np.asarray(mask)
        if m.shape != (6,) or m.dtype != bool:
            raise InvalidParameter(f"lock mask must be a (6,) bool array, got {mask!r}")
        prof = self.profile
        if np.any(m[3:]) and not prof.renders_torque:
            raise InvalidParameter(f"device {prof.name!r} renders no torque (max_torque = 0); "
                                   "rotational axes cannot be locked")
        K = self._per_axis(stiffness, prof.wall_stiffness, prof.rotation_wall_stiffness,
                           "stiffness", positive=True)
        D = self._per_axis(damping, prof.wall_damping, prof.rotation_wall_damping, "damping",
                           positive=False)
        self._lock_mask = m.copy()
        self._lock_K = np.where(m, K, 0.0)
        self._lock_D = np.where(m, D, 0.0)
        self._anchor_p = self._p.copy()
        self._anchor_R = self._R.copy()
        self._locks_changed()

    def unlock(self) -> None:
        """Release all locks."""
        self._lock_mask = np.zeros(6, dtype=bool)
        self._lock_K = np.zeros(6)
        self._lock_D = np.zeros(6)
        self._locks_changed()

    def _locks_changed(self) -> None:
        """Recompute the substep bound and the kernel's parameter vector."""
        self._max_substep = self._stable_substep()
        self._substeps_for: tuple[float, int, float] | None = None  # (dt, n_sub, h) of the last step
        self._prm = _mk.pack_params(self._M, self._B, wrench_caps(self.profile), self._lock_mask, self._lock_K,
                                    self._lock_D, self._anchor_p, self._anchor_R, self.profile, MAX_STATE)

    @property
    def locked_axes(self) -> np.ndarray:
        """(6,) bool mask of the locked twist components."""
        return self._lock_mask.copy()

    def locks_are(self, mask: np.ndarray) -> bool:
        """Whether exactly the axes of ``mask`` (6,) bool are locked (no copy of the mask)."""
        if type(mask) is np.ndarray and mask.dtype == np.bool_ and mask.shape == (6,):
            return mask.tolist() == self._lock_mask.tolist()  # cheaper than array_equal on 6 entries
        return bool(np.array_equal(mask, self._lock_mask))

    def locking_wrench(self) -> np.ndarray:
        """Lock wrench (6,) [N, N m] at the current state, before actuator saturation."""
        return self._lock_wrench(self._p, self._R, self._u)

    def wall_wrench(self) -> np.ndarray:
        """Wall wrench (6,) [N, N m] at the current state."""
        return self._wall_wrench(self._p, self._R, self._u)

    @staticmethod
    def _per_axis(value: float | np.ndarray | None, linear: float, angular: float, what: str,
                  positive: bool) -> np.ndarray:
        if value is None:
            return np.array([linear] * 3 + [angular] * 3)
        try:
            array = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
        except (TypeError, ValueError) as exc:
            raise InvalidParameter(f"lock {what} must be a number or 6 numbers: {exc}") from exc
        ok = np.all(np.isfinite(array)) and (np.all(array > 0) if positive else np.all(array >= 0))
        if not ok:
            bound = "> 0" if positive else ">= 0"
            raise InvalidParameter(f"lock {what} must be finite and {bound}, got {value!r}")
        return array

    def _lock_error(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        return np.concatenate([p - self._anchor_p, kernel_so3_log(R @ self._anchor_R.T)])

    def _lock_wrench(self, p: np.ndarray, R: np.ndarray, u: np.ndarray) -> np.ndarray:
        if not np.any(self._lock_mask):
            return np.zeros(6)
        return -(self._lock_K * self._lock_error(p, R) + self._lock_D * u) * self._lock_mask

    def _wall_wrench(self, p: np.ndarray, R: np.ndarray, u: np.ndarray) -> np.ndarray:
        prof = self.profile
        wrench = np.zeros(6)
        r = float(np.linalg.norm(p))
        if r > prof.workspace_radius:
            n = p / r  # outward normal
            push = prof.wall_stiffness * (r - prof.workspace_radius)
            push += prof.wall_damping * float(n @ u[:3])
            wrench[:3] = -max(0.0, push) * n
        cos_angle = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
        if cos_angle < math.cos(prof.rotation_limit):  # cheap test before the log
            rv = kernel_so3_log(R)
            angle = float(np.linalg.norm(rv))
            n = rv / angle  # d(angle)/dt = n . omega
            push = prof.rotation_wall_stiffness * max(0.0, angle - prof.rotation_limit)
            push += prof.rotation_wall_damping * float(n @ u[3:])
            wrench[3:] = -max(0.0, push) * n
        return wrench

    # ----------------------------------------------------------------- integration
    def max_substep(self) -> float:
        """Longest substep [s] used for the explicit wall and lock spring-dampers."""
        return self._max_substep

    def _stable_substep(self) -> float:
        prof = self.profile
        bounds = []
        for sl, k_wall, d_wall in ((slice(0, 3), prof.wall_stiffness, prof.wall_damping),
                                   (slice(3, 6), prof.rotation_wall_stiffness,
                                    prof.rotation_wall_damping)):
            inertia = float(self._M[sl][0])
            k = k_wall + float(np.max(self._lock_K[sl]))
            d = d_wall + float(np.max(self._lock_D[sl]))
            bounds.append(2.0 * math.sqrt(inertia / k))
            if d > 0:
                bounds.append(2.0 * inertia / d)
        return _STABILITY_FRACTION * min(bounds)

    def step(self, f_m: np.ndarray, f_h: np.ndarray, dt: float | None = None) -> MasterStep:
        """Advance eq 2 by ``dt`` [s] (default the profile's period) with constant wrenches.

        Args:
            f_m: (6,) commanded control wrench [N, N m] in W; saturated with the lock wrench.
            f_h: (6,) human wrench [N, N m] in W.
            dt: step [s] > 0.

        Raises:
            InvalidConfiguration: wrong shape, non-finite input, dt <= 0, or a state that would
                overflow (the state is then left unchanged).
        """
        if not (_kernel_ready(f_m) and _kernel_ready(f_h)):
            f_m = finite_vector(f_m, 6, "f_m")
            f_h = finite_vector(f_h, 6, "f_h")
        if dt is None:
            dt = self._default_dt
        cached = self._substeps_for
        if cached is not None and cached[0] == dt and type(dt) is float:
            n_sub, h = cached[1], cached[2]
        else:
            n_sub, h = self._substeps(f_m, f_h, dt)
        out = _mk.master_step(self._x, f_m, f_h, h, n_sub, self._prm)
        status = out[_mk.O_STATUS]
        if status != _mk.STATUS_OK:
            if status == _mk.STATUS_BAD_INPUT:
                finite_vector(f_m, 6, "f_m")  # raises, naming the entry
                finite_vector(f_h, 6, "f_h")
            if status == _mk.STATUS_WORK_OVERFLOW:
                raise InvalidConfiguration("master port work would overflow; inputs too large")
            raise InvalidConfiguration(f"master state diverged (|u| or |x| > {MAX_STATE:g}); "
                                       "inputs too large, state left unchanged")
        self._x = out[_mk.O_STATE:_mk.O_STATE + _mk.STATE_SIZE]
        self.time += dt
        return MasterStep(out[_mk.O_POSE:_mk.O_POSE + 6], out[_mk.O_TWIST:_mk.O_TWIST + 6],
                          out[_mk.O_RENDERED:_mk.O_RENDERED + 6], out[_mk.O_LOCK:_mk.O_LOCK + 6],
                          out[_mk.O_WALL:_mk.O_WALL + 6], float(out[_mk.O_HUMAN_WORK]),
                          float(out[_mk.O_CONTROL_WORK]))

    # ----------------------------------------------------------------- compiled couplings
    def coupling(self, dt: float) -> KernelCoupling:
        """The device's own state and parameter vectors (no copies: this runs every control period)
        and the substeps of a step of ``dt`` [s], for a compiled hand coupled to the device
        (hsc.operator.hand.Hand.drive). The compiled code must write ``state`` only once all its
        steps succeeded (so a failure leaves the device as it was) and never write ``params``;
        :meth:`advance_clock` then moves the device clock on."""
        n_sub, h = self.substeps(dt)
        return KernelCoupling(self._x, self._prm, n_sub, h, self.time)

    def advance_clock(self, elapsed: float) -> None:
        """Move the device clock on by ``elapsed`` [s], the time a compiled coupling
        (:meth:`coupling`) has just integrated."""
        self.time += float(elapsed)

    def substeps(self, dt: float) -> tuple[int, float]:
        """(n_sub, h): the substeps the device uses for a step of ``dt`` [s]."""
        cached = self._substeps_for
        if cached is not None and cached[0] == dt and type(dt) is float:
            return cached[1], cached[2]
        return self._substeps(np.zeros(6), np.zeros(6), dt)

    def _substeps(self, f_m: np.ndarray, f_h: np.ndarray, dt: object) -> tuple[int, float]:
        """Validated (n_sub, h) of a step of ``dt`` [s]; remembered for the next call."""
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not (
                math.isfinite(dt) and dt > 0):
            finite_vector(f_m, 6, "f_m")  # a bad wrench is reported first, as it always was
            finite_vector(f_h, 6, "f_h")
            raise InvalidConfiguration(f"dt must be a finite number > 0 [s], got {dt!r}")
        n_sub = max(1, math.ceil(dt / self._max_substep - 1e-9))
        if n_sub > MAX_SUBSTEPS:
            raise InvalidConfiguration(f"dt = {dt} s needs {n_sub} substeps for the wall/lock "
                                       f"stiffness (max {MAX_SUBSTEPS}); use a shorter dt")
        h = dt / n_sub
        self._substeps_for = (float(dt), n_sub, h)
        return n_sub, h

    def run(self, f_m: WrenchSource, f_h: WrenchSource, duration: float) -> MasterTrajectory:
        """Integrate for ``duration`` [s] at the device rate (equal steps <= 1 / rate_hz).

        ``f_m`` and ``f_h`` are each a constant (6,) wrench or a function ``(t, device) -> (6,)``
        evaluated at the start of every step.
        """
        if isinstance(duration, bool) or not isinstance(duration, int | float) or not (
                math.isfinite(duration) and duration > 0):
            raise InvalidConfiguration(f"duration must be a finite number > 0 [s], "
                                       f"got {duration!r}")
        n = max(1, math.ceil(duration * self.profile.rate_hz - 1e-9))
        dt = duration / n
        source_m = f_m if callable(f_m) else finite_vector(f_m, 6, "f_m")
        source_h = f_h if callable(f_h) else finite_vector(f_h, 6, "f_h")
        time = np.empty(n + 1)
        pose = np.empty((n + 1, 6))
        twist = np.empty((n + 1, 6))
        work = np.zeros(n + 1)
        energy = np.empty(n + 1)
        time[0], pose[0], twist[0], energy[0] = self.time, self.pose, self._u, self.kinetic_energy()
        for k in range(n):
            wrench_m = source_m(self.time, self) if callable(source_m) else source_m
            wrench_h = source_h(self.time, self) if callable(source_h) else source_h
            result = self.step(wrench_m, wrench_h, dt)
            time[k + 1], pose[k + 1], twist[k + 1] = self.time, result.pose, result.twist
            work[k + 1] = work[k] + result.human_work
            energy[k + 1] = self.kinetic_energy()
        return MasterTrajectory(time, pose, twist, work, energy)
