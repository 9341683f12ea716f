"""One URDF model per arm (hsc.urdf_model): the file is read once and the same object serves the
arm (Pinocchio), its generated spheres and the MuJoCo plant; editors get copies of the parsed tree."""

from __future__ import annotations

from pathlib import Path

import pytest
from vendor_robots import vendor_urdf

from hsc.layout import load_layout
from hsc.robots import ROBOTS_DIR
from hsc.system import system_from_layout
from hsc.urdf_model import UrdfModel


def test_element_tree_is_a_copy_the_model_does_not_see_edited() -> None:
    urdf = UrdfModel.load(ROBOTS_DIR / "viper850.urdf")
    text, joints = urdf.text, urdf.joints()
    tree = urdf.element_tree()
    for joint in tree.findall("joint"):
        joint.set("type", "fixed")
    tree.remove(tree.findall("link")[-1])
    assert urdf.text == text and urdf.joints() == joints
    fresh = urdf.element_tree()
    assert [j.get("type") for j in fresh.findall("joint")] == [j.type for j in joints]
    assert len(fresh.findall("link")) == len(urdf.links)


def _count_urdf_reads(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Reads of URDF files, through the one reader of every file input (hsc.file_input)."""
    import hsc.file_input

    reads: dict[str, int] = {}
    original = hsc.file_input.read_input

    def counting(path: str | Path, *args: object, **kwargs: object) -> bytes:
        if Path(path).suffix == ".urdf":
            reads[Path(path).name] = reads.get(Path(path).name, 0) + 1
        return original(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(hsc.file_input, "read_input", counting)
    return reads


def _plant_arm_urdfs(system):  # the URDF models the plant's scene was generated from
    from hsc.sim.mjcf import ARM_PREFIXES, arm_spec

    assert system.layout is not None
    return tuple(arm_spec(table, prefix, arm).urdf for table, prefix, arm in
                 zip((system.layout.arm_a, system.layout.arm_b), ARM_PREFIXES, (system.arm_a, system.arm_b),
                     strict=True))


def test_the_paper_cell_reads_each_urdf_once_for_arm_spheres_and_plant(monkeypatch) -> None:
    pytest.importorskip("mujoco")
    from hsc.sim.plant import Plant

    layout = load_layout()
    reads = _count_urdf_reads(monkeypatch)
    system = system_from_layout(layout)
    plant = Plant(system)
    assert reads == {"viper850.urdf": 1, "viper650.urdf": 1}
    assert plant.model.nbody > 2
    urdf_a, urdf_b = _plant_arm_urdfs(system)
    assert urdf_a is system.arm_a.urdf and urdf_b is system.arm_b.urdf


def test_a_mounted_camera_is_read_once_and_the_plant_takes_the_arms_model(monkeypatch, tmp_path) -> None:
    pytest.importorskip("mujoco")
    ur5 = vendor_urdf("ur5")
    paper = (ROBOTS_DIR.parent / "data" / "paper_scene.toml").read_text()
    path = tmp_path / "cell.toml"
    path.write_text(paper.replace('urdf = "viper650.urdf"', f'urdf = "{ur5}"')
                    .replace('spheres = "viper650_spheres.toml"\n', "")
                    .replace('tool_frame = "camera_optical"', 'tool_frame = "tool0"\ncamera = "auto"')
                    .replace('flange_frame = "flange"\nbase_xyz = [0.2', 'base_xyz = [0.2'))
    layout = load_layout(path)
    reads = _count_urdf_reads(monkeypatch)
    system = system_from_layout(layout)
    urdf_a, urdf_b = _plant_arm_urdfs(system)
    assert reads == {"viper850.urdf": 1, ur5.name: 1}
    assert urdf_b is system.arm_b.urdf and "camera_optical" in urdf_b.links  # the mounted text, not the file's
    assert urdf_a is system.arm_a.urdf
