"""Every parameter's range (hsc.params RANGES; finding 3 of the robustness issue): the values that
used to overflow are refused by name with the range, the boundaries hold, every number has a
range, the shipped parameter sets lie inside, the docs list the same ranges, and the corner of
all ranges keeps H, its gradients and the commands finite."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

import hsc
from hsc.cli import main
from hsc.errors import InvalidParameter
from hsc.params import (
    CollisionParams,
    ControlParams,
    CostParams,
    EnvironmentParams,
    JointLimitParams,
    SelfCollisionParams,
    SingularityParams,
    SystemParams,
    parameter_range,
    parameter_ranges,
)
from hsc.teleop.tuning import TUNABLES, Tuning
from hsc.trial import STUDY_PARAMS

ROOT = Path(__file__).resolve().parents[1]
OVERFLOWING = {"cost.collision.rho": "CollisionParams.rho", "cost.singularity.gamma_linear":
               "SingularityParams.gamma_linear", "control.k_A2": "ControlParams.k_A2"}


def _leaves(obj, prefix=""):
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            yield from _leaves(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", value


def _with(dotted: str, value):
    return SystemParams().with_overrides({dotted: value})


@pytest.mark.parametrize("dotted", sorted(OVERFLOWING))
def test_the_values_that_overflowed_are_refused_naming_the_field_and_range(dotted, tmp_path) -> None:
    rng = parameter_range(dotted)
    expected = f"{OVERFLOWING[dotted]} must be in {re.escape(str(rng))}, got 1e\\+308"
    with pytest.raises(InvalidParameter, match=expected):  # library: the dataclass itself
        _with(dotted, 1e308)
    table, _, key = dotted.rpartition(".")
    path = tmp_path / "p.toml"
    path.write_text(f"[{table}]\n{key} = 1e308\n")
    with pytest.raises(InvalidParameter, match=expected) as info:  # a file
        SystemParams.load(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)
    tuning = Tuning(STUDY_PARAMS)  # the teleop page: its "load parameters" and, for a tunable, its slider
    with pytest.raises(InvalidParameter, match=expected):
        tuning.load(path)
    if dotted in {t.key for t in TUNABLES}:
        old = tuning.value(dotted)
        result = tuning.apply(dotted, 1e308)
        assert not result.ok and str(rng) in result.message and tuning.value(dotted) == old
    assert tuning.params == STUDY_PARAMS


def test_hsc_trial_refuses_an_overflowing_file_in_one_line(tmp_path, capsys) -> None:
    path = tmp_path / "p.toml"
    path.write_text("[cost.collision]\nrho = 1e308\n")
    assert main(["trial", "--params", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "CollisionParams.rho must be in [1e-06, 1] J m" in err
    assert not (tmp_path / "out").exists()


def test_every_number_has_a_range_and_the_defaults_lie_inside() -> None:
    ranged = dict(parameter_ranges())
    for dotted, value in _leaves(SystemParams()):
        if isinstance(value, bool) or dotted in ("device", "control.autonomy"):  # true/false; a name
            assert dotted not in ranged
            continue
        assert dotted in ranged, f"{dotted} has no range"
    assert set(ranged) <= {name for name, _ in _leaves(SystemParams())}
    for params in (SystemParams(), STUDY_PARAMS):
        for dotted, value in _leaves(params):
            if dotted in ranged:
                rng = ranged[dotted]
                for v in value if isinstance(value, tuple) else (value,):
                    assert rng.lo <= v <= rng.hi, (dotted, v, rng)


@pytest.mark.parametrize("dotted", [name for name, _ in parameter_ranges()])
def test_range_boundaries_are_accepted_and_just_outside_refused(dotted) -> None:
    rng = parameter_range(dotted)
    default = dict(_leaves(SystemParams()))[dotted]
    # bounds that depend on another field: d_th above hysteresis + 2 hold_distance, the cap below the device's
    context = {"control.d_th": {"control.hysteresis": 0.0}, "control.hysteresis": {"control.d_th": 1.0},
               "control.hold_distance": {"control.d_th": 1.0, "control.hysteresis": 0.0},
               "control.approach_distance": {"control.d_th": 1.0, "control.hysteresis": 0.0},
               "device_force_cap": {"device": "virtuose6d-desktop"}}.get(dotted, {})

    def value(v):
        return (v,) * len(default) if isinstance(default, tuple) else v

    for edge in (rng.lo, rng.hi):
        if dotted == "device_force_cap" and edge == rng.hi:
            continue  # above the Virtuose's 10 N: the device's own bound, tested below
        params = SystemParams().with_overrides({**context, dotted: value(edge)})
        got = dict(_leaves(params))[dotted]
        assert (got[0] if isinstance(got, tuple) else got) == edge
    step = 1 if rng.integer else max(abs(rng.lo), abs(rng.hi), 1.0) * 1e-9
    for outside in (rng.lo - (step if rng.lo == 0 or rng.integer else abs(rng.lo) * 1e-6), rng.hi + step):
        with pytest.raises(InvalidParameter, match=re.escape(str(rng))):
            SystemParams().with_overrides({**context, dotted: value(outside)})


def test_bounds_between_fields_and_the_device_cap() -> None:
    with pytest.raises(InvalidParameter, match="hysteresis"):
        ControlParams(d_th=0.05, hysteresis=0.06)
    with pytest.raises(InvalidParameter, match="hold_distance"):
        ControlParams(d_th=0.05, hysteresis=0.02, hold_distance=0.045)
    with pytest.raises(InvalidParameter, match=r"device_force_cap must be in \[0, 3.3\]"):
        SystemParams(device="touch", device_force_cap=5.0)
    assert SystemParams(device="omega.6", device_force_cap=12.0).device_profile().max_force == 12.0


@pytest.mark.parametrize(("build", "field"), [
    (lambda v: CollisionParams(rho=v), "CollisionParams.rho"),
    (lambda v: SingularityParams(gamma_angular=v), "SingularityParams.gamma_angular"),
    (lambda v: ControlParams(k_M=v), "ControlParams.k_M"),
    (lambda v: ControlParams(jerk_limit_b=(375.0, v, 375.0, 750.0, 750.0, 750.0)), r"ControlParams.jerk_limit_b\[1\]"),
    (lambda v: SelfCollisionParams(min_joint_gap=v), "SelfCollisionParams.min_joint_gap"),
    (lambda v: SystemParams(device_force_cap=v), "SystemParams.device_force_cap"),
])
@pytest.mark.parametrize("bad", ["1.0", None, True, [1.0], float("nan"), 10**400])
def test_non_numbers_are_refused_naming_the_field(build, field, bad) -> None:
    with pytest.raises(InvalidParameter, match=field) as info:
        build(bad)
    assert len(str(info.value)) < 200  # a 400-digit integer is shown by its length, not spelled out


def test_other_wrong_types_name_the_field() -> None:
    with pytest.raises(InvalidParameter, match="CostParams.collision must be a CollisionParams"):
        CostParams(collision=EnvironmentParams())  # type: ignore[arg-type]
    with pytest.raises(InvalidParameter, match="JointLimitParams.normalised must be true or false"):
        JointLimitParams(normalised="yes")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameter, match="SystemParams.device must be a device name"):
        SystemParams(device=3)  # type: ignore[arg-type]


def test_sliders_span_the_parameter_ranges() -> None:
    tuning = Tuning(SystemParams())
    for t in TUNABLES:
        rng = parameter_range(t.key)
        assert (t.low, t.high, t.unit) == (rng.lo, rng.hi, rng.unit), t.key
        assert t.low <= tuning.value(t.key) <= t.high, t.key
        outside = Tuning(SystemParams()).apply(t.key, t.high * 1.01 + 1e-9)
        assert not outside.ok and str(rng) in outside.message, t.key


def _documented_ranges() -> dict[str, tuple[float, float]]:
    """The "Valid ranges" table of docs/parameters.md, expanded to dotted paths."""
    text = (ROOT / "docs" / "parameters.md").read_text()
    section = text.split("## Valid ranges", 1)[1].split("\n## ", 1)[0]
    terms = ("joint_limits", "singularity", "collision", "environment", "self_collision")
    found: dict[str, tuple[float, float]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[0].startswith("`"):
            continue
        lo, hi = (float(v) for v in re.match(r"\[([^,]+), ([^\]]+)\]", cells[1]).groups())
        names = re.findall(r"`([^`]+)`", cells[0])
        first = names[0]
        for name in names:
            if name.startswith("_"):  # acceleration_limit_a, `_b`
                name = first[: first.rindex("_")] + name
            elif "." not in name and "." in first:  # control.k_A, `k_A1`
                name = first.rsplit(".", 1)[0] + "." + name
            for expanded in ([name.replace("*", t) for t in terms] if "*" in name else [name]):
                found[expanded] = (lo, hi)
    return found


def test_the_docs_list_every_range_as_the_code_has_it() -> None:
    documented = _documented_ranges()
    for dotted, rng in parameter_ranges():
        assert dotted in documented, f"{dotted} missing from docs/parameters.md, 'Valid ranges'"
        assert documented[dotted] == (rng.lo, rng.hi), (dotted, documented[dotted], rng)


def test_every_parameter_file_in_the_repository_loads() -> None:
    """Parameter files shipped or used by the examples and docs: each lies inside the ranges."""
    files = [p for p in ROOT.glob("**/*.toml") if ".venv" not in p.parts and p.name != "pyproject.toml"
             and any(line.strip().startswith(("[control", "[cost")) for line in p.read_text().splitlines())]
    for path in files:
        SystemParams.load(path)
    # the example tuned set and the teleop page's saved files go through the same constructors
    assert Tuning(STUDY_PARAMS).checked_toml()


def _corner_params() -> SystemParams:
    def corner(cls, **kw):
        r = cls.RANGES
        return cls(rho=r["rho"].hi, alpha=r["alpha"].hi, beta=r["beta"].hi, floor=r["floor"].lo, **kw)

    gain = ControlParams.RANGES["k_A"].hi
    return SystemParams(
        cost=CostParams(joint_limits=corner(JointLimitParams),
                        singularity=corner(SingularityParams, gamma_linear=SingularityParams.RANGES["gamma_linear"].hi,
                                           gamma_angular=SingularityParams.RANGES["gamma_angular"].hi),
                        collision=corner(CollisionParams), environment=corner(EnvironmentParams),
                        self_collision=corner(SelfCollisionParams, enabled=True, min_joint_gap=1)),
        control=ControlParams(k_A=gain, k_A1=gain, k_A2=gain, k_M=gain, k_B1=ControlParams.RANGES["k_B1"].hi,
                              k_B2=ControlParams.RANGES["k_B2"].hi))


def test_the_corner_of_all_ranges_keeps_h_and_the_commands_finite() -> None:
    system = hsc.paper_system(_corner_params())
    objects = system.layout.objects
    guarded = hsc.ControlStatus.OUTPUT_GUARDED
    for name in ("home", "pregrasp", "grasp"):
        q_a, q_b = system.configuration(name)
        cost = system.cost.evaluate_q(q_a, q_b)
        assert math.isfinite(cost.value) and cost.value < 1e30
        assert np.all(np.isfinite(cost.grad_a)) and np.all(np.isfinite(cost.grad_b))
        for condition in ("SHR", "THR"):
            controller = hsc.SharedController(system, hsc.Condition.parse(condition))
            obs = hsc.Observation(q_a, q_b, objects["cube"].position, objects["parallelepiped"].position)
            for _ in range(3):
                command = controller.step(obs, np.full(6, 0.1))
                assert not command.status & guarded, (name, condition)
                for v in (command.qdot_a, command.qdot_b, command.master_force):
                    assert np.all(np.isfinite(v))
