"""Sphere models: the envelope encloses each capsule, the reported gap is right, storage."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hsc
from hsc.robots import ROBOTS_DIR
from hsc.spheres import Capsule, capsule_gap, discretise_capsule, spheres_from_urdf


@pytest.mark.parametrize("length,radius,spacing",
                         [(0.4, 0.07, 1.0), (0.05, 0.05, 1.0), (0.3, 0.02, 0.5), (0.0, 0.03, 1.0)])
def test_capsule_spheres_enclose_capsule(length, radius, spacing):
    cap = Capsule("l", np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.0, length]) + [0.1 * length, 0, 0], radius)
    spheres = discretise_capsule(cap, spacing)
    rng = np.random.default_rng(0)
    axis = cap.end - cap.start
    # random points inside the capsule must be inside some sphere
    t = rng.uniform(0, 1, (4000, 1))
    direction = rng.normal(size=(4000, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    pts = cap.start + t * axis + direction * radius * rng.uniform(0, 1, (4000, 1)) ** (1 / 3)
    inside = (np.linalg.norm(pts[:, None, :] - spheres.centres[None], axis=2) <= spheres.radii[None] + 1e-12).any(1)
    assert inside.all()
    n = len(spheres.radii) - 1
    if length > 0:
        expected_gap = math.sqrt(radius**2 + (np.linalg.norm(axis) / (2 * n)) ** 2) - radius
        assert spheres.radii[0] - radius == pytest.approx(expected_gap)
        assert capsule_gap(cap, spheres) == pytest.approx(expected_gap, rel=1e-3)
        assert np.linalg.norm(axis) / n <= spacing * radius + 1e-12


def test_shipped_sphere_files_match_generation():
    for name in ("viper850", "viper650"):
        generated = spheres_from_urdf((ROBOTS_DIR / f"{name}.urdf").read_text()).model
        stored = hsc.SphereModel.load(ROBOTS_DIR / f"{name}_spheres.toml")
        assert [ls.link for ls in stored.links] == [ls.link for ls in generated.links]
        for a, b in zip(stored.links, generated.links, strict=True):
            assert np.allclose(a.centres, b.centres, atol=1e-8) and np.allclose(a.radii, b.radii, atol=1e-8)


def test_paper_models_cover_gripper_and_camera_with_small_gaps():
    a = spheres_from_urdf((ROBOTS_DIR / "viper850.urdf").read_text())
    b = spheres_from_urdf((ROBOTS_DIR / "viper650.urdf").read_text())
    assert {"gripper_body", "finger_left", "finger_right"} <= set(a.worst_gap_per_link)
    assert "camera_body" in b.worst_gap_per_link
    assert max(a.worst_gap_per_link.values()) < 0.015 and max(b.worst_gap_per_link.values()) < 0.015


def test_segment_rule_for_urdf_without_geometry(seven_dof_system):
    arm = seven_dof_system.arm_a
    assert len(arm.sphere_radii) > 7
    assert np.allclose(arm.sphere_radii[arm.sphere_radii > 0].min(), arm.sphere_radii.min())


def test_round_trip_and_malformed_files(tmp_path):
    model = spheres_from_urdf((ROBOTS_DIR / "viper650.urdf").read_text()).model
    path = tmp_path / "s.toml"
    model.save(path)
    again = hsc.SphereModel.load(path)
    assert again.count == model.count
    for text, message in (("[[sphere]]\nlink = 'a'\ncentre = [0, 0]\nradius = 0.1\n", "centre"),
                          ("[[sphere]]\nlink = 'a'\ncentre = [0, 0, 0]\nradius = -0.1\n", "radius"),
                          ("[[sphere]]\ncentre = [0, 0, 0]\nradius = 0.1\n", "needs link"),
                          ("spacing = 1.0\n", "no \\[\\[sphere\\]\\]"),
                          ("[[sphere\n", "cannot read")):
        path.write_text(text)
        with pytest.raises(hsc.ModelError, match=message):
            hsc.SphereModel.load(path)
    path.write_text("[[sphere]]\nlink = 'no_such_link'\ncentre = [0, 0, 0]\nradius = 0.1\n")
    with pytest.raises(hsc.ModelError, match="no_such_link"):
        hsc.Arm.from_urdf(ROBOTS_DIR / "viper650.urdf", tool_frame="camera_optical", spheres=path)
