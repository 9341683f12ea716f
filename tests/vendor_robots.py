"""Third-party URDFs for the tests: UR5 and Panda from the example-robot-data package (a test
dependency, in the dev extra), located among the installed package data."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest


def robots_dir() -> Path | None:
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    return None


def vendor_urdf(name: str) -> Path:
    """``"ur5"`` or ``"panda"``: the URDF file, or skip with the reason when the package is absent."""
    root = robots_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed (pip install -e '.[dev]')")
    return {"ur5": root / "ur_description" / "urdf" / "ur5_robot.urdf",
            "panda": root / "panda_description" / "urdf" / "panda.urdf"}[name]


TOOLS = {"ur5": "tool0", "panda": "panda_hand_tcp"}
