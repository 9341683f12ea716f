"""Named parameter sets (hsc.param_sets): the shipped data files, ``--params SET|FILE`` and the
label every subcommand prints and writes (docs/parameters.md, "Parameter sets")."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hsc.cli import main
from hsc.errors import InvalidParameter
from hsc.param_sets import (
    DEFAULT_SET,
    load_parameter_set,
    parameter_set_label,
    parameter_set_names,
    parameter_set_path,
    resolve_params,
)
from hsc.params import CollisionParams, ControlParams, CostParams, SystemParams
from hsc.trial import METRIC_KEYS, STUDY_PARAMS
from hsc.trial_io import METRICS_FILE, SERIES_FILE, read_series

# the literal STUDY_PARAMS of hsc.trial before the set became a data file
FORMER_STUDY_PARAMS = SystemParams(cost=CostParams(collision=CollisionParams(rho=0.002, alpha=60.0)),
                                   control=ControlParams(k_A=1.0, k_A1=1.0, k_A2=1.0, k_M=1.0, orbit_distance=0.1))


def _leaves(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _same_bits(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return type(a) is type(b) and (a == b or (math.isnan(a) and math.isnan(b))) and a.hex() == b.hex()
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(_same_bits(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def test_the_study_set_is_the_former_literal_field_by_field():
    loaded = load_parameter_set("study")
    assert STUDY_PARAMS is loaded and DEFAULT_SET == "study"
    got, want = _leaves(loaded.to_dict()), _leaves(FORMER_STUDY_PARAMS.to_dict())
    assert got.keys() == want.keys()
    different = [k for k in want if not _same_bits(got[k], want[k])]
    assert not different, different
    assert loaded == FORMER_STUDY_PARAMS and loaded.to_toml() == FORMER_STUDY_PARAMS.to_toml()


def test_the_defaults_set_is_the_dataclass_defaults_and_differs_from_the_study():
    assert {"defaults", "study"} <= set(parameter_set_names())
    assert load_parameter_set("defaults") == SystemParams()
    assert load_parameter_set("defaults").cost.collision.rho == 0.02 and STUDY_PARAMS.cost.collision.rho == 0.002


def test_every_shipped_set_loads_and_is_a_valid_parameter_file():
    for name in parameter_set_names():
        path = parameter_set_path(name)
        assert path.suffix == ".toml" and path.stem == name
        assert SystemParams.load(path) == load_parameter_set(name)  # validated like any file


def test_resolve_params_names_files_and_errors(tmp_path, monkeypatch):
    assert resolve_params(None) == (STUDY_PARAMS, "study")
    assert resolve_params("defaults") == (SystemParams(), "defaults")
    custom = SystemParams().with_overrides({"cost.collision.rho": 0.01})
    path = tmp_path / "mine.toml"
    custom.save(path)
    assert resolve_params(str(path)) == (custom, str(path))
    assert resolve_params(path) == (custom, str(path))  # a Path is always a file
    monkeypatch.chdir(tmp_path)
    custom.save(tmp_path / "study")  # a file named like a set: the set wins unless written with a folder
    assert resolve_params("study") == (STUDY_PARAMS, "study")
    assert resolve_params("./study") == (custom, "./study")
    with pytest.raises(InvalidParameter, match="neither a parameter set .*defaults, study"):
        resolve_params("stdy")
    with pytest.raises(InvalidParameter, match="not found"):
        resolve_params("nosuch.toml")
    with pytest.raises(InvalidParameter, match="unknown parameter set"):
        parameter_set_path("../study")


def test_labels_by_value():
    assert parameter_set_label(STUDY_PARAMS) == "study"
    assert parameter_set_label(SystemParams()) == "defaults"
    assert parameter_set_label(STUDY_PARAMS.with_overrides({"control.k_B2": 0.3})) == "custom"


def test_cli_refuses_an_unknown_set_in_one_line(capsys):
    assert main(["cost", "--params", "stdy"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "neither a parameter set" in err


def _trial_start(tmp_path, capsys, *params: str) -> tuple[dict, dict]:
    out = tmp_path / ("t" + "_".join(p.replace("/", "_") for p in params))
    main(["trial", "--condition", "SHR", "--timeout", "0.05", "--out", str(out), *params])
    printed = capsys.readouterr().out
    metrics = json.loads((out / METRICS_FILE).read_text())
    assert set(metrics) == set(METRIC_KEYS)  # metrics.json is written with sorted keys
    assert f"parameters {metrics['param_set']}" in printed
    return metrics, read_series(out / SERIES_FILE)


def _cost_h(capsys, q_a, q_b, *params: str) -> tuple[float, str]:
    assert main(["cost", "--json", "--q-a", ",".join(map(repr, q_a)), "--q-b", ",".join(map(repr, q_b)),
                 *params]) == 0
    data = json.loads(capsys.readouterr().out)
    return data["H"], data["param_set"]


def test_hsc_cost_and_hsc_trial_agree_on_h_for_the_same_scene_and_set(tmp_path, capsys):
    """The first tick of `hsc trial` and `hsc cost` at that tick's q: the same H, with the default
    set and with --params defaults; the two sets give different H (so the check can fail)."""
    hs = {}
    for params in ((), ("--params", "defaults")):
        metrics, series = _trial_start(tmp_path, capsys, *params)
        q_a, q_b = np.asarray(series["q_a"])[0], np.asarray(series["q_b"])[0]
        h, label = _cost_h(capsys, q_a.tolist(), q_b.tolist(), *params)
        assert label == metrics["param_set"] == (params[1] if params else "study")
        assert h == pytest.approx(float(series["H"][0]), rel=1e-12, abs=1e-12)
        hs[label] = h
    assert abs(hs["study"] - hs["defaults"]) > 1e-6


def test_a_parameter_file_is_named_by_its_path(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    STUDY_PARAMS.with_overrides({"control.k_B2": 0.3}).save(path)
    metrics, _ = _trial_start(tmp_path, capsys, "--params", str(path))
    assert metrics["param_set"] == str(path)
    assert main(["cost", "--params", str(path)]) == 0
    assert f"parameters {path}" in capsys.readouterr().out
