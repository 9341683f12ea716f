"""``hsc cost``: the breakdown of H at a configuration of a scene."""

from __future__ import annotations

import argparse
import json

import numpy as np

from hsc.cli.common import PARAMS_HELP, floats
from hsc.errors import HscError
from hsc.param_sets import resolve_params
from hsc.system import paper_system

EXAMPLES: dict[str, tuple[str, ...]] = {
    "cost": ("hsc cost --config pregrasp", "hsc cost --q-a 0,-0.5,0.3,0,0.6,0 --q-b -0.77,0.1,0.4,0,0.3,0 --json"),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc cost``."""
    cost = sub.add_parser("cost", help="cost breakdown of H at a configuration of the paper scene")
    cost.add_argument("--config", default="pregrasp", help="named configuration of the layout (default pregrasp)")
    cost.add_argument("--q-a", type=floats, help="joint values of arm A [rad], comma separated")
    cost.add_argument("--q-b", type=floats, help="joint values of arm B [rad], comma separated")
    cost.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
    cost.add_argument("--params", metavar="SET|FILE", help=PARAMS_HELP)
    cost.add_argument("--json", action="store_true", help="print JSON instead of a table")
    cost.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    params, param_set = resolve_params(args.params)
    system = paper_system(params=params, layout=args.layout)
    q_a, q_b = system.configuration(args.config)
    if args.q_a is not None:
        q_a = system.arm_a.check_q(args.q_a, "--q-a")
    if args.q_b is not None:
        q_b = system.arm_b.check_q(args.q_b, "--q-b")
    e = system.cost.evaluate_q(q_a, q_b)
    if args.json:
        data = {
            "configuration": args.config, "param_set": param_set, "q_a": q_a.tolist(), "q_b": q_b.tolist(),
            "H": e.value,
            "terms": e.terms, "margins": e.margins, "violated": e.violated,
            "grad_a": e.grad_a.tolist(), "grad_b": e.grad_b.tolist(),
        }
        try:  # strict JSON: Infinity and NaN are not JSON (the bounded inputs keep every number finite)
            text = json.dumps(data, indent=2, allow_nan=False)
        except ValueError:
            raise HscError("the cost breakdown has a non-finite number at this configuration; no JSON "
                           "written") from None
        print(text)
        return 0
    print(f"scene {system.layout.name if system.layout else '?'}, configuration {args.config!r}, "
          f"parameters {param_set}")
    print(f"  q_a [rad] = {np.array2string(q_a, precision=4)}")
    print(f"  q_b [rad] = {np.array2string(q_b, precision=4)}")
    print(f"  {'term':18s} {'value [J]':>12s} {'margin':>10s}  violated")
    for name, value in e.terms.items():
        print(f"  {name:18s} {value:12.6g} {e.margins[name]:10.4g}  {'YES' if e.violated[name] else 'no'}")
    print(f"  {'H':18s} {e.value:12.6g}")
    print(f"  |dH/dq_a| = {np.linalg.norm(e.grad_a):.4g}   |dH/dq_b| = {np.linalg.norm(e.grad_b):.4g}")
    print("  margins: joint limits as a fraction of the range, singularity as w, others in metres")
    return 0
