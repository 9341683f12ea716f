"""The online passivity monitor: the integrated inequality (20) checked sample by sample, and its
per-trial summary."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.passivity._checks import finite_scalar

IntegrationRule = Literal["trapezoid", "left", "right"]
_RULES: tuple[str, ...] = ("trapezoid", "left", "right")


class PassivityMonitor:
    """Online check of the integrated passivity inequality (20),
    ``V(t) - V(0) <= int_0^t u_m^T f_h dt + tolerance``.

    The first :meth:`update` fixes the reference ``t0``, ``V(0)``. Port work is accumulated
    either from samples ``u_m`` [m/s, rad/s] and ``f_h`` [N, N m] given to :meth:`update`
    (integrated with ``rule``: "trapezoid" (default), "left" or "right" rectangle; "right" with
    the twist after a step and the wrench held during it reproduces ``MasterStep.human_work``
    of one unsplit master step), or directly as the work [J] of each interval via
    :meth:`add_work` (e.g. ``MasterStep.human_work``). Within one interval use one or the other.
    If the previous sample carried no power, the interval uses the current sample's power.

    ``surplus = V(t) - V(0) - W(t)`` [J]; the monitor flags a violation when it exceeds
    ``tolerance`` (absolute, [J]), and records the first violation and the maximum surplus.
    Each call is O(1) (a 6-element dot product and a few scalar checks), for 100 Hz - 1 kHz use.

    Raises:
        InvalidParameter: tolerance < 0 or not finite; unknown rule.
        InvalidConfiguration: non-finite or ill-shaped samples, time going backwards,
            :meth:`add_work` before the first :meth:`update`, or both work sources in one interval.
    """

    __slots__ = ("_tolerance", "_rule", "_started", "_t0", "_V0", "_t", "_V", "_work", "_last_power",
                 "_pending_work", "_surplus", "_max_surplus", "_max_surplus_time", "_violation_time",
                 "_violation_surplus", "_samples")

    def __init__(self, tolerance: float = 1e-6, rule: IntegrationRule = "trapezoid") -> None:
        if isinstance(tolerance, bool) or not isinstance(tolerance, int | float | np.floating | np.integer) or not (
                math.isfinite(float(tolerance)) and float(tolerance) >= 0.0):
            raise InvalidParameter(f"PassivityMonitor.tolerance must be a finite number >= 0 [J], got {tolerance!r}")
        if rule not in _RULES:
            raise InvalidParameter(f"PassivityMonitor.rule must be one of {', '.join(_RULES)}, got {rule!r}")
        self._tolerance = float(tolerance)
        self._rule: str = rule
        self.reset()

    def reset(self) -> None:
        """Forget all samples (the next :meth:`update` is the new reference)."""
        self._started = False
        self._t0 = self._V0 = self._t = self._V = 0.0
        self._work = 0.0
        self._last_power: float | None = None
        self._pending_work = False
        self._surplus = self._max_surplus = 0.0
        self._max_surplus_time = 0.0
        self._violation_time: float | None = None
        self._violation_surplus = 0.0
        self._samples = 0

    # ----------------------------------------------------------------- inputs
    @staticmethod
    def _power(u_m: Sequence[float] | np.ndarray, f_h: Sequence[float] | np.ndarray) -> float:
        try:
            u = np.asarray(u_m, dtype=float)
            f = np.asarray(f_h, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidConfiguration(f"u_m and f_h must be arrays of numbers: {exc}") from exc
        if u.ndim != 1 or u.shape != f.shape:
            raise InvalidConfiguration(f"u_m and f_h must be vectors of equal length, got {u.shape} and {f.shape}")
        if not (np.isfinite(u).all() and np.isfinite(f).all()):
            raise InvalidConfiguration(f"u_m and f_h must be finite, got u_m={u}, f_h={f}")
        power = float(u @ f)
        if not math.isfinite(power):
            raise InvalidConfiguration(f"port power u_m^T f_h overflows, got u_m={u}, f_h={f}")
        return power

    def add_work(self, work: float) -> None:
        """Add the port work ``int u_m^T f_h dt`` [J] of the interval ending at the next
        :meth:`update` (e.g. ``MasterStep.human_work``; several calls add up)."""
        value = finite_scalar(work, "work")
        if not self._started:
            raise InvalidConfiguration("call update() once to set V(0) before add_work()")
        self._work += value
        self._pending_work = True

    def update(self, t: float, V: float, u_m: Sequence[float] | np.ndarray | None = None,
               f_h: Sequence[float] | np.ndarray | None = None) -> float:
        """Record a sample at time ``t`` [s] of the storage ``V`` [J] (eq 18) and, optionally,
        the port variables ``u_m`` (6,) [m/s, rad/s] and ``f_h`` (6,) [N, N m] (both or neither).

        Returns:
            The current surplus ``V(t) - V(0) - W(t)`` [J] (> tolerance means inequality 20 failed).
        """
        time = finite_scalar(t, "t")
        energy = finite_scalar(V, "V")
        if (u_m is None) != (f_h is None):
            raise InvalidConfiguration("give both u_m and f_h, or neither")
        power = None if u_m is None or f_h is None else self._power(u_m, f_h)
        if not self._started:
            self._started = True
            self._t0 = self._t = self._max_surplus_time = time
            self._V0 = self._V = energy
            self._last_power = power
            self._samples = 1
            return 0.0
        dt = time - self._t
        if dt < 0.0:
            raise InvalidConfiguration(f"time went backwards: t = {time} s after {self._t} s")
        if power is not None:
            if self._pending_work:
                raise InvalidConfiguration("this interval already got add_work(); do not also pass u_m and f_h")
            previous = power if self._last_power is None else self._last_power
            if self._rule == "trapezoid":
                self._work += 0.5 * (previous + power) * dt
            elif self._rule == "left":
                self._work += previous * dt
            else:
                self._work += power * dt
        self._pending_work = False
        self._last_power = power
        self._t, self._V = time, energy
        self._samples += 1
        surplus = energy - self._V0 - self._work
        self._surplus = surplus
        if surplus > self._max_surplus:
            self._max_surplus, self._max_surplus_time = surplus, time
        if self._violation_time is None and surplus > self._tolerance:
            self._violation_time, self._violation_surplus = time, surplus
        return surplus

    # ----------------------------------------------------------------- results
    @property
    def tolerance(self) -> float:
        """Accepted surplus [J]."""
        return self._tolerance

    @property
    def rule(self) -> str:
        """Quadrature rule of the port power."""
        return self._rule

    @property
    def samples(self) -> int:
        """Number of :meth:`update` calls since the last reset."""
        return self._samples

    @property
    def start_time(self) -> float:
        """t0 [s] of the reference sample (0 before the first update)."""
        return self._t0

    @property
    def initial_energy(self) -> float:
        """V(0) [J] (0 before the first update)."""
        return self._V0

    @property
    def time(self) -> float:
        """Time [s] of the last sample."""
        return self._t

    @property
    def work(self) -> float:
        """Port work ``int u_m^T f_h dt`` [J] accumulated so far (including pending add_work)."""
        return self._work

    @property
    def surplus(self) -> float:
        """``V(t) - V(0) - W(t)`` [J] at the last sample."""
        return self._surplus

    @property
    def max_surplus(self) -> float:
        """Largest surplus [J] seen (>= 0: the reference sample has surplus 0)."""
        return self._max_surplus

    @property
    def max_surplus_time(self) -> float:
        """Time [s] of :attr:`max_surplus`."""
        return self._max_surplus_time

    @property
    def violated(self) -> bool:
        """True once the surplus exceeded the tolerance."""
        return self._violation_time is not None

    @property
    def violation_time(self) -> float | None:
        """Time [s] of the first violation, or None."""
        return self._violation_time

    @property
    def violation_surplus(self) -> float | None:
        """Surplus [J] at the first violation, or None."""
        return self._violation_surplus if self._violation_time is not None else None

    @property
    def verdict(self) -> str:
        """"passive", or "energy surplus of X J at t = Y s" for the first violation (with
        " (max X' J at t = Y' s)" appended when the maximum exceeds it by more than the tolerance)."""
        if self._violation_time is None:
            return "passive"
        text = f"energy surplus of {self._violation_surplus:.6g} J at t = {self._violation_time:.6g} s"
        if self._max_surplus - self._violation_surplus > max(self._tolerance, 1e-9 * abs(self._violation_surplus)):
            text += f" (max {self._max_surplus:.6g} J at t = {self._max_surplus_time:.6g} s)"
        return text

    def summary(self) -> dict[str, float]:
        """The per-trial result as numbers (JSON-friendly floats): ``max_surplus`` [J] (>= 0),
        ``final_surplus`` [J], ``work`` [J] (port work so far), ``initial_energy`` and ``energy`` [J]
        (V(0) and the last V), ``violated`` (1.0 or 0.0), ``violation_time`` [s] and
        ``violation_surplus`` [J] of the first violation (both NaN without one), ``max_surplus_time``
        [s], ``duration`` [s] since the reference sample and ``tolerance`` [J]."""
        violated = self._violation_time is not None
        return {
            "max_surplus": float(self._max_surplus),
            "final_surplus": float(self._surplus),
            "work": float(self._work),
            "initial_energy": float(self._V0),
            "energy": float(self._V),
            "violated": 1.0 if violated else 0.0,
            "violation_time": float(self._violation_time) if violated else math.nan,  # type: ignore[arg-type]
            "violation_surplus": float(self._violation_surplus) if violated else math.nan,
            "max_surplus_time": float(self._max_surplus_time),
            "duration": float(self._t - self._t0),
            "tolerance": float(self._tolerance),
        }

    def __repr__(self) -> str:
        return (f"PassivityMonitor(tolerance={self._tolerance!r}, rule={self._rule!r}, samples={self._samples}, "
                f"verdict={self.verdict!r})")
