"""Arm B's perception: camera calibration (OpenCV's distortion model, ROS ``camera_info`` files,
the hand-eye transform), fiducial and colour-blob detectors that turn an image into B's point
feature, and a tracker that tells an occluded target from a lost one (docs/perception.md).

The detectors need OpenCV (the ``vision`` extra); it is imported when one is built.
"""

from hsc.perception.calibration import CameraCalibration, load_camera_info, pose_from_xyz_rpy
from hsc.perception.detectors import BlobDetector, Detection, DetectionStatus, TagDetector
from hsc.perception.tracker import FeatureTracker, Percept

__all__ = ["BlobDetector", "CameraCalibration", "Detection", "DetectionStatus", "FeatureTracker", "Percept",
           "TagDetector", "load_camera_info", "pose_from_xyz_rpy"]
