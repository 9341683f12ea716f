"""Meshes in every format a description package uses (hsc.meshes, docs/sphere-models.md "Mesh
formats"): converted once, cached by content, Collada's unit applied and its up axis not, STL as it
is, bad input in one line naming the file and the link; frame names resolved by type
(hsc.frame_names)."""

from __future__ import annotations

import hashlib
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from vendor_robots import robots_dir

from hsc.cli import main
from hsc.errors import ModelError
from hsc.robots import ROBOTS_DIR
from hsc.urdf_model import UrdfModel

trimesh = pytest.importorskip("trimesh")
pytest.importorskip("collada")
pytest.importorskip("mujoco")

BOX = (0.2, 0.1, 0.05)  # [file units] the test mesh's edges along x, y, z


@pytest.fixture(autouse=True)
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("HSC_MESH_CACHE", str(folder))
    return folder


def _collada(path: Path, unit: str | None, up: str | None, offset: float = 0.0) -> Path:
    """A box (BOX, centred at x = ``offset``) written as Collada with the given <unit meter> and up axis."""
    box = trimesh.creation.box(extents=BOX)
    box.apply_translation([offset, 0.0, 0.0])
    text = trimesh.exchange.dae.export_collada(box).decode()
    head, rest = text.split("<asset>", 1)
    asset, tail = rest.split("</asset>", 1)
    asset = "".join(part for part in (f'<unit meter="{unit}" name="u"/>' if unit else "",
                                      f"<up_axis>{up}</up_axis>" if up else ""))
    path.write_text(head + "<asset>" + asset + "</asset>" + tail)
    return path


def _urdf(folder: Path, mesh: str, link: str = "l1", scale: str | None = None) -> Path:
    scaled = f' scale="{scale}"' if scale else ""
    text = f"""<robot name="r"><link name="base"/>
<link name="{link}"><collision><geometry><mesh filename="{mesh}"{scaled}/></geometry></collision></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="{link}"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>"""
    path = folder / "r.urdf"
    path.write_text(text)
    return path


def _extent(urdf: Path, link: str = "l1") -> np.ndarray:
    (shape,) = UrdfModel.load(urdf).link_shapes()[link]
    assert shape.vertices is not None
    return shape.vertices.max(axis=0) - shape.vertices.min(axis=0)


@pytest.mark.parametrize(("unit", "up", "factor"), [(None, None, 1.0), ("1", "Z_UP", 1.0), ("0.001", "Z_UP", 0.001),
                                                    ("0.0254", "Y_UP", 0.0254), ("1", "X_UP", 1.0)])
def test_collada_unit_is_applied_and_its_up_axis_is_not(tmp_path: Path, unit, up, factor) -> None:
    _collada(tmp_path / "box.dae", unit, up)
    extent = _extent(_urdf(tmp_path, "box.dae"))
    assert extent == pytest.approx(factor * np.array(BOX), rel=1e-6)  # x, y, z as written: never turned


def test_urdf_scale_applies_on_top_of_the_collada_unit(tmp_path: Path) -> None:
    _collada(tmp_path / "box.dae", "0.01", "Z_UP")
    extent = _extent(_urdf(tmp_path, "box.dae", scale="2 1 3"))
    assert extent == pytest.approx(0.01 * np.array(BOX) * [2, 1, 3], rel=1e-6)


def test_other_formats_convert_to_the_same_triangles(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=BOX)
    for suffix in ("ply", "off", "glb", "obj"):
        box.export(tmp_path / f"box.{suffix}")
        assert _extent(_urdf(tmp_path, f"box.{suffix}")) == pytest.approx(BOX, rel=1e-6), suffix
    ascii_stl = tmp_path / "ascii.stl"
    ascii_stl.write_bytes(trimesh.exchange.stl.export_stl_ascii(box).encode())
    assert _extent(_urdf(tmp_path, "ascii.stl")) == pytest.approx(BOX, rel=1e-6)  # MuJoCo reads binary STL only


def test_a_conversion_is_cached_by_content_and_made_once(tmp_path: Path, cache: Path, monkeypatch) -> None:
    from hsc import meshes

    source = _collada(tmp_path / "box.dae", "1", "Z_UP")
    first = meshes.mujoco_mesh(source, "here")
    digest = hashlib.sha256(meshes.CONVERSION.encode() + b"\0.dae\0" + source.read_bytes()).hexdigest()
    assert first == cache / f"{digest}.stl" and first.is_file()
    assert not list(cache.glob(".part-*"))  # written under a temporary name, then renamed

    def no_conversion(*args):
        raise AssertionError("converted again")

    monkeypatch.setattr(meshes, "read_triangles", no_conversion)
    copy = tmp_path / "other_name.dae"
    shutil.copy(source, copy)
    assert meshes.mujoco_mesh(copy, "here") == first  # same bytes, another name: the same conversion
    _collada(source, "0.5", "Z_UP")  # new bytes: a new conversion
    with pytest.raises(AssertionError, match="converted again"):
        meshes.mujoco_mesh(source, "here")


def test_binary_stl_and_obj_go_to_mujoco_as_they_are(tmp_path: Path, cache: Path) -> None:
    from hsc import meshes

    box = trimesh.creation.box(extents=BOX)
    stl, obj = tmp_path / "box.stl", tmp_path / "box.obj"
    box.export(stl)
    box.export(obj)
    before = stl.read_bytes()
    assert meshes.mujoco_mesh(stl, "here") == stl and meshes.mujoco_mesh(obj, "here") == obj
    assert stl.read_bytes() == before and not cache.exists()
    spec = UrdfModel.load(_urdf(tmp_path, "box.stl")).spec()
    assert [m.file for m in spec.meshes] == [str(stl)]  # MuJoCo reads the file itself


def test_the_paper_arms_have_no_meshes_to_convert(cache: Path) -> None:
    for name in ("viper850.urdf", "viper650.urdf"):
        model = UrdfModel.load(ROBOTS_DIR / name)
        assert model.has_collision_geometry() and not list(model.spec().meshes)
    assert not cache.exists()


@pytest.mark.parametrize(("name", "content", "message"), [
    ("missing.stl", None, "not found"),
    ("box.xyz1", b"1 2 3", "unknown mesh format '.xyz1'"),
    ("broken.dae", b"<COLLADA><library_geometries>", "not a Collada file"),
    ("empty.dae", b'<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" '
                  b'version="1.4.1"><asset><unit meter="1"/></asset></COLLADA>', "cannot read it as .dae"),
    ("bad_unit.dae", b'<COLLADA><asset><unit meter="-3"/></asset></COLLADA>', "must be > 0"),
    ("random.stl", bytes(range(256)) * 3, "not an STL file"),
    ("empty.stl", b"x" * 80 + struct.pack("<I", 0), "no triangles"),
    ("junk.ply", b"ply\nformat nonsense\n", "cannot read it as .ply"),
])
def test_bad_meshes_get_one_line_naming_the_file_and_the_link(tmp_path: Path, capsys, name, content, message) -> None:
    if content is not None:
        (tmp_path / name).write_bytes(content)
    urdf = _urdf(tmp_path, name, link="forearm")
    with pytest.raises(ModelError, match=message) as caught:
        UrdfModel.load(urdf).link_shapes()
    text = str(caught.value)
    assert "\n" not in text and name in text and "link 'forearm'" in text and str(urdf) in text
    assert main(["spheres", str(urdf), "--tool", "forearm", "--out", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and "link 'forearm'" in err


def test_a_mesh_mujoco_refuses_at_compile_is_named_with_its_link(tmp_path: Path) -> None:
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")  # MuJoCo wants 4 vertices
    with pytest.raises(ModelError, match=r"at least 4 vertices.*\(mesh .*flat\.obj of link 'l1'\)"):
        UrdfModel.load(_urdf(tmp_path, "flat.obj")).link_shapes()


# --- the package's own Collada files: why the up axis is not applied ---------------------------


def _package() -> Path:
    root = robots_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed")
    return root


def test_tiago_y_up_collision_meshes_coincide_with_their_stl_visuals_only_unturned() -> None:
    from hsc.meshes import collada_asset, read_triangles

    arm = _package() / "tiago_description" / "meshes" / "arm"
    for k in (1, 2, 3):
        dae = arm / f"arm_{k}_collision.dae"
        assert collada_asset(dae.read_bytes(), "x").up_axis == "Y_UP"
        vertices, _ = read_triangles(dae, "x")
        visual = np.asarray(trimesh.load(arm / f"arm_{k}.stl").vertices)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        assert lo == pytest.approx(visual.min(axis=0), abs=0.003) and hi == pytest.approx(visual.max(axis=0), abs=0.003)


def test_the_flying_arms_y_up_links_hold_their_child_joints_only_unturned() -> None:
    """The Y_UP meshes of hextilt and borinot contain the origins of their links' child joints as
    written; turned y -> z (what applying up_axis would do), some lie 4-15 cm outside."""
    import xml.etree.ElementTree as ET

    from hsc.meshes import collada_asset, read_triangles
    from hsc.urdf_model import resolve_uri

    turned = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    worst_turned = 0.0
    for urdf in ("hextilt_description/urdf/hextilt_flying_arm_5.urdf",
                 "borinot_description/urdf/borinot_flying_arm_2.urdf"):
        path = _package() / urdf
        root = ET.parse(path).getroot()
        children: dict[str, list[np.ndarray]] = {}
        for joint in root.findall("joint"):
            origin = joint.find("origin")
            xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
            children.setdefault(str(joint.find("parent").get("link")), []).append(xyz)  # type: ignore[union-attr]
        for link in root.findall("link"):
            mesh = link.find("collision/geometry/mesh")
            if mesh is None or link.get("name") not in children:
                continue
            file = resolve_uri(str(mesh.get("filename")), path.parent)
            assert collada_asset(file.read_bytes(), "x").up_axis == "Y_UP"
            vertices, _ = read_triangles(file, "x")
            for vs, bound in ((vertices, 1e-3), (vertices @ turned.T, None)):
                lo, hi = vs.min(axis=0), vs.max(axis=0)
                gap = max(float(np.linalg.norm(np.maximum(0, np.maximum(lo - c, c - hi))))
                          for c in children[str(link.get("name"))])
                if bound is not None:
                    assert gap <= bound, (urdf, link.get("name"))
                else:
                    worst_turned = max(worst_turned, gap)
    assert worst_turned > 0.04


# --- frame names ---------------------------------------------------------------------------------


def _chain_urdf(folder: Path, extra: str = "") -> Path:
    """A 6-joint arm whose fixed joint and tool link are both named "tool", and whose jaw joint and
    a link are both named "jaw"."""
    links = "".join(f'<link name="l{k}"><collision><geometry><box size="0.05 0.05 0.2"/></geometry></collision></link>'
                    for k in range(7))
    joints = "".join(f'<joint name="j{k}" type="revolute"><parent link="l{k - 1}"/><child link="l{k}"/>'
                     f'<origin xyz="0 0 0.2"/><axis xyz="{"0 0 1" if k % 2 else "0 1 0"}"/>'
                     '<limit lower="-2" upper="2" velocity="1" effort="1"/></joint>' for k in range(1, 7))
    tool = ('<link name="tool"/><joint name="tool" type="fixed"><parent link="l6"/><child link="tool"/>'
            '<origin xyz="0 0 0.1"/></joint>'
            '<link name="jaw"><collision><geometry><box size="0.02 0.02 0.05"/></geometry></collision></link>'
            '<link name="finger"/><joint name="jaw" type="prismatic"><parent link="tool"/><child link="finger"/>'
            '<axis xyz="1 0 0"/><limit lower="0" upper="0.04" velocity="0.1" effort="10"/></joint>'
            '<joint name="jaw_mount" type="fixed"><parent link="tool"/><child link="jaw"/>'
            '<origin xyz="0 0.05 0"/></joint>')
    path = folder / "arm.urdf"
    path.write_text(f'<robot name="arm">{links}{joints}{tool}{extra}</robot>')
    return path


def test_a_link_frame_wins_over_a_joint_frame_of_the_same_name(tmp_path: Path) -> None:
    from hsc.arm import Arm

    arm = Arm.from_urdf(_chain_urdf(tmp_path), tool_frame="tool")  # link and fixed joint "tool"
    assert arm.dof == 6
    T = arm.tool_pose(np.zeros(6))
    assert T[:3, 3] == pytest.approx([0.0, 0.0, 1.3])  # the tool link, 0.1 m past l6's origin
    # "jaw" names a link and the prismatic (locked) finger joint: the link's frame, no Pinocchio error
    assert arm.frame_pose(np.zeros(6), "jaw")[:3, 3] == pytest.approx([0.0, 0.05, 1.3])  # the link, 5 cm aside
    assert "jaw" in arm.sphere_links  # the sphere model's link "jaw" found by its link frame


def test_a_name_two_frames_share_with_no_link_among_them_is_refused_in_one_line() -> None:
    import pinocchio as pin

    from hsc.frame_names import frame_id

    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    model.addFrame(pin.Frame("f", joint, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("f", joint, 0, pin.SE3.Identity(), pin.FrameType.SENSOR))
    for _ in range(2):  # addFrame would return the first: two links of one name only come from outside
        model.frames.append(pin.Frame("l", joint, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    with pytest.raises(ModelError, match=r"^here: frame name 'f' is ambiguous: 2 frames, none a link's"):
        frame_id(model, "f", "here")
    with pytest.raises(ModelError, match=r"^here: frame name 'l' is ambiguous: 2 links carry it"):
        frame_id(model, "l", "here")
    with pytest.raises(ModelError, match=r"no frame 'nope'"):
        frame_id(model, "nope", "here")


def test_two_links_of_one_name_are_refused_in_one_line(tmp_path: Path, capsys) -> None:
    from hsc.arm import Arm

    urdf = _chain_urdf(tmp_path, extra='<link name="l3"/>')
    with pytest.raises(ModelError, match=r"link name 'l3' is ambiguous: 2 links carry it"):
        Arm.from_urdf(urdf, tool_frame="tool")
    assert main(["spheres", str(urdf), "--tool", "tool", "--out", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'l3' is ambiguous" in err


def test_collada_without_pycollada_says_what_to_install(tmp_path: Path, monkeypatch) -> None:
    from hsc import meshes

    real = meshes.find_spec
    monkeypatch.setattr(meshes, "find_spec", lambda name: None if name == "collada" else real(name))
    _collada(tmp_path / "box.dae", "1", "Z_UP")
    with pytest.raises(ModelError, match=r"link 'l1': mesh .*box\.dae: reading Collada meshes needs pycollada: pip "
                                         r"install 'haptic-shared-control\[sim\]'"):
        UrdfModel.load(_urdf(tmp_path, "box.dae")).link_shapes()
