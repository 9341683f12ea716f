"""Camera-in-the-loop perception for simulated trials: which vision arm B uses in the plant.

:class:`SimVision` names the vision (``"ideal"``: the true point projected through the kinematics,
what trials use by default; ``"tag"``: the AprilTag on the top face of B's target, the layout's
``[roles] target`` (the parallelepiped in the paper scene), see :mod:`hsc.sim.markers`; ``"blob"``:
the target's green) and the camera's timing, and
builds the :class:`~hsc.devices.sim_camera.PlantCamera` object source of a simulated cell.
``perceive_a=True`` also perceives arm A's object: the cube's tag seen by the layout's fixed camera
``[camera.scene]`` (10 Hz, 50 ms latency, the layout's image size). It is
a small frozen value, so a study's worker processes can be handed it.

The blob's apparent area, ``BLOB_AREA`` [m^2], is the silhouette's green area times Z^2/(fx fy)
in B's home view of the paper scene (measured once with the renderer: 3.96e-3 m^2, the slanted
0.04 x 0.12 m side faces the camera sees around the tagged top face); the depth estimate is exact
there and biased elsewhere, as any known-size estimate of a 3D object is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hsc.devices.sim_camera import CameraTiming, PlantCamera, SceneCameraObject, render_calibration
from hsc.errors import InvalidParameter
from hsc.perception.detectors import BlobDetector, Detector, TagDetector
from hsc.perception.tracker import FeatureTracker
from hsc.sim.markers import MARKER_THICKNESS, MARKERS, tag_for
from hsc.sim.scene_cameras import scene_cameras

__all__ = ["BLOB_AREA", "VISIONS", "SimVision", "scene_tag_detector"]

VISIONS = ("ideal", "tag", "blob")
BLOB_AREA = 3.96e-3  # [m^2] module docstring
SCENE_CAMERA = "scene"  # the layout's fixed camera that sees A's object
SCENE_CAMERA_TIMING = CameraTiming(rate_hz=10.0, latency=0.05)  # its size comes from the layout


def scene_tag_detector(layout: Any, role: str = "target") -> TagDetector:
    """The detector of the simulated tag on the layout object with ``role`` ("target": B's target,
    "grasp": the object A grasps; the layout's ``[roles]``): its feature point is the object's
    centre, half the object's height (plus the tag's thickness) behind the tag."""
    if role not in MARKERS:
        raise InvalidParameter(f"no simulated tag for role {role!r}; roles: {', '.join(MARKERS)}")
    name = layout.target_object if role == "target" else layout.grasp_object
    if name not in layout.objects:
        raise InvalidParameter(f"the simulated scene has no object {name!r} (role {role}) to carry a tag")
    size = layout.objects[name].size
    marker = tag_for(role, size)
    depth = 0.5 * float(size[2]) + MARKER_THICKNESS
    return TagDetector(marker.tag_id, marker.size, (0.0, 0.0, -depth), family=marker.family)


@dataclass(frozen=True)
class SimVision:
    """``SimVision(mode="tag", timing=CameraTiming())`` (module docstring)."""

    mode: str = "tag"
    timing: CameraTiming = field(default_factory=CameraTiming)
    # arm A's object from the layout's fixed camera "scene" and the cube's tag (else the plant's truth)
    perceive_a: bool = False
    scene_timing: CameraTiming = field(default_factory=lambda: SCENE_CAMERA_TIMING)

    def __post_init__(self) -> None:
        if self.mode not in VISIONS:
            raise InvalidParameter(f"unknown vision {self.mode!r}; choose from {', '.join(VISIONS)}")
        if not isinstance(self.timing, CameraTiming):
            raise InvalidParameter("timing must be a CameraTiming")

    def detector(self, layout: Any) -> Detector | None:
        if self.mode == "tag":
            return scene_tag_detector(layout)
        if self.mode == "blob":
            return BlobDetector(BLOB_AREA)
        return None

    def source(self, cell: Any) -> PlantCamera:
        """The object source of a :class:`hsc.sim.cell.SimulatedCell` with this vision."""
        plant = cell.plant
        layout = plant.system.layout
        detector = self.detector(layout)
        tracker = None
        if detector is not None:
            tracker = FeatureTracker(detector, render_calibration(plant.model, self.timing.width, self.timing.height))
        cube = None
        if self.perceive_a:
            cameras = scene_cameras(plant.system.layout.raw)
            if SCENE_CAMERA not in cameras:
                raise InvalidParameter(f"perceiving arm A's object needs a [camera.{SCENE_CAMERA}] in the layout")
            cam = cameras[SCENE_CAMERA]
            timing = CameraTiming(self.scene_timing.rate_hz, self.scene_timing.latency, cam.width, cam.height)
            cube_tracker = FeatureTracker(scene_tag_detector(plant.system.layout, "grasp"),
                                          render_calibration(plant.model, cam.width, cam.height, cam.name))
            cube = SceneCameraObject(cell.hub, cam, cube_tracker, timing, object_name=layout.grasp_object)
        return PlantCamera(cell.hub, tracker, self.timing, target=layout.target_object,
                           object_a=layout.grasp_object, cube=cube)
