"""Arm B's tasks as a list (hsc.control.autonomous): the built-in list is eq 7 as before, a task
added in its own file is stacked under it, and H is descended in the null space of both."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import hsc
from hsc.control.autonomous import BUILTIN_B_TASKS, VisualServoTask, autonomous_arm_command, stacked_task_command
from hsc.control.kinematic_utils import damped_inverse
from hsc.errors import InvalidConfiguration

sys.path.insert(0, str(Path(__file__).resolve().parent))
from extra_b_task import CameraHeightTask  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    system = hsc.paper_system()
    q_a, q_b = system.configuration("pregrasp")
    kin_b = system.arm_b.kinematics(q_b)
    box = system.layout.objects["parallelepiped"].position
    grad_b = system.cost.value_and_grad(q_a, q_b)[2]
    from hsc.control import _kinematic_kernels
    from hsc.vision import CameraIntrinsics, Feature, project_optical_xyz

    X, Y, Z = _kinematic_kernels.to_frame(kin_b.T_world_tool, np.asarray(box, dtype=float)).tolist()
    x, y, Z, status = project_optical_xyz(X, Y, Z, CameraIntrinsics())
    return system, q_a, q_b, kin_b, Feature(x, y, Z, status), grad_b


def test_the_stacked_form_of_the_built_in_task_is_eq7(scene):
    system, _, _, kin_b, feature, grad_b = scene
    params = system.params.control
    fused = autonomous_arm_command(feature, kin_b, grad_b, system.arm_b.qdot_max, params, 0.2)
    stacked = stacked_task_command(BUILTIN_B_TASKS, feature, kin_b, grad_b, system.arm_b.qdot_max, params, 0.2)
    np.testing.assert_allclose(stacked.qdot, fused.qdot, atol=1e-12)
    np.testing.assert_allclose(stacked.null_projector, fused.null_projector, atol=1e-12)
    assert stacked.status == fused.status


def test_a_task_in_its_own_file_is_stacked_and_h_descends_in_both_null_spaces(scene):
    system, _, _, kin_b, feature, grad_b = scene
    params = system.params.control
    tasks = [VisualServoTask(), CameraHeightTask(kin_b.T_world_tool[2, 3] + 0.05)]
    qmax = np.full(system.arm_b.dof, 1e3)  # no velocity scaling: the law as written
    out = autonomous_arm_command(feature, kin_b, grad_b, qmax, params, 0.2, tasks)
    # the oracle, typed here: M = [L_s J_B; J_z], e = [s_d - s; dz], qdot = k_B1 M^+ e - k_B2 (I - M^+ M) grad H
    J_s, e_s = VisualServoTask().jacobian_and_error(feature, kin_b, params)
    M = np.vstack([J_s, kin_b.J_tool[2:3]])
    e = np.concatenate([e_s, [0.05]])
    M_inv, _ = damped_inverse(M, params.damping_threshold, params.damping_max)
    P = np.eye(system.arm_b.dof) - M_inv @ M
    np.testing.assert_allclose(out.qdot, params.k_B1 * M_inv @ e - 0.2 * P @ grad_b, atol=1e-12)
    # both tasks move as wanted, and the H descent does not disturb either
    np.testing.assert_allclose(M @ out.qdot, params.k_B1 * e, atol=1e-9)
    np.testing.assert_allclose(M @ (P @ grad_b), 0.0, atol=1e-9)


def test_the_controller_takes_the_list_and_refuses_a_malformed_task(scene):
    system, q_a, q_b, kin_b, feature, grad_b = scene
    box = system.layout.objects["parallelepiped"].position
    cube = system.layout.objects["cube"].position
    obs = hsc.Observation(q_a, q_b, object_a=cube, target_b=box)
    plain = hsc.SharedController(system, hsc.Condition.parse("SHR")).step(obs, np.zeros(6))
    height = kin_b.T_world_tool[2, 3] + 0.05
    both = hsc.SharedController(system, hsc.Condition.parse("SHR"),
                                b_tasks=[VisualServoTask(), CameraHeightTask(height)]).step(obs, np.zeros(6))
    assert np.linalg.norm(both.qdot_b - plain.qdot_b) > 1e-4  # the added task acts
    z_rate = float(kin_b.J_tool[2] @ both.qdot_b_law)
    assert z_rate > 0.0  # upward, toward the wanted height

    class Broken:
        name = "broken"

        def jacobian_and_error(self, feature, kin_b, params):
            return np.zeros((1, 5)), np.zeros(1)

    with pytest.raises(InvalidConfiguration, match=r"B task broken: Jacobian must be \(m, 6\)"):
        stacked_task_command([Broken()], feature, kin_b, grad_b, system.arm_b.qdot_max, system.params.control, 0.2)
