"""What the subcommands share: the ``--params`` help, argument types, the checked ``--layout`` cell, the
help formatter with each subcommand's examples, and the joining of negative vectors."""

from __future__ import annotations

import argparse
import re
from collections.abc import Mapping, Sequence

import numpy as np

from hsc.param_sets import DEFAULT_SET, parameter_set_names
from hsc.params import AUTONOMY_LEVEL_NAMES, SystemParams
from hsc.system import DualArmSystem, paper_system

# every subcommand's --params: a shipped set's name or a TOML file (hsc.param_sets, docs/parameters.md)
PARAMS_HELP = (f"parameter set ({', '.join(parameter_set_names())}) or parameter TOML file; "
               f"default: the set {DEFAULT_SET}")
# --autonomy of hsc trial / teleop / study (hsc.control.autonomy, docs/control.md "Autonomy levels")
AUTONOMY_HELP = (f"autonomy level of arm A near the object, one of {', '.join(AUTONOMY_LEVEL_NAMES)} (shorthand for "
                 "control.autonomy in the parameters; default: the parameter set's, pointing in the paper's)")
# options that take a comma-separated vector, which may start with a minus sign
VECTOR_OPTIONS = ("--q-a", "--q-b")


def floats(text: str) -> np.ndarray:
    try:
        return np.array([float(v) for v in text.replace(",", " ").split()])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from exc


def autonomy_levels(text: str) -> tuple[str, ...]:
    """``--autonomy LEVEL[,LEVEL...]`` -> the levels (argparse's one-line error for an unknown or repeated one)."""
    levels = tuple(part.strip() for part in text.split(","))
    unknown = [level for level in levels if level not in AUTONOMY_LEVEL_NAMES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown autonomy level {unknown[0]!r}; valid: "
                                         f"{', '.join(AUTONOMY_LEVEL_NAMES)}")
    if len(set(levels)) != len(levels):
        raise argparse.ArgumentTypeError(f"a level is listed twice in {text!r}")
    return levels


def autonomy_level(text: str) -> str:
    """``--autonomy LEVEL``: one level (argparse's one-line error otherwise)."""
    levels = autonomy_levels(text)
    if len(levels) != 1:
        raise argparse.ArgumentTypeError(f"one autonomy level, got {text!r} (several levels: hsc study --autonomy)")
    return levels[0]


def with_autonomy(params: SystemParams, label: str, level: str | None) -> tuple[SystemParams, str]:
    """(parameters, label) at ``--autonomy`` ``level`` (None: unchanged); the label names the override."""
    if level is None or level == params.control.autonomy:
        return params, label
    return params.with_overrides({"control.autonomy": level}), f"{label}, control.autonomy = {level}"


def port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 1 to 65535, got {port}")
    return port


def layout_system(layout: str, params: SystemParams | None) -> DualArmSystem:
    """The cell of ``--layout`` with ``params`` (default: the study's), checked for a trial."""
    from hsc.layout import check_trial_layout
    from hsc.trial import STUDY_PARAMS

    system = paper_system(params or STUDY_PARAMS, layout=layout)
    assert system.layout is not None
    check_trial_layout(system.layout, system.arm_a.dof, system.arm_b.dof)
    return system


def epilog(lines: Sequence[str]) -> str:
    """A help epilog of example command lines ("" for none)."""
    return ("examples:\n" + "\n".join(f"  {line}" for line in lines)) if lines else ""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the examples' line breaks and shows each option's default unless its help already does."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("default" not in text and action.default not in (None, False, argparse.SUPPRESS)
                and action.option_strings and action.nargs != 0):
            text += " (default: %(default)s)"
        return text


def describe(sub: argparse._SubParsersAction, examples: Mapping[str | None, Sequence[str]]) -> None:
    """Give every subcommand a description (its help line), its examples and the help formatter."""
    helps = {action.dest: action.help for action in sub._choices_actions}
    for name, parser in sub.choices.items():
        parser.formatter_class = HelpFormatter
        if not parser.description:
            parser.description = helps.get(name)
        if not parser.epilog:
            parser.epilog = epilog(examples.get(name, ()))
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                describe(action, examples)


def join_negative_vectors(argv: Sequence[str]) -> list[str]:
    """``--q-b -0.77,0.1`` as ``--q-b=-0.77,0.1``: argparse would read the value as an option."""
    out: list[str] = []
    args = list(argv)
    k = 0
    while k < len(args):
        if args[k] in VECTOR_OPTIONS and k + 1 < len(args) and re.match(r"-\.?\d", args[k + 1]):
            out.append(f"{args[k]}={args[k + 1]}")
            k += 2
            continue
        out.append(args[k])
        k += 1
    return out
