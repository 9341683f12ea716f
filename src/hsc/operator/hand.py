"""The operator's hand/arm on the haptic handle (docs/human-model.md, "The hand"): an impedance to a
moving equilibrium, coupled to the simulated device (eq 2) at the master rate.

:class:`Hand` keeps the hand's state in the flat layout of its compiled kernel
(:mod:`hsc.operator._hand_kernel`), which runs hand + device + energy tank for a whole control period
in one call (:meth:`Hand.drive`).

Frames and units: the handle pose, twist and wrenches are in the device workspace frame W
(hsc.devices.master_dynamics); SI units (m, rad, s, N, N m).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hsc import tank as _tank
from hsc.devices.master_dynamics import MasterDevice
from hsc.errors import InvalidConfiguration
from hsc.operator import _hand_kernel as _hk
from hsc.operator.subject import SubjectProfile
from hsc.tank import EnergyTank, TankParams

__all__ = ["LOCK_RELAX_TIME", "NEUROMUSCULAR_BANDWIDTH", "TREMOR_COMPONENTS", "Hand", "HandDrive"]

NEUROMUSCULAR_BANDWIDTH = 10.5  # [rad/s] first-order lag of the motor command (van der El: omega ~ 10.5 rad/s)
TREMOR_COMPONENTS = 3  # sinusoids per axis, frequencies within +-1 Hz of the subject's tremor frequency
LOCK_RELAX_TIME = 0.2  # [s] the hand stops pushing against locked handle axes with this time constant


class Hand:
    """The operator's hand/arm holding the handle: a 6-D spring-damper to a moving equilibrium.

    ``f_h = [K (x_e + x_tremor - x) + B (v_e + v_tremor - v);  K_r log(R_e R^T) + B_r (w_e - w)]``
    in W, with the handle pose (x, R) and twist (v, w) of the device. The equilibrium pose
    (x_e, R_e) moves at the twist ``v_e`` that follows the commanded twist (:meth:`command`) through
    a first-order neuromuscular lag (bandwidth NEUROMUSCULAR_BANDWIDTH). Tremor: a sum of
    TREMOR_COMPONENTS sinusoids per axis. On locked handle axes the equilibrium relaxes toward
    the handle (the hand gives up pushing where nothing moves), time constant LOCK_RELAX_TIME.
    """

    def __init__(self, profile: SubjectProfile, rng: np.random.Generator) -> None:
        self.profile = profile
        self._K = np.array([profile.stiffness] * 3 + [profile.rotational_stiffness] * 3)
        self._B = np.array([profile.damping] * 3 + [profile.rotational_damping] * 3)
        # tremor: per axis and component a frequency [Hz], phase [rad]; equal amplitudes
        f0 = profile.tremor_frequency
        omega = 2 * math.pi * rng.uniform(f0 - 1.0, f0 + 1.0, (3, TREMOR_COMPONENTS))
        phase = rng.uniform(0.0, 2 * math.pi, (3, TREMOR_COMPONENTS))
        # 3-D RMS = tremor_rms: each of the 3 x n sinusoids has RMS a / sqrt(2)
        amplitude = profile.tremor_rms * math.sqrt(2.0 / (3 * TREMOR_COMPONENTS))
        # parameters and state in the compiled kernel's layouts (hsc.operator._hand_kernel)
        self._hp = np.concatenate([self._K, self._B, [NEUROMUSCULAR_BANDWIDTH, LOCK_RELAX_TIME, amplitude,
                                                      TREMOR_COMPONENTS], omega.ravel(), phase.ravel()])
        self.reset(np.zeros(3), np.eye(3))

    def reset(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Equilibrium at the given handle pose, at rest; the tremor clock restarts."""
        hs = np.zeros(_hk.HS_SIZE)
        hs[_hk.H_XE:_hk.H_XE + 3] = np.asarray(position, dtype=float)
        hs[_hk.H_RE:_hk.H_RE + 9] = np.asarray(rotation, dtype=float).ravel()
        hs[_hk.H_BRACE_DONE] = 1.0  # no brace pending
        self._hs = hs

    # views of the state vector
    @property
    def x_e(self) -> np.ndarray:
        """Equilibrium position (3,) [m] in W."""
        return self._hs[_hk.H_XE:_hk.H_XE + 3].copy()

    @property
    def R_e(self) -> np.ndarray:
        """Equilibrium orientation (3, 3) in W."""
        return self._hs[_hk.H_RE:_hk.H_RE + 9].reshape(3, 3).copy()

    @property
    def v_e(self) -> np.ndarray:
        """Equilibrium twist (6,) [m/s, rad/s] in W."""
        return self._hs[_hk.H_VE:_hk.H_VE + 6].copy()

    @property
    def time(self) -> float:
        """Hand clock [s] since reset (the tremor's time)."""
        return float(self._hs[_hk.H_TIME])

    @property
    def stiffness(self) -> np.ndarray:
        """K (6,) [N/m x3, N m/rad x3]."""
        return self._K.copy()

    @property
    def damping(self) -> np.ndarray:
        """B (6,) [N s/m x3, N m s/rad x3]."""
        return self._B.copy()

    def command(self, twist: np.ndarray) -> None:
        """Wanted equilibrium twist (6,) [m/s, rad/s] in W, held until the next call."""
        self._hs[_hk.H_CMD:_hk.H_CMD + 6] = twist

    @property
    def commanded_twist(self) -> np.ndarray:
        """The wanted equilibrium twist (6,) [m/s, rad/s] in W of the last :meth:`command`."""
        return self._hs[_hk.H_CMD:_hk.H_CMD + 6].copy()

    def brace(self, wrench: np.ndarray, duration: float) -> None:
        """Anticipate a device wrench (6,) [N, N m] that fades in over ``duration`` [s] from now:
        the equilibrium is shifted by -wrench/K (rotation: -torque/K_r) at the same rate, so the
        handle stays where it is when the expected force comes back."""
        hs = self._hs
        hs[_hk.H_BRACE:_hk.H_BRACE + 6] = wrench
        hs[_hk.H_BRACE_START] = hs[_hk.H_TIME]
        hs[_hk.H_BRACE_DURATION] = float(duration)
        hs[_hk.H_BRACE_DONE] = 0.0

    def wrench(self, device: MasterDevice, dt: float) -> np.ndarray:
        """Advance the equilibrium by dt [s] and return f_h (6,) [N, N m] in W for the coming step."""
        coupled = device.coupling(dt)
        f = np.empty(6)
        _hk.hand_wrench(self._hs, self._hp, coupled.state, coupled.params, float(dt), f)
        return f

    def drive(self, device: MasterDevice, f_m: np.ndarray, ticks: int, dt: float, *, t0: float | None = None,
              fade_from: float = -math.inf, fade_time: float = 0.0, tank: EnergyTank | None = None) -> HandDrive:
        """Hold the handle for ``ticks`` device steps of ``dt`` [s] under the cue ``f_m`` (6,) [N, N m]:
        per step the hand wrench, then eq 2 with f_m scaled by min(1, max(0, (t - fade_from) /
        fade_time)) at the step's end time t = t0 + k dt (t0 [s] default the device clock) and, with
        a ``tank`` (hsc.tank), by the tank's scale. Without a tank: the same as ``ticks`` calls of
        :meth:`wrench` and ``device.step``, in one compiled call.

        Raises:
            InvalidConfiguration: non-finite f_m, bad dt or ticks, or a diverging device; hand and
                device are then left as they were.
        """
        if isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 1:
            raise InvalidConfiguration(f"ticks must be an int >= 1, got {ticks!r}")
        f_m = np.asarray(f_m, dtype=float)
        if f_m.shape != (6,):
            raise InvalidConfiguration(f"f_m must be a finite (6,) wrench, got {f_m!r}")
        coupled = device.coupling(dt)  # the device's own state: the kernel writes it only on success
        start = coupled.time if t0 is None else float(t0)
        if tank is None:
            ts, tp = _NO_TANK_STATE, _NO_TANK_PARAMS  # a disabled tank: accounts into scratch, never scales
        else:
            ts, tp = tank.state_vector(), tank.kernel_params()
        out = _hk.drive_device(self._hs, self._hp, coupled.state, coupled.params, f_m, start, float(fade_from),
                               float(fade_time), float(dt), ticks, coupled.n_sub, coupled.h, ts, tp)
        if out[_hk.D_STATUS] != 0:
            # the kernel refuses a non-finite cue at the first tick (the device step's input check)
            if not np.all(np.isfinite(f_m)):
                raise InvalidConfiguration(f"f_m must be a finite (6,) wrench, got {f_m!r}")
            raise InvalidConfiguration(f"master state diverged at tick {int(out[_hk.D_TICK])} of {ticks} "
                                       "(hand-device coupling); state left unchanged")
        device.advance_clock(ticks * dt)
        means = out[:_hk.D_WORK] / ticks
        result = out.tolist()
        if tank is None:
            return HandDrive(means[_hk.D_FH:_hk.D_FH + 6], means[_hk.D_FM:_hk.D_FM + 6], result[_hk.D_WORK],
                             result[_hk.D_CUE_WORK])
        level = ts.tolist()
        return HandDrive(means[_hk.D_FH:_hk.D_FH + 6], means[_hk.D_FM:_hk.D_FM + 6], result[_hk.D_WORK],
                         result[_hk.D_CUE_WORK], level[_tank.T_LEVEL], level[_tank.T_DISSIPATED],
                         level[_tank.T_DRAWN], level[_tank.T_WITHHELD], result[_hk.D_SCALE])


_NO_TANK = TankParams(enabled=False)
_NO_TANK_PARAMS = _NO_TANK.kernel_params()
_NO_TANK_STATE = _NO_TANK.initial_state()  # scratch (its sums are never read)


class HandDrive(NamedTuple):
    """Result of :meth:`Hand.drive` over one control period: means over the ticks of f_h and of the
    rendered f_m (6,) [N, N m] in W (after fade-in and tank), the human port work int u_m^T f_h dt
    [J], the cue's port work int u_m^T f_m dt [J], and the energy tank (hsc.tank) at the end of the
    period: level [J], cumulative energy credited from the master's damping [J], cumulative cue
    work drawn [J], cumulative cue work the tank withheld [J], and the smallest scale of the period
    [-] (1: the cue went through unchanged). Without a tank the tank fields are NaN (scale 1)."""

    f_h_mean: np.ndarray
    f_m_mean: np.ndarray
    human_work: float
    cue_work: float = 0.0
    tank_energy: float = math.nan
    tank_dissipated: float = math.nan
    tank_drawn: float = math.nan
    tank_withheld: float = math.nan
    tank_scale: float = 1.0

