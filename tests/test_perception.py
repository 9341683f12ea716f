"""Perception: OpenCV's distortion model, camera_info files, the tag and blob detectors on
synthetic images, the tracker's occlusion logic and the simulated tags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from hsc.errors import InvalidParameter  # noqa: E402
from hsc.perception.calibration import CameraCalibration, load_camera_info, pose_from_xyz_rpy  # noqa: E402
from hsc.perception.detectors import BlobDetector, Detection, DetectionStatus, TagDetector  # noqa: E402
from hsc.perception.tracker import FeatureTracker  # noqa: E402
from hsc.sim.markers import TAG36H11_CODES, tag_cells  # noqa: E402
from hsc.vision import CameraIntrinsics, project_point  # noqa: E402

PLUMB = CameraCalibration(640, 480, 520.0, 515.0, 322.5, 236.0, "plumb_bob", (-0.28, 0.09, 0.0012, -0.0008, -0.012))
RATIONAL = CameraCalibration(640, 480, 500.0, 502.0, 318.0, 241.0, "rational_polynomial",
                             (0.4, -0.1, 0.001, 0.0005, 0.01, 0.7, -0.05, 0.02))

CAMERA_INFO_YAML = """\
image_width: 640
image_height: 480
camera_name: arm_b_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [520.0, 0.0, 322.5, 0.0, 515.0, 236.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.28, 0.09, 0.0012, -0.0008, -0.012]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [520.0, 0.0, 322.5, 0.0, 0.0, 515.0, 236.0, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def grid_points(n: int = 9, half: float = 0.55) -> np.ndarray:
    g = np.linspace(-half, half, n)
    return np.array([[x, y] for x in g for y in g])


# ----------------------------------------------------------------------------- calibration
@pytest.mark.parametrize("calibration", [PLUMB, RATIONAL], ids=["plumb_bob", "rational_polynomial"])
def test_distortion_is_opencvs_model(calibration: CameraCalibration) -> None:
    xy = grid_points()
    points = np.column_stack([xy, np.ones(len(xy))])
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), calibration.K, calibration.D)
    np.testing.assert_allclose(calibration.distort(xy), expected.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("calibration", [PLUMB, RATIONAL], ids=["plumb_bob", "rational_polynomial"])
def test_undistort_inverts_distort(calibration: CameraCalibration) -> None:
    xy = grid_points(half=0.5)
    np.testing.assert_allclose(calibration.undistort(calibration.distort(xy)), xy, atol=1e-7)
    uv = calibration.distort(xy)
    ref = cv2.undistortPointsIter(uv.reshape(-1, 1, 2), calibration.K, calibration.D, None, None,
                                  (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)).reshape(-1, 2)
    np.testing.assert_allclose(calibration.undistort(uv), ref, atol=1e-6)


def test_camera_info_yaml_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "camera.yaml"
    path.write_text(CAMERA_INFO_YAML)
    calibration = load_camera_info(path)
    assert (calibration.width, calibration.height, calibration.fx, calibration.fy, calibration.cx, calibration.cy) \
        == (640, 480, 520.0, 515.0, 322.5, 236.0)
    assert calibration.distortion_model == "plumb_bob"
    assert calibration.camera_name == "arm_b_camera"
    np.testing.assert_array_equal(calibration.D, PLUMB.D)
    again = tmp_path / "again.yaml"
    again.write_text(calibration.to_yaml())
    assert load_camera_info(again) == calibration


@pytest.mark.parametrize("text, message", [
    ("image_width: 640\n", "missing key"),
    (CAMERA_INFO_YAML.replace("distortion_model: plumb_bob", "distortion_model: fisheye_x"), "not supported"),
    (CAMERA_INFO_YAML.replace("cols: 3\n  data: [520.0, 0.0, 322.5, 0.0,", "cols: 3\n  data: [520.0, 322.5, 0.0,"),
     "9 entries"),
    (CAMERA_INFO_YAML.replace("520.0, 0.0, 322.5", "-520.0, 0.0, 322.5", 1), "fx must be > 0"),
    (CAMERA_INFO_YAML.replace("-0.28", ".nan"), "finite"),
    ("camera_matrix: [1, 2\n", "not valid YAML"),
])
def test_bad_camera_info_is_one_clear_error(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InvalidParameter, match=message) as info:
        load_camera_info(path)
    assert "\n" not in str(info.value)


def test_missing_calibration_file() -> None:
    with pytest.raises(InvalidParameter, match="cannot read camera calibration"):
        load_camera_info("/nonexistent/camera.yaml")


def test_pixel_convention_against_hsc_vision() -> None:
    """hsc.vision counts pixels from the image edge, OpenCV from the first pixel's centre."""
    intrinsics = CameraIntrinsics()
    calibration = CameraCalibration.from_intrinsics(intrinsics)
    assert calibration.cx == pytest.approx(319.5)
    assert calibration.intrinsics == intrinsics
    p = project_point(np.eye(4), np.array([0.03, -0.02, 0.4]), intrinsics)
    u_edge, v_edge = intrinsics.normalised_to_pixel(p.x, p.y)
    np.testing.assert_allclose(calibration.distort([[p.x, p.y]])[0], [u_edge - 0.5, v_edge - 0.5])
    half = calibration.scaled(320, 240)
    assert (half.fx, half.cx, half.cy) == pytest.approx((intrinsics.fx / 2, 159.5, 119.5))


# ----------------------------------------------------------------------------- synthetic images
def render_plane(calibration: CameraCalibration, T_camera_plane: np.ndarray, texture: np.ndarray,
                 texture_size: float, background: tuple[int, int, int] = (128, 128, 128)) -> np.ndarray:
    """An exact image of a square texture (texture_size [m] wide, centred on the plane frame's
    origin, x right and y up on the texture) seen by a distorted camera: each pixel's ray is cut
    with the plane (nearest-texel sampling at 4x4 sub-pixels, averaged)."""
    H, W = calibration.height, calibration.width
    n = 4
    offsets = (np.arange(n) + 0.5) / n - 0.5
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    acc = np.zeros((H, W, 3))
    R, t = T_camera_plane[:3, :3], T_camera_plane[:3, 3]
    normal = R[:, 2]
    for du in offsets:
        for dv in offsets:
            uv = np.column_stack([(u + du).ravel(), (v + dv).ravel()])
            xy = calibration.undistort(uv)
            rays = np.column_stack([xy, np.ones(len(xy))])
            s = (normal @ t) / (rays @ normal)
            local = (rays * s[:, None] - t) @ R  # points in the plane frame
            tex = texture.shape[0]
            col = np.floor((local[:, 0] / texture_size + 0.5) * tex).astype(int)
            row = np.floor((0.5 - local[:, 1] / texture_size) * tex).astype(int)
            inside = (col >= 0) & (col < tex) & (row >= 0) & (row < tex) & (s > 0)
            colour = np.tile(np.array(background, float), (len(xy), 1))
            colour[inside] = texture[row[inside], col[inside]]
            acc += colour.reshape(H, W, 3)
    return np.clip(acc / (n * n), 0, 255).astype(np.uint8)


def tag_texture(tag_id: int, cells_px: int = 12) -> tuple[np.ndarray, float]:
    """The tag with a one-cell white quiet zone as an RGB texture; returns (texture, width / tag)."""
    cells = tag_cells(tag_id)
    padded = np.ones((10, 10), dtype=bool)
    padded[1:9, 1:9] = cells
    img = np.where(np.kron(padded, np.ones((cells_px, cells_px))) > 0, 235, 15).astype(np.uint8)
    return np.repeat(img[:, :, None], 3, axis=2), 10.0 / 8.0


@pytest.mark.parametrize("calibration", [PLUMB, CameraCalibration.from_intrinsics(CameraIntrinsics())],
                         ids=["distorted", "pinhole"])
def test_tag_detector_finds_the_point_behind_the_tag(calibration: CameraCalibration) -> None:
    size = 0.04
    T = pose_from_xyz_rpy([0.06, -0.03, 0.45], [2.7, 0.25, 0.6])
    texture, scale = tag_texture(0)
    image = render_plane(calibration, T, texture, size * scale)
    point_in_tag = np.array([0.0, 0.0, -0.06])
    detection = TagDetector(0, size, point_in_tag).detect(image, calibration)
    assert detection.status is DetectionStatus.SEEN
    truth = T[:3, :3] @ point_in_tag + T[:3, 3]
    assert detection.p_camera is not None
    err_px = calibration.fx * math.hypot(detection.x - truth[0] / truth[2], detection.y - truth[1] / truth[2])
    assert err_px < 1.0  # the tag's rotation error, 6 cm behind it
    centre = TagDetector(0, size).detect(image, calibration)
    assert calibration.fx * math.hypot(centre.x - T[0, 3] / T[2, 3], centre.y - T[1, 3] / T[2, 3]) < 0.1
    assert detection.Z is not None and math.isclose(detection.Z, truth[2], rel_tol=0.01)
    np.testing.assert_allclose(detection.p_camera, truth, atol=0.004)
    # the other tag id, and an empty image, are not this target
    assert TagDetector(1, size).detect(image, calibration).status is DetectionStatus.LOST
    blank = np.full_like(image, 128)
    assert TagDetector(0, size).detect(blank, calibration).status is DetectionStatus.LOST


def test_tag_at_the_border_is_reported() -> None:
    calibration = CameraCalibration.from_intrinsics(CameraIntrinsics(width=320, height=240, fx=277.0, fy=277.0,
                                                                      cx=160.0, cy=120.0))
    texture, scale = tag_texture(0)
    # the tag's black square 4 px from the image's left border: found, but AT_BORDER
    x_left = (4.0 - calibration.cx) / calibration.fx * 0.3
    T = pose_from_xyz_rpy([x_left + 0.02, 0.0, 0.3], [math.pi, 0.0, 0.0])
    image = render_plane(calibration, T, texture, 0.04 * scale)
    detection = TagDetector(0, 0.04).detect(image, calibration)
    assert detection.status is DetectionStatus.AT_BORDER
    assert TagDetector(0, 0.04, border_margin=0.0).detect(image, calibration).status is DetectionStatus.SEEN


def test_blob_detector_centroid_and_depth() -> None:
    calibration = CameraCalibration.from_intrinsics(CameraIntrinsics())
    image = np.full((480, 640, 3), 110, dtype=np.uint8)
    u0, v0, r = 401.25, 180.5, 30.0
    v, u = np.mgrid[0:480, 0:640]
    disc = (u - u0) ** 2 + (v - v0) ** 2 <= r * r
    image[disc] = (30, 190, 50)  # green
    image[(u - 100) ** 2 + (v - 100) ** 2 <= 100] = (30, 190, 50)  # a smaller green speck: not the target
    image[(u - 500) ** 2 + (v - 400) ** 2 <= 900] = (200, 30, 30)  # a red disc: not green
    depth = 0.5
    area = disc.sum() * depth * depth / (calibration.fx * calibration.fy)
    detection = BlobDetector(area).detect(image, calibration)
    assert detection.status is DetectionStatus.SEEN
    assert detection.pixel is not None
    np.testing.assert_allclose(detection.pixel, [u0, v0], atol=0.05)
    assert detection.x == pytest.approx((u0 - calibration.cx) / calibration.fx, abs=1e-4)
    assert detection.Z is not None and math.isclose(detection.Z, depth, rel_tol=1e-9)
    assert detection.feature(calibration) is not None
    image[:, :] = 110
    assert BlobDetector(area).detect(image, calibration).status is DetectionStatus.LOST


def test_detector_parameters_are_checked() -> None:
    with pytest.raises(InvalidParameter, match="tag size"):
        TagDetector(0, 0.0)
    with pytest.raises(InvalidParameter, match="unknown tag family"):
        TagDetector(0, 0.03, family="qr")
    with pytest.raises(InvalidParameter, match="ids 0.."):
        TagDetector(10_000, 0.03)
    with pytest.raises(InvalidParameter, match="hsv_low"):
        BlobDetector(1e-3, (90, 0, 0), (80, 255, 255))
    calibration = CameraCalibration.from_intrinsics(CameraIntrinsics())
    with pytest.raises(InvalidParameter, match="calibration is 640x480"):
        TagDetector(0, 0.03).detect(np.zeros((240, 320, 3), np.uint8), calibration)


# ----------------------------------------------------------------------------- tracker
class Scripted:
    def __init__(self, detections: list[Detection]) -> None:
        self.detections = list(detections)

    def detect(self, image: np.ndarray, calibration: CameraCalibration) -> Detection:
        return self.detections.pop(0)


def found(status: DetectionStatus, pixels: float = 1000.0, x: float = 0.0) -> Detection:
    return Detection(status, x, 0.0, 0.5, np.array([x * 0.5, 0.0, 0.5]), np.array([320.0, 240.0]), pixels)


def test_tracker_tells_occluded_from_lost() -> None:
    calibration = CameraCalibration.from_intrinsics(CameraIntrinsics())
    lost = Detection(DetectionStatus.LOST)
    script = [found(DetectionStatus.SEEN), lost, lost, found(DetectionStatus.SEEN, x=0.1),
              found(DetectionStatus.SEEN, pixels=300.0), found(DetectionStatus.AT_BORDER), lost]
    tracker = FeatureTracker(Scripted(script), calibration)
    T = pose_from_xyz_rpy([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    statuses, worlds = [], []
    for k in range(len(script)):
        percept = tracker.update(np.zeros((1, 1)), 0.1 * k, T)
        statuses.append(percept.status)
        worlds.append(percept.p_world)
    assert statuses == [DetectionStatus.SEEN, DetectionStatus.OCCLUDED, DetectionStatus.OCCLUDED,
                        DetectionStatus.SEEN, DetectionStatus.OCCLUDED, DetectionStatus.AT_BORDER,
                        DetectionStatus.LOST]
    np.testing.assert_allclose(worlds[0], [1.0, 2.0, 3.5])
    np.testing.assert_allclose(worlds[2], worlds[0])  # kept while hidden
    np.testing.assert_allclose(worlds[3], [1.05, 2.0, 3.5])
    np.testing.assert_allclose(worlds[4], worlds[3])  # the shrunken blob is not used


# ----------------------------------------------------------------------------- the simulated tags
@pytest.mark.parametrize("tag_id", sorted(TAG36H11_CODES))
def test_simulated_tags_are_opencvs_36h11(tag_id: int) -> None:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    printed = cv2.aruco.generateImageMarker(dictionary, tag_id, 8, borderBits=1)
    np.testing.assert_array_equal(tag_cells(tag_id), printed > 127)
