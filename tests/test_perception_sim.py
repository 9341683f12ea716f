"""Camera in the loop: B's camera rendered from the plant, the detectors on it, the camera's rate
and latency, and a trial servoing B on what the camera sees."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("cv2")

from hsc.devices.sim_camera import CameraTiming, PlantCamera, render_calibration  # noqa: E402
from hsc.perception.detectors import BlobDetector, DetectionStatus  # noqa: E402
from hsc.perception.sim import BLOB_AREA, SimVision, scene_tag_detector  # noqa: E402
from hsc.perception.tracker import FeatureTracker  # noqa: E402
from hsc.sim.render import renderer_available  # noqa: E402
from hsc.vision import FeatureStatus, project_point  # noqa: E402

ok, why = renderer_available()
pytestmark = pytest.mark.skipif(not ok, reason=why)


@pytest.fixture(scope="module")
def cell():
    import hsc
    from hsc.sim.cell import SimulatedCell

    return SimulatedCell(hsc.paper_system())


def test_detectors_on_the_rendered_home_view(cell) -> None:
    from hsc.sim.render import render

    cell.reset()
    plant = cell.plant
    calibration = render_calibration(plant.model, 320, 240)
    image = render(plant, "B_camera", 320, 240)
    truth = project_point(plant.camera_pose(), plant.state().object_poses["parallelepiped"][:3, 3])
    tag = scene_tag_detector(plant.system.layout).detect(image, calibration)
    blob = BlobDetector(BLOB_AREA).detect(image, calibration)
    assert tag.status is DetectionStatus.SEEN and blob.status is DetectionStatus.SEEN
    err_tag = calibration.fx * math.hypot(tag.x - truth.x, tag.y - truth.y)
    err_blob = calibration.fx * math.hypot(blob.x - truth.x, blob.y - truth.y)
    assert err_tag < 1.0  # the tag's pose puts the box's centre within a pixel
    assert 1.0 < err_blob < 8.0  # the silhouette's centroid is not the centre's projection
    assert abs(tag.Z / truth.Z - 1) < 0.02
    assert abs(blob.Z / truth.Z - 1) < 0.01  # BLOB_AREA is calibrated in this view


def test_camera_rate_and_latency(cell) -> None:
    """Images at the camera's rate; a result is used from latency after its capture on."""
    cell.reset()
    plant = cell.plant
    timing = CameraTiming(rate_hz=20.0, latency=0.07, width=320, height=240)
    tracker = FeatureTracker(scene_tag_detector(plant.system.layout), render_calibration(plant.model, 320, 240))
    source = PlantCamera(cell.hub, tracker, timing)
    cell.hub.qdot["b"] = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])  # B turns slowly: the feature moves
    used_stamps = []
    for _ in range(40):  # 0.4 s at 100 Hz
        sample = source.read()
        assert sample.feature_b is not None and sample.feature_b.status is FeatureStatus.OK
        assert source._current is not None
        used_stamps.append((cell.hub.stamp, source._current.stamp))
        cell.hub.step()
    captures = [f["t"] for f in source.frames]
    np.testing.assert_allclose(captures, np.arange(len(captures)) * 0.05, atol=1e-9)
    assert len(captures) == 8
    for now, stamp in used_stamps[1:]:
        newest_ready = max(c for c in captures if c + 0.07 <= now + 1e-9) if now >= 0.07 - 1e-9 else 0.0
        assert stamp == pytest.approx(newest_ready)
    summary = source.summary()
    assert summary["seen"] == 1.0 and summary["err_px_p95"] < 3.0
    assert summary["used_err_px_p95"] > summary["err_px_p95"]  # latency adds to the detector's error


def test_ideal_vision_is_the_true_point(cell) -> None:
    cell.reset()
    source = SimVision("ideal").source(cell)
    sample = source.read()
    assert sample.feature_b is None
    np.testing.assert_array_equal(sample.target_b, cell.state.object_poses["parallelepiped"][:3, 3])
    assert source.frames == []


def test_lost_target_falls_back_to_its_last_world_position(cell) -> None:
    cell.reset()
    plant = cell.plant
    tracker = FeatureTracker(scene_tag_detector(plant.system.layout), render_calibration(plant.model, 320, 240))
    source = PlantCamera(cell.hub, tracker, CameraTiming(rate_hz=100.0, latency=0.0))
    first = source.read()
    assert first.feature_b is not None
    tracker.detector = BlobDetector(1e-3, (0, 0, 0), (0, 0, 0))  # finds nothing from now on
    cell.hub.step()
    hidden = source.read()
    assert hidden.feature_b is None and hidden.target_b is not None
    truth = plant.state().object_poses["parallelepiped"][:3, 3]
    assert np.linalg.norm(hidden.target_b - truth) < 0.005
    assert source.frames[-1]["status"] == "occluded"


def test_trial_servoes_b_on_the_detected_tag() -> None:
    from hsc.trial import run_trial

    used = []

    def source(cell):
        camera = SimVision("tag", CameraTiming(rate_hz=25.0, latency=0.04)).source(cell)
        used.append(camera)
        return camera

    result = run_trial("SHR", 0, 0, timeout=1.5, objects=source)
    m = result.metrics
    assert m["perception_frames"] == pytest.approx(1.5 * 25 + 1, abs=1)
    assert m["perception_seen"] > 0.9
    assert m["perception_err_px_p95"] < 2.0
    assert m["perception_task_err_max"] < 0.02  # B keeps the box's centre near s_d
    assert m["perception_out_of_view"] == 0.0


def test_scene_camera_sees_the_cube_where_it_is(cell) -> None:
    """The layout's fixed camera and the cube's tag give the cube's centre in the world."""
    from hsc.sim.render import render
    from hsc.sim.scene_cameras import scene_cameras

    cell.reset()
    plant = cell.plant
    camera = scene_cameras(plant.system.layout.raw)["scene"]
    calibration = render_calibration(plant.model, camera.width, camera.height, camera.name)
    image = render(plant, camera.name, camera.width, camera.height)
    detection = scene_tag_detector(plant.system.layout, "grasp").detect(image, calibration)
    assert detection.status is DetectionStatus.SEEN and detection.p_camera is not None
    T = camera.T_world_camera
    p_world = T[:3, :3] @ detection.p_camera + T[:3, 3]
    truth = plant.state().object_poses["cube"][:3, 3]
    assert np.linalg.norm(p_world - truth) < 0.002


@pytest.mark.parametrize("table, message", [
    ({"position": [0, 0, 1], "look_at": [0, 0, 0]}, "straight below"),
    ({"position": [0, 0], "look_at": [1, 0, 0]}, r"position \[m\] must have shape \(3,\)"),
    ({"position": [0, 0, 1], "look_at": [1, 0, 0], "hfov": 4}, "hfov"),
    ({"position": [0, 0, 1], "look_at": [1, 0, 0], "fov": 1}, "unknown key"),
])
def test_scene_camera_tables_are_checked(table, message) -> None:
    from hsc.errors import LayoutError
    from hsc.sim.scene_cameras import scene_cameras

    with pytest.raises(LayoutError, match=message):
        scene_cameras({"camera": {"scene": table}})


def test_trial_with_a_perceived_cube() -> None:
    from hsc.trial import run_trial

    result = run_trial("SHR", 0, 0, timeout=1.0, objects=SimVision("tag", perceive_a=True).source)
    m = result.metrics
    assert m["perception_a_frames"] == pytest.approx(11, abs=1)  # 10 Hz
    assert m["perception_a_seen"] == 1.0
    assert m["perception_a_used_err_mm_max"] < 2.0


def test_scene_camera_rate_and_latency(cell) -> None:
    from hsc.devices.sim_camera import SceneCameraObject
    from hsc.sim.scene_cameras import scene_cameras

    cell.reset()
    plant = cell.plant
    camera = scene_cameras(plant.system.layout.raw)["scene"]
    tracker = FeatureTracker(scene_tag_detector(plant.system.layout, "grasp"),
                             render_calibration(plant.model, camera.width, camera.height, camera.name))
    cube = SceneCameraObject(cell.hub, camera, tracker, CameraTiming(10.0, 0.15, camera.width, camera.height))
    truth = plant.state().object_poses["cube"][:3, 3]
    used = []
    for _ in range(40):
        cube.point(cell.hub.stamp, truth)
        assert cube._current is not None
        used.append((cell.hub.stamp, cube._current.stamp))
        cell.hub.step()
    captures = np.arange(4) * 0.1
    assert len(cube.frames) == 4
    for now, stamp in used:
        ready = [c for c in captures if c + 0.15 <= now + 1e-9]
        assert stamp == pytest.approx(max(ready) if ready else 0.0)


def test_cli_refuses_perceive_a_without_a_camera(tmp_path, capsys) -> None:
    from hsc.cli import main

    assert main(["trial", "--perceive-a", "--out", str(tmp_path / "t")]) == 2
    assert "--perceive-a needs --vision" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_study_trial_functions_resolve_and_run() -> None:
    from hsc.perception.study import TRIAL_FUNCTIONS
    from hsc.study.runner import resolve_trial_fn

    fns = {v: resolve_trial_fn(path) for v, path in TRIAL_FUNCTIONS.items()}
    result = fns["tag+a"]("SH", subject=1, seed=0, system=None, params=None, rates=None, timeout=0.3)
    assert result.metrics["vision"] == "tag+a"
    assert result.metrics["perception_frames"] > 0 and result.metrics["perception_a_frames"] > 0


def test_ros2_camera_source_with_the_blob_on_recorded_images(cell) -> None:
    """``hsc run --robot ros2 --vision blob``'s object source on B's rendered images handed over as
    ``sensor_msgs/Image`` messages (no ROS needed): B's feature is the blob's, near the true point."""
    from types import SimpleNamespace

    from hsc.devices.base import ObjectSample
    from hsc.devices.ros2_camera import Ros2Camera
    from hsc.sim.render import render

    cell.reset()
    plant = cell.plant
    calibration = render_calibration(plant.model, 320, 240)
    inner = SimpleNamespace(read=lambda: ObjectSample(0.0, np.zeros(3), None, object_held=False))
    now = [10.0]
    camera = Ros2Camera(BlobDetector(BLOB_AREA), inner, calibration=calibration, feature_topic=None,
                        perceived_topic=None, clock=lambda: now[0])
    assert camera.read().feature_b.status is FeatureStatus.NOT_DETECTED  # nothing yet
    image = render(plant, "B_camera", 320, 240)
    header = SimpleNamespace(frame_id="camera_optical", stamp=None)
    msg = SimpleNamespace(encoding="bgr8", height=240, width=320, step=960, data=image[:, :, ::-1].tobytes(),
                          header=header)
    camera._on_image(msg)
    feature = camera.read().feature_b
    truth = project_point(plant.camera_pose(), plant.state().object_poses["parallelepiped"][:3, 3])
    assert feature.usable and camera.detected == 1
    assert calibration.fx * math.hypot(feature.x - truth.x, feature.y - truth.y) < 8.0
    assert abs(feature.Z / truth.Z - 1) < 0.02
    now[0] += 1.0  # the stream stopped: past image_timeout the target counts as not detected
    assert camera.read().feature_b.status is FeatureStatus.NOT_DETECTED


def test_study_vision_trial_functions_take_the_population() -> None:
    """``hsc study --vision V --population P``: one trial function per vision and population, each
    runs its population's participant (a novice moves differently from the expert)."""
    from hsc.cli.study import vision_trial_fn
    from hsc.operator.population import POPULATIONS
    from hsc.perception.study import TRIAL_FUNCTIONS, trial_function
    from hsc.study.runner import resolve_trial_fn

    for vision in TRIAL_FUNCTIONS:
        for population in POPULATIONS:
            resolve_trial_fn(trial_function(vision, population))  # every pair names a function
    assert vision_trial_fn("tag", "novice") == "hsc.perception.study:tag_trial_novice"
    assert vision_trial_fn("truth", "novice") is None  # the population's own trial function then
    with pytest.raises(Exception, match="unknown population"):
        trial_function("tag", "beginner")
    kwargs = {"subject": 1, "seed": 0, "system": None, "params": None, "rates": None}
    tag = resolve_trial_fn(trial_function("tag", "novice"))("SH", timeout=0.3, **kwargs)
    assert tag.metrics["population"] == "novice" and tag.metrics["vision"] == "tag"
    assert tag.metrics["perception_frames"] > 0
    novice = resolve_trial_fn(trial_function("ideal", "novice"))("SHR", timeout=0.8, **kwargs)
    expert = resolve_trial_fn(trial_function("ideal", "expert"))("SHR", timeout=0.8, **kwargs)
    assert novice.metrics["population"] == "novice" and expert.metrics["population"] == "expert"
    assert not np.array_equal(novice.series["f_m"], expert.series["f_m"])


def test_scene_camera_source_refuses_a_pose_that_is_not_rigid() -> None:
    from hsc.devices.ros2_scene_camera import Ros2SceneCamera
    from hsc.errors import HscError

    with pytest.raises(HscError, match="scene camera: T_world_camera must be a rigid transform"):
        Ros2SceneCamera(BlobDetector(BLOB_AREA), np.diag([1.0, 1.0, -1.0, 1.0]))  # a mirror
