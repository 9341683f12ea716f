"""The objects' tags are visual only: the plant's physics is that of the scene without them, bit for bit
(MuJoCo's body sizes, the sleep test's length scale, are recomputed without the tag geoms)."""

from __future__ import annotations

import numpy as np
import pytest

import hsc
from hsc.sim.body_size import body_sizes


@pytest.fixture(scope="module")
def plants():
    from hsc.sim import Plant

    tagged = Plant(hsc.paper_system())
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("hsc.sim.mjcf._markers", lambda *args, **kwargs: None)
        plain = Plant(hsc.paper_system())
    return tagged, plain


def test_body_sizes_follow_mujocos_rule_bit_for_bit(plants) -> None:
    tagged, _ = plants
    raw = tagged.scene.spec.compile()  # the compiler's own figures, tags included
    size = body_sizes(raw)
    rotational = raw.dof_length != 1.0
    assert rotational.sum() >= 12 + 6  # the arms' hinges and the two objects' rotations
    assert np.array_equal(size[raw.dof_bodyid[rotational]], raw.dof_length[rotational])
    assert sum(size[b] / (raw.nbody - 1) for b in range(1, raw.nbody)) == raw.stat.meansize


def test_tags_leave_the_physics_alone(plants) -> None:
    tagged, plain = plants
    assert tagged.model.ngeom > plain.model.ngeom + 30  # the tags are there
    assert np.array_equal(tagged.model.dof_length, plain.model.dof_length)
    assert tagged.model.stat.meansize == plain.model.stat.meansize
    cube = tagged.scene.objects["cube"].body
    assert tagged.scene.spec.compile().dof_length[tagged.model.body_dofadr[cube] + 3] > \
        tagged.model.dof_length[tagged.model.body_dofadr[cube] + 3] + 0.01  # what MuJoCo alone would give
    # the objects settle and fall asleep on the belt step for step as without tags
    states = []
    for plant in (tagged, plain):
        q_a, q_b = plant.system.configuration("home")
        plant.reset(q_a, q_b)
        trace = []
        for k in range(150):
            plant.step(np.full(6, 0.05 if k < 50 else 0.0), np.zeros(6), False)
            trace.append(np.concatenate([plant.data.qpos, plant.data.qvel]))
        states.append((np.array(trace), plant.data.tree_asleep.copy()))
    assert np.array_equal(states[0][0], states[1][0])
    assert np.array_equal(states[0][1], states[1][1])
