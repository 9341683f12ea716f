"""Detectors that turn one camera image into arm B's point feature (paper sec. II-C, eq 7).

Two detectors a lab would use on a real cell:

- :class:`TagDetector`: a fiducial (AprilTag 36h11 by default, any OpenCV ArUco/AprilTag
  dictionary) of known edge length stuck on the target. OpenCV finds its four corners with
  sub-pixel refinement; they are undistorted with the calibration and the tag's pose follows
  from ``solvePnP`` (IPPE for squares). The feature point is a fixed point of the tag's frame,
  ``point_in_tag`` [m] (the object's centre: the tag sits on a face, so the centre is behind it),
  expressed in the optical frame: ``(X, Y, Z)``, ``x = X / Z``, ``y = Y / Z``.
- :class:`BlobDetector`: a colour blob for the paper's plain parallelepiped. Pixels in an HSV
  box are segmented, the largest connected region kept; its centroid (undistorted) is the
  feature ``(x, y)`` and the depth comes from the target's known apparent area ``area`` [m^2]:
  ``Z = sqrt(fx fy area / pixels)``. A silhouette's centroid is not the projection of the
  object's centre (perspective, the faces in view), so this feature carries a bias the tag's
  does not; docs/perception.md gives its size in the study's scene.

Both return a :class:`Detection`: ``SEEN``, ``AT_BORDER`` (found, but touching the image border,
so part of it may be cut off) or ``LOST``; :class:`hsc.perception.tracker.FeatureTracker` turns a
loss inside the image into ``OCCLUDED``. Images are (H, W, 3) uint8 RGB or (H, W) uint8 grey, row 0
at the top, pixel (u, v) = (column, row) with pixel centres at integers (OpenCV's convention).
OpenCV (the ``vision`` extra) is imported when a detector is built.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hsc.errors import DeviceUnavailable, InvalidParameter
from hsc.perception.calibration import CameraCalibration
from hsc.validation import finite_vector, positive_number
from hsc.vision import MIN_DEPTH, Feature

__all__ = ["BlobDetector", "Detection", "DetectionStatus", "Detector", "TagDetector", "import_cv2"]

DEFAULT_BORDER_MARGIN = 8.0  # [px] a detection closer than this to the image border is AT_BORDER (OpenCV drops
# tags whose corners come within 3 px of it, so a tag about to be lost is first reported AT_BORDER)


def import_cv2() -> Any:
    """OpenCV with its contrib ArUco module, or a one-line error naming what to install."""
    from hsc.extras import install_hint, require

    require("vision", "the perception detectors")
    import cv2

    if not hasattr(cv2, "aruco"):
        raise DeviceUnavailable(f"this OpenCV has no aruco module (opencv-contrib-python-headless): "
                                f"{install_hint('vision')}")
    return cv2


class DetectionStatus(enum.Enum):
    """What the camera made of the target in one image."""

    SEEN = "seen"  # found, clear of the image border
    AT_BORDER = "at_border"  # found, touching the border (may be cut off)
    OCCLUDED = "occluded"  # not (fully) found although it was well inside the image before
    LOST = "lost"  # not found (never seen, or it left through the border)

    @property
    def found(self) -> bool:
        """Whether the detection carries a measurement (x, y, Z)."""
        return self in (DetectionStatus.SEEN, DetectionStatus.AT_BORDER)


@dataclass(frozen=True)
class Detection:
    """One image's result. Optical frame (z forward, x right, y down), metres, pixels.

    ``x, y`` [-] normalised undistorted coordinates of the feature point, ``Z`` [m] its depth,
    ``p_camera`` (3,) [m] the point, ``pixel`` (2,) [px] where it is in the raw image, ``pixels``
    the blob's size [px] or the tag's area [px^2], ``corners`` (4, 2) [px] a tag's raw corners.
    All None / 0 when not found.
    """

    status: DetectionStatus
    x: float | None = None
    y: float | None = None
    Z: float | None = None
    p_camera: np.ndarray | None = None
    pixel: np.ndarray | None = None
    pixels: float = 0.0
    corners: np.ndarray | None = None

    def feature(self, calibration: CameraCalibration | None = None) -> Feature | None:
        """The eq-7 feature of a found detection (None otherwise)."""
        if not self.status.found or self.x is None or self.y is None or self.Z is None:
            return None
        return Feature.from_measurement(self.x, self.y, self.Z,
                                        None if calibration is None else calibration.intrinsics)

    def with_status(self, status: DetectionStatus) -> Detection:
        """The same measurement (or none) under another status."""
        return Detection(status, self.x, self.y, self.Z, self.p_camera, self.pixel, self.pixels, self.corners)


LOST = Detection(DetectionStatus.LOST)


class Detector(Protocol):
    """``detect(image, calibration) -> Detection`` for one target."""

    def detect(self, image: np.ndarray, calibration: CameraCalibration) -> Detection: ...


def _check_image(image: np.ndarray, calibration: CameraCalibration) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise InvalidParameter(f"image must be (H, W, 3) RGB or (H, W) grey uint8, got {img.dtype} {img.shape}")
    if img.shape[:2] != (calibration.height, calibration.width):
        raise InvalidParameter(f"image is {img.shape[1]}x{img.shape[0]} px but the calibration is "
                               f"{calibration.width}x{calibration.height} px")
    return img


def _finite_point(p: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(p))) and float(p[2]) >= MIN_DEPTH


# OpenCV's predefined dictionaries by the names used in configuration files
_DICTIONARIES = {"apriltag_36h11": "DICT_APRILTAG_36h11", "apriltag_25h9": "DICT_APRILTAG_25h9",
                 "apriltag_16h5": "DICT_APRILTAG_16h5", "aruco_4x4_50": "DICT_4X4_50", "aruco_5x5_100": "DICT_5X5_100",
                 "aruco_6x6_250": "DICT_6X6_250", "aruco_original": "DICT_ARUCO_ORIGINAL"}


class TagDetector:
    """``TagDetector(tag_id, size, point_in_tag=(0, 0, 0), family="apriltag_36h11",
    border_margin=8.0)``: one fiducial of edge ``size`` [m] (the black square).

    ``point_in_tag`` (3,) [m]: the feature point in OpenCV's marker frame (x right, y up on the
    printed tag, z out of it); e.g. ``(0, 0, -h/2)`` for the centre of a box of height h tagged
    on its top face.
    """

    def __init__(self, tag_id: int, size: float, point_in_tag: Any = (0.0, 0.0, 0.0), *,
                 family: str = "apriltag_36h11", border_margin: float = DEFAULT_BORDER_MARGIN) -> None:
        if isinstance(tag_id, bool) or not isinstance(tag_id, int) or tag_id < 0:
            raise InvalidParameter(f"tag_id must be an integer >= 0, got {tag_id!r}")
        positive_number(size, "tag size", unit="m")
        if family not in _DICTIONARIES:
            raise InvalidParameter(f"unknown tag family {family!r}; known: {', '.join(_DICTIONARIES)}")
        point = finite_vector(point_in_tag, 3, "point_in_tag [m]", InvalidParameter)
        if not (isinstance(border_margin, int | float) and math.isfinite(border_margin) and border_margin >= 0):
            raise InvalidParameter(f"border_margin must be a number >= 0 [px], got {border_margin!r}")
        cv2 = import_cv2()
        self._cv2 = cv2
        self.tag_id, self.size, self.family = tag_id, float(size), family
        self.point_in_tag = point
        self.border_margin = float(border_margin)
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, _DICTIONARIES[family]))
        if tag_id >= dictionary.bytesList.shape[0]:
            raise InvalidParameter(f"{family} has ids 0..{dictionary.bytesList.shape[0] - 1}, got {tag_id}")
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(dictionary, parameters)
        h = 0.5 * self.size  # OpenCV's corner order: top-left, top-right, bottom-right, bottom-left
        self._object_points = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])

    def detect(self, image: np.ndarray, calibration: CameraCalibration) -> Detection:
        cv2 = self._cv2
        img = _check_image(image, calibration)
        grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
        corners, ids, _ = self._detector.detectMarkers(grey)
        if ids is None:
            return LOST
        match = [k for k, i in enumerate(ids.ravel()) if int(i) == self.tag_id]
        if not match:
            return LOST
        uv = np.asarray(corners[match[0]], dtype=float).reshape(4, 2)
        xy = calibration.undistort(uv)  # ideal normalised corners: solve with K = I, no distortion
        ok, rvec, tvec = cv2.solvePnP(self._object_points, xy.reshape(4, 1, 2), np.eye(3), None,
                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return LOST
        R, _ = cv2.Rodrigues(rvec)
        p = R @ self.point_in_tag + tvec.ravel()
        if not _finite_point(p):
            return LOST
        x, y, Z = float(p[0] / p[2]), float(p[1] / p[2]), float(p[2])
        status = DetectionStatus.SEEN if bool(np.all(calibration.in_image(uv, self.border_margin))) \
            else DetectionStatus.AT_BORDER
        d1, d2 = uv[2] - uv[0], uv[3] - uv[1]
        area = 0.5 * abs(float(d1[0] * d2[1] - d1[1] * d2[0]))  # quadrilateral from its diagonals
        return Detection(status, x, y, Z, p, calibration.distort(np.array([[x, y]]))[0], area, uv)


class BlobDetector:
    """``BlobDetector(area, hsv_low=(45, 120, 40), hsv_high=(85, 255, 255), min_pixels=30,
    border_margin=8.0)``: the largest region whose HSV colour (OpenCV ranges: H 0-179, S and V
    0-255) lies in [hsv_low, hsv_high]; ``area`` [m^2] is the target's apparent area seen from the
    camera (the depth estimate, module docstring). The defaults select the simulated
    parallelepiped's green."""

    def __init__(self, area: float, hsv_low: Any = (45, 120, 40), hsv_high: Any = (85, 255, 255), *,
                 min_pixels: int = 30, border_margin: float = DEFAULT_BORDER_MARGIN) -> None:
        positive_number(area, "blob area", unit="m^2")
        low, high = np.asarray(hsv_low, dtype=float), np.asarray(hsv_high, dtype=float)
        limits = np.array([179.0, 255.0, 255.0])
        if (low.shape != (3,) or high.shape != (3,) or np.any(low < 0) or np.any(high > limits)
                or np.any(low > high)):
            raise InvalidParameter(f"hsv_low/hsv_high must be 3 numbers with 0 <= low <= high <= (179, 255, 255), "
                                   f"got {hsv_low!r}, {hsv_high!r}")
        if isinstance(min_pixels, bool) or not isinstance(min_pixels, int) or min_pixels < 1:
            raise InvalidParameter(f"min_pixels must be an integer >= 1, got {min_pixels!r}")
        if not (isinstance(border_margin, int | float) and math.isfinite(border_margin) and border_margin >= 0):
            raise InvalidParameter(f"border_margin must be a number >= 0 [px], got {border_margin!r}")
        self._cv2 = import_cv2()
        self.area = float(area)
        self.hsv_low, self.hsv_high = low.astype(np.uint8), high.astype(np.uint8)
        self.min_pixels = min_pixels
        self.border_margin = float(border_margin)

    def mask(self, image: np.ndarray) -> np.ndarray:
        """(H, W) uint8, 255 where the colour matches."""
        cv2 = self._cv2
        img = np.asarray(image)
        if img.ndim != 3:
            raise InvalidParameter("the blob detector needs a colour (H, W, 3) RGB image")
        return cv2.inRange(cv2.cvtColor(img, cv2.COLOR_RGB2HSV), self.hsv_low, self.hsv_high)

    def detect(self, image: np.ndarray, calibration: CameraCalibration) -> Detection:
        cv2 = self._cv2
        img = _check_image(image, calibration)
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(self.mask(img), connectivity=8)
        if count < 2:
            return LOST
        k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        pixels = float(stats[k, cv2.CC_STAT_AREA])
        if pixels < self.min_pixels:
            return LOST
        uv = np.asarray(centroids[k], dtype=float)
        x, y = calibration.undistort(uv)[0]
        Z = math.sqrt(calibration.fx * calibration.fy * self.area / pixels)
        left, top = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_TOP]
        right = left + stats[k, cv2.CC_STAT_WIDTH] - 1
        bottom = top + stats[k, cv2.CC_STAT_HEIGHT] - 1
        m = self.border_margin
        inside = left >= m and top >= m and right <= calibration.width - 1 - m and bottom <= calibration.height - 1 - m
        status = DetectionStatus.SEEN if inside else DetectionStatus.AT_BORDER
        p = np.array([x * Z, y * Z, Z])
        return Detection(status, float(x), float(y), Z, p, uv, pixels)
