"""Spheres in the floor at every configuration leave h_E automatically, and are reported."""

from __future__ import annotations

import logging

import numpy as np
from vendor_robots import vendor_urdf

import hsc
import hsc.geometry
from hsc.environment import Environment, Plane
from hsc.floor_contact import spheres_always_touching


def test_paper_scene_keeps_every_sphere(system):
    for arm in (system.arm_a, system.arm_b):
        assert arm.environment_auto_excluded == {}
    assert int(system.arm_a.sphere_in_environment.sum()) == 34 and int(system.arm_b.sphere_in_environment.sum()) == 31


def test_ur5_shoulder_sphere_in_the_floor_is_left_out(caplog):
    floor = Environment((Plane("floor", np.zeros(3), np.array([0.0, 0.0, 1.0])),))
    arm = hsc.Arm.from_urdf(vendor_urdf("ur5"), tool_frame="tool0", name="A")
    other = hsc.Arm.from_urdf(vendor_urdf("panda"), tool_frame="panda_hand_tcp", name="B",
                              base_pose=hsc.geometry.pose_matrix(np.array([1.5, 0.0, 0.0]), np.zeros(3)))
    before = spheres_always_touching(arm, floor)
    assert before.any()
    with caplog.at_level(logging.INFO, logger="hsc.floor_contact"):
        system = hsc.DualArmSystem(arm, other, floor)
    assert "shoulder_link" in arm.environment_auto_excluded
    assert sum(arm.environment_auto_excluded.values()) == int(before.sum())
    assert any("left out of h_E" in r.message and "shoulder_link" in r.message for r in caplog.records)
    # arm raised (upper arm up): h_E of A is no longer violated, as it was for every configuration before
    q = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    assert not system.cost.evaluate_q(q, other.mid_configuration()).violated["environment_a"]
    kin = arm.kinematics(q)
    d, _ = floor.signed_distances(kin.sphere_centres)
    assert (d[0][before] < arm.sphere_radii[before]).all()  # the left-out spheres do touch there
