"""The cell ``hsc layout init`` builds, as numbers both it and the arms' role check read (hsc.arm_roles):
the paper's objects and how far from them the bases stand. World frame, metres."""

from __future__ import annotations

import numpy as np

__all__ = ["B_ABOVE", "BELT_TOP", "CUBE", "MIN_SETBACK", "TARGET"]

BELT_TOP = 0.2  # [m] the paper's belt top
CUBE = np.array([-0.05, 0.0, 0.225])  # [m] the paper's cube centre
TARGET = np.array([0.12, 0.03, 0.26])  # [m] the paper's parallelepiped centre
MIN_SETBACK = 0.35  # [m] the bases from the belt's centre line, at least
B_ABOVE = 0.3  # [m] B's camera at home: this far above the target
