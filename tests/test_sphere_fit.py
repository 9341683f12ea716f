"""Sphere models fitted to vendor collision meshes: coverage, counts, the check at load time."""

from __future__ import annotations

import logging
import struct

import numpy as np
import pytest
from vendor_robots import TOOLS, vendor_urdf

import hsc
from hsc.sphere_fit import coverage, fit_mesh, outside_distance
from hsc.spheres import LinkSpheres, SphereModel
from hsc.urdf_model import UrdfModel, resolve_uri


@pytest.fixture(scope="module", params=["ur5", "panda"])
def vendor_arm(request):
    return request.param, hsc.Arm.from_urdf(vendor_urdf(request.param), tool_frame=TOOLS[request.param])


def test_vendor_meshes_are_covered(vendor_arm):
    name, arm = vendor_arm
    assert arm.sphere_coverage, "the coverage check ran at load time"
    # the target: no sampled surface point more than 5 mm outside; the fit contains every triangle
    for link, c in arm.sphere_coverage.items():
        assert c.points >= 2000, link
        assert c.worst_outside <= 1e-6 and c.outside_share == 0.0, (link, c)
    # every mesh link got spheres and the count stays within the cost budget (bench_cost.py --vendor)
    mesh_links = [k for k, v in arm.urdf.link_shapes().items() if any(s.kind == "mesh" for s in v)]
    assert set(mesh_links) <= {ls.link for ls in arm.sphere_model.links}
    assert arm.sphere_model.count <= {"ur5": 40, "panda": 80}[name]


def test_coverage_measures_points_outside():
    shapes = UrdfModel.load(vendor_urdf("ur5")).link_shapes()
    arm = hsc.Arm.from_urdf(vendor_urdf("ur5"), tool_frame="tool0")
    full = {ls.link: (ls.centres, ls.radii) for ls in arm.sphere_model.links}
    shrunk = {k: (c, r - 0.01) for k, (c, r) in full.items()}
    report = coverage(shapes, shrunk)
    # 1 cm thinner spheres: points outside, by at most 1 cm
    assert report["upper_arm_link"].outside_share > 0.005
    assert 0.0 < report["upper_arm_link"].worst_outside <= 0.01 + 1e-9
    assert outside_distance(np.array([[2.0, 0, 0]]), np.zeros((1, 3)), np.array([0.5]))[0] == pytest.approx(1.5)


def test_thin_spheres_are_warned_about(tmp_path, caplog):
    arm = hsc.Arm.from_urdf(vendor_urdf("panda"), tool_frame="panda_hand_tcp")
    thin = SphereModel(tuple(LinkSpheres(ls.link, ls.centres, 0.5 * ls.radii) for ls in arm.sphere_model.links))
    with caplog.at_level(logging.WARNING, logger="hsc.arm"):
        again = hsc.Arm.from_urdf(vendor_urdf("panda"), tool_frame="panda_hand_tcp", spheres=thin)
    assert any("panda_link4" in r.message and "outside its spheres" in r.message for r in caplog.records)
    assert again.sphere_coverage["panda_link4"].worst_outside > 0.005


def _box_stl(path, half):
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    data = bytearray(80) + struct.pack("<I", len(tris))
    for t in tris:
        v = corners[list(t)]
        n = np.cross(v[1] - v[0], v[2] - v[0])
        data += struct.pack("<12fH", *n, *v.ravel(), 0)
    path.write_bytes(bytes(data))
    return corners, np.array(tris)


def test_fit_contains_a_long_box_and_its_reach_is_bounded(tmp_path):
    vertices, faces = _box_stl(tmp_path / "box.stl", np.array([0.03, 0.03, 0.2]))
    fitted = fit_mesh(vertices, faces, resolution=0.02)
    assert 2 <= len(fitted.radii) <= 8
    rng = np.random.default_rng(1)
    # points on the faces, and the corners: all inside the union
    pts = rng.uniform(-1, 1, (5000, 3)) * [0.03, 0.03, 0.2]
    axis = rng.integers(0, 3, 5000)
    pts[np.arange(5000), axis] = np.sign(pts[np.arange(5000), axis]) * np.array([0.03, 0.03, 0.2])[axis]
    assert outside_distance(np.vstack([pts, vertices]), fitted.centres, fitted.radii).max() <= 1e-12
    # the spheres do not balloon: none is as large as the box's half-diagonal
    assert fitted.radii.max() < 0.5 * np.linalg.norm([0.06, 0.06, 0.4])


def test_mesh_urdf_with_relative_mesh_and_missing_mesh(tmp_path):
    _box_stl(tmp_path / "link.stl", np.array([0.04, 0.04, 0.15]))
    urdf = """<robot name="m"><link name="base"/>
      <link name="arm"><collision><origin xyz="0 0 0.15"/><geometry><mesh filename="{f}"/></geometry></collision>
      <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="tool"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="t" type="fixed"><parent link="arm"/><child link="tool"/><origin xyz="0 0 0.3"/></joint></robot>"""
    (tmp_path / "r.urdf").write_text(urdf.format(f="link.stl"))
    arm = hsc.Arm.from_urdf(tmp_path / "r.urdf", tool_frame="tool")
    assert arm.sphere_coverage["arm"].worst_outside <= 1e-6
    centres = arm.sphere_model.links[0].centres
    assert arm.sphere_model.links[0].link == "arm" and 0.0 < centres[:, 2].min() < centres[:, 2].max() < 0.3
    (tmp_path / "bad.urdf").write_text(urdf.format(f="package://nowhere/link.stl"))
    with pytest.raises(hsc.ModelError, match="package 'nowhere' not found"):
        hsc.Arm.from_urdf(tmp_path / "bad.urdf", tool_frame="tool")
    assert resolve_uri("file://" + str(tmp_path / "link.stl"), tmp_path) == tmp_path / "link.stl"


def test_hsc_spheres_command_writes_model_picture_and_report(tmp_path, capsys):
    from hsc.cli import main

    out = tmp_path / "ur5.toml"
    assert main(["spheres", str(vendor_urdf("ur5")), "--tool", "tool0", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "upper_arm_link" in text and "outside [%]" in text
    assert SphereModel.load(out).count == hsc.Arm.from_urdf(vendor_urdf("ur5"), tool_frame="tool0").sphere_model.count
    assert (tmp_path / "ur5.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["spheres", str(vendor_urdf("ur5")), "--tool", "nope", "--out", str(out)]) == 2
    assert "tool frame 'nope' not found" in capsys.readouterr().err
