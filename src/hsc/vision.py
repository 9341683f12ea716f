"""Pinhole camera, point projection and the point-feature interaction matrix (paper sec. II-C).

Manipulator B keeps an object point in view by regulating its image feature ``s = (x, y)``
with the projected-gradient law of eq 7, where ``s_dot = L_s J_B q_dot_B``. This module gives
``s`` (from a world point and the camera pose, "ideal vision", or from a real camera's
measurement) and ``L_s``.

Frames and units:

- ``T_world_camera`` (4, 4): pose of the camera's optical frame in the world frame [m].
- Optical frame: z forward along the optical axis, x right, y down (image convention).
- Normalised image coordinates ``x = X / Z``, ``y = Y / Z`` [-] of a camera-frame point
  ``(X, Y, Z)`` [m]; pixels ``u = cx + fx x``, ``v = cy + fy y`` [px], the image spanning
  ``[0, width] x [0, height]`` in continuous pixel coordinates.
- Camera twist ``v = [vx vy vz wx wy wz]`` [m/s, rad/s] in the camera frame, translation first.

Nothing here raises or returns NaN for a point behind or at the camera: projections carry a
:class:`FeatureStatus` instead, and only :func:`point_interaction_matrix` (which has no value
there) raises.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import numpy as np

from hsc import _vision_kernels
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.validation import finite_number, finite_vector, require_positive, rigid_transform

MIN_DEPTH = 1.0e-6  # [m] smallest |Z| with a defined projection / interaction matrix


class FeatureStatus(enum.Enum):
    """Why a projected feature can or cannot be used (``OK`` and ``OUT_OF_VIEW`` have a valid Z)."""

    OK = "ok"
    BEHIND_CAMERA = "behind_camera"
    TOO_CLOSE = "too_close"
    OUT_OF_VIEW = "out_of_view"
    NOT_DETECTED = "not_detected"  # a camera's detector has no measurement (hsc.perception)

    @property
    def message(self) -> str:
        return _STATUS_MESSAGES[self]

    @property
    def has_depth(self) -> bool:
        """True when Z >= MIN_DEPTH, i.e. x, y and the interaction matrix are defined."""
        return self in (FeatureStatus.OK, FeatureStatus.OUT_OF_VIEW)


_STATUS_MESSAGES = {
    FeatureStatus.OK: "point projects inside the image",
    FeatureStatus.BEHIND_CAMERA: "point is behind the camera (Z <= 0)",
    FeatureStatus.TOO_CLOSE: f"point is too close to the camera centre (Z < {MIN_DEPTH} m)",
    FeatureStatus.OUT_OF_VIEW: "point is in front of the camera but outside the image",
    FeatureStatus.NOT_DETECTED: "the camera has not detected the target",
}


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics without distortion. Default: 640x480, 60 deg horizontal field of view."""

    fx: float = 320.0 / math.tan(math.radians(30.0))  # [px] (554.26: 60 deg horizontal FOV)
    fy: float = 320.0 / math.tan(math.radians(30.0))  # [px] square pixels
    cx: float = 320.0  # [px]
    cy: float = 240.0  # [px]
    width: int = 640  # [px]
    height: int = 480  # [px]

    def __post_init__(self) -> None:
        owner = "CameraIntrinsics"
        require_positive(owner, "fx", self.fx)
        require_positive(owner, "fy", self.fy)
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidParameter(f"{owner}.{name} must be an integer >= 1, got {value!r}")
        for name, size in (("cx", self.width), ("cy", self.height)):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and 0 <= value <= size):
                raise InvalidParameter(f"{owner}.{name} must be in [0, {size}], got {value!r}")

    @staticmethod
    def from_fov(width: int, height: int, hfov_rad: float) -> CameraIntrinsics:
        """Square-pixel camera with the principal point at the image centre."""
        if not (isinstance(hfov_rad, int | float) and 0.0 < hfov_rad < math.pi):
            raise InvalidParameter(f"hfov_rad must be in (0, pi) [rad], got {hfov_rad!r}")
        if isinstance(width, bool) or not isinstance(width, int) or width < 1:
            raise InvalidParameter(f"CameraIntrinsics.width must be an integer >= 1, got {width!r}")
        f = 0.5 * width / math.tan(0.5 * hfov_rad)
        return CameraIntrinsics(f, f, 0.5 * width, 0.5 * height, width, height)

    @property
    def hfov_rad(self) -> float:
        """Horizontal field of view [rad] (for a centred principal point)."""
        return 2.0 * math.atan(0.5 * self.width / self.fx)

    def pixel_to_normalised(self, u: float, v: float) -> tuple[float, float]:
        """Pixel ``(u, v)`` [px] -> normalised image coordinates ``(x, y)`` [-]."""
        return (u - self.cx) / self.fx, (v - self.cy) / self.fy

    def normalised_to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """Normalised image coordinates ``(x, y)`` [-] -> pixel ``(u, v)`` [px]."""
        return self.cx + self.fx * x, self.cy + self.fy * y


class ProjectedPoint(NamedTuple):
    """Normalised coordinates ``x, y`` [-] and depth ``Z`` [m] in the optical frame.

    When ``status`` has no depth (BEHIND_CAMERA, TOO_CLOSE) ``x = y = 0`` are placeholders;
    ``Z`` is always the true (finite) optical-axis coordinate.
    """

    x: float
    y: float
    Z: float
    status: FeatureStatus


# image and camera coordinates are state: refused as InvalidConfiguration
_coordinate = partial(finite_number, error=InvalidConfiguration)


def world_to_camera(T_world_camera: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    """A world point (3,) [m] expressed in the camera's optical frame (3,) [m]."""
    T = rigid_transform(T_world_camera, "T_world_camera")
    p = finite_vector(p_world, 3, "p_world")
    R_world_camera, t_world_camera = T[:3, :3], T[:3, 3]
    return R_world_camera.T @ (p - t_world_camera)


def in_field_of_view(x: float, y: float, intrinsics: CameraIntrinsics,
                     margin_px: float = 0.0) -> bool:
    """Whether normalised ``(x, y)`` falls in the image, at least ``margin_px`` from its border."""
    if not (isinstance(margin_px, int | float) and math.isfinite(margin_px) and margin_px >= 0
            and 2 * margin_px < min(intrinsics.width, intrinsics.height)):
        raise InvalidParameter("margin_px must be in [0, min(width, height) / 2) [px], "
                               f"got {margin_px!r}")
    return _in_view(_coordinate(x, "x"), _coordinate(y, "y"), intrinsics, margin_px)


def _in_view(x: float, y: float, intrinsics: CameraIntrinsics, margin_px: float) -> bool:
    u, v = intrinsics.normalised_to_pixel(x, y)
    return (margin_px <= u <= intrinsics.width - margin_px
            and margin_px <= v <= intrinsics.height - margin_px)


def _status_of_depth(Z: float) -> FeatureStatus:
    if Z <= 0.0:
        return FeatureStatus.BEHIND_CAMERA
    if Z < MIN_DEPTH:
        return FeatureStatus.TOO_CLOSE
    return FeatureStatus.OK


def project_camera_point(p_camera: np.ndarray,
                         intrinsics: CameraIntrinsics | None = None) -> ProjectedPoint:
    """Project a point given in the optical frame (3,) [m]; see :func:`project_point`."""
    X, Y, Z = finite_vector(p_camera, 3, "p_camera").tolist()
    return project_optical_xyz(X, Y, Z, intrinsics)


def project_optical_xyz(X: float, Y: float, Z: float, intrinsics: CameraIntrinsics | None) -> ProjectedPoint:
    """:func:`project_camera_point` of the optical-frame coordinates X, Y, Z [m], which the caller
    has checked to be finite (the controller's per-tick path, without a second check)."""
    status = _status_of_depth(Z)
    if not status.has_depth:
        return ProjectedPoint(0.0, 0.0, Z, status)
    x, y = X / Z, Y / Z
    if not (math.isfinite(x) and math.isfinite(y)):  # huge lateral offset at tiny depth
        return ProjectedPoint(0.0, 0.0, Z, FeatureStatus.TOO_CLOSE)
    if intrinsics is not None and not _in_view(x, y, intrinsics, 0.0):
        status = FeatureStatus.OUT_OF_VIEW
    return ProjectedPoint(x, y, Z, status)


def project_point(T_world_camera: np.ndarray, p_world: np.ndarray,
                  intrinsics: CameraIntrinsics | None = None) -> ProjectedPoint:
    """Normalised image coordinates and depth of a world point seen by a camera.

    Args:
        T_world_camera: (4, 4) pose of the optical frame in the world [m].
        p_world: (3,) point in the world frame [m].
        intrinsics: when given, an in-front point outside the image gets ``OUT_OF_VIEW``.

    Returns:
        ``ProjectedPoint(x, y, Z, status)``; never NaN (placeholders 0, 0 when Z < 1e-6).
    """
    return project_camera_point(world_to_camera(T_world_camera, p_world), intrinsics)


def back_project(x: float, y: float, Z: float) -> np.ndarray:
    """The optical-frame point (3,) [m] with normalised coordinates ``(x, y)`` at depth Z [m]."""
    x, y, Z = _coordinate(x, "x"), _coordinate(y, "y"), _coordinate(Z, "Z")
    return np.array([x * Z, y * Z, Z])


def point_interaction_matrix(x: float, y: float, Z: float) -> np.ndarray:
    """Interaction matrix L_s (2, 6) of a point feature: ``s_dot = L_s v`` (used in eq 7).

    ``v = [vx vy vz wx wy wz]`` is the camera twist in the camera frame, translation first.

    Raises:
        InvalidConfiguration: non-finite input, ``Z <= 0`` or ``|Z| < 1e-6`` [m].
    """
    x, y, Z = _coordinate(x, "x"), _coordinate(y, "y"), _coordinate(Z, "Z")
    if Z <= 0.0 or abs(Z) < MIN_DEPTH:
        raise InvalidConfiguration(f"interaction matrix needs depth Z >= {MIN_DEPTH} m, got {Z!r}")
    # [[-1/Z, 0, x/Z, x y, -(1 + x^2), y], [0, -1/Z, y/Z, 1 + y^2, -x y, -x]]; compiled, as the
    # controller's eq 7 kernel uses the same function
    return _vision_kernels.point_interaction(x, y, Z)


@dataclass(frozen=True)
class Feature:
    """The image feature ``s = (x, y)`` [-] of eq 7 with its depth Z [m] and status.

    Build it from geometry (:func:`feature_from_point`, ideal vision) or from a real camera's
    measurement (:meth:`from_measurement`).
    """

    x: float  # [-] normalised image coordinate (right)
    y: float  # [-] normalised image coordinate (down)
    Z: float  # [m] depth along the optical axis
    status: FeatureStatus = FeatureStatus.OK

    @staticmethod
    def from_measurement(x: float, y: float, Z: float,
                         intrinsics: CameraIntrinsics | None = None) -> Feature:
        """A measured feature; raises InvalidConfiguration for non-finite input or Z < 1e-6 m."""
        x, y, Z = _coordinate(x, "x"), _coordinate(y, "y"), _coordinate(Z, "Z")
        if Z < MIN_DEPTH:
            raise InvalidConfiguration(f"measured depth Z must be >= {MIN_DEPTH} m, got {Z!r}")
        status = FeatureStatus.OK
        if intrinsics is not None and not in_field_of_view(x, y, intrinsics):
            status = FeatureStatus.OUT_OF_VIEW
        return Feature(x, y, Z, status)

    @staticmethod
    def from_pixel(u: float, v: float, Z: float, intrinsics: CameraIntrinsics) -> Feature:
        """A measured feature from pixel coordinates [px] and a depth [m]."""
        x, y = intrinsics.pixel_to_normalised(_coordinate(u, "u"), _coordinate(v, "v"))
        return Feature.from_measurement(x, y, Z, intrinsics)

    @property
    def s(self) -> np.ndarray:
        """The feature vector (2,) [-]."""
        return np.array([self.x, self.y])

    @property
    def usable(self) -> bool:
        """Whether x, y and L_s are defined (the point is in front of the camera)."""
        return self.status.has_depth

    def interaction_matrix(self) -> np.ndarray:
        """L_s (2, 6); raises InvalidConfiguration when the feature has no valid depth."""
        if not self.usable:
            raise InvalidConfiguration(f"no interaction matrix: {self.status.message}")
        return point_interaction_matrix(self.x, self.y, self.Z)


def feature_from_point(T_world_camera: np.ndarray, p_world: np.ndarray,
                       intrinsics: CameraIntrinsics) -> Feature:
    """Ideal-vision feature of a world point (3,) [m] seen from ``T_world_camera`` (4, 4)."""
    projected = project_point(T_world_camera, p_world, intrinsics)
    return Feature(projected.x, projected.y, projected.Z, projected.status)
