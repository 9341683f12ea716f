"""The example scripts run and do what their headers say (short settings where a run is long)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

import hsc

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name.replace(".py", ""), EXAMPLES / name)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_has_a_header_and_a_main_guard() -> None:
    scripts = sorted(EXAMPLES.glob("[0-9][0-9]_*.py"))
    assert len(scripts) >= 4
    for path in scripts:
        text = path.read_text()
        assert text.startswith('"""') and 'if __name__ == "__main__":' in text, path.name


def test_cost_breakdown_matches_the_cost() -> None:
    totals = _load("01_cost_breakdown.py").main()
    system = hsc.paper_system()
    assert totals["pregrasp"] == pytest.approx(system.cost.evaluate_q(*system.configuration("pregrasp")).value)
    assert totals["home"] < totals["pregrasp"]


def test_one_trial_writes_its_outputs(tmp_path: Path) -> None:
    metrics = _load("02_one_trial.py").main(str(tmp_path / "trial"), timeout=1.0)
    assert metrics["duration"] == pytest.approx(1.0, abs=0.011)
    assert {p.name for p in (tmp_path / "trial").iterdir()} >= {"metrics.json", "timeseries.parquet", "trial.png"}
    assert json.loads((tmp_path / "trial" / "metrics.json").read_text())["condition"] == "SHR"


def test_tuned_parameters_round_trip_and_cap_the_cue(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    metrics = _load("04_tuned_parameters.py").main(str(path), timeout=3.0)
    params = hsc.SystemParams.load(path)
    assert params.control.k_M == 0.8 and params.device_force_cap == 5.0
    assert metrics["peak_force"] <= 5.0 * 3**0.5 + 1e-9  # per-axis cap of 5 N


def test_small_study_runs_and_is_analysed(tmp_path: Path) -> None:
    out = tmp_path / "study"
    assert _load("03_small_study.py").main(2, str(out)) == 0
    assert (out / "report.md").exists() and (out / "stats.json").exists()


def test_tune_pareto_draws_its_front(tmp_path: Path) -> None:
    pytest.importorskip("optuna")
    out = tmp_path / "tune"
    result = _load("05_tune_pareto.py").main(str(out), points=2, subjects=(0,), timeout=15.0)
    assert result["complete"] == 2 and result["front"]
    assert all(Path(f).stat().st_size > 0 for f in result["figure"])
    assert all((out / "pareto" / f"point-{n}.toml").is_file() for n in result["front"])
