"""Object positions of a fixed cell: read once from the scene layout, never stale."""

from __future__ import annotations

import math

import numpy as np

from hsc.devices.base import ObjectSample
from hsc.errors import LayoutError
from hsc.layout import SceneLayout

__all__ = ["LayoutObjects"]


class LayoutObjects:
    """``LayoutObjects(layout, object_a="cube", target_b="parallelepiped")``: the centres [m, W] of
    two layout objects. There is no grasp sensor: ``object_held`` is always False (the near
    phase then keeps aligning until the gripper is within ``hold_distance``, docs/control.md)."""

    def __init__(self, layout: SceneLayout, object_a: str = "cube", target_b: str = "parallelepiped") -> None:
        missing = [name for name in (object_a, target_b) if name not in layout.objects]
        if missing:
            raise LayoutError(f"the layout has no object {missing[0]!r} (objects: {', '.join(layout.objects)})")
        self._sample = ObjectSample(-math.inf, np.array(layout.objects[object_a].position, dtype=float),
                                    np.array(layout.objects[target_b].position, dtype=float),
                                    object_a_rotation=np.eye(3))  # layout boxes are axis-aligned

    def read(self) -> ObjectSample:
        return self._sample

    def sample_age(self, now: float) -> float:
        return 0.0  # a fixed cell does not go stale
