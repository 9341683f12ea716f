"""Ground-truth contact bookkeeping of the plant (paper sec. IV-B counts A-B collisions).

An A-B collision is a MuJoCo contact between any geom of arm A and any geom of arm B: the real
collision geometry (URDF primitives), not the sphere model of the cost H. Contacts are sampled
after every physics step and counted as *events* per arm pair: the rising edge of "A and B
touch somewhere". A contact that persists over consecutive physics steps (even if it moves from
one pair of links to another) is one event. Touching again after a separation shorter than the
merge gap (``CONTACT_MERGE_TIME``, 0.1 s by default) continues the same event: a link scraping
along the other arm with tremor makes and breaks contact every few milliseconds, which an
observer counts as one collision. After a longer separation, touching again is a new event
(``merge_steps = 0`` counts every rising edge). Arms touching at ``reset`` count as one event in
the first step.

"A and B touch" is read from the scene's A-B contact sensor (:mod:`hsc.sim.mjcf`), which MuJoCo
fills from the same contact list in every step; :func:`ab_touching` is the equivalent scan of
``mjData.contact`` with the scene's geom owners (used when a scene has no such sensor).
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np

from hsc.sim.scene import OWNER_A, OWNER_B, Scene

CONTACT_MERGE_TIME = 0.1  # [s] separations shorter than this do not end an A-B collision event
_AB = OWNER_A * OWNER_B  # product of the owners of an A-B geom pair (1 * 2); A-A gives 1, B-B 4


class ContactMonitor:
    """Counts A-B contact events over physics steps; call :meth:`sample` after each ``mj_step``,
    let :meth:`advance` run the steps, or :meth:`count` the sensor a rollout recorded per step."""

    def __init__(self, scene: Scene, merge_steps: int = 0) -> None:
        if isinstance(merge_steps, bool) or not isinstance(merge_steps, int) or merge_steps < 0:
            raise ValueError(f"merge_steps must be an int >= 0, got {merge_steps!r}")
        self._owner = scene.geom_owner
        self._adr = scene.ab_contact_adr
        self.merge_steps = merge_steps  # physics steps of separation that still continue an event
        self.reset()

    def reset(self) -> None:
        self.in_contact = False
        self.events = 0
        self._apart = self.merge_steps + 1  # physics steps since A and B last touched

    def touching(self, data: mujoco.MjData) -> bool:
        """Whether A and B touch in the contacts of ``data``."""
        if self._adr >= 0:
            return bool(data.sensordata[self._adr] > 0.0)
        return ab_touching(data, self._owner)

    def sample(self, data: mujoco.MjData) -> bool:
        """Update from the contacts of ``data``; True when a new event started."""
        return self.count((self.touching(data),)) > 0

    def count(self, touching: Iterable[bool | np.bool_]) -> int:
        """Update from whether A and B touch after each of consecutive physics steps (e.g. the
        A-B contact sensor recorded by a rollout); the new events."""
        apart, merge = self._apart, self.merge_steps
        now: bool | np.bool_ = self.in_contact
        started = 0
        for now in touching:
            if now:
                if apart > merge:
                    started += 1
                apart = 0
            else:
                apart += 1
        self._apart = apart
        self.in_contact = bool(now)
        self.events += started
        return started

    def advance(self, model: mujoco.MjModel, data: mujoco.MjData, nstep: int) -> int:
        """``nstep`` calls of ``mj_step``, each followed by :meth:`sample`; the new events."""
        if self._adr < 0:
            before = self.events
            for _ in range(nstep):
                mujoco.mj_step(model, data)
                self.sample(data)
            return self.events - before
        found = data.sensordata  # a view of mjData: every step writes the sensor into it
        adr, step = self._adr, mujoco.mj_step
        touching = []
        for _ in range(nstep):
            step(model, data)
            touching.append(found[adr] > 0.0)
        return self.count(touching)


def ab_touching(data: mujoco.MjData, geom_owner: np.ndarray) -> bool:
    """True when ``data.contact`` holds a contact between a geom of A and a geom of B."""
    if not data.ncon:
        return False
    owners = geom_owner[data.contact.geom]
    return bool(np.any(owners[:, 0] * owners[:, 1] == _AB))


def ab_contact_bodies(model: mujoco.MjModel, data: mujoco.MjData, scene: Scene,
                      body_names: tuple[str, ...] | None = None) -> tuple[tuple[str, str], ...]:
    """Sorted (A body, B body) name pairs in contact now, e.g. ``("A/gripper_body", "B/camera_body")``.

    ``body_names``: the body name of every geom (:func:`geom_body_names`), to skip the look-ups."""
    if not data.ncon:
        return ()
    geoms = data.contact.geom
    owners = scene.geom_owner[geoms]
    ab = owners[:, 0] * owners[:, 1] == _AB
    if not ab.any():
        return ()
    names = body_names if body_names is not None else geom_body_names(model)
    pairs = set()
    for (g1, g2), o1 in zip(geoms[ab].tolist(), owners[ab, 0].tolist(), strict=True):
        a, b = (g1, g2) if o1 == OWNER_A else (g2, g1)
        pairs.add((names[a], names[b]))
    return tuple(sorted(pairs))


def geom_body_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The name of the body of every geom, indexed by geom id."""
    return tuple(model.body(int(b)).name for b in model.geom_bodyid)


def touches(data: mujoco.MjData, geom: int, others: np.ndarray) -> bool:
    """True when ``geom`` is in contact with any geom of ``others``."""
    if not data.ncon or len(others) == 0:
        return False
    g = data.contact.geom
    return bool(np.any(((g[:, 0] == geom) & np.isin(g[:, 1], others)) | ((g[:, 1] == geom) & np.isin(g[:, 0], others))))
