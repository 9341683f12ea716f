"""The participant's clutch (hsc.operator.clutch): it engages beyond the comfort radius (or angle) only
on an outward stroke, plans a minimum-jerk return past the centre, releases at the return point when
the handle is nearly still (or gives up), and braces for the cue fading back in."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hsc.devices.master_dynamics import MasterDevice
from hsc.operator.clutch import (
    CLUTCH_GIVE_UP,
    CLUTCH_MIN_DURATION,
    CLUTCH_PEAK_SPEED,
    CLUTCH_RELEASE_DISTANCE,
    CLUTCH_RELEASE_SPEED,
    CLUTCH_RETURN,
    CLUTCH_TRACKING_GAIN,
    Clutch,
)
from hsc.operator.hand import Hand
from hsc.operator.subject import sample_subject

RADIUS, ANGLE = 0.05, 0.4  # [m], [rad] comfort radius and angle of the tests


def _hand(device: MasterDevice) -> Hand:
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0)
    hand = Hand(profile, np.random.default_rng(0))
    hand.reset(device.position, device.rotation)
    return hand


def test_engages_beyond_the_comfort_radius_on_an_outward_stroke_only() -> None:
    clutch = Clutch(RADIUS, ANGLE)
    out = np.array([1.0, 0.0, 0.0])
    push = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert not clutch.wants_to_engage(0.99 * RADIUS * out, np.zeros(3), push)  # inside
    assert clutch.wants_to_engage(1.01 * RADIUS * out, np.zeros(3), push)  # outside, pushing out
    assert not clutch.wants_to_engage(1.01 * RADIUS * out, np.zeros(3), -push)  # outside, coming back
    turn = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    z = np.array([0.0, 0.0, 1.0])
    assert not clutch.wants_to_engage(np.zeros(3), 0.99 * ANGLE * z, turn)
    assert clutch.wants_to_engage(np.zeros(3), 1.01 * ANGLE * z, turn)
    assert not clutch.wants_to_engage(np.zeros(3), 1.01 * ANGLE * z, -turn)


def test_return_goes_past_the_centre_against_the_stroke_in_minimum_jerk_time() -> None:
    device = MasterDevice()
    device.reset(position=np.array([RADIUS, 0.0, 0.0]))
    hand = _hand(device)
    clutch = Clutch(RADIUS, ANGLE)
    stroke = np.array([0.06, 0.08, 0.0, 0.0, 0.0, 0.0])  # direction (0.6, 0.8, 0)
    clutch.engage(hand, stroke, np.zeros(6), t=1.0)
    assert clutch.engaged and clutch.count == 1
    x_return, R_return = clutch.return_pose
    np.testing.assert_allclose(x_return, -CLUTCH_RETURN * RADIUS * np.array([0.6, 0.8, 0.0]), rtol=1e-12)
    np.testing.assert_array_equal(R_return, np.eye(3))  # no rotation in the stroke: none in the return
    amplitude = np.linalg.norm(x_return - hand.x_e)
    assert clutch.return_duration == pytest.approx(max(CLUTCH_MIN_DURATION, 1.875 * amplitude / CLUTCH_PEAK_SPEED))
    # halfway, the minimum-jerk rate 30 tau^2 - 60 tau^3 + 30 tau^4 = 1.875 / T along the path, plus the
    # tracking of the reference x0 + 0.5 A by the still hand
    clutch.follow(hand, device, 1.0 + 0.5 * clutch.return_duration)
    path = x_return - hand.x_e
    expected = 1.875 / clutch.return_duration * path + CLUTCH_TRACKING_GAIN * 0.5 * path
    np.testing.assert_allclose(hand.commanded_twist[:3], expected, rtol=1e-9)
    assert clutch.engaged  # not before the end of the return


def test_releases_at_the_return_point_when_still_or_gives_up() -> None:
    for where, speed, t_after, released in (
            ("there", 0.0, 0.01, True),
            ("there", 2.0 * CLUTCH_RELEASE_SPEED, 0.01, False),  # still moving
            ("away", 0.0, 0.01, False),  # not back yet
            ("away", 0.0, CLUTCH_GIVE_UP + 0.01, True)):  # too long: give up
        device = MasterDevice()
        device.reset(position=np.array([RADIUS, 0.0, 0.0]))
        hand = _hand(device)
        clutch = Clutch(RADIUS, ANGLE, force_fade_in=0.2)
        felt = np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
        clutch.engage(hand, np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]), felt, t=0.0)
        x_return, _ = clutch.return_pose
        position = x_return + ([0.5 * CLUTCH_RELEASE_DISTANCE, 0.0, 0.0] if where == "there"
                               else [4.0 * CLUTCH_RELEASE_DISTANCE, 0.0, 0.0])
        device.reset(position=position, twist=np.array([speed, 0.0, 0.0, 0.0, 0.0, 0.0]))
        clutch.follow(hand, device, clutch.return_duration + t_after)
        assert clutch.engaged is not released, (where, speed, t_after)
        if released:
            np.testing.assert_array_equal(hand.commanded_twist, np.zeros(6))
            x_before = hand.x_e
            for _ in range(300):  # past the fade-in: the brace has shifted the equilibrium by -f/K
                hand.wrench(device, 1e-3)
            np.testing.assert_allclose(hand.x_e - x_before, -felt[:3] / hand.stiffness[:3], atol=1e-12)
