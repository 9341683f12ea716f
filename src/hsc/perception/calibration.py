"""Camera calibration: intrinsics with lens distortion (OpenCV's model) and the ROS
``camera_info`` YAML format, plus the camera-flange (hand-eye) transform.

Pixels ``(u, v)`` [px] of the raw (distorted) image relate to normalised image coordinates
``(x, y)`` [-] of the ideal pinhole (``hsc.vision``) through OpenCV's model; with
``r^2 = x^2 + y^2``:

    plumb_bob (k1, k2, p1, p2, k3):
        radial = 1 + k1 r^2 + k2 r^4 + k3 r^6
    rational_polynomial (k1, k2, p1, p2, k3, k4, k5, k6):
        radial = (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
    x_d = x radial + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y radial + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fx x_d + cx,   v = fy y_d + cy

:meth:`CameraCalibration.distort` is that map; :meth:`CameraCalibration.undistort` inverts it by
fixed-point iteration (as OpenCV's ``undistortPoints`` does), which converges for the distortion
of ordinary lenses inside the image. The rectification and projection matrices of a
``camera_info`` (stereo rigs) are kept but not applied: hsc uses one monocular camera.

Pixel convention: OpenCV's and ROS's, pixel centres at integers, so the image spans
``[-0.5, width - 0.5]``. ``hsc.vision.CameraIntrinsics`` counts from the image's left edge
(``u = 0`` there, the centre of a 640 px image at 320), so its ``cx`` is this one's plus 0.5
(:meth:`CameraCalibration.from_intrinsics`, :attr:`CameraCalibration.intrinsics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hsc.errors import InvalidParameter
from hsc.file_input import read_text_input
from hsc.geometry import pose_matrix
from hsc.validation import finite_number
from hsc.vision import CameraIntrinsics

__all__ = ["DISTORTION_MODELS", "CameraCalibration", "load_camera_info", "pose_from_xyz_rpy"]

# number of coefficients each model takes (ROS may send plumb_bob with 5 and rational with 8)
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}
_UNDISTORT_ITERATIONS = 20


@dataclass(frozen=True)
class CameraCalibration:
    """One monocular camera: image size [px], pinhole ``K`` and distortion ``D`` (OpenCV order).

    ``distortion``: coefficients of ``distortion_model`` (``plumb_bob``: k1 k2 p1 p2 k3;
    ``rational_polynomial``: k1 k2 p1 p2 k3 k4 k5 k6); fewer are padded with zeros.
    ``frame_id``: the optical frame's name (z forward, x right, y down).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = "plumb_bob"
    distortion: tuple[float, ...] = ()
    camera_name: str = "camera"
    frame_id: str = "camera_optical"
    rectification: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    projection: tuple[float, ...] | None = None
    _D: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = "camera calibration"
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidParameter(f"{owner}: {name} must be an integer >= 1 [px], got {value!r}")
        for name in ("fx", "fy"):
            if finite_number(getattr(self, name), f"{owner}: {name}") <= 0.0:
                raise InvalidParameter(f"{owner}: {name} must be > 0 [px], got {getattr(self, name)!r}")
        for name, size in (("cx", self.width), ("cy", self.height)):
            if not -0.5 <= finite_number(getattr(self, name), f"{owner}: {name}") <= size - 0.5:
                raise InvalidParameter(f"{owner}: {name} must be in [-0.5, {size - 0.5}] [px], "
                                       f"got {getattr(self, name)!r}")
        if self.distortion_model not in DISTORTION_MODELS:
            raise InvalidParameter(f"{owner}: distortion model {self.distortion_model!r} is not supported "
                                   f"(supported: {', '.join(DISTORTION_MODELS)})")
        n = DISTORTION_MODELS[self.distortion_model]
        coefficients = [finite_number(c, f"{owner}: distortion[{i}]") for i, c in enumerate(self.distortion)]
        if len(coefficients) > n:
            if any(c != 0.0 for c in coefficients[n:]):
                raise InvalidParameter(f"{owner}: {self.distortion_model} takes {n} coefficients, got "
                                       f"{len(coefficients)} (non-zero beyond the {n}th)")
            coefficients = coefficients[:n]
        object.__setattr__(self, "distortion", tuple(coefficients + [0.0] * (n - len(coefficients))))
        object.__setattr__(self, "_D", np.array(self.distortion))
        if len(self.rectification) != 9:
            raise InvalidParameter(f"{owner}: rectification_matrix must have 9 entries")
        if self.projection is not None and len(self.projection) != 12:
            raise InvalidParameter(f"{owner}: projection_matrix must have 12 entries")

    # ------------------------------------------------------------------ constructors
    @staticmethod
    def from_intrinsics(intrinsics: CameraIntrinsics, *, frame_id: str = "camera_optical",
                        camera_name: str = "camera") -> CameraCalibration:
        """A distortion-free calibration of ``hsc.vision`` intrinsics (the simulated camera)."""
        return CameraCalibration(intrinsics.width, intrinsics.height, intrinsics.fx, intrinsics.fy,
                                 intrinsics.cx - 0.5, intrinsics.cy - 0.5, camera_name=camera_name, frame_id=frame_id)

    @staticmethod
    def from_dict(data: Any, source: str = "camera_info") -> CameraCalibration:
        """From the mapping of a ROS ``camera_info`` YAML file (camera_calibration_parsers' keys)."""
        if not isinstance(data, dict):
            raise InvalidParameter(f"{source}: expected a mapping with image_width, camera_matrix, ...")
        try:
            K = _matrix(data["camera_matrix"], 3, 3, source, "camera_matrix")
            model = str(data.get("distortion_model", "plumb_bob"))
            D = _matrix(data["distortion_coefficients"], 1, None, source, "distortion_coefficients") \
                if "distortion_coefficients" in data else []
            R = _matrix(data["rectification_matrix"], 3, 3, source, "rectification_matrix") \
                if "rectification_matrix" in data else [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
            P = _matrix(data["projection_matrix"], 3, 4, source, "projection_matrix") \
                if "projection_matrix" in data else None
            width, height = data["image_width"], data["image_height"]
        except KeyError as exc:
            raise InvalidParameter(f"{source}: missing key {exc.args[0]!r}") from None
        if K[1] != 0.0 or K[3] != 0.0 or K[6:] != [0.0, 0.0, 1.0]:
            raise InvalidParameter(f"{source}: camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)")
        try:
            return CameraCalibration(width, height, K[0], K[4], K[2], K[5], model, tuple(D),
                                     str(data.get("camera_name", "camera")),
                                     str(data.get("frame_id", "camera_optical")), tuple(R),
                                     None if P is None else tuple(P))
        except InvalidParameter as exc:
            raise InvalidParameter(f"{source}: {exc}") from None

    @staticmethod
    def from_camera_info(msg: Any) -> CameraCalibration:
        """From a ``sensor_msgs/CameraInfo`` message (its ``k``, ``d``, ``r``, ``p`` arrays)."""
        return CameraCalibration.from_dict({
            "image_width": int(msg.width), "image_height": int(msg.height),
            "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in msg.k]},
            "distortion_model": msg.distortion_model or "plumb_bob",
            "distortion_coefficients": {"rows": 1, "cols": len(msg.d), "data": [float(v) for v in msg.d]},
            "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in msg.r]},
            "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in msg.p]},
            "frame_id": msg.header.frame_id or "camera_optical",
        }, "CameraInfo message")

    # ------------------------------------------------------------------ forms
    def to_dict(self) -> dict[str, Any]:
        """The ``camera_info`` YAML mapping (camera_calibration_parsers' layout)."""
        P = self.projection or (self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0)
        return {"image_width": self.width, "image_height": self.height, "camera_name": self.camera_name,
                "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in self.K.ravel()]},
                "distortion_model": self.distortion_model,
                "distortion_coefficients": {"rows": 1, "cols": len(self.distortion), "data": list(self.distortion)},
                "rectification_matrix": {"rows": 3, "cols": 3, "data": list(self.rectification)},
                "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in P]}}

    def to_yaml(self) -> str:
        import yaml

        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def fill_camera_info(self, msg: Any) -> Any:
        """Write this calibration into a ``sensor_msgs/CameraInfo`` (header left to the caller)."""
        data = self.to_dict()
        msg.width, msg.height = self.width, self.height
        msg.distortion_model = self.distortion_model
        msg.d = [float(v) for v in self.distortion]
        msg.k = [float(v) for v in data["camera_matrix"]["data"]]
        msg.r = [float(v) for v in self.rectification]
        msg.p = [float(v) for v in data["projection_matrix"]["data"]]
        return msg

    @property
    def K(self) -> np.ndarray:
        """The camera matrix (3, 3) [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """The distortion coefficients in OpenCV's order (5,) or (8,)."""
        return self._D.copy()

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The pinhole part as ``hsc.vision`` intrinsics (for field-of-view checks of a feature)."""
        return CameraIntrinsics(self.fx, self.fy, min(self.cx + 0.5, self.width), min(self.cy + 0.5, self.height),
                                self.width, self.height)

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self._D != 0.0))

    # ------------------------------------------------------------------ the model
    def _radial_tangential(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        D = self._D
        k1, k2, p1, p2, k3 = D[:5]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        if D.size == 8:
            radial = radial / (1.0 + r2 * (D[5] + r2 * (D[6] + r2 * D[7])))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return xd, yd

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Normalised ideal coordinates (N, 2) [-] -> raw-image pixels (N, 2) [px]."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        xd, yd = self._radial_tangential(xy[:, 0], xy[:, 1])
        return np.column_stack([self.fx * xd + self.cx, self.fy * yd + self.cy])

    def undistort(self, uv: np.ndarray) -> np.ndarray:
        """Raw-image pixels (N, 2) [px] -> normalised ideal coordinates (N, 2) [-]."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        xd = (uv[:, 0] - self.cx) / self.fx
        yd = (uv[:, 1] - self.cy) / self.fy
        if not self.has_distortion:
            return np.column_stack([xd, yd])
        x, y = xd.copy(), yd.copy()
        D = self._D
        p1, p2 = D[2], D[3]
        for _ in range(_UNDISTORT_ITERATIONS):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (D[0] + r2 * (D[1] + r2 * D[4]))
            if D.size == 8:
                radial = radial / (1.0 + r2 * (D[5] + r2 * (D[6] + r2 * D[7])))
            dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x = (xd - dx) / radial
            y = (yd - dy) / radial
        return np.column_stack([x, y])

    def in_image(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Whether pixels (N, 2) lie in the image at least ``margin_px`` from its border (N,) bool."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        lo = margin_px - 0.5
        return ((uv[:, 0] >= lo) & (uv[:, 0] <= self.width - 0.5 - margin_px)
                & (uv[:, 1] >= lo) & (uv[:, 1] <= self.height - 0.5 - margin_px))

    def scaled(self, width: int, height: int) -> CameraCalibration:
        """The same camera read out at another resolution (binning): K scales, D is unchanged."""
        sx, sy = width / self.width, height / self.height  # pixel edges scale, so centres shift by 0.5
        return CameraCalibration(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                                 (self.cy + 0.5) * sy - 0.5,
                                 self.distortion_model, self.distortion, self.camera_name, self.frame_id)


def _matrix(entry: Any, rows: int, cols: int | None, source: str, key: str) -> list[float]:
    if isinstance(entry, dict):
        values = entry.get("data")
    else:
        values = entry
    if not isinstance(values, list | tuple):
        raise InvalidParameter(f"{source}: {key} must be a mapping with a 'data' list")
    if cols is not None and len(values) != rows * cols:
        raise InvalidParameter(f"{source}: {key} must have {rows * cols} entries, got {len(values)}")
    out = []
    for i, v in enumerate(values):
        out.append(finite_number(v, f"{source}: {key}[{i}]"))
    return out


def load_camera_info(path: str | Path) -> CameraCalibration:
    """Read a ROS ``camera_info`` YAML file (as written by the ROS camera calibrator)."""
    import yaml

    p = Path(path)
    text = read_text_input(p, "camera calibration", InvalidParameter)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InvalidParameter(f"{p}: not valid YAML: {str(exc).splitlines()[0]}") from None
    return CameraCalibration.from_dict(data, str(p))


def pose_from_xyz_rpy(xyz: Any, rpy: Any, what: str = "pose") -> np.ndarray:
    """(4, 4) transform from a translation [m] and roll-pitch-yaw [rad] (URDF convention,
    R = Rz(yaw) Ry(pitch) Rx(roll))."""
    values = []
    for name, vec in (("xyz", xyz), ("rpy", rpy)):
        if not isinstance(vec, list | tuple) or len(vec) != 3:
            raise InvalidParameter(f"{what}: {name} must be 3 numbers, got {vec!r}")
        values.append([finite_number(v, f"{what}: {name}") for v in vec])
    return pose_matrix(np.array(values[0]), np.array(values[1]))
