"""Spheres that touch the environment at every configuration (a base column, a shoulder) leave h_E.

h_E (the environment term of H, docs/parameters.md) is a barrier on the distance of each sphere
to each obstacle. A sphere that reaches into an obstacle (the floor, mostly) at every configuration
(one on the first moving link, turning about a vertical axis just above the floor) would make
h_E a constant and set its violated flag everywhere, so the cost would say nothing about the
environment. Such spheres are found by sampling: ``samples`` configurations uniform within the
joint limits (seed 0) plus the zero configuration clamped into them; a sphere that penetrates an
obstacle (signed distance of its centre below its radius) at all of them is taken out of h_E.
The exclusion is per sphere, so the rest of such a link still keeps its distance; it is logged
and kept per link (sphere counts) in ``arm.environment_auto_excluded``. Base-link spheres never
enter h_E (they cannot move), so they are not tested.
"""

from __future__ import annotations

import logging

import numpy as np

from hsc.arm import Arm
from hsc.environment import Environment

log = logging.getLogger(__name__)


def spheres_always_touching(arm: Arm, environment: Environment, samples: int = 64, seed: int = 0) -> np.ndarray:
    """Mask (S,) of spheres in h_E that penetrate an obstacle at every sampled configuration."""
    always = arm.sphere_in_environment.copy()
    if not environment.obstacles or not always.any():
        return np.zeros_like(always)
    rng = np.random.default_rng(seed)
    lo, hi = arm.sampling_bounds()
    for q in [np.clip(np.zeros(arm.dof), lo, hi), *rng.uniform(lo, hi, (samples, arm.dof))]:
        distance, _ = environment.signed_distances(arm.kinematics(q).sphere_centres)
        always &= (distance < arm.sphere_radii[None, :]).any(axis=0)
        if not always.any():
            break
    return always


def exclude_always_touching(arm: Arm, environment: Environment) -> dict[str, int]:
    """Take the spheres of :func:`spheres_always_touching` out of h_E; log and record them per link."""
    mask = spheres_always_touching(arm, environment)
    counts: dict[str, int] = {}
    for link, hit in zip(arm.sphere_links, mask, strict=True):
        if hit:
            counts[link] = counts.get(link, 0) + 1
    if counts:
        arm.sphere_in_environment = arm.sphere_in_environment & ~mask
        log.info("arm %s: spheres in an obstacle at every configuration, left out of h_E: %s", arm.name,
                 ", ".join(f"{link} ({n} of {arm.sphere_links.count(link)})" for link, n in counts.items()))
    arm.environment_auto_excluded = counts
    return counts
