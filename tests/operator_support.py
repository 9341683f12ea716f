"""Shared set-up of the operator package's tests: a noise-free participant at the home configuration."""

from __future__ import annotations

import dataclasses

import numpy as np

import hsc
from hsc.devices.master_dynamics import MasterDevice
from hsc.operator import SimulatedOperator, sample_subject
from hsc.trial import STUDY_PARAMS

CUBE = np.array([-0.05, 0.0, 0.225])  # [m] the paper scene's cube centre (world)
TARGET_B = np.array([0.12, 0.03, 0.26])  # [m] a point for B's camera
HOME_TCP_DOWN = np.array([-0.25, -0.17, 0.473])  # [m] a TCP position above and beside the cube


def cube_pose(yaw: float = 0.0) -> np.ndarray:
    """The cube's pose (4, 4, world), turned by ``yaw`` [rad] about z."""
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = CUBE
    return T


def tcp_down(position: np.ndarray) -> np.ndarray:
    """A TCP pose (4, 4, world) pointing down (z_G = -z) at ``position``."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = position
    return T


def still_operator(condition: str = "T", **changes: float) -> tuple[SimulatedOperator, hsc.Command, MasterDevice]:
    """An operator (noise-free subject 0 with ``changes``) looking along +y, its device, and the
    command of the home configuration."""
    system = hsc.paper_system(STUDY_PARAMS)
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0, **changes)
    controller = hsc.SharedController(system, hsc.Condition.parse(condition))
    device = MasterDevice(controller.device)
    operator = SimulatedOperator(profile, condition, device=controller.device,
                                 line_of_sight=np.array([0.0, 1.0, 0.0]))
    operator.reset(device)
    q_a, q_b = system.configuration("home")
    command = controller.step(hsc.Observation(q_a, q_b, CUBE, TARGET_B), np.zeros(6))
    return operator, command, device
