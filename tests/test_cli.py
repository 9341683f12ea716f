"""The `hsc cost` command."""

from __future__ import annotations

import argparse
import json

import pytest

from hsc.cli import main


def test_cost_table(capsys):
    assert main(["cost", "--config", "pregrasp"]) == 0
    out = capsys.readouterr().out
    for name in ("joint_limits_a", "singularity_b", "collision_ab", "environment_a", "H"):
        assert name in out


def test_cost_json_sums(capsys):
    assert main(["cost", "--config", "home", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert abs(sum(data["terms"].values()) - data["H"]) < 1e-12
    assert len(data["grad_a"]) == 6


def test_cost_given_configuration_and_errors(capsys):
    assert main(["cost", "--q-a", "0,-1.2,2.5,0,1.2,0"]) == 0
    assert main(["cost", "--q-a", "0,1"]) == 2
    assert "shape (6,)" in capsys.readouterr().err
    assert main(["cost", "--config", "nowhere"]) == 2


def test_every_help_example_parses_and_every_subcommand_describes_itself():
    import shlex

    from hsc.cli import EXAMPLES, build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) <= set(EXAMPLES), set(sub.choices) - set(EXAMPLES)
    for name, lines in EXAMPLES.items():
        assert lines, name
        for line in lines:
            argv = shlex.split(line)[1:]
            args = parser.parse_args(_join(argv))
            if name is not None:
                assert args.command == name, line
    for name, child in sub.choices.items():
        text = child.format_help()
        assert child.description and "examples:" in text, name


def test_subcommands_keep_their_listing_order():
    """hsc --help lists the subcommands in this order (each from its own module of hsc.cli)."""
    from hsc.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == ["cost", "spheres", "layout", "trial", "study", "tune", "analyze", "export", "compile",
                                 "teleop", "run", "sim-robot", "sim-device"]
    assert [a.dest for a in sub._choices_actions] == list(sub.choices)  # every one has its help line


def _join(argv):
    from hsc.cli.common import join_negative_vectors

    return join_negative_vectors(argv)


def test_version_negative_vectors_and_defaults_in_help(capsys):
    import hsc
    from hsc.cli import main

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"hsc {hsc.__version__}"
    assert main(["cost", "--q-b", "-0.77,0.1,0.4,0,0.3,0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["q_b"][0] == -0.77
    with pytest.raises(SystemExit):
        main(["trial", "--help"])
    assert "(default: 120.0)" in capsys.readouterr().out


def test_a_timed_out_trial_exits_1(tmp_path, capsys):
    from hsc.cli import main

    assert main(["trial", "--condition", "SHR", "--timeout", "0.3", "--out", str(tmp_path / "t")]) == 1
    assert "FAILED (timeout" in capsys.readouterr().out


def test_trial_summary_prints_the_passivity_numbers(tmp_path, capsys):
    from hsc.cli import main

    main(["trial", "--condition", "SHR", "--timeout", "0.2", "--out", str(tmp_path / "t")])
    out = capsys.readouterr().out
    assert "passive_port      True" in out and "passive_with_h" in out
    assert "passivity " not in out  # the old verdict key is gone
