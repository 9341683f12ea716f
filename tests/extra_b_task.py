"""A B task written as a user would: keep arm B's camera at a height (one new file, passed in
with ``SharedController(..., b_tasks=[VisualServoTask(), CameraHeightTask(0.9)])``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsc.arm import ArmKinematics
from hsc.params import ControlParams
from hsc.vision import Feature


@dataclass(frozen=True)
class CameraHeightTask:
    """The camera's world z to ``height`` [m]: J is the z row of J_B (world axes), e = height - z."""

    height: float
    name: str = "camera_height"

    def jacobian_and_error(self, feature: Feature, kin_b: ArmKinematics,
                           params: ControlParams) -> tuple[np.ndarray, np.ndarray] | None:
        del feature, params
        return kin_b.J_tool[2:3, :].copy(), np.array([self.height - kin_b.T_world_tool[2, 3]])
