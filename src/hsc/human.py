"""A virtual participant of the user study (paper sec. IV-A): a simulated operator on the haptic handle.

The model and the literature behind every number are in docs/human-model.md. In short:

- **Subject.** :func:`sample_subject` draws a :class:`SubjectProfile` (visual delay, aimed gripper
  speed, hand/arm impedance, tremor, motor noise, tolerances) from the ranges in :data:`RANGES`,
  reproducibly from ``(seed, subject)``.
- **Task.** :class:`SimulatedOperator` runs the grasp as phases APPROACH (TCP 12 cm above the cube,
  gripper pointing down) -> DESCEND (TCP at the cube centre; align first, then go down) -> CLOSE
  (close the gripper, wait for the fingers) -> LIFT (raise 10 cm) -> DONE, and starts again at
  APPROACH after a missed grasp. It aims straight at each goal (no anticipation of arm B) from a
  delayed view of the scene (a FIFO of percepts, one per control tick).
- **Interface knowledge.** An expert: from the current :class:`~hsc.control.Command`'s mode and the
  controller gains it forms the 6x6 map G from master twist to gripper twist in world axes
  (TELEOP ``k_A T`` eq 8, FAR ``k_A1 S T`` eq 13, NEAR ``k_A2 T_g N Lambda`` eq 11) and picks the
  handle twist by weighted, regularised least squares.
- **Hand.** :class:`Hand` is an impedance: an equilibrium pose moves at the wanted handle twist and
  the hand applies ``f_h = K (x_e - x) + B (v_e - v)`` (translation and rotation), so the cue f_m
  deflects the handle by about f/K and the operator yields to it. Tremor moves the equilibrium;
  motor noise scales the wanted twist.
- **Clutch.** The coupling is velocity-velocity and the handle workspace small, so near the edge of
  a comfortable radius the operator clutches (the loop then sends a zero twist to the controller and
  no force to the device), brings the handle back past the centre with a minimum-jerk movement and
  releases; the loop fades the cue back in (FORCE_FADE_IN) and the operator braces for it.

Frames and units: the handle pose, twist and wrenches are in the device workspace frame W
(hsc.master), which is also the controller's master frame M; gripper and cube poses are world poses
(z up); SI units (m, rad, s, N, N m).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from hsc import _human_kernels as _hk
from hsc import tank as _tank
from hsc.conditions import Condition
from hsc.control.controller import Command
from hsc.control.kinematic_utils import twist_rotation
from hsc.control.operator_arm import S_TRANSLATION, SELECTION, bearing, shared_null_space
from hsc.control.status import ControlStatus, Mode
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.master import DeviceProfile, MasterDevice, so3_exp, so3_log
from hsc.params import ControlParams
from hsc.population import EXPERT, Skill
from hsc.tank import EnergyTank, TankParams

__all__ = ["RANGES", "Hand", "ParameterRange", "Phase", "SimulatedOperator", "SubjectProfile", "sample_subject"]


class ParameterRange(NamedTuple):
    """Documented range of one subject parameter (docs/human-model.md)."""

    low: float
    high: float
    unit: str
    source: str


# Rotational damping is proportional to the rotational stiffness (damping ~ 0.05 K, Selen et al. 2009).
ROTATIONAL_DAMPING_RATIO = 0.05  # [s]

RANGES: Mapping[str, ParameterRange] = MappingProxyType({
    "visual_delay": ParameterRange(0.15, 0.30, "s", "simple RT ~190 ms; visual feedback delay ~200 ms; McRuer "
                                   "effective delay 0.2-0.35 s"),
    "peak_speed": ParameterRange(0.08, 0.20, "m/s", "assumed: aimed peak gripper speed of a careful teleoperator"),
    "stiffness": ParameterRange(100.0, 550.0, "N/m", "van Beek et al. 2015 (135 N/m); simulation values up to "
                                "550 N/m"),
    "damping": ParameterRange(5.0, 25.0, "N s/m", "van Beek et al. 2015 (6.45 N s/m); 5.5-23.45 N s/m in "
                              "simulations"),
    "rotational_stiffness": ParameterRange(8.0, 23.0, "N m/rad", "Crisco et al. 2011, passive wrist"),
    "rotational_damping": ParameterRange(ROTATIONAL_DAMPING_RATIO * 8.0, ROTATIONAL_DAMPING_RATIO * 23.0,
                                         "N m s/rad", "0.05 s x rotational stiffness (Selen et al. 2009)"),
    "tremor_rms": ParameterRange(50e-6, 200e-6, "m", "Riviere et al. 1997; 50-200 um RMS in microsurgery"),
    "tremor_frequency": ParameterRange(8.0, 12.0, "Hz", "physiological tremor 6-12 Hz (Lakie et al. 2015)"),
    "motor_noise": ParameterRange(0.05, 0.15, "-", "assumed coefficient of variation of the velocity command, "
                                  "signal-dependent (Harris & Wolpert 1998)"),
    "position_tolerance": ParameterRange(0.005, 0.015, "m", "assumed (task spec of the issue)"),
    "orientation_tolerance": ParameterRange(math.radians(3.0), math.radians(8.0), "rad",
                                            "assumed (task spec of the issue)"),
    "comfort_fraction": ParameterRange(0.6, 0.8, "-", "assumed: share of the handle workspace used before "
                                       "clutching"),
    "depth_bias": ParameterRange(-0.06, 0.06, "m", "assumed: misjudged depth of the cube along the line of "
                                 "sight (screen view, no stereo); egocentric distances in mediated views are "
                                 "misjudged by 10-30 % (Renner et al. 2013 review)"),
    "approach_height": ParameterRange(0.08, 0.16, "m", "assumed: personal pre-grasp height above the cube centre"),
    "loop_gain_delay": ParameterRange(0.4, 0.8, "rad", "crossover frequency x effective delay of the visual "
                                      "loop: McRuer crossover model, crossover ~2-4 rad/s with 0.2-0.35 s delay "
                                      "(phase margin 67 deg down to 44 deg)"),
    "cue_compliance": ParameterRange(0.004, 0.012, "m/(s N)", "assumed: voluntary yielding to the guidance "
                                     "force, added to the wanted handle speed (operators who relax and let the "
                                     "cue guide them, Abbink et al. 2012)"),
})

# Fixed parts of the model (docs/human-model.md, "assumptions").
PLAN_PERIOD = 0.02  # [s] the operator decides at 50 Hz: a 20 ms hold adds at most 10 ms to the 150-300 ms
#                    visual delay, well above the 10.5 rad/s neuromuscular bandwidth (docs/human-model.md)
LOOP_GAIN_DELAY = 0.4  # [-] visual feedback gain x delay: 0.4 rad of phase lost at crossover (margin ~65 deg)
NEUROMUSCULAR_BANDWIDTH = 10.5  # [rad/s] first-order lag of the motor command (van der El: omega ~ 10.5 rad/s)
ROTATION_LENGTH = 0.3  # [m] peak angular speed = peak_speed / ROTATION_LENGTH [rad/s]
NOISE_CORRELATION_TIME = 0.1  # [s] motor noise is low-pass (first-order Gauss-Markov)
TREMOR_COMPONENTS = 3  # sinusoids per axis, frequencies within +-1 Hz of the subject's tremor frequency
LOCK_RELAX_TIME = 0.2  # [s] the hand stops pushing against locked handle axes with this time constant
CLUTCH_RETURN = 0.5  # [-] the handle is brought back to -CLUTCH_RETURN x comfort radius along the stroke
CLUTCH_PEAK_SPEED = 0.25  # [m/s] peak speed of the minimum-jerk return of the hand while clutched
CLUTCH_PEAK_ANGULAR_SPEED = 2.5  # [rad/s]
CLUTCH_MIN_DURATION = 0.25  # [s] shortest return movement
CLUTCH_TRACKING_GAIN = 10.0  # [1/s] the hand tracks its minimum-jerk reference (proprioception)
CLUTCH_GIVE_UP = 1.0  # [s] release at most this long after the planned end of the return
CLUTCH_RELEASE_DISTANCE = 0.005  # [m] release when the handle is this close to the return point ...
CLUTCH_RELEASE_ANGLE = 0.05  # [rad] ... and this close in rotation ...
CLUTCH_RELEASE_SPEED = 0.02  # [m/s] ... and nearly still
FORCE_FADE_IN = 0.2  # [s] after a clutch release the loop fades f_m back in over this time; the operator
#                      braces for it (shifts its equilibrium by -f/K over the same time, an anticipatory
#                      compensation of a known force)
APPROACH_HEIGHT = 0.12  # [m] pre-grasp point above the cube centre (the default subject's)
DEPTH_BIAS_RANGE = 0.15  # [m] closer than this to the cube the depth misjudgement shrinks in proportion
#                          (the gripper and the cube are judged against each other; at contact no error)
LIFT_HEIGHT = 0.10  # [m] the cube is raised this much (>= 8 cm)
CLOSE_MIN_TIME = 0.3  # [s] shortest wait after commanding the gripper closed (perceived time)
CLOSE_SETTLE_RATE = 2e-3  # [m/s] fingers count as stopped below this opening rate ...
CLOSE_SETTLE_TIME = 0.1  # [s] ... for this long
MISSED_GRASP_OPENING = 0.6  # [-] fingers settled below this share of the object size: nothing grasped
DROP_CHECK_HEIGHT = 0.03  # [m] after raising the gripper this much the cube must have followed
STUCK_TIME = 1.5  # [s] approaching or descending without STUCK_PROGRESS of progress for this long
STUCK_PROGRESS = 0.005  # [m] ... means the arm is blocked (it touches B, or a cue holds it back) ...
STUCK_EXPECTED = 0.03  # [m] ... when the handle commanded at least this much gripper motion toward the goal
BACK_OFF_DISTANCE = 0.06  # [m] a blocked operator backs the gripper off this far (up and toward itself)
COMPLIANCE_RANGE = 0.05  # [m] closer than this to the current goal the operator yields less to cues
CUE_REACTION_TIME = 0.12  # [s] first-order lag of the voluntary response to a felt cue (70-320 ms, Crago 1976)
BIAS_LEARNING = 0.5  # [-] after a blocked approach the depth misjudgement shrinks by this factor
ROTATION_WEIGHT = 0.03  # [m/rad] weight of gripper rotation errors in the least squares
SERIAL_TRANSLATION_SHARE = 0.2  # [-] translation speed kept while the orientation error is over twice its
#                                  tolerance (teleoperation only: in shared control the autonomy points)
REGULARISATION = 0.02  # [-] Tikhonov term of the least squares (gains are ~2)


def _range_check(name: str, value: float) -> None:
    r = RANGES[name]
    if not (math.isfinite(value) and r.low - 1e-12 <= value <= r.high + 1e-12):
        raise InvalidParameter(f"SubjectProfile.{name} must be in [{r.low:g}, {r.high:g}] {r.unit}, got {value!r}")


@dataclass(frozen=True)
class SubjectProfile:
    """One virtual participant (units in :data:`RANGES`). ``tremor_rms`` is the RMS of the 3-D tremor
    displacement of the hand's equilibrium point; a profile with ``tremor_rms = 0`` or
    ``motor_noise = 0`` is allowed (noise-free tests)."""

    subject: int
    seed: int
    visual_delay: float  # [s]
    peak_speed: float  # [m/s] gripper speed aimed for
    stiffness: float  # [N/m] hand/arm endpoint, translational
    damping: float  # [N s/m]
    rotational_stiffness: float  # [N m/rad]
    rotational_damping: float  # [N m s/rad]
    tremor_rms: float  # [m]
    tremor_frequency: float  # [Hz]
    motor_noise: float  # [-]
    position_tolerance: float  # [m]
    orientation_tolerance: float  # [rad]
    comfort_fraction: float  # [-]
    depth_bias: float = 0.0  # [m] cube seen this much farther (+) or nearer (-) along the line of sight
    approach_height: float = APPROACH_HEIGHT  # [m] pre-grasp point above the cube centre
    cue_compliance: float = 0.0  # [m/(s N)] wanted handle speed added per newton of felt cue (0: ignore cues)
    loop_gain_delay: float = LOOP_GAIN_DELAY  # [rad] visual loop gain x delay (higher: faster, overshoots)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name in ("subject", "seed"):
                continue
            value = float(getattr(self, f.name))
            if f.name in ("tremor_rms", "motor_noise", "cue_compliance") and value == 0.0:
                continue
            _range_check(f.name, value)

    @property
    def feedback_gain(self) -> float:
        """Gain of the visual position/orientation loop [1/s], loop_gain_delay / visual_delay."""
        return self.loop_gain_delay / self.visual_delay

    @property
    def peak_angular_speed(self) -> float:
        """Fastest gripper rotation aimed for [rad/s]."""
        return self.peak_speed / ROTATION_LENGTH


def sample_subject(subject: int, seed: int = 0) -> SubjectProfile:
    """Subject ``subject`` of the population ``seed``: uniform draws within :data:`RANGES` from a
    NumPy Generator seeded with ``(seed, subject)`` (same arguments, same profile).

    A single "grip" level in [0, 1] sets translational stiffness and damping and the wrist stiffness
    together (stiffness and damping grow together with grip force, Van Doren 1998), each with a
    +-0.15 independent jitter, so a tense subject is stiff and well damped on every axis.
    """
    for name, value in (("subject", subject), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise InvalidParameter(f"{name} must be an integer >= 0, got {value!r}")
    rng = np.random.default_rng([int(seed), int(subject)])

    def lerp(name: str, u: float) -> float:
        r = RANGES[name]
        return float(r.low + min(1.0, max(0.0, u)) * (r.high - r.low))

    grip = float(rng.uniform())
    jitter = rng.uniform(-0.15, 0.15, 3)
    k_rot = lerp("rotational_stiffness", grip + jitter[2])
    return SubjectProfile(
        subject=int(subject), seed=int(seed),
        visual_delay=lerp("visual_delay", rng.uniform()),
        peak_speed=lerp("peak_speed", rng.uniform()),
        stiffness=lerp("stiffness", grip + jitter[0]),
        damping=lerp("damping", grip + jitter[1]),
        rotational_stiffness=k_rot,
        rotational_damping=ROTATIONAL_DAMPING_RATIO * k_rot,
        tremor_rms=lerp("tremor_rms", rng.uniform()),
        tremor_frequency=lerp("tremor_frequency", rng.uniform()),
        motor_noise=lerp("motor_noise", rng.uniform()),
        position_tolerance=lerp("position_tolerance", rng.uniform()),
        orientation_tolerance=lerp("orientation_tolerance", rng.uniform()),
        comfort_fraction=lerp("comfort_fraction", rng.uniform()),
        depth_bias=lerp("depth_bias", rng.uniform()),
        approach_height=lerp("approach_height", rng.uniform()),
        cue_compliance=lerp("cue_compliance", rng.uniform()),
        loop_gain_delay=lerp("loop_gain_delay", rng.uniform()),
    )


# --------------------------------------------------------------------------- the hand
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
        # parameters and state in the compiled kernel's layouts (hsc._human_kernels)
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
        x, prm = device.kernel_state()
        f = np.empty(6)
        _hk.hand_wrench(self._hs, self._hp, x, prm, float(dt), f)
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
        # the sum is non-finite iff an entry is (or the entries are absurdly large): one cheap check
        if f_m.shape != (6,) or not math.isfinite(float(f_m.sum())):
            raise InvalidConfiguration(f"f_m must be a finite (6,) wrench, got {f_m!r}")
        n_sub, h = device.substeps(dt)
        x, prm = device.kernel_state()
        start = device.time if t0 is None else float(t0)
        if tank is None:
            ts, tp = _NO_TANK_STATE, _NO_TANK_PARAMS  # a disabled tank: accounts into scratch, never scales
        else:
            ts, tp = tank.state_vector(), tank.kernel_params()
        out = _hk.drive_device(self._hs, self._hp, x, prm, f_m, start, float(fade_from), float(fade_time),
                               float(dt), ticks, n_sub, h, ts, tp)
        if out[_hk.D_STATUS] != 0:
            raise InvalidConfiguration(f"master state diverged at tick {int(out[_hk.D_TICK])} of {ticks} "
                                       "(hand-device coupling); state left unchanged")
        device.advance_clock(ticks * dt)
        means = out[:_hk.D_WORK] / ticks
        if tank is None:
            return HandDrive(means[_hk.D_FH:_hk.D_FH + 6], means[_hk.D_FM:_hk.D_FM + 6], float(out[_hk.D_WORK]),
                             float(out[_hk.D_CUE_WORK]))
        level, dissipated, drawn, withheld = ts[_TANK_FIELDS].tolist()
        return HandDrive(means[_hk.D_FH:_hk.D_FH + 6], means[_hk.D_FM:_hk.D_FM + 6], float(out[_hk.D_WORK]),
                         float(out[_hk.D_CUE_WORK]), level, dissipated, drawn, withheld, float(out[_hk.D_SCALE]))


_NO_TANK = TankParams(enabled=False)
_NO_TANK_PARAMS = _NO_TANK.kernel_params()
_NO_TANK_STATE = _NO_TANK.initial_state()  # scratch (its sums are never read)
_TANK_FIELDS = np.array([_tank.T_LEVEL, _tank.T_DISSIPATED, _tank.T_DRAWN, _tank.T_WITHHELD])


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


# --------------------------------------------------------------------------- the operator
class Phase(enum.Enum):
    APPROACH = "APPROACH"
    BACK_OFF = "BACK_OFF"
    DESCEND = "DESCEND"
    CLOSE = "CLOSE"
    LIFT = "LIFT"
    DONE = "DONE"


class _Percept(NamedTuple):
    t: float
    T_world_gripper: np.ndarray
    T_world_cube: np.ndarray
    gripper_opening: float


_MOVEMENTS = (Phase.APPROACH, Phase.BACK_OFF, Phase.DESCEND, Phase.LIFT)  # phases that start a movement
DOWN = np.array([0.0, 0.0, -1.0])  # the gripper's approach axis z_G, pointing down (world)


def desired_rotation(R_world_gripper: np.ndarray, R_world_cube: np.ndarray,
                     approach_axis: np.ndarray | None = None) -> np.ndarray:
    """Grasp orientation that needs the least yaw: the gripper's z axis on ``approach_axis`` (unit,
    world; default DOWN) and its x axis (finger opening) on the cube face normal, projected
    across the approach axis, nearest to the current x axis."""
    z = DOWN if approach_axis is None else approach_axis
    zx, zy, zz = float(z[0]), float(z[1]), float(z[2])
    x_g = R_world_gripper[:, 0]
    best, best_dot = None, -math.inf
    for k in range(3):
        a0, a1, a2 = float(R_world_cube[0, k]), float(R_world_cube[1, k]), float(R_world_cube[2, k])
        along = a0 * zx + a1 * zy + a2 * zz
        a0, a1, a2 = a0 - along * zx, a1 - along * zy, a2 - along * zz  # part across the approach axis
        n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        if n < 0.5:  # the cube axis (nearly) along the approach
            continue
        for sign in (1.0, -1.0):
            c = (sign * a0 / n, sign * a1 / n, sign * a2 / n)
            dot = c[0] * float(x_g[0]) + c[1] * float(x_g[1]) + c[2] * float(x_g[2])
            if dot > best_dot:
                best, best_dot = c, dot
    assert best is not None
    cx, cy, cz = best
    # columns x = c, y = z x c, z
    return np.array([[cx, zy * cz - zz * cy, zx],
                     [cy, zz * cx - zx * cz, zy],
                     [cz, zx * cy - zy * cx, zz]])


_LSQ_WEIGHTS = np.array([1.0, 1.0, 1.0] + [ROTATION_WEIGHT] * 3) ** 2  # W^2 of handle_twist
_NO_LOCKS = np.zeros(6, dtype=bool)
_NO_LOCKS.setflags(write=False)
_CUE_AXIS_SCALE = np.array([1.0, 1.0, 1.0] + [1.0 / ROTATION_LENGTH**2] * 3)  # [-, 1/m^2]: omega = c tau / L^2


def _least_squares_map(G: np.ndarray) -> np.ndarray:
    """(G^T W^2 G + mu^2 I)^-1 G^T W^2 (6, 6): the map from wanted gripper twist to handle twist of
    :meth:`SimulatedOperator.handle_twist`."""
    GtW = G.T * _LSQ_WEIGHTS
    return np.linalg.solve(GtW @ G + REGULARISATION**2 * np.eye(6), GtW)


def _norm(v: np.ndarray) -> float:
    """Euclidean norm of a small 1-D vector (np.linalg.norm costs more than the arithmetic here)."""
    return math.sqrt(float(v @ v))


def _horizontal_unit(direction: np.ndarray, what: str) -> np.ndarray:
    v = np.array(direction, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or math.hypot(v[0], v[1]) < 1e-9:
        raise InvalidParameter(f"{what} must be a finite (3,) direction with a horizontal part, got {direction!r}")
    return np.array([v[0], v[1], 0.0]) / math.hypot(v[0], v[1])


def _capped(vector: np.ndarray, gain: float, cap: float) -> np.ndarray:
    """gain * vector with its norm capped at cap."""
    n = _norm(vector)
    if n == 0.0:
        return np.zeros_like(vector)
    return vector * (min(gain * n, cap) / n)


class SimulatedOperator:
    """Virtual participant driving the handle for one trial (module docstring, docs/human-model.md).

    Use per control tick: :meth:`perceive` (what the scene looks like now; the operator sees it
    ``visual_delay`` later), then :meth:`plan` with the tick's Command and the device (phase,
    wanted handle twist, clutch); then :meth:`hold_device` for the period's master ticks (hand,
    device, felt cue). :attr:`clutched` says
    whether the loop must send a zero twist to the controller and no force to the device,
    :attr:`gripper_closed` is the gripper command.

    Args:
        subject: the participant (:func:`sample_subject`).
        condition: the trial's condition (kept for the record: the operator always wants the grasp
            pose, and the interface map of the current mode decides what of it the handle can
            command: all six axes in T, translation far from the cube and approach, roll and the
            two orbits near it in S).
        params: the controller gains the operator knows (k_A, k_A1, k_A2).
        device: the handle's profile (workspace radius and rotation limit set the clutch radii).
        control_dt: control period [s] (percept FIFO length = round(visual_delay / control_dt)).
        R_world_master: the operator's view (master frame -> world), as given to the controller.
        noise_seed: seed (int or sequence of ints) of the tremor phases and the motor noise.
        force_fade_in: [s] how long the loop takes to fade f_m back in after a clutch release.
        object_size: [m] smallest edge of the cube (a grasp that closes the fingers below
            MISSED_GRASP_OPENING x this is retried).
        line_of_sight: (3,) world direction in which the operator looks at the scene (the depth
            axis of ``depth_bias``; it is made horizontal and unit); None: the horizontal direction
            from the gripper to the cube at each percept.
        tank: the energy tank between the cue and the device (hsc.tank, docs/passivity.md); default
            ``TankParams()`` (on). ``TankParams(enabled=False)`` renders the cue unchanged and
            only accounts (the level then shows what the cue drew).
        skill: how the participant commands the 6-DoF handle (hsc.population; default the expert,
            the original model). Its interface map is the one of ``R_world_master``, so a novice
            is given the view it believes in (docs/human-model.md, "Populations").
        crosstalk: (3, 3) [rad/m] unintended handle angular velocity per handle velocity (W), added
            to the wanted handle twist (None: none).
        movement_pause: [s] the operator holds still this long before each new movement (the
            first one and every APPROACH, BACK_OFF, DESCEND and LIFT) to rotate the map mentally.
    """

    def __init__(self, subject: SubjectProfile, condition: Condition | str, *, params: ControlParams | None = None,
                 device: DeviceProfile | None = None, control_dt: float = 0.01,
                 R_world_master: np.ndarray | None = None, noise_seed: int | tuple[int, ...] = 0,
                 force_fade_in: float = FORCE_FADE_IN, object_size: float = 0.05,
                 line_of_sight: np.ndarray | None = None, tank: TankParams | None = None,
                 skill: Skill | None = None, crosstalk: np.ndarray | None = None,
                 movement_pause: float = 0.0) -> None:
        if not isinstance(subject, SubjectProfile):
            raise InvalidParameter(f"subject must be a SubjectProfile, got {type(subject).__name__}")
        self.profile = subject
        self.skill = skill if skill is not None else EXPERT
        if not isinstance(self.skill, Skill):
            raise InvalidParameter(f"skill must be a hsc.population.Skill, got {type(skill).__name__}")
        self._crosstalk = None if crosstalk is None else np.array(crosstalk, dtype=float).reshape(3, 3)
        if self._crosstalk is not None and not np.all(np.isfinite(self._crosstalk)):
            raise InvalidParameter("crosstalk must be a finite (3, 3) matrix [rad/m]")
        if not (math.isfinite(movement_pause) and movement_pause >= 0.0):
            raise InvalidParameter(f"movement_pause must be >= 0 [s], got {movement_pause!r}")
        self.movement_pause = float(movement_pause)
        f = self.skill.rotation_noise_factor
        self._noise_scale = None if f == 1.0 else np.array([1.0, 1.0, 1.0, f, f, f])
        self.condition = Condition.parse(condition) if isinstance(condition, str) else condition
        self.params = params or ControlParams()
        self.device_profile = device or DeviceProfile()
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise InvalidParameter(f"control_dt must be > 0 [s], got {control_dt!r}")
        self.control_dt = float(control_dt)
        self._T_view = None if R_world_master is None else twist_rotation(np.asarray(R_world_master, dtype=float))
        self._noise_seed = noise_seed
        # the interface maps that depend on the gains and the view only (TELEOP eq 8, FAR eq 13, and the
        # near phase's translation fallback) with their least-squares maps, kept for the whole trial
        T = self._T_view if self._T_view is not None else np.eye(6)
        c = self.params
        self._constant_maps = {key: (G, _least_squares_map(G)) for key, G in (
            (Mode.TELEOP, c.k_A * T), (Mode.FAR, c.k_A1 * (S_TRANSLATION @ T)), (None, c.k_A2 * (S_TRANSLATION @ T)))}
        self.force_fade_in = float(force_fade_in)
        self.object_size = float(object_size)  # [m] smallest edge of the cube (judged by eye)
        self.line_of_sight = None if line_of_sight is None else _horizontal_unit(line_of_sight, "line_of_sight")
        self.delay_ticks = max(0, round(subject.visual_delay / self.control_dt))
        self.plan_every = max(1, round(PLAN_PERIOD / self.control_dt))  # control ticks per decision
        self.plan_dt = self.plan_every * self.control_dt  # [s]
        self.comfort_radius = subject.comfort_fraction * self.device_profile.workspace_radius  # [m]
        self.comfort_angle = subject.comfort_fraction * self.device_profile.rotation_limit  # [rad]
        # the tank between the cue and the device; in hold_device it is credited with the device's own
        # damping (the kernel reads B_m from the device), so no damping is given here
        self.tank = EnergyTank(tank if tank is not None else TankParams())
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self, device: MasterDevice | None = None) -> None:
        """Start of a trial: APPROACH, gripper open, not clutched, hand on the handle at rest."""
        rng = np.random.default_rng(self._noise_seed)
        self.hand = Hand(self.profile, rng)
        self.tank.reset()
        self._rng = rng
        if device is not None:
            self.hand.reset(device.position, device.rotation)
        self._noise = np.zeros(6)
        self._buffer: deque[_Percept] = deque(maxlen=self.delay_ticks + 1)
        self.phase = Phase.APPROACH
        self.phase_times: dict[str, float] = {Phase.APPROACH.value: 0.0}  # [s] first entry of each phase
        self.phase_log: list[tuple[float, str]] = [(0.0, Phase.APPROACH.value)]  # every phase change
        self.retries = 0
        self._now = 0.0  # [s] time of the current plan (latest percept)
        self._lift_start = (0.0, 0.0)  # [m] seen TCP and cube heights when the lift began
        self.clutched = False
        self.clutch_count = 0
        self._return_x = np.zeros(3)
        self._return_R = np.eye(3)
        self._felt = np.zeros(6)  # [N, N m] cue felt when the clutch was engaged
        self._return_from = (np.zeros(3), np.eye(3))
        self._return_path = (np.zeros(3), np.zeros(3))
        self._return_start = self._return_duration = 0.0
        self._close_started: float | None = None
        self._close_at = np.zeros(3)  # [m] seen TCP position when the gripper was closed
        self._settled_since: float | None = None
        self._last_opening: tuple[float, float] | None = None
        self._lift_goal: np.ndarray | None = None
        self.blocked_count = 0  # approaches abandoned because the gripper stopped making progress
        self._bias_scale = 1.0  # share of depth_bias left (BIAS_LEARNING after each blocked approach)
        # progress window: (start [s], distance to goal [m], phase, commanded motion toward it [m])
        self._progress: tuple[float, float, Phase, float] | None = None
        self._back_off_goal = np.zeros(3)
        self._felt_cue = np.zeros(6)  # [N, N m] in W, the cue as the operator has registered it
        self._coupled_since = 0.0  # [s] end of the last clutch (the cue fades in from there)
        self._plan_ticks = 0  # calls of plan() since reset
        self._residual_for: _Percept | None = None  # the percept _residual belongs to
        self._residual = np.zeros(3)
        self.wanted_gripper_twist = np.zeros(6)  # [m/s, rad/s] world, from the last plan
        self.wanted_handle_twist = np.zeros(6)  # [m/s, rad/s] W, from the last plan (after noise)
        self.goal: np.ndarray | None = None  # current TCP goal (world) [m]
        self._pause_until = -math.inf  # [s] mental rotation before a movement (movement_pause)
        self._started = False  # whether the first percept has been acted on

    @property
    def gripper_closed(self) -> bool:
        return self.phase in (Phase.CLOSE, Phase.LIFT, Phase.DONE)

    # ----------------------------------------------------------------- perception
    def perceive(self, t: float, T_world_gripper: np.ndarray, T_world_cube: np.ndarray,
                 gripper_opening: float) -> None:
        """Scene at time t [s]: gripper TCP pose, cube pose (4, 4, world) and finger gap [m]."""
        self._buffer.append(_Percept(float(t), np.array(T_world_gripper, dtype=float),
                                     np.array(T_world_cube, dtype=float), float(gripper_opening)))

    def feel(self, wrench: np.ndarray) -> None:
        """The cue (6,) [N, N m] in W the device rendered over the last control period; the
        operator registers it with the lag CUE_REACTION_TIME."""
        a = 1.0 - math.exp(-self.control_dt / CUE_REACTION_TIME)
        self._felt_cue = self._felt_cue + a * (np.asarray(wrench, dtype=float) - self._felt_cue)

    def delayed_percept(self) -> _Percept | None:
        """The percept the operator acts on (``visual_delay`` old), None during the reaction time."""
        if len(self._buffer) <= self.delay_ticks:
            return None
        return self._buffer[0]

    # ----------------------------------------------------------------- decisions (control rate)
    def _goal_and_orientation(self, seen: _Percept) -> tuple[np.ndarray | None, bool]:
        """Advance the phase on what is seen; return the TCP goal (None: hold still) and whether the
        orientation is to be corrected."""
        prof = self.profile
        T_g, T_c = seen.T_world_gripper, seen.T_world_cube
        p_g = T_g[:3, 3]
        p_c = T_c[:3, 3]
        if self.phase in (Phase.APPROACH, Phase.DESCEND):
            p_c = self.judged_cube_position(p_g, p_c)
        ori_ok = self._orientation_error(seen) < prof.orientation_tolerance
        if self.phase is Phase.BACK_OFF:
            if _norm(self._back_off_goal - p_g) < prof.position_tolerance:
                self._enter(Phase.APPROACH)
            else:
                return self._back_off_goal.copy(), False
        if self.phase is Phase.APPROACH:
            goal = p_c + np.array([0.0, 0.0, prof.approach_height])
            # in shared control the descent runs along the bearing the autonomy points (eq 11): the
            # pre-grasp point only needs to be reached roughly (twice the tolerance)
            reach = prof.position_tolerance * (2.0 if self.condition.shared_control else 1.0)
            if _norm(goal - p_g) < reach and ori_ok:
                self._enter(Phase.DESCEND)
        if self.phase is Phase.DESCEND:
            goal = p_c.copy()
            if _norm(goal - p_g) < prof.position_tolerance and ori_ok:
                self._enter(Phase.CLOSE)
                self._close_started = seen.t
                self._close_at = p_g.copy()
        if self.phase is Phase.CLOSE:
            assert self._close_started is not None
            if self._last_opening is not None and seen.t > self._last_opening[0]:
                rate = abs(seen.gripper_opening - self._last_opening[1]) / (seen.t - self._last_opening[0])
                if rate > CLOSE_SETTLE_RATE:
                    self._settled_since = None
                elif self._settled_since is None:
                    self._settled_since = seen.t
            self._last_opening = (seen.t, seen.gripper_opening)
            settled = self._settled_since is not None and seen.t - self._settled_since >= CLOSE_SETTLE_TIME
            if settled and seen.t - self._close_started >= CLOSE_MIN_TIME:
                if seen.gripper_opening < MISSED_GRASP_OPENING * self.object_size:  # closed on nothing
                    self._retry()
                    return self._goal_and_orientation(seen)
                self._enter(Phase.LIFT)
                self._lift_goal = p_g + np.array([0.0, 0.0, LIFT_HEIGHT])
                self._lift_start = (float(p_g[2]), float(p_c[2]))
            else:
                return self._close_at.copy(), True  # hold the gripper where it was while the fingers close
        if self.phase is Phase.LIFT:
            assert self._lift_goal is not None
            risen = float(p_g[2]) - self._lift_start[0]
            if risen > DROP_CHECK_HEIGHT and float(p_c[2]) - self._lift_start[1] < 0.5 * risen:
                self._retry()  # the cube stays behind: open, go back up and try again
                return self._goal_and_orientation(seen)
            goal = self._lift_goal
            if _norm(goal - p_g) < prof.position_tolerance:
                self._enter(Phase.DONE)
            else:
                return goal, False
        if self.phase is Phase.DONE:
            return None, False
        return goal, True

    def judged_cube_position(self, p_gripper: np.ndarray, p_cube: np.ndarray,
                             p_target: np.ndarray | None = None) -> np.ndarray:
        """Where the operator believes the cube is (3,) [m]: shifted by ``depth_bias`` along the
        line of sight, the shift shrinking in proportion to the distance between the gripper and
        the point it is brought to (``p_target``, default the cube) below DEPTH_BIAS_RANGE: the two
        are compared side by side at the end of a movement, so each movement ends where it should
        but its path bends toward the misjudged point on the way."""
        bias = self.profile.depth_bias * self._bias_scale * self.skill.depth_bias_gain
        if bias == 0.0:
            return p_cube
        offset = (p_cube if p_target is None else p_target) - p_gripper
        distance = math.sqrt(float(offset @ offset))
        axis = self.line_of_sight
        if axis is None:
            horizontal = math.hypot(float(offset[0]), float(offset[1]))
            if horizontal < 1e-9:
                return p_cube
            axis = np.array([offset[0] / horizontal, offset[1] / horizontal, 0.0])
        return p_cube + (bias * min(1.0, distance / DEPTH_BIAS_RANGE)) * axis

    def _aim(self, command: Command, seen: _Percept, goal: np.ndarray | None,
             orient: bool) -> tuple[np.ndarray, np.ndarray]:
        """(G, handle twist): the interface map of the current mode and the handle twist (6,) that
        moves the gripper toward ``goal`` through it (before motor noise and cue yielding)."""
        self.goal = goal
        u_gripper = self._wanted_gripper_twist(seen, goal, orient)
        self.wanted_gripper_twist = u_gripper
        G, M = self._interface(command, seen)
        if self.phase is Phase.LIFT and command.mode is Mode.NEAR:
            # lifting, the operator only pulls the handle's v_z: the approach direction n1 of eq 11,
            # or straight up once the gripper reports the cube held (the translation fallback)
            G, M = G * np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), None
        return G, (M if M is not None else _least_squares_map(G)) @ u_gripper

    def _blocked(self, seen: _Percept, goal: np.ndarray | None, u_expected: np.ndarray) -> bool:
        """Whether the operator gives up the current approach: approaching or descending, the handle
        has commanded STUCK_EXPECTED of gripper motion toward the goal (``u_expected`` (6,): the
        gripper twist the interface should give) over at least STUCK_TIME while the gripper came less
        than STUCK_PROGRESS closer. The arm is then blocked (the operator sees it press on arm B, or
        feels a cue hold it back): back off and approach again, judging depth better (BIAS_LEARNING).
        A blocked back-off ends it (approach again from there)."""
        if goal is None or self.phase not in (Phase.APPROACH, Phase.DESCEND, Phase.BACK_OFF):
            self._progress = None
            return False
        offset = goal - seen.T_world_gripper[:3, 3]
        distance = _norm(offset)
        ref = self._progress
        if ref is None or ref[2] is not self.phase or ref[1] - distance > STUCK_PROGRESS:
            self._progress = (seen.t, distance, self.phase, 0.0)
            return False
        commanded = ref[3]  # [m] gripper motion toward the goal commanded since the window began
        if not self.clutched and distance > 0.0:
            toward = float(u_expected[:3] @ offset) / distance  # [m/s] commanded speed toward the goal
            commanded += max(0.0, toward) * self.plan_dt
            self._progress = (ref[0], ref[1], ref[2], commanded)
        if (seen.t - ref[0] < STUCK_TIME or commanded < STUCK_EXPECTED
                or distance < 2.0 * self.profile.position_tolerance):
            return False
        self._progress = None
        if self.phase is Phase.BACK_OFF:  # cannot back off further: approach again from here
            self._enter(Phase.APPROACH)
            return True
        self.blocked_count += 1
        self._bias_scale *= BIAS_LEARNING
        back = -BACK_OFF_DISTANCE * (self.line_of_sight if self.line_of_sight is not None else np.zeros(3))
        self._back_off_goal = seen.T_world_gripper[:3, 3] + np.array([back[0], back[1], BACK_OFF_DISTANCE])
        self._enter(Phase.BACK_OFF)
        return True

    def _retry(self) -> None:
        """A failed grasp: open the gripper and start again from the pre-grasp point."""
        self.retries += 1
        self._close_started = self._settled_since = None
        self._last_opening = None
        self._lift_goal = None
        self._enter(Phase.APPROACH)

    def _enter(self, phase: Phase) -> None:
        """Switch phase; the logs get the current time (that of the triggering percept + the delay)."""
        self.phase = phase
        self.phase_times.setdefault(phase.value, self._now)
        self.phase_log.append((self._now, phase.value))
        if phase in _MOVEMENTS:
            self._pause_until = self._now + self.movement_pause

    def _grasp_rotation(self, R_g: np.ndarray, R_c: np.ndarray) -> np.ndarray:
        """The orientation the operator wants: pointing down, fingers on two cube faces. In shared
        control the two pointing DoF belong to the autonomy (eqs 11-14), so the operator keeps the
        gripper's current approach axis and only judges the yaw about it."""
        return desired_rotation(R_g, R_c, R_g[:, 2] if self.condition.shared_control else None)

    def _orientation_residual(self, seen: _Percept) -> np.ndarray:
        """Rotation vector (3,) [rad, world] from the seen gripper to :meth:`_grasp_rotation` (kept
        for the percept: phase logic and the wanted twist both use it)."""
        if self._residual_for is not seen:
            R_g = seen.T_world_gripper[:3, :3]
            self._residual = so3_log(self._grasp_rotation(R_g, seen.T_world_cube[:3, :3]) @ R_g.T)
            self._residual_for = seen
        return self._residual

    def _orientation_error(self, seen: _Percept) -> float:
        """Angle [rad] of the rotation from the seen gripper to :meth:`_grasp_rotation`."""
        return _norm(self._orientation_residual(seen))

    def _wanted_gripper_twist(self, seen: _Percept, goal: np.ndarray | None, orient: bool) -> np.ndarray:
        """Gripper twist (6,) in world axes the operator wants now (straight at the goal, speed
        min(peak, gain x error))."""
        prof = self.profile
        u = np.zeros(6)
        if goal is None:
            return u
        T_g = seen.T_world_gripper
        error = goal - T_g[:3, 3]
        if self.phase is Phase.DESCEND:
            # align first, then go down: the descent slows to zero as the lateral (or orientation)
            # error grows from one to two tolerances (coarse-to-fine positioning)
            lateral = _norm(error[:2]) / prof.position_tolerance
            tilt = self._orientation_error(seen) / prof.orientation_tolerance
            error[2] *= min(1.0, max(0.0, 2.0 - max(lateral, tilt)))
        u[:3] = _capped(error, prof.feedback_gain, prof.peak_speed)
        if orient:
            rot = self._orientation_residual(seen)
            u[3:] = _capped(rot, prof.feedback_gain, prof.peak_angular_speed * self.skill.angular_speed_factor)
            if not self.condition.shared_control:
                # serial allocation of 6-DoF control (Masliah & Milgram 2000): with a large orientation
                # error the operator mostly rotates, translating at the skill's serial_share of the speed
                # (the expert's is SERIAL_TRANSLATION_SHARE)
                excess = _norm(rot) / prof.orientation_tolerance - 1.0
                u[:3] *= 1.0 - (1.0 - self.skill.serial_share) * min(1.0, max(0.0, excess))
        return u

    def interface_map(self, command: Command, seen: _Percept) -> np.ndarray:
        """G (6, 6): gripper twist in world axes per master twist, as the operator understands the
        current mode (eq 8, eq 13, eq 11; the bearing of eq 9 from the seen gripper and cube)."""
        return self._interface(command, seen)[0]

    def _interface(self, command: Command, seen: _Percept) -> tuple[np.ndarray, np.ndarray | None]:
        """(G, its least-squares map, or None where G changes with the bearing)."""
        if command.mode is not Mode.NEAR:
            return self._constant_maps[command.mode]
        p, d = bearing(seen.T_world_gripper, seen.T_world_cube[:3, 3])
        c = self.params
        if ControlStatus.A_TARGET_TOO_CLOSE in command.status or d < c.hold_distance:
            return self._constant_maps[None]
        T_g = twist_rotation(seen.T_world_gripper[:3, :3])
        return c.k_A2 * (T_g @ shared_null_space(p, d, c.orbit_distance) @ SELECTION), None

    @staticmethod
    def handle_twist(G: np.ndarray, u_gripper: np.ndarray) -> np.ndarray:
        """Least-squares handle twist: argmin |W (G u - u_d)|^2 + mu^2 |u|^2 with W = diag(1 I3,
        ROTATION_WEIGHT I3) [-, m/rad] and mu = REGULARISATION. T: the angular rows carry the wanted
        rotation; S: wanted rotations are roll only, other rotations are wanted zero."""
        return _least_squares_map(G) @ u_gripper

    def plan(self, command: Command, device: MasterDevice) -> None:
        """One control tick: every PLAN_PERIOD (the first tick and then every ``plan_every``
        ticks) update the phase from the delayed percept, choose the wanted handle twist through
        the interface map of ``command``, clutch or release; in between the hand keeps its command."""
        self._plan_ticks += 1
        if (self._plan_ticks - 1) % self.plan_every:
            return
        a = math.exp(-self.plan_dt / NOISE_CORRELATION_TIME)
        self._noise = a * self._noise + math.sqrt(1.0 - a * a) * self._rng.standard_normal(6)
        now = self._buffer[-1].t if self._buffer else 0.0  # [s] time of the latest perceive()
        self._now = now
        seen = self.delayed_percept()
        if seen is None:  # reaction time: holding still
            self.hand.command(np.zeros(6))
            return
        if not self._started:  # the first movement is planned too (movement_pause)
            self._started = True
            self._pause_until = now + self.movement_pause
        goal, orient = self._goal_and_orientation(seen)
        if now < self._pause_until and not self.clutched:  # rotating the map mentally: hold still
            self.wanted_handle_twist = np.zeros(6)
            self.hand.command(np.zeros(6))
            return
        G, u_handle = self._aim(command, seen, goal, orient)
        if self._blocked(seen, goal, G @ u_handle):  # now backing off: aim at the new goal
            goal, orient = self._goal_and_orientation(seen)
            G, u_handle = self._aim(command, seen, goal, orient)
        noise = self._noise if self._noise_scale is None else self._noise * self._noise_scale
        u_handle = u_handle * (1.0 + self.profile.motor_noise * noise)  # signal-dependent noise
        c = self.profile.cue_compliance
        if c > 0.0 and goal is not None:
            # voluntary yielding: go where the cue pushes (torques through ROTATION_LENGTH), fully in
            # transit, less and less within COMPLIANCE_RANGE of the goal and not at all within two
            # position tolerances of it (the fine positioning overrides the cue)
            distance = _norm(goal - seen.T_world_gripper[:3, 3])
            reach = (distance - 2.0 * self.profile.position_tolerance) / COMPLIANCE_RANGE
            u_handle = u_handle + (c * min(1.0, max(0.0, reach))) * self._felt_cue * _CUE_AXIS_SCALE
        if self._crosstalk is not None:  # the hand turns the handle while translating it
            u_handle = u_handle.copy()
            u_handle[3:] += self._crosstalk @ u_handle[:3]
        self.wanted_handle_twist = u_handle
        x, rv = device.position, device.rotation_vector
        if not self.clutched:
            out_t = _norm(x) > self.comfort_radius and float(x @ u_handle[:3]) > 0.0
            out_r = _norm(rv) > self.comfort_angle and float(rv @ u_handle[3:]) > 0.0
            if out_t or out_r:
                self._engage(u_handle, command.master_force, now)
        if self.clutched:
            self._return(device, now)
        else:
            self.hand.command(u_handle)

    def _engage(self, u_handle: np.ndarray, felt: np.ndarray, t: float) -> None:
        """Press the clutch: plan a minimum-jerk return of the hand (Flash & Hogan 1985) to a point
        past the centre, opposite to the stroke, so the next stroke is long."""
        self.clutched = True
        self.clutch_count += 1
        self._felt = np.array(felt, dtype=float)
        v, w = u_handle[:3], u_handle[3:]
        nv, nw = _norm(v), _norm(w)
        self._return_x = -CLUTCH_RETURN * self.comfort_radius * v / nv if nv > 1e-9 else np.zeros(3)
        self._return_R = so3_exp(-CLUTCH_RETURN * self.comfort_angle * w / nw) if nw > 1e-9 else np.eye(3)
        hand = self.hand
        self._return_from = (hand.x_e.copy(), hand.R_e.copy())
        self._return_path = (self._return_x - hand.x_e, so3_log(self._return_R @ hand.R_e.T))
        amplitude = _norm(self._return_path[0])
        angle = _norm(self._return_path[1])
        self._return_start = t
        self._return_duration = max(CLUTCH_MIN_DURATION, 1.875 * amplitude / CLUTCH_PEAK_SPEED,
                                    1.875 * angle / CLUTCH_PEAK_ANGULAR_SPEED)

    def _return(self, device: MasterDevice, t: float) -> None:
        """Clutched: the hand follows its minimum-jerk return; release when the handle is there."""
        hand = self.hand
        elapsed = t - self._return_start
        tau = min(1.0, max(0.0, elapsed / self._return_duration))
        shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # x(t) = x0 + A shape(tau)
        rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / self._return_duration
        dx, dr = self._return_path
        x_ref = self._return_from[0] + shape * dx
        R_ref = so3_exp(shape * dr) @ self._return_from[1]
        twist = np.concatenate([rate * dx + CLUTCH_TRACKING_GAIN * (x_ref - hand.x_e),
                                rate * dr + CLUTCH_TRACKING_GAIN * so3_log(R_ref @ hand.R_e.T)])
        if tau >= 1.0 and (elapsed > self._return_duration + CLUTCH_GIVE_UP  # the return is over: release
                           or (_norm(device.position - self._return_x) < CLUTCH_RELEASE_DISTANCE  # if there
                               and _norm(so3_log(self._return_R @ device.rotation.T)) < CLUTCH_RELEASE_ANGLE
                               and _norm(device.twist[:3]) < CLUTCH_RELEASE_SPEED)):
            self.clutched = False
            twist = np.zeros(6)
            hand.brace(self._felt, self.force_fade_in)
        hand.command(twist)

    # ----------------------------------------------------------------- the hand (master rate)
    def hold_device(self, device: MasterDevice, command: Command, t: float, ticks: int, dt: float) -> HandDrive:
        """The control period after :meth:`plan`, on the device: the command's axis locks (none
        while clutched), then ``ticks`` device steps of ``dt`` [s] from time t [s] with the hand
        (:meth:`Hand.drive`) and the cue, which is off while clutched, fades in over
        ``force_fade_in`` after each release (and at the start) and passes through the energy tank
        (:attr:`tank`); the rendered cue is then felt (:meth:`feel`). The result carries the tank's
        state at the end of the period (:class:`HandDrive`)."""
        wanted = _NO_LOCKS if self.clutched else command.locked_axes
        if not device.locks_are(wanted):
            if np.any(wanted):
                device.lock_axes(wanted)
            else:
                device.unlock()
        if self.clutched:
            self._coupled_since = math.inf
        elif self._coupled_since == math.inf:
            self._coupled_since = float(t)
        self.tank.start_period()
        held = self.hand.drive(device, command.master_force, ticks, dt, t0=t, fade_from=self._coupled_since,
                               fade_time=self.force_fade_in, tank=self.tank)
        self.feel(held.f_m_mean)
        return held
