"""The camera-flange (hand-eye) transform: where the camera's optical frame sits on arm B.

A hand-eye calibration gives ``T_flange_camera`` (4, 4) [m]: the optical frame (z forward, x
right, y down) in the arm's flange frame. The camera's pose in the world at joint angles q is
``T_world_flange(q) T_flange_camera``; the perception sources use it to place a detected point in
the world (the position arm A's shared control needs, and B's memory of its target). Without a
calibration the URDF's own flange-to-camera chain is used (:func:`model_hand_eye`), which is what
the simulated camera is mounted on.
"""

from __future__ import annotations

import numpy as np

from hsc.arm import Arm
from hsc.errors import InvalidParameter
from hsc.validation import rigid_transform

__all__ = ["CameraMount", "model_hand_eye"]


def model_hand_eye(arm: Arm) -> np.ndarray:
    """T_flange_camera (4, 4) of the arm model (flange frame to tool frame, fixed in the URDF)."""
    if arm.flange_frame is None:
        raise InvalidParameter(f"arm {arm.name!r} has no flange frame: give T_flange_camera explicitly")
    q = arm.mid_configuration()
    T_world_flange = arm.frame_pose(q, arm.flange_frame)
    return np.linalg.inv(T_world_flange) @ arm.tool_pose(q)


class CameraMount:
    """``CameraMount(arm, T_flange_camera=None)``: the camera pose of ``arm`` at q,
    ``camera_pose(q) = T_world_flange(q) T_flange_camera`` (4, 4)."""

    def __init__(self, arm: Arm, T_flange_camera: object | None = None) -> None:
        self.arm = arm
        self.T_flange_camera = model_hand_eye(arm) if T_flange_camera is None \
            else rigid_transform(T_flange_camera, "T_flange_camera")
        if arm.flange_frame is None:
            raise InvalidParameter(f"arm {arm.name!r} has no flange frame")
        self._flange = arm.flange_frame

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        return self.arm.frame_pose(q, self._flange) @ self.T_flange_camera
