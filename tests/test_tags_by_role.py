"""The simulated tags and the perception follow the layout's [roles], not the objects' names: a cell
whose objects are called "brick" (A grasps it) and "post" (B's target) gets tagged, detectable
objects."""

from __future__ import annotations

import math
from importlib import resources

import mujoco
import pytest

pytest.importorskip("cv2")

from hsc.devices.sim_camera import render_calibration  # noqa: E402
from hsc.errors import InvalidParameter  # noqa: E402
from hsc.layout import load_layout  # noqa: E402
from hsc.perception.detectors import DetectionStatus  # noqa: E402
from hsc.perception.sim import SimVision, scene_tag_detector  # noqa: E402
from hsc.sim.render import renderer_available  # noqa: E402
from hsc.vision import project_point  # noqa: E402

ok, why = renderer_available()
pytestmark = pytest.mark.skipif(not ok, reason=why)


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    from hsc.sim.cell import SimulatedCell
    from hsc.system import system_from_layout

    text = resources.files("hsc.data").joinpath("paper_scene.toml").read_text()
    assert "[object.cube]" in text and "[object.parallelepiped]" in text
    text = text.replace("[object.cube]", "[object.brick]").replace("[object.parallelepiped]", "[object.post]")
    path = tmp_path_factory.mktemp("renamed") / "cell.toml"
    path.write_text(text + '\n[roles]\ngrasp = "brick"\ntarget = "post"\n')
    return SimulatedCell(system_from_layout(load_layout(path)))


def test_renamed_objects_carry_the_tags_of_their_roles(cell) -> None:
    model = cell.plant.model
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)}
    assert "obj/post/tag/plate" in names and "obj/brick/tag/plate" in names
    layout = cell.plant.system.layout
    target, grasp = scene_tag_detector(layout), scene_tag_detector(layout, "grasp")
    assert (target.tag_id, target.size) == (0, 0.032) and (grasp.tag_id, grasp.size) == (1, 0.04)
    with pytest.raises(InvalidParameter, match="role"):
        scene_tag_detector(layout, "parallelepiped")  # roles, not names


def test_the_target_is_detected_under_its_new_name(cell) -> None:
    from hsc.sim.render import render

    cell.reset()
    plant = cell.plant
    calibration = render_calibration(plant.model, 320, 240)
    image = render(plant, "B_camera", 320, 240)
    truth = project_point(plant.camera_pose(), plant.state().object_poses["post"][:3, 3])
    tag = scene_tag_detector(plant.system.layout).detect(image, calibration)
    assert tag.status is DetectionStatus.SEEN
    assert calibration.fx * math.hypot(tag.x - truth.x, tag.y - truth.y) < 1.0
    source = SimVision("tag").source(cell)  # B's camera follows the target role
    assert (source.target, source.object_a) == ("post", "brick")
