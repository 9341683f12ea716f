"""Arm B's camera in the MuJoCo plant as an :class:`~hsc.devices.base.ObjectSource`: the plant
renders B's view, a detector finds the target in the image, and the controller servoes on what
was detected (paper sec. II-C, eq 7), with the camera's own rate and latency.

Per :meth:`PlantCamera.read` at the plant's time t (once per control tick):

1. at every camera period (``CameraTiming.rate_hz``) the plant renders ``B_camera`` at
   ``width x height`` px (:mod:`hsc.sim.render`) and the tracker (:mod:`hsc.perception.tracker`)
   runs the detector on it; the result becomes usable ``latency`` seconds later (exposure, transfer,
   processing), i.e. from the first control tick at or after ``t_capture + latency``. The very first
   image (the scene at rest before the start) is usable at once;
2. the newest usable result is handed out until the next one: a found target as ``feature_b``
   (``Feature.from_measurement``: x, y, Z in the optical frame of capture time); a hidden or lost one
   as ``target_b`` = its last measured world position (re-projected by the controller through the
   current kinematics); with no detection yet, a ``NOT_DETECTED`` feature (eq 7 then only descends
   H, and the controller reports B_TARGET_LOST);
3. arm A's object is the plant's ground truth unless ``cube`` gives a camera source for it
   (:class:`SceneCameraObject`: a fixed camera of the layout that sees the cube's tag).

``tracker=None`` is ideal vision through the same source: B's target is the true point (what
``PlantObjects`` gives), nothing is rendered, and the ground-truth statistics below are still kept,
so a run with a detector and one without are measured the same way.

Ground truth, kept for the report (:meth:`PlantCamera.summary`), never given to the controller:
per image, the ideal projection of the target's true centre through MuJoCo's camera pose (the
detector's error, px and normalised) and whether arm A hides the target (MuJoCo rays from the
camera to the target's centre and its eight corners: any ray whose first hit is a geom of A); per
tick, the true feature (B's task error |s - s_d| and whether the target is in the image) and the
error of the feature the controller used (detector error plus latency).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from hsc.devices.base import ObjectSample
from hsc.devices.sim_robot import PlantHub
from hsc.errors import InvalidParameter
from hsc.perception.calibration import CameraCalibration
from hsc.perception.detectors import DetectionStatus
from hsc.perception.handeye import CameraMount
from hsc.perception.tracker import FeatureTracker, Percept
from hsc.sim.mjcf import CAMERA_NAME
from hsc.sim.scene import OWNER_A
from hsc.vision import Feature, FeatureStatus, project_point

__all__ = ["CameraTiming", "PlantCamera", "SceneCameraObject", "render_calibration"]

_EPS = 1e-9  # [s] time comparisons on the plant's clock
_NOT_DETECTED = Feature(0.0, 0.0, 0.0, FeatureStatus.NOT_DETECTED)


@dataclass(frozen=True)
class CameraTiming:
    """The simulated camera: frame rate [Hz], latency [s] from exposure to a usable result, and
    the rendered size [px] (same field of view as the plant's camera at any size)."""

    rate_hz: float = 25.0
    latency: float = 0.04
    width: int = 320
    height: int = 240

    def __post_init__(self) -> None:
        if not (isinstance(self.rate_hz, int | float) and math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 1000):
            raise InvalidParameter(f"camera rate_hz must be in (0, 1000] [Hz], got {self.rate_hz!r}")
        if not (isinstance(self.latency, int | float) and math.isfinite(self.latency) and 0 <= self.latency <= 1.0):
            raise InvalidParameter(f"camera latency must be in [0, 1] [s], got {self.latency!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 16 <= value <= 1920:
                raise InvalidParameter(f"camera {name} must be an integer in [16, 1920] [px], got {value!r}")


def render_calibration(model: mujoco.MjModel, width: int, height: int, camera: str = CAMERA_NAME) -> CameraCalibration:
    """The distortion-free calibration of a MuJoCo camera rendered at ``width x height`` px
    (vertical field of view ``fovy``, square pixels, principal point at the image centre)."""
    cam = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera))
    if cam < 0:
        raise InvalidParameter(f"the plant has no camera {camera!r}")
    f = 0.5 * height / math.tan(0.5 * math.radians(float(model.cam_fovy[cam])))
    return CameraCalibration(width, height, f, f, 0.5 * width - 0.5, 0.5 * height - 0.5, camera_name=camera)


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


class PlantCamera:
    """``PlantCamera(hub, tracker, timing=CameraTiming(), *, mount=None, target="parallelepiped",
    object_a="cube", cube=None)`` (module docstring). ``tracker``: a
    :class:`~hsc.perception.tracker.FeatureTracker` whose calibration is that of the rendered image
    (:func:`render_calibration`), or None for ideal vision. ``mount``: B's hand-eye transform
    (default: the arm model's)."""

    def __init__(self, hub: PlantHub, tracker: FeatureTracker | None, timing: CameraTiming | None = None, *,
                 mount: CameraMount | None = None, target: str = "parallelepiped", object_a: str = "cube",
                 cube: Any = None) -> None:
        self.hub, self.tracker = hub, tracker
        self.timing = timing or CameraTiming()
        plant = hub.plant
        self.mount = mount or CameraMount(plant.arm_b)
        self.target, self.object_a, self.cube = target, object_a, cube
        if target not in plant.scene.objects:
            raise InvalidParameter(f"the plant has no object {target!r}")
        self.calibration = tracker.calibration if tracker is not None else \
            render_calibration(plant.model, self.timing.width, self.timing.height)
        if tracker is not None and (self.calibration.width, self.calibration.height) != \
                (self.timing.width, self.timing.height):
            raise InvalidParameter("the tracker's calibration must be that of the rendered image size")
        self._intrinsics = self.calibration.intrinsics
        self._desired = np.array(plant.system.params.control.feature_desired, dtype=float)
        self._period = 1.0 / self.timing.rate_hz
        self._pending: deque[tuple[float, Percept]] = deque()
        self._current: Percept | None = None
        self._next_capture = -math.inf
        self._owner = plant.scene.geom_owner
        self._half = 0.5 * plant.scene.objects[target].size
        self.frames: list[dict[str, Any]] = []  # per image: status, errors, occlusion (ground truth)
        self.ticks: list[tuple[float, float, bool, float]] = []  # per read: t, |s_true - s_d|, in view, used err
        self.render_times: list[float] = []  # [s] wall time per image
        self.detect_times: list[float] = []

    # ------------------------------------------------------------------ ObjectSource
    def read(self) -> ObjectSample:
        hub = self.hub
        now, state = hub.stamp, hub.state
        truth = state.object_poses[self.target][:3, 3]
        T_true = hub.plant.camera_pose()
        if self.tracker is not None:
            if now >= self._next_capture - _EPS:
                self._capture(now, state, truth, T_true)
            while self._pending and self._pending[0][0] <= now + _EPS:
                self._current = self._pending.popleft()[1]
        feature, target_b = self._output(truth)
        self._record_tick(now, truth, T_true, feature, target_b)
        pose_a = state.object_poses[self.object_a]
        object_a = pose_a[:3, 3]
        if self.cube is not None:
            object_a = self.cube.point(now, object_a)
        # the orientation is the plant's (the cube's perception estimates its position only)
        return ObjectSample(now, object_a, target_b, feature, object_held=state.cube_in_gripper,
                            object_a_rotation=pose_a[:3, :3])

    def sample_age(self, now: float) -> float:
        return float(now) - self.hub.stamp

    # ------------------------------------------------------------------ internals
    def _output(self, truth: np.ndarray) -> tuple[Feature | None, np.ndarray | None]:
        if self.tracker is None:
            return None, truth
        current = self._current
        if current is None:
            return _NOT_DETECTED, None
        feature = current.detection.feature(self.calibration)
        if feature is not None:
            return feature, None
        if current.p_world is not None:
            return None, current.p_world
        return _NOT_DETECTED, None

    def _capture(self, now: float, state: Any, truth: np.ndarray, T_true: np.ndarray) -> None:
        import time

        from hsc.sim.render import render

        assert self.tracker is not None
        t0 = time.perf_counter()
        image = render(self.hub.plant, CAMERA_NAME, self.timing.width, self.timing.height)
        t1 = time.perf_counter()
        percept = self.tracker.update(image, now, self.mount.camera_pose(state.q_b))
        t2 = time.perf_counter()
        self.render_times.append(t1 - t0)
        self.detect_times.append(t2 - t1)
        first = self._current is None and not self._pending
        if first:
            self._current = percept
        else:
            self._pending.append((now + self.timing.latency, percept))
        # the next image one camera period after this one's slot (or after now, when behind)
        self._next_capture = now + self._period if not math.isfinite(self._next_capture) \
            else max(self._next_capture + self._period, now + _EPS)
        self.frames.append(self._frame_record(now, percept, truth, T_true))

    def _frame_record(self, now: float, percept: Percept, truth: np.ndarray, T_true: np.ndarray) -> dict[str, Any]:
        ideal = project_point(T_true, truth, self._intrinsics)
        d = percept.detection
        record: dict[str, Any] = {"t": now, "status": d.status.value, "ideal_in_view": ideal.status is FeatureStatus.OK,
                                  "occluded_by_a": self._occluded_by_a(T_true[:3, 3], truth),
                                  "err_norm": math.nan, "err_px": math.nan, "depth_err": math.nan}
        if d.status.found and d.x is not None and d.y is not None and d.Z is not None and ideal.status.has_depth:
            e = math.hypot(d.x - ideal.x, d.y - ideal.y)
            record.update(err_norm=e, err_px=math.hypot(self.calibration.fx * (d.x - ideal.x),
                                                        self.calibration.fy * (d.y - ideal.y)),
                          depth_err=(d.Z - ideal.Z) / ideal.Z)
        return record

    def _occluded_by_a(self, eye: np.ndarray, centre: np.ndarray) -> bool:
        plant = self.hub.plant
        pose = self.hub.state.object_poses[self.target]
        corners = [np.zeros(3)] + [0.9 * self._half * np.array(s) for s in
                                   ((1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1), (-1, 1, 1), (-1, 1, -1),
                                    (-1, -1, 1), (-1, -1, -1))]
        geom = np.zeros(1, dtype=np.int32)
        for local in corners:
            point = pose[:3, :3] @ local + pose[:3, 3]
            vec = point - eye
            length = float(np.linalg.norm(vec))
            if length < 0.02:
                continue
            start = eye + 0.01 * vec / length  # just outside the camera's own geometry
            dist = mujoco.mj_ray(plant.model, plant.data, start, vec, None, 1, -1, geom)
            if dist >= 0 and dist < 1.0 and geom[0] >= 0 and int(self._owner[geom[0]]) == OWNER_A:
                return True
        return False

    def _record_tick(self, now: float, truth: np.ndarray, T_true: np.ndarray, feature: Feature | None,
                     target_b: np.ndarray | None) -> None:
        ideal = project_point(T_true, truth, self._intrinsics)
        if not ideal.status.has_depth:
            self.ticks.append((now, math.nan, False, math.nan))
            return
        task = math.hypot(ideal.x - self._desired[0], ideal.y - self._desired[1])
        used = math.nan
        if feature is not None and feature.usable:
            used = math.hypot(feature.x - ideal.x, feature.y - ideal.y)
        elif target_b is not None:
            T_kin = self.mount.camera_pose(self.hub.state.q_b)
            seen = project_point(T_kin, target_b)
            if seen.status.has_depth:
                used = math.hypot(seen.x - ideal.x, seen.y - ideal.y)
        self.ticks.append((now, task, ideal.status is FeatureStatus.OK, used))

    # ------------------------------------------------------------------ report
    def summary(self) -> dict[str, float]:
        """Shares of images per status, detector and used-feature errors, B's task (module docstring).

        Keys: frames, seen, at_border, occluded, lost (shares of images), occluded_by_a (share of
        images in which A hides the target, ground truth), err_px_p50 / p95 / max and
        err_norm_p50 / p95 (detected vs ideal, found images), depth_err_p50 (relative |dZ|/Z),
        used_err_px_p50 / p95 (the feature the controller used vs the true one, every tick),
        task_err_mean / max (|s - s_d| of the true feature [-]), out_of_view (share of ticks
        with the true target outside the image), render_ms_p50, detect_ms_p50."""
        frames = self.frames
        n = len(frames)
        out: dict[str, float] = {"frames": float(n)}
        for status in DetectionStatus:
            out[status.value] = sum(f["status"] == status.value for f in frames) / n if n else math.nan
        out["occluded_by_a"] = sum(f["occluded_by_a"] for f in frames) / n if n else math.nan
        px = [f["err_px"] for f in frames if math.isfinite(f["err_px"])]
        norm = [f["err_norm"] for f in frames if math.isfinite(f["err_norm"])]
        depth = [abs(f["depth_err"]) for f in frames if math.isfinite(f["depth_err"])]
        out.update(err_px_p50=_percentile(px, 50), err_px_p95=_percentile(px, 95),
                   err_px_max=max(px) if px else math.nan, err_norm_p50=_percentile(norm, 50),
                   err_norm_p95=_percentile(norm, 95), depth_err_p50=_percentile(depth, 50))
        f_px = self.calibration.fx
        used = [u * f_px for _, _, _, u in self.ticks if math.isfinite(u)]
        out.update(used_err_px_p50=_percentile(used, 50), used_err_px_p95=_percentile(used, 95))
        task = [e for _, e, _, _ in self.ticks if math.isfinite(e)]
        out["task_err_mean"] = float(np.mean(task)) if task else math.nan
        out["task_err_max"] = max(task) if task else math.nan
        out["out_of_view"] = sum(not v for _, _, v, _ in self.ticks) / len(self.ticks) if self.ticks else math.nan
        out["render_ms_p50"] = 1e3 * _percentile(self.render_times, 50)
        out["detect_ms_p50"] = 1e3 * _percentile(self.detect_times, 50)
        if self.cube is not None:
            out.update(self.cube.summary())
        return out


class SceneCameraObject:
    """``SceneCameraObject(hub, camera, tracker, timing)``: arm A's object perceived by a fixed
    camera of the layout (:class:`hsc.sim.scene_cameras.SceneCamera`, whose pose is known), at the
    timing's rate and latency like :class:`PlantCamera`. :meth:`point` gives the object's world
    position [m]: the newest usable detection, else the last one (hidden: the gripper over the cube),
    else ``fallback`` (nothing detected yet). Ground truth is kept for :meth:`summary` only."""

    def __init__(self, hub: PlantHub, camera: Any, tracker: FeatureTracker, timing: CameraTiming,
                 object_name: str = "cube") -> None:
        self.hub, self.camera, self.tracker, self.timing = hub, camera, tracker, timing
        self.object_name = object_name
        self._T = camera.T_world_camera
        self._period = 1.0 / timing.rate_hz
        self._next = -math.inf
        self._pending: deque[tuple[float, Percept]] = deque()
        self._current: Percept | None = None
        self.frames: list[tuple[str, float]] = []  # per image: status, |p - truth| [m] (nan when not found)
        self.used: list[float] = []  # per read: |point - truth| [m]

    def point(self, now: float, truth: np.ndarray) -> np.ndarray:
        if now >= self._next - _EPS:
            from hsc.sim.render import render

            image = render(self.hub.plant, self.camera.name, self.timing.width, self.timing.height)
            percept = self.tracker.update(image, now, self._T)
            d = percept.detection
            err = math.nan
            if d.status.found and d.p_camera is not None:
                p = self._T[:3, :3] @ d.p_camera + self._T[:3, 3]
                err = float(np.linalg.norm(p - truth))
            self.frames.append((d.status.value, err))
            if self._current is None and not self._pending:
                self._current = percept
            else:
                self._pending.append((now + self.timing.latency, percept))
            self._next = now + self._period if not math.isfinite(self._next) else \
                max(self._next + self._period, now + _EPS)
        while self._pending and self._pending[0][0] <= now + _EPS:
            self._current = self._pending.popleft()[1]
        current = self._current
        point = self._fallback() if current is None or current.p_world is None else current.p_world
        self.used.append(float(np.linalg.norm(point - truth)))
        return point

    def _fallback(self) -> np.ndarray:
        return np.array(self.hub.plant.scene.objects[self.object_name].rest_position, dtype=float)

    def summary(self) -> dict[str, float]:
        """``a_frames``, ``a_seen`` / ``a_at_border`` / ``a_occluded`` / ``a_lost`` (shares of images),
        ``a_err_mm_p50`` / ``_p95`` (found images), ``a_used_err_mm_p50`` / ``_p95`` / ``_max`` (every
        tick: the position shared control used vs the true one)."""
        n = len(self.frames)
        out: dict[str, float] = {"a_frames": float(n)}
        for status in DetectionStatus:
            out[f"a_{status.value}"] = sum(s == status.value for s, _ in self.frames) / n if n else math.nan
        err = [1e3 * e for _, e in self.frames if math.isfinite(e)]
        used = [1e3 * e for e in self.used]
        out.update(a_err_mm_p50=_percentile(err, 50), a_err_mm_p95=_percentile(err, 95),
                   a_used_err_mm_p50=_percentile(used, 50), a_used_err_mm_p95=_percentile(used, 95),
                   a_used_err_mm_max=max(used) if used else math.nan)
        return out
