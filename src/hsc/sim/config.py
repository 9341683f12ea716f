"""Settings of the MuJoCo plant: loop rates and joint-servo gains (paper sec. IV-A).

The paper's slave side (V-REP) runs "velocity-controlled manipulators" with a 100 Hz control
loop. Here the controller's joint-velocity command is integrated into the target of a stiff
position servo with velocity feed-forward, running inside the physics step:

    tau = kp (q_ref - q) + kv (qdot_ref - qdot) + g(q) + M(q) qddot_ref     [N m or N]
    qdot_ref(t) = the command interpolated linearly over the period, from the previous one
    q_ref(t) = integral of qdot_ref, clamped to [q_min, q_max] and to max_following_error of q

``g(q)`` is exact gravity compensation (MuJoCo ``gravcomp`` of every arm body, the gravity
feed-forward of an industrial controller), so the arm does not sag. The gains follow from a
servo bandwidth and damping ratio and the joint-space inertia at the zero configuration:
``kp_i = M_ii w^2``, ``kv_i = 2 zeta M_ii w`` with ``w = 2 pi bandwidth_hz``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hsc.errors import InvalidParameter
from hsc.validation import require_positive

MIN_PHYSICS_HZ = 1000.0  # [Hz] normal use: 2 kHz gives the same outcomes (docs/simulation.md, "Rates")
# [Hz] the coarsest physics measured sound (with allow_coarse_physics): at 500 Hz 48 trials kept every
# success and 47 of 48 collision counts; at 200 Hz 15 of 48 outcomes flipped (docs/simulation.md)
COARSEST_PHYSICS_HZ = 500.0


@dataclass(frozen=True)
class SimRates:
    """Loop rates [Hz]: controller (paper: 100 Hz), haptic master, physics.

    ``physics_hz`` must be >= MIN_PHYSICS_HZ (1 kHz) and an integer multiple of ``control_hz``;
    ``master_hz`` an integer multiple of ``control_hz`` too, so every control period holds whole
    physics and master ticks.

    ``allow_coarse_physics=True`` admits physics down to COARSEST_PHYSICS_HZ, for parameter
    searches only (:meth:`for_search`; its effect on the trial metrics is measured in
    docs/simulation.md, "Coarse physics for searches"). It is a permission, not a setting of the
    physics: it is left out of ``repr`` (so of the trials' ``param_hash``) and of equality.
    """

    control_hz: float = 100.0  # [Hz] sec. IV-A
    master_hz: float = 1000.0  # [Hz]
    physics_hz: float = 1000.0  # [Hz] (2 kHz gives the same tracking, contacts and grasp; docs/simulation.md)
    allow_coarse_physics: bool = field(default=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("control_hz", "master_hz", "physics_hz"):
            value = getattr(self, name)
            if isinstance(value, bool):
                raise InvalidParameter(f"SimRates.{name} must be a number, got {value!r}")
            require_positive("SimRates", name, value)
        if not isinstance(self.allow_coarse_physics, bool):
            raise InvalidParameter(f"SimRates.allow_coarse_physics must be a bool, got {self.allow_coarse_physics!r}")
        if self.physics_hz < MIN_PHYSICS_HZ and not self.allow_coarse_physics:
            raise InvalidParameter(f"SimRates.physics_hz must be >= {MIN_PHYSICS_HZ:g} Hz, got {self.physics_hz!r} "
                                   "(coarser physics for searches only: allow_coarse_physics=True)")
        if self.physics_hz < COARSEST_PHYSICS_HZ:
            raise InvalidParameter(f"SimRates.physics_hz must be >= {COARSEST_PHYSICS_HZ:g} Hz even with "
                                   f"allow_coarse_physics, got {self.physics_hz!r}")
        for name in ("physics_hz", "master_hz"):
            ratio = getattr(self, name) / self.control_hz
            if ratio < 1.0 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise InvalidParameter(f"SimRates.{name} ({getattr(self, name)!r} Hz) must be an integer "
                                       f"multiple of control_hz ({self.control_hz!r} Hz)")

    @classmethod
    def for_search(cls, physics_hz: float = COARSEST_PHYSICS_HZ) -> SimRates:
        """Default rates with coarser physics (default 500 Hz, 5 steps per control period) for
        ``hsc tune``'s trials; not for studies or teleoperation (docs/simulation.md)."""
        return cls(physics_hz=physics_hz, allow_coarse_physics=True)

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_hz

    @property
    def physics_dt(self) -> float:
        """MuJoCo time step [s]."""
        return 1.0 / self.physics_hz

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.physics_hz / self.control_hz)

    @property
    def master_ticks(self) -> int:
        """Master-device ticks per control period."""
        return round(self.master_hz / self.control_hz)


@dataclass(frozen=True)
class ServoGains:
    """Joint servos of the arms and the gripper.

    Arm joints: ``bandwidth_hz`` [Hz] and ``damping_ratio`` [-] set kp, kv from the joint-space
    inertia (module docstring); ``armature`` [kg m^2] is the reflected rotor inertia added to
    every arm joint (geared drives; it also keeps the stiff wrist servos well inside the
    integrator's stability region); ``max_following_error`` [rad] bounds |q_ref - q| at every
    control tick (a drive's following-error window: beyond it the reference is re-synchronised to
    the measured position, so an arm held back by a contact is driven at kp times this window plus
    its velocity feed-forward, and does not wind its target up). 20 mrad: the position term's pull
    after a contact lets go is at most (2 pi bandwidth)^2 x 20 mrad, 79 rad/s^2 at 10 Hz (it was 0.1 rad:
    up to 400 rad/s^2 of catch-up; 5 mrad made an arm pressed against B chatter on and off the
    contact every few milliseconds, docs/simulation.md).

    ``interpolate_commands``: the servo's interpolator ramps the velocity reference from the
    previous command to the new one over the control period (a first-order hold, as a robot's
    1 kHz interpolator does with a 100 Hz command), so the reference's acceleration is the
    command's difference over T, bounded by the controller's acceleration limits.
    ``acceleration_feedforward``: the servo adds the torque ``M(q) qddot_ref`` of that reference
    (inertia feed-forward, MuJoCo's joint-space inertia with the armature); without it the PD with
    velocity feed-forward overshoots a ramp's acceleration by 13-24 % (a zero of the loop).

    Gripper joints (off the root-to-tool chain, e.g. the fingers): the open/close command moves
    their target at the URDF velocity limit toward the upper (open) or lower (closed) limit;
    ``finger_kp`` [N/m] and ``finger_kv`` [N s/m] are their servo gains and ``finger_force``
    [N] the largest force of each finger (the grip force on an object).
    """

    bandwidth_hz: float = 10.0
    damping_ratio: float = 1.0
    armature: float = 0.1
    max_following_error: float = 0.02
    # the velocity command is interpolated over the control period (first-order hold) and the servo
    # adds the torque M(q) qddot_ref of the interpolated reference (inertia feed-forward); False, False:
    # the command held over the period and a PD with velocity feed-forward only (the former model)
    interpolate_commands: bool = True
    acceleration_feedforward: bool = True
    finger_kp: float = 2000.0
    finger_kv: float = 20.0
    finger_force: float = 20.0

    def __post_init__(self) -> None:
        for name in ("bandwidth_hz", "damping_ratio", "armature", "max_following_error", "finger_kp",
                     "finger_kv", "finger_force"):
            require_positive("ServoGains", name, getattr(self, name))
        for name in ("interpolate_commands", "acceleration_feedforward"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameter(f"ServoGains.{name} must be a bool, got {getattr(self, name)!r}")

    @property
    def omega(self) -> float:
        """Servo natural frequency [rad/s]."""
        return 2.0 * math.pi * self.bandwidth_hz
