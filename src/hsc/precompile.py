"""Compile the Numba kernels once, into their on-disk cache (``hsc compile``; ``make`` runs it at install).

The kernels are compiled with ``cache=True``: the first process that calls one compiles it
(some 15-20 s for all of them on one core) and writes the machine code next to the source (or
into ``NUMBA_CACHE_DIR``); every later process loads it in well under a second. Running this
right after installing moves that one-off cost out of the first trial or robot session.
"""

from __future__ import annotations

import logging
import time

import numpy as np

_log = logging.getLogger(__name__)


def compile_controller() -> None:
    """Every kernel of ``SharedController.step`` (cost, laws, cue, stiffness bound, limits), in each mode,
    and the two the tick does not reach: the energy tank a real device's loop runs per sample
    (``EnergyTank.render``) and the public barrier (``hsc.costs.barrier``)."""
    import hsc
    from hsc.costs import barrier
    from hsc.params import JointLimitParams
    from hsc.tank import EnergyTank

    EnergyTank().render(np.zeros(6), np.zeros(6), 0.01)
    barrier(np.ones(2), JointLimitParams())

    system = hsc.paper_system()
    objects = system.layout.objects if system.layout is not None else {}
    for condition, configuration in (("SHR", "home"), ("SHR", "pregrasp"), ("THR", "home")):
        controller = hsc.SharedController(system, hsc.Condition.parse(condition))
        q_a, q_b = system.configuration(configuration)
        observation = hsc.Observation(q_a, q_b, objects["cube"].position, objects["parallelepiped"].position)
        for _ in range(3):
            controller.step(observation, np.full(6, 0.01))
    # the cost's public curvature API: grad_qA H at other configurations of A, and the analytic products
    q_a, q_b = system.configuration("home")
    kin_b = system.arm_b.kinematics(q_b)
    system.cost.grad_a_at(q_a, kin_b)
    system.cost.grad_a_at_many(np.array([q_a, q_a]), kin_b)
    system.cost.hessian_a_times(system.arm_a.kinematics(q_a), kin_b, np.eye(6)[:, :2], skip=1e-12)


def compile_simulation() -> None:
    """The participant's, the simulated device's and the plant's kernels: a short trial per condition kind."""
    from hsc.trial import run_trial

    for condition in ("SHR", "THR", "S"):
        run_trial(condition, subject=0, seed=0, timeout=0.2)


def compile_all() -> dict[str, float]:
    """Compile what the installed extras can run; returns the seconds each part took."""
    from hsc.extras import missing_modules

    took = {}
    start = time.perf_counter()
    compile_controller()
    took["controller"] = time.perf_counter() - start
    if not missing_modules("sim"):
        start = time.perf_counter()
        compile_simulation()
        took["simulation"] = time.perf_counter() - start
    else:
        _log.info("the [sim] extra is not installed: the simulation's kernels compile on first use")
    return took
