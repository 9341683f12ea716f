"""What a teleoperation session shows after a tick (the page's scene, status and plots; tests)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsc.control.joint_limit_yield import JointBlock
from hsc.teleop.mapping import HandlePose

__all__ = ["Snapshot"]


@dataclass(frozen=True)
class Snapshot:
    """State after a tick, for display and tests (arrays are copies; world frame, SI units).

    ``u_m`` is the twist given to the controller, ``f_m`` the saturated cue it returned,
    ``f_applied`` the mean wrench actually rendered on the device over the period (zero without
    "spring"). ``device`` is the handle's pose in W, ``setpoint`` the hand's. ``blocks`` are the
    controller's ``Command.blocks``: arm A's joints at a limit this tick and the commanded master
    axes each blocks (empty when the autonomy yields and the command goes on).
    """

    tick: int
    t: float  # [s] simulated
    wall: float  # [s] monotonic clock at the tick
    q_a: np.ndarray
    q_b: np.ndarray
    qdot_a: np.ndarray  # measured [rad/s]
    qdot_a_cmd: np.ndarray  # commanded [rad/s]
    qdot_b_cmd: np.ndarray
    T_world_tcp: np.ndarray
    T_world_cube: np.ndarray
    geom_xpos: np.ndarray  # (G, 3)
    geom_xmat: np.ndarray  # (G, 9)
    u_m: np.ndarray
    f_m: np.ndarray
    f_applied: np.ndarray
    device: HandlePose
    setpoint: HandlePose
    mode: str
    status: tuple[str, ...]
    locked_axes: np.ndarray
    H: float
    d_min: float
    feature: tuple[float, float, float, str]  # x, y [-], Z [m], status
    feature_desired: tuple[float, float]
    holder: str | None
    live: bool
    watchdog_trips: int
    condition: str
    gripper_closed: bool
    spring: bool
    ghost: bool
    ghost_phase: str | None
    message: str
    spheres_a: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # centres, radii, clearance
    spheres_b: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    blocks: tuple[JointBlock, ...] = ()

