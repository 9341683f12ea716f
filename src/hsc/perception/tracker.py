"""From one detection per image to a tracked target: occlusion, loss and the last known position.

:class:`FeatureTracker` runs a detector on each image and decides the status a single image
cannot tell:

- a target that was ``SEEN`` (clear of the border) in the previous accepted image and is not
  found now disappeared inside the image: ``OCCLUDED`` (something came in front of it, e.g. arm
  A); one that was ``AT_BORDER`` and is not found left the view: ``LOST``;
- a blob that shrank to less than ``occlusion_fraction`` of its previous size from one image to
  the next is partly hidden: ``OCCLUDED`` too, and its (biased) centroid is not used;
- the reference for both is the last accepted detection, so a target that stays hidden keeps
  its status until it is found again.

A target that leaves the view while hidden, or moves out between two images while clear of the
border, is reported as occluded: the tracker has nothing else to go on.

It also keeps the target's last measured position in the world, ``p_world`` [m] = the camera
pose at capture times the measured camera-frame point: the object sources hand it to the
controller while the target is not seen, so arm B keeps looking where the target was (eq 7 on
the re-projected point; the target is assumed still: a moving belt carries it away from there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hsc.errors import InvalidParameter
from hsc.perception.calibration import CameraCalibration
from hsc.perception.detectors import Detection, DetectionStatus, Detector

__all__ = ["FeatureTracker", "Percept"]


@dataclass(frozen=True)
class Percept:
    """One image's outcome: the detection with its tracked status, when the image was taken
    (``stamp`` [s], loop clock) and the target's last known world position (3,) [m] (None before
    the first detection)."""

    stamp: float
    detection: Detection
    p_world: np.ndarray | None

    @property
    def status(self) -> DetectionStatus:
        return self.detection.status


class FeatureTracker:
    """``FeatureTracker(detector, calibration, occlusion_fraction=0.5)``."""

    def __init__(self, detector: Detector, calibration: CameraCalibration, occlusion_fraction: float = 0.5) -> None:
        if not (isinstance(occlusion_fraction, int | float) and math.isfinite(occlusion_fraction)
                and 0.0 <= occlusion_fraction < 1.0):
            raise InvalidParameter(f"occlusion_fraction must be in [0, 1), got {occlusion_fraction!r}")
        self.detector, self.calibration = detector, calibration
        self.occlusion_fraction = float(occlusion_fraction)
        self.last: Detection | None = None  # last accepted (found) detection
        self.p_world: np.ndarray | None = None

    def reset(self) -> None:
        self.last = None
        self.p_world = None

    def update(self, image: np.ndarray, stamp: float, T_world_camera: np.ndarray | None = None) -> Percept:
        """Detect in ``image`` (taken at ``stamp`` from ``T_world_camera`` (4, 4), the camera pose
        the robot's kinematics give for that moment; None: no world position is kept)."""
        detection = self.detector.detect(image, self.calibration)
        last = self.last
        if detection.status.found:
            if last is not None and detection.pixels < self.occlusion_fraction * last.pixels:
                detection = detection.with_status(DetectionStatus.OCCLUDED)
            else:
                self.last = detection
                if T_world_camera is not None and detection.p_camera is not None:
                    T = np.asarray(T_world_camera, dtype=float)
                    self.p_world = T[:3, :3] @ detection.p_camera + T[:3, 3]
        elif last is not None and last.status is DetectionStatus.SEEN:
            detection = detection.with_status(DetectionStatus.OCCLUDED)
        return Percept(float(stamp), detection, None if self.p_world is None else self.p_world.copy())
