"""The optional parts of hsc and the extra that installs each (``pip install 'haptic-shared-control[EXTRA]'``).

The core (robot models, the cost H, the control laws, the master model, the device seams and the
closed loop) needs NumPy, SciPy, Pinocchio and Numba only. Each optional package checks its
extra when it is imported (:func:`require`), so a missing dependency gives one line naming the
extra instead of a ``ModuleNotFoundError`` from deep inside.
"""

from __future__ import annotations

from importlib.util import find_spec

from hsc.errors import HscError

DISTRIBUTION = "haptic-shared-control"

# extra -> the importable modules it brings (what `require` checks)
EXTRAS: dict[str, tuple[str, ...]] = {
    "sim": ("mujoco", "pyarrow", "matplotlib"),  # the plant, a trial's Parquet series and its plot
    "study": ("pandas", "statsmodels", "tqdm"),  # the study runner, its statistics and report (with [sim])
    "teleop": ("viser",),  # the browser teleoperation server (with [sim])
    "video": ("imageio", "imageio_ffmpeg"),  # MP4 of a trial
    "vision": ("cv2", "yaml"),  # B's camera: tag and blob detectors, camera_info files
    "mcap": ("rosbags",),  # MCAP logs with ROS 2 message types (hsc.mcap_log)
    "ros2": ("rclpy",),  # hsc run, hsc sim-robot, hsc sim-device
    "ray": ("ray",),  # a study on a Ray cluster
    "tune": ("optuna",),  # hsc tune: the parameter search (with [study])
}


class MissingExtra(HscError, ImportError):
    """An optional part was used without its extra installed; the message says what to install."""


def install_hint(extra: str) -> str:
    return f"pip install '{DISTRIBUTION}[{extra}]'"


def missing_modules(extra: str) -> list[str]:
    """The modules of ``extra`` that cannot be imported here."""
    return [name for name in EXTRAS[extra] if find_spec(name) is None]


def require(extra: str, what: str) -> None:
    """Raise :class:`MissingExtra` when a module of ``extra`` is missing; ``what`` names the part using it."""
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; known: {', '.join(EXTRAS)}")
    missing = missing_modules(extra)
    if missing:
        raise MissingExtra(f"{what} needs the [{extra}] extra (missing: {', '.join(missing)}): {install_hint(extra)}")
