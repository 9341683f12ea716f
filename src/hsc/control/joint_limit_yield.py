"""Shared control that yields to the joint limits: the autonomous part of eqs 11-14 gives way before a
joint limit blocks the motion the operator commands (docs/control.md, "Yielding to the joint limits").

The paper's laws are one twist u = u_op + u_auto at the TCP (world axes), turned into joint velocities
by the inverse A of J_A. The operator's part u_op is linear in the master twist u_m; the autonomous
part (eq 11's pointing and the autonomy level's columns, eq 13's descent of H by the orientation)
does not depend on it. Near a joint limit the rate limiter caps the speed of each joint toward its
limit (``JointRateLimiter.braking_caps``); a capped joint then no longer does its share of A u,
and the gripper moves along neither part: in the study's S trials the wrist (joint 5) stopped at
its limit, the other joints went on, the bearing drifted, eq 11 turned the gripper back, and the
descent the operator commanded stalled.

Here, when A u leaves the box ``lo <= qdot <= hi`` of the caps, the command is solved again with
two priorities and the box as a hard constraint, by saturation in the null space (Flacco, De Luca
and Khatib, ICRA 2012 and IEEE T-RO 2015):

    task coordinates c = E^-1 u for a basis E of twists (6, 6) whose columns split into the
    operator's (the m1 coordinates a = M u_m) and the autonomous ones (b, the rest);
    J1 = (E^-1 J)[operator rows], J2 = (E^-1 J)[autonomous rows];
    joints in the saturated set are held at their bound, the others (selector W) solve
        x1 = (J1 W)^+ (a - J1 q_s)                         the operator's part first,
        x2 = P1 (J2 W P1)^+ (b - J2 (q_s + x1))            the autonomy in what is left, P1 = W - (J1 W)^+ J1 W,
        qdot = q_s + x1 + x2;
    the free joint that leaves the box most is saturated at its bound, and the solve repeats
    (at most n times).

With the saturated set S fixed, qdot is affine in u_m: qdot = X M u_m + (terms without u_m),
X = (I - P1 (J2 W P1)^+ J2) (J1 W)^+. ``operator_map`` = X M (n, 6) replaces A G as the law's map of
the master twist, and the cue takes its transpose (hsc.control.guidance), so the interconnection of
eqs 21-23 stays skew-symmetric: u_m^T f_m = -(k_M / k) grad_qA H^T (X M u_m) at every tick.

While the operator's coordinates remain reachable (J1 W of full row rank), J1 qdot = a exactly: the
operator's approach, roll and orbits (near) or translation (far) go on as commanded, and the autonomous
coordinates take the error (the bearing drifts from p_d, the orientation leaves the descent of H). When
they do not, the least-squares remainder ``shortfall`` (master axes) names what the limit blocks.

Pure computation (numpy); frames: twists in world axes at the TCP, joint velocities in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BLOCK_SHARE", "JointBlock", "LimitYield", "joint_blocks", "leaves_box", "yield_to_joint_limits"]

MASTER_AXES = ("v_x", "v_y", "v_z", "w_x", "w_y", "w_z")  # u_m = [v; w], master frame M
BOX_TOLERANCE = 1e-9  # [rad/s] a joint this far outside its box counts as inside (rounding)
# a master axis is named as blocked when its commanded motion falls short by at least this share
# (of the axis' own command), or pushes the joint toward the limit with at least this share of the push
BLOCK_SHARE = 0.25
_DAMPING = 1e-6  # [-] singular values below this (relative to the largest) are dropped from the pseudo-inverses


@dataclass(frozen=True, slots=True)
class LimitYield:
    """One re-solved command (module docstring).

    Attributes:
        qdot: (n,) [rad/s] the law's joint velocities, inside the box.
        operator_map: (n, 6) [rad/s per master m/s, rad/s] joint velocity per master twist of the
            operator's part (X M).
        saturated: the joints held at a bound, in the order they were saturated.
        sides: +1 (upper limit) or -1 (lower limit) per saturated joint.
        shortfall: (6,) master twist [m/s, rad/s] of the operator's command that the saturated joints
            left undone (zero while the operator's coordinates stay reachable).
        gain: [-] k of the operator's channel (M = k x a selection), so that the cue is
            -(k_M / k) operator_map^T grad_qA H.
    """

    qdot: np.ndarray
    operator_map: np.ndarray
    saturated: tuple[int, ...]
    sides: tuple[int, ...]
    shortfall: np.ndarray
    gain: float


@dataclass(frozen=True, slots=True)
class JointBlock:
    """A joint at a limit and what it does to the operator's command (``Command.blocks``).

    Attributes:
        joint: index into q_a (0-based).
        name: the joint's name in the robot description.
        limit: "upper" or "lower".
        directions: the master axes (``MASTER_AXES`` names) whose commanded motion the joint blocks;
            empty when the autonomy yielded and the operator's command went on.
        autonomy_yielded: whether the autonomous part of the law gave way to keep the command going.
    """

    joint: int
    name: str
    limit: str
    directions: tuple[str, ...]
    autonomy_yielded: bool

    def describe(self) -> str:
        where = f"arm A joint {self.joint + 1} ({self.name}) at its {self.limit} limit"
        if self.directions:
            return f"{where} blocks the commanded {', '.join(self.directions)}"
        return f"{where}: the autonomous part of the law yields to it"


def _pinv(M: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a small matrix; singular values below _DAMPING of the largest are dropped
    (a column of a saturated joint is zero, so rank loss is the normal case here)."""
    if M.size == 0:
        return np.zeros((M.shape[1], M.shape[0]))
    return np.linalg.pinv(M, rcond=_DAMPING)


def leaves_box(qdot: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether a joint velocity (n,) [rad/s] leaves the box lo <= qdot <= hi by more than BOX_TOLERANCE."""
    return bool(np.any(qdot > hi + BOX_TOLERANCE) or np.any(qdot < lo - BOX_TOLERANCE))


def yield_to_joint_limits(J: np.ndarray, basis: np.ndarray, operator_columns: np.ndarray,
                          operator_from_master: np.ndarray, u: np.ndarray, qdot_law: np.ndarray,
                          lo: np.ndarray, hi: np.ndarray, gain: float) -> LimitYield | None:
    """The command re-solved with the operator's coordinates first (module docstring), or None when
    ``qdot_law`` is inside the box (the paper's law stands) or the solve is degenerate (a singular basis,
    a non-finite result: the paper's law then stands too, and the rate limiter brakes it).

    Args:
        J: (6, n) J_A in world axes at the TCP.
        basis: (6, 6) E, a basis of twists (world axes) in which the law's twist is u = E c.
        operator_columns: (6,) bool, the columns of E the operator drives.
        operator_from_master: (m1, 6) M, the operator's coordinates per master twist: c[op] = M u_m; M is
            ``gain`` times a matrix with orthonormal rows.
        u: (6,) the law's twist, world axes (before any speed scaling).
        qdot_law: (n,) A u, the law's joint velocities.
        lo, hi: (n,) [rad/s] the box, lo <= 0 <= hi (the braking caps toward each limit).
        gain: [-] k of M (recorded for the cue, :attr:`LimitYield.gain`).
    """
    qdot_law = np.asarray(qdot_law, dtype=float)
    if not leaves_box(qdot_law, lo, hi):
        return None
    n = J.shape[1]
    try:
        coordinates = np.linalg.solve(basis, np.column_stack([J, u]))  # E^-1 [J u]
    except np.linalg.LinAlgError:  # a degenerate basis: the paper's law, braked by the rate limiter
        return None
    if not np.all(np.isfinite(coordinates)):
        return None
    Jc, c = coordinates[:, :n], coordinates[:, n]
    op = np.asarray(operator_columns, dtype=bool)
    J1, J2, a, b = Jc[op], Jc[~op], c[op], c[~op]
    free = np.ones(n, dtype=bool)
    q_s = np.zeros(n)
    saturated: list[int] = []
    sides: list[int] = []
    qdot = qdot_law
    X = np.zeros((n, a.shape[0]))
    for _ in range(n):
        # saturate the free joint that leaves the box most, at the bound it crosses
        over = np.where(free, np.maximum(qdot - hi, lo - qdot), -np.inf)
        j = int(np.argmax(over))
        if not over[j] > BOX_TOLERANCE:
            break
        side = 1 if qdot[j] > hi[j] else -1
        free[j] = False
        q_s[j] = hi[j] if side > 0 else lo[j]
        saturated.append(j)
        sides.append(side)
        W = free.astype(float)
        J1W, J2W = J1 * W, J2 * W
        J1W_pinv = _pinv(J1W)  # (n, m1), zero rows for the saturated joints
        P1 = np.diag(W) - J1W_pinv @ J1W
        x1 = J1W_pinv @ (a - J1 @ q_s)
        J2P = J2W @ P1
        J2P_pinv = P1 @ _pinv(J2P)
        x2 = J2P_pinv @ (b - J2 @ (q_s + x1))
        qdot = q_s + x1 + x2
        X = (np.eye(n) - J2P_pinv @ J2) @ J1W_pinv
    # what of the operator's coordinates the saturated joints left undone, in master axes; M is k times a
    # matrix with orthonormal rows (a selection of master axes, or the view's rotation), so M^+ = M^T / k^2
    M = np.asarray(operator_from_master, dtype=float)
    shortfall = (M.T / (gain * gain)) @ (a - J1 @ qdot)
    if not (np.all(np.isfinite(qdot)) and np.all(np.isfinite(X))):
        return None  # never a non-finite command: the paper's law, braked by the rate limiter
    return LimitYield(qdot, X @ M, tuple(saturated), tuple(sides), shortfall, float(gain))


def joint_blocks(names: tuple[str, ...], saturated: tuple[int, ...], sides: tuple[int, ...],
                 operator_map: np.ndarray, u_m: np.ndarray, shortfall: np.ndarray | None,
                 yielded: bool) -> tuple[JointBlock, ...]:
    """The :class:`JointBlock` of each joint at a limit (``saturated``, ``sides``: +1 upper, -1 lower).

    A master axis is blocked by a joint when its command falls short (``shortfall``, from the re-solved
    law) by at least BLOCK_SHARE of the axis' command; without a re-solve (``shortfall`` None: the
    law has no autonomous part to yield, eq 8) when its commanded motion pushes the joint toward the
    limit with at least BLOCK_SHARE of the whole push (``operator_map`` (n, 6) times ``u_m`` (6,)).
    """
    u_m = np.asarray(u_m, dtype=float)
    out = []
    for joint, side in zip(saturated, sides, strict=True):
        if shortfall is not None:
            short = np.abs(shortfall) >= BLOCK_SHARE * np.maximum(np.abs(u_m), 1e-9)
            directions = tuple(MASTER_AXES[i] for i in range(6) if short[i] and abs(u_m[i]) > 1e-9)
        else:
            push = side * operator_map[joint] * u_m  # (6,) each axis' push toward the limit [rad/s]
            total = float(np.clip(push, 0.0, None).sum())
            directions = tuple(MASTER_AXES[i] for i in range(6)
                               if total > 0.0 and push[i] >= BLOCK_SHARE * total)
        out.append(JointBlock(int(joint), names[joint], "upper" if side > 0 else "lower", directions,
                              bool(yielded)))
    return tuple(out)
