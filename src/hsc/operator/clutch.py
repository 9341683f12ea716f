"""The participant's clutch (docs/human-model.md, "Clutch"): the coupling is velocity-velocity and the
handle workspace small, so near the edge of a comfortable radius the operator presses the clutch
(the loop then sends a zero twist to the controller and no force to the device), brings the handle
back past the centre with a minimum-jerk movement (Flash & Hogan 1985) and releases; the loop fades
the cue back in over FORCE_FADE_IN and the hand braces for it (:meth:`hsc.operator.hand.Hand.brace`).

Frames and units: handle pose and twists in the device workspace frame W; m, rad, s, N, N m.
"""

from __future__ import annotations

import numpy as np

from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.master_dynamics import kernel_so3_exp as so3_exp
from hsc.devices.master_dynamics import kernel_so3_log as so3_log
from hsc.operator._vectors import norm as _norm
from hsc.operator.hand import Hand

__all__ = ["CLUTCH_GIVE_UP", "CLUTCH_MIN_DURATION", "CLUTCH_PEAK_ANGULAR_SPEED", "CLUTCH_PEAK_SPEED",
           "CLUTCH_RELEASE_ANGLE", "CLUTCH_RELEASE_DISTANCE", "CLUTCH_RELEASE_SPEED", "CLUTCH_RETURN",
           "CLUTCH_TRACKING_GAIN", "FORCE_FADE_IN", "Clutch"]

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


class Clutch:
    """When to clutch, the return stroke and the release, for one trial.

    Args:
        comfort_radius: [m] handle distance from the workspace centre beyond which an outward stroke
            engages the clutch (comfort_fraction x the device's workspace radius).
        comfort_angle: [rad] the same for the handle's rotation vector (x the device's rotation limit).
        force_fade_in: [s] how long the loop takes to fade f_m back in after a release (the hand's brace).
    """

    def __init__(self, comfort_radius: float, comfort_angle: float, force_fade_in: float = FORCE_FADE_IN) -> None:
        self.comfort_radius = float(comfort_radius)
        self.comfort_angle = float(comfort_angle)
        self.force_fade_in = float(force_fade_in)
        self.reset()

    def reset(self) -> None:
        """Released, no clutch yet."""
        self.engaged = False
        self.count = 0
        self._return_x = np.zeros(3)
        self._return_R = np.eye(3)
        self._felt = np.zeros(6)  # [N, N m] cue felt when the clutch was engaged
        self._return_from = (np.zeros(3), np.eye(3))
        self._return_path = (np.zeros(3), np.zeros(3))
        self._return_start = self._return_duration = 0.0

    @property
    def return_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) [m], rotation (3, 3)) in W the handle is brought back to while engaged."""
        return self._return_x.copy(), self._return_R.copy()

    @property
    def return_duration(self) -> float:
        """[s] planned duration of the current (or last) return movement."""
        return self._return_duration

    def wants_to_engage(self, position: np.ndarray, rotation_vector: np.ndarray, u_handle: np.ndarray) -> bool:
        """Whether a released operator clutches now: the handle is beyond the comfort radius (or angle)
        and the wanted handle twist ``u_handle`` (6,) [m/s, rad/s, W] pushes it further out."""
        x, rv = position, rotation_vector
        out_t = _norm(x) > self.comfort_radius and float(x.dot(u_handle[:3])) > 0.0
        out_r = _norm(rv) > self.comfort_angle and float(rv.dot(u_handle[3:])) > 0.0
        return out_t or out_r

    def engage(self, hand: Hand, u_handle: np.ndarray, felt: np.ndarray, t: float) -> None:
        """Press the clutch at time t [s]: plan a minimum-jerk return of the hand to a point past the
        centre, opposite to the stroke ``u_handle`` (6,), so the next stroke is long; ``felt`` (6,)
        [N, N m] is the cue of this tick, braced for at the release."""
        self.engaged = True
        self.count += 1
        self._felt = np.array(felt, dtype=float)
        v, w = u_handle[:3], u_handle[3:]
        nv, nw = _norm(v), _norm(w)
        self._return_x = -CLUTCH_RETURN * self.comfort_radius * v / nv if nv > 1e-9 else np.zeros(3)
        self._return_R = so3_exp(-CLUTCH_RETURN * self.comfort_angle * w / nw) if nw > 1e-9 else np.eye(3)
        self._return_from = (hand.x_e.copy(), hand.R_e.copy())
        self._return_path = (self._return_x - hand.x_e, so3_log(self._return_R @ hand.R_e.T))
        amplitude = _norm(self._return_path[0])
        angle = _norm(self._return_path[1])
        self._return_start = t
        self._return_duration = max(CLUTCH_MIN_DURATION, 1.875 * amplitude / CLUTCH_PEAK_SPEED,
                                    1.875 * angle / CLUTCH_PEAK_ANGULAR_SPEED)

    def follow(self, hand: Hand, device: MasterDevice, t: float) -> None:
        """Engaged, at time t [s]: the hand follows its minimum-jerk return; release when the handle is
        there (within CLUTCH_RELEASE_DISTANCE, CLUTCH_RELEASE_ANGLE, below CLUTCH_RELEASE_SPEED) or
        CLUTCH_GIVE_UP after the planned end, and brace for the cue fading back in."""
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
            self.engaged = False
            twist = np.zeros(6)
            hand.brace(self._felt, self.force_fade_in)
        hand.command(twist)
