"""An energy tank on the haptic cue: passivity of the master port by construction.

The paper's passivity argument (sec. III, eqs 18-23) holds in continuous time, with matched
gains, unsaturated cues, ideal velocity-controlled slaves and no mode switch (its footnote 2
points to energy tanks for the switch). A sampled, saturated, switching cue can put net energy
into the operator's hand. The tank here (Franken et al., IEEE T-RO 2011; Ferraguti et al., ICRA
2013; in the discrete form of Ryu and Hannaford's passivity observer, IEEE T-RA 2002) makes the
cue's port passive whatever the controller commands: every joule the cue delivers to the handle
is drawn from a finite reservoir, and the cue is scaled down when the reservoir would run dry.

Port energy (what the tank accounts)
------------------------------------
The cue's work on the master over a sample of length T is ``T f_out . u_m`` [J] with ``f_out``
(6,) [N, N m] the wrench the device renders for the cue and ``u_m`` (6,) [m/s, rad/s] the handle
twist (master frame W, hsc.devices.master_dynamics). Summed, ``E_cue = sum_k T f_out(k) . u_m(k)`` is the
energy the cue has put into the master port (negative: energy the operator spent against it).
In the simulated device loop (hsc.operator._hand_kernel) this is evaluated exactly as the device
integrates eq 2: per substep h, ``h (rendered - sat(lock)) . u1`` with u1 the post-substep twist,
so it is the same work that enters the device's energy balance (hsc.devices.master_dynamics).

What feeds it
-------------
``level(k+1) = min(capacity, level(k) + T u_m^T B u_m - T f_out . u_m)``:

- the energy the operator spends pushing against the cue (the cue's negative work) refills it;
- with ``harvest_damping`` the energy the master's viscous friction B_m removes
  (``T u_m^T B_m u_m``, eq 2) is credited too: it has left the port storage anyway;
- above ``capacity`` the surplus is spilled (dissipated), which bounds the energy any burst of
  cue can inject.

It is not fed by the decrease of H: H also changes for reasons the master port does not see
(arm B's motion, the primary tasks, contacts), and a tank that must pay for every rise of H
cannot be kept non-negative from the master side (docs/passivity.md).

Guarantee
---------
With ``V_port = KE_master + PE_device + level`` (the master's energy of eq 18 without H, plus the
tank), eq 20 at the human port holds: ``V_port(t) - V_port(0) <= sum T f_h . u_m``; equivalently
the cue's net work ``E_cue(t) <= initial + dissipated(t) - spilled(t) - level(t)``, and the
level never falls below ``min(initial, threshold) >= 0``. In the 1 kHz simulation the
accounting is exact (the device's own integration); at a real device's loop rate the accounting
uses the sampled twist (``render``: rectangle rule), and the guarantee is on that sum (the
true work differs by ``int f_out . (u(t) - u_m(k)) dt`` within each period).

Scaling
-------
A sample whose net draw ``T f_out . u_m - harvest`` would take the level below the floor
``min(level, threshold)`` is rendered at ``alpha f_cmd`` with the largest alpha in [0, 1] that
keeps the level at or above the floor; a sample that does not draw (the handle still, or moving
against the cue) is rendered in full. Scaling never touches the mechanical walls or the axis
locks (both passive on their own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.validation import finite_vector, positive_number, require_nonnegative

__all__ = ["EnergyTank", "TankParams"]

_jit = njit(cache=True, nogil=True)

# tank state layout (flat float array, shared with the compiled device loop)
T_LEVEL = 0  # [J] energy in the tank
T_DISSIPATED = 1  # [J] cumulative energy credited from the master's damping
T_DRAWN = 2  # [J] cumulative cue work on the master port (signed)
T_WITHHELD = 3  # [J] cumulative cue work the scaling refused (cost to the operator)
T_SPILLED = 4  # [J] cumulative energy discarded above capacity
T_SCALE = 5  # [-] last scale factor alpha
T_MIN_SCALE = 6  # [-] smallest alpha since the last reset_period()
T_SCALED_SAMPLES = 7  # samples rendered with alpha < 1
TS_SIZE = 8

# tank parameter layout
TP_ENABLED = 0
TP_CAPACITY = 1
TP_THRESHOLD = 2
TP_HARVEST = 3  # 1.0: credit the master's damping
TP_SIZE = 4


@dataclass(frozen=True)
class TankParams:
    """Energy tank of the cue (docs/passivity.md).

    Attributes:
        enabled: False renders the cue as commanded (the tank still accounts, never scales).
        initial: level at reset [J].
        capacity: largest level [J]; also the most energy one burst of cue can inject.
        threshold: floor [J] the scaling keeps the level at (when it starts above it).
        harvest_damping: credit the energy the master's viscous friction dissipates.
    """

    enabled: bool = True
    initial: float = 0.5  # [J]
    capacity: float = 1.0  # [J]
    threshold: float = 0.005  # [J]
    harvest_damping: bool = True

    def __post_init__(self) -> None:
        for name in ("enabled", "harvest_damping"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameter(f"TankParams.{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("initial", "capacity", "threshold"):
            require_nonnegative("TankParams", name, getattr(self, name), unit="J")
        if self.capacity <= 0.0:
            raise InvalidParameter(f"TankParams.capacity must be > 0 [J], got {self.capacity!r}")
        if not self.threshold <= self.initial <= self.capacity:
            raise InvalidParameter("TankParams needs threshold <= initial <= capacity, got "
                                   f"{self.threshold!r}, {self.initial!r}, {self.capacity!r}")

    def kernel_params(self) -> np.ndarray:
        """The parameter vector (TP_SIZE,) of the compiled functions."""
        tp = np.zeros(TP_SIZE)
        tp[TP_ENABLED] = 1.0 if self.enabled else 0.0
        tp[TP_CAPACITY] = self.capacity
        tp[TP_THRESHOLD] = self.threshold
        tp[TP_HARVEST] = 1.0 if self.harvest_damping else 0.0
        return tp

    def initial_state(self) -> np.ndarray:
        """A fresh state vector (TS_SIZE,)."""
        ts = np.zeros(TS_SIZE)
        ts[T_LEVEL] = self.initial
        ts[T_SCALE] = ts[T_MIN_SCALE] = 1.0
        return ts


# --------------------------------------------------------------------------- compiled per-sample functions
@_jit
def floor_of(ts, tp):
    """The level a draw may not cross: min(level, threshold)."""
    level = ts[T_LEVEL]
    return level if level < tp[TP_THRESHOLD] else tp[TP_THRESHOLD]


@_jit
def accepts(ts, tp, harvest, draw):
    """Whether a sample with cue work ``draw`` [J] and damping loss ``harvest`` [J] keeps the level
    at or above the floor (always True when the tank is disabled or the sample does not draw)."""
    if tp[TP_ENABLED] == 0.0:
        return True
    credit = harvest if tp[TP_HARVEST] != 0.0 else 0.0
    if draw <= credit:
        return True
    return ts[T_LEVEL] + credit - draw >= floor_of(ts, tp)


@_jit
def first_scale(ts, tp, harvest, draw):
    """Scale alpha in [0, 1) for a refused sample, on the model draw(alpha) = alpha draw."""
    credit = harvest if tp[TP_HARVEST] != 0.0 else 0.0
    room = ts[T_LEVEL] - floor_of(ts, tp) + credit
    if not (draw > 0.0 and room > 0.0):
        return 0.0
    alpha = room / draw
    return alpha if alpha < 1.0 else 1.0


@_jit
def commit(ts, tp, harvest, draw, wanted, alpha):
    """Book one rendered sample: cue work ``draw`` [J] at scale ``alpha``, damping loss ``harvest``
    [J]; ``wanted`` [J] is the work the unscaled cue would have done (for the withheld sum)."""
    credit = harvest if tp[TP_HARVEST] != 0.0 else 0.0
    level = ts[T_LEVEL] + credit - draw
    cap = tp[TP_CAPACITY]
    if level > cap:
        ts[T_SPILLED] += level - cap
        level = cap
    ts[T_LEVEL] = level
    ts[T_DISSIPATED] += credit
    ts[T_DRAWN] += draw
    ts[T_SCALE] = alpha
    if alpha < ts[T_MIN_SCALE]:
        ts[T_MIN_SCALE] = alpha
    if alpha < 1.0:
        ts[T_SCALED_SAMPLES] += 1.0
        if wanted > draw:
            ts[T_WITHHELD] += wanted - draw


@_jit
def render_sample(ts, tp, f_cmd, u, dt, damping, f_out):
    """One sample at a given twist (rectangle rule): f_out (6,) <- alpha f_cmd; books the sample.

    ``u`` (6,) [m/s, rad/s] is the twist the sample's work is evaluated with, ``damping`` (6,) the
    diagonal of B_m credited with ``harvest_damping`` [N s/m, N m s/rad]. Exact on this
    accounting: the draw is linear in alpha, so the level ends at or above the floor."""
    draw = 0.0
    harvest = 0.0
    for i in range(6):
        draw += f_cmd[i] * u[i]
        harvest += damping[i] * u[i] * u[i]
    draw *= dt
    harvest *= dt
    alpha = 1.0
    if not accepts(ts, tp, harvest, draw):
        alpha = first_scale(ts, tp, harvest, draw)
    for i in range(6):
        f_out[i] = alpha * f_cmd[i]
    commit(ts, tp, harvest, alpha * draw, draw, alpha)


# --------------------------------------------------------------------------- the class
class EnergyTank:
    """Energy tank on one haptic cue (module docstring; docs/passivity.md).

    Use once per sample: ``f_out = tank.render(f_cmd, u_m, dt)`` with the commanded cue f_cmd (6,)
    [N, N m], the handle twist u_m (6,) [m/s, rad/s] the sample's work is evaluated with (the
    latest measured twist at a real device's rate), and the sample length dt [s]; send f_out to
    the device. The simulated 1 kHz device loop books samples itself with the device's exact
    work (:meth:`state_vector` is shared with hsc.operator._hand_kernel).

    Args:
        params: TankParams (default: on, 0.5 J initial, 1 J capacity, 5 mJ threshold).
        damping: diagonal of the master's viscous friction B_m (6,) [N s/m, N m s/rad] credited to
            the tank with ``harvest_damping``; default zero (a real device whose friction is not
            known: credit nothing, which is conservative).
    """

    def __init__(self, params: TankParams | None = None, damping: np.ndarray | None = None) -> None:
        self.params = params or TankParams()
        if not isinstance(self.params, TankParams):
            raise InvalidParameter(f"params must be TankParams, got {type(params).__name__}")
        B = np.zeros(6) if damping is None else finite_vector(damping, 6, "damping")
        if np.any(B < 0.0):
            raise InvalidParameter(f"damping must be >= 0, got {B}")
        self._B = B
        self._tp = self.params.kernel_params()
        self.reset()

    def reset(self) -> None:
        """Back to the initial level; the cumulative sums restart."""
        self._ts = self.params.initial_state()

    def render(self, f_cmd: np.ndarray, u_m: np.ndarray, dt: float) -> np.ndarray:
        """The cue to render (6,) [N, N m] for a sample of ``dt`` [s] at twist ``u_m``.

        Raises:
            InvalidConfiguration: non-finite or ill-shaped inputs, dt not > 0.
        """
        f = finite_vector(f_cmd, 6, "f_cmd")
        u = finite_vector(u_m, 6, "u_m")
        dt = positive_number(dt, "dt", InvalidConfiguration, unit="s")
        out = np.empty(6)
        render_sample(self._ts, self._tp, f, u, dt, self._B, out)
        return out

    def book(self, work: float) -> None:
        """Book a correction of the cue's port work [J] found after the fact, e.g. the difference
        between the true work of the last held force (``f_out . dx`` from two pose samples) and what
        :meth:`render` booked for it (``dt f_out . u_m``). A positive correction lowers the level,
        which may then lie below the floor by at most that amount; the next draws are refused until
        the operator's work or the damping credit has refilled it."""
        value = float(work)
        if not math.isfinite(value):
            raise InvalidConfiguration(f"work must be a finite number [J], got {work!r}")
        self._ts[T_LEVEL] -= value
        self._ts[T_DRAWN] += value

    def state_vector(self) -> np.ndarray:
        """The live state (TS_SIZE,) (layout: the T_* offsets), for compiled device loops."""
        return self._ts

    def kernel_params(self) -> np.ndarray:
        """The parameter vector (TP_SIZE,) of the compiled functions."""
        return self._tp

    def start_period(self) -> None:
        """Restart the smallest-scale record (the trial calls it once per control tick)."""
        self._ts[T_MIN_SCALE] = 1.0

    @property
    def energy(self) -> float:
        """Level [J]."""
        return float(self._ts[T_LEVEL])

    @property
    def dissipated(self) -> float:
        """Energy credited from the master's damping since reset [J]."""
        return float(self._ts[T_DISSIPATED])

    @property
    def drawn(self) -> float:
        """Net cue work on the master port since reset [J] (E_cue; negative: the operator did work)."""
        return float(self._ts[T_DRAWN])

    @property
    def withheld(self) -> float:
        """Cue work the scaling refused since reset [J]."""
        return float(self._ts[T_WITHHELD])

    @property
    def spilled(self) -> float:
        """Energy discarded above capacity since reset [J]."""
        return float(self._ts[T_SPILLED])

    @property
    def scale(self) -> float:
        """Scale of the last sample [-] (1: rendered as commanded)."""
        return float(self._ts[T_SCALE])

    @property
    def min_scale(self) -> float:
        """Smallest scale since :meth:`start_period` (or reset) [-]."""
        return float(self._ts[T_MIN_SCALE])

    @property
    def scaled_samples(self) -> int:
        """Samples rendered with scale < 1 since reset."""
        return int(self._ts[T_SCALED_SAMPLES])

    def summary(self) -> dict[str, Any]:
        """Per-trial numbers (floats, J or -): level, dissipated, drawn, withheld, spilled and the
        count of scaled samples."""
        return {"tank_energy": self.energy, "tank_dissipated": self.dissipated, "tank_drawn": self.drawn,
                "tank_withheld": self.withheld, "tank_spilled": self.spilled,
                "tank_scaled_samples": float(self.scaled_samples)}

    def __repr__(self) -> str:
        return f"EnergyTank(level={self.energy:.6g} J, enabled={self.params.enabled})"
