"""A trial metric as a row and back (hsc.study.store.metric_codec), and the settings a study folder
accepts (hsc.study.store.config)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hsc.study.store.config import StudyConfig
from hsc.study.store.errors import StudyDatabaseDamaged
from hsc.study.store.metric_codec import decode_metric, encode_metric


@pytest.mark.parametrize(("value", "row"), [
    (None, ("null", None, None)),
    (True, ("bool", 1, None)),  # a bool is no int here
    (False, ("bool", 0, None)),
    (7, ("int", 7, None)),
    (2**63 - 1, ("int", 2**63 - 1, None)),  # 64-bit seeds stay exact
    (-(2**63), ("int", -(2**63), None)),
    (2**63, ("json", None, str(2**63))),  # beyond SQLite's integers: as JSON text
    (0.25, ("float", 0.25, None)),
    (math.nan, ("float", None, None)),  # NaN is stored as NULL
    (math.inf, ("float", math.inf, None)),
    ("lifted", ("str", None, "lifted")),
    ([1, 2.5, "x"], ("json", None, '[1, 2.5, "x"]')),
    (np.float64(1.5), ("float", 1.5, None)),
    (np.int64(-3), ("int", -3, None)),
    (np.bool_(True), ("bool", 1, None)),
])
def test_encode_gives_the_row_and_decode_gives_the_value_back(value, row) -> None:
    encoded = encode_metric(value)
    assert encoded == row and type(encoded[1]) is type(row[1])
    back = decode_metric(*encoded)
    if isinstance(value, float) and math.isnan(value):
        assert isinstance(back, float) and math.isnan(back)
    else:
        expected = value.item() if isinstance(value, np.generic) else value
        assert back == expected and type(back) is type(expected)


def test_other_objects_are_stored_as_their_json_text() -> None:
    kind, value, text = encode_metric({"phase": "lift", "at": (1, 2)})
    assert (kind, value) == ("json", None) and decode_metric(kind, value, text) == {"phase": "lift", "at": [1, 2]}


@pytest.mark.parametrize(("row", "shown"), [
    (("bool", 7, None), "7"),
    (("bool", 1.0, None), "1.0"),
    (("int", 1.5, None), "1.5"),
    (("int", "12", None), "'12'"),
    (("float", "fast", None), "'fast'"),
    (("str", None, None), "None"),
    (("json", None, "{not json"), "'{not json'"),
])
def test_a_value_of_another_type_than_its_kind_is_a_damaged_database(row, shown) -> None:
    with pytest.raises(StudyDatabaseDamaged, match="is damaged") as caught:
        decode_metric(*row, where="metric 'duration' of trial 4")
    message = str(caught.value)
    assert "metric 'duration' of trial 4" in message and f"of type {row[0]}" in message and shown in message
    assert "\n" not in message


CONFIG = StudyConfig(subjects=4, seed=7, seed_scheme="population", practice=False, timeout=120.0,
                     params_toml="[control]\nk = 1\n", param_hash="a" * 64, layout="paper", layout_hash="b" * 64,
                     rates_json='{"control_hz": 100}', trial_fn="hsc.trial:run_trial", package_version="1.0")


def test_a_folder_accepts_its_own_settings_and_lists_each_difference() -> None:
    assert CONFIG.differences(CONFIG) == []
    other = dataclasses.replace(CONFIG, subjects=5, param_hash="c" * 64, practice=True)
    diffs = CONFIG.differences(other)
    assert diffs == [
        "  number of subjects (--subjects): folder has 4, this run asks for 5",
        "  practice trial (--practice): folder has False, this run asks for True",
        f"  system parameters (hash of the parameter TOML): folder has {'a' * 12!r}, this run asks for {'c' * 12!r}",
    ]
    # the parameters and the layout are compared by their hashes only
    assert CONFIG.differences(dataclasses.replace(CONFIG, params_toml="# same\n", layout="renamed")) == []
    # every setting is checked except the two whose hashes are
    assert set(StudyConfig.CHECKED) == {f.name for f in dataclasses.fields(StudyConfig)} - {"params_toml", "layout"}
    for name in StudyConfig.CHECKED:
        assert name in StudyConfig.LABELS


@pytest.mark.parametrize("name", StudyConfig.CHECKED)
def test_every_checked_setting_is_compared(name) -> None:
    value = getattr(CONFIG, name)
    if isinstance(value, tuple):  # the autonomy levels
        changed: object = (*value, "pointing", "none")
    else:
        changed = (not value) if isinstance(value, bool) else value + (1 if isinstance(value, int | float) else "x")
    diffs = CONFIG.differences(dataclasses.replace(CONFIG, **{name: changed}))
    assert len(diffs) == 1 and StudyConfig.LABELS[name] in diffs[0]


def test_the_study_row_gives_the_config_back() -> None:
    row = {"subjects": 4, "study_seed": 7, "seed_scheme": "population", "practice": 0, "timeout": 120.0,
           "params_toml": CONFIG.params_toml, "param_hash": CONFIG.param_hash, "layout": "paper",
           "layout_hash": CONFIG.layout_hash, "rates_json": CONFIG.rates_json, "trial_fn": CONFIG.trial_fn,
           "package_version": "1.0", "kind": "simulated"}
    assert StudyConfig.from_study_row(row) == CONFIG
    assert StudyConfig.from_study_row({**row, "practice": 1}).practice is True
    assert CONFIG.design.subjects == 4 and CONFIG.design.seed == 7
