"""Bounded ranges of the physical quantities in layouts, URDFs, configurations and joint values:
a finite but absurd value (1e308 m, 1e100 rad) is refused with one line naming the key, before a
trial runs on nonsense or crashes; q is real (a complex q is refused, not cut to its real part)."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import hsc
from hsc.errors import InvalidConfiguration, LayoutError, ModelError
from hsc.layout import PAPER_LAYOUT
from tests.test_cli_errors import one_line_error


def _write(tmp_path: Path, old: str, new: str) -> Path:
    text = PAPER_LAYOUT.read_text()
    assert old in text, old
    path = tmp_path / "scene.toml"
    path.write_text(text.replace(old, new, 1).replace('"viper', f'"{hsc.layout.ROBOTS_DIR}/viper'))
    return path


@pytest.mark.parametrize("old,new,key", [
    ("base_xyz = [0.2, 0.55, 0.0]", "base_xyz = [1e308, 0.55, 0.0]", "arm_b.base_xyz"),
    ("base_xyz = [0.2, 0.55, 0.0]", "base_xyz = [1e100, 0.55, 0.0]", "arm_b.base_xyz"),
    ("base_xyz = [0.2, 0.55, 0.0]", "base_xyz = [100.5, 0.55, 0.0]", "arm_b.base_xyz"),
    ("base_rpy = [0.0, 0.0, -1.5707963267948966]", "base_rpy = [0.0, 0.0, 1e100]", "arm_b.base_rpy"),
    ("half_extents = [1.0, 0.2, 0.1]", "half_extents = [1e9, 0.2, 0.1]", "half_extents"),
    ("half_extents = [1.0, 0.2, 0.1]", "half_extents = [0.0, 0.2, 0.1]", "half_extents"),
    ("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]", "normal"),
    ("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 1e200]", "normal"),
    ("point = [0.0, 0.0, 0.0]", "point = [0.0, 0.0, -1e200]", "point"),
    ("mass = 0.1", "mass = 1e300", "object.cube.mass"),
    ("friction = 0.9", "friction = 1e9", "object.cube.friction"),
    ("q_a = [0.0, -1.570796, 3.141593, 0.0, 1.570796, 0.0]", "q_a = [1e308, -1.570796, 3.141593, 0.0, 1.570796, 0.0]",
     "configuration.home.q_a"),
])
def test_absurd_layout_values_name_their_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    with pytest.raises(LayoutError, match=key.replace(".", r"\.")) as info:
        hsc.load_layout(_write(tmp_path, old, new))
    assert "\n" not in str(info.value)


def test_joint_limits_and_locked_joints_are_bounded(tmp_path: Path) -> None:
    base = "tool_frame = \"camera_optical\""
    for extra, key in (("joint_limits = { joint1 = { velocity = 1e30 } }", "joint_limits.joint1.velocity"),
                       ("joint_limits = { joint1 = { jerk = 1e-300 } }", "joint_limits.joint1.jerk"),
                       ("locked_joints = { joint1 = 1e300 }", "locked_joints.joint1"),
                       ("locked_joints = { joint1 = true }", "locked_joints")):
        with pytest.raises(LayoutError, match=key.replace(".", r"\.")):
            hsc.load_layout(_write(tmp_path, base, f"{base}\n{extra}"))


def test_the_crashing_layout_of_the_red_team_pass_gets_one_line(capsys, tmp_path: Path) -> None:
    """base_xyz = [1e308, ...] was accepted and the trial crashed (ZeroDivisionError)."""
    path = _write(tmp_path, "base_xyz = [0.2, 0.55, 0.0]", "base_xyz = [1e308, 0.0, 0.0]")
    line = one_line_error(capsys, ["trial", "--layout", str(path), "--out", str(tmp_path / "t"), "--timeout", "0.1"])
    assert "arm_b.base_xyz must be 3 finite numbers of magnitude <= 100 [m]" in line
    assert not (tmp_path / "t").exists()


def test_a_scene_cameras_position_is_bounded(tmp_path: Path) -> None:
    path = _write(tmp_path, "position = [-0.40, 0.30, 0.55]", "position = [-1e200, 0.30, 0.55]")
    from hsc.sim.scene_cameras import scene_cameras

    with pytest.raises(LayoutError, match=r"camera\.scene\.position"):
        scene_cameras(hsc.load_layout(path).raw)


def _urdf(tmp_path: Path, origin: str = "0 0 0.1", limit: str = 'lower="-1" upper="1" velocity="1" effort="1"',
          extra: str = "") -> Path:
    path = tmp_path / "arm.urdf"
    path.write_text(f'<robot name="r"><link name="base"/><link name="l1">{extra}</link>'
                    f'<joint name="j1" type="revolute"><origin xyz="{origin}" rpy="0 0 0"/><axis xyz="0 0 1"/>'
                    f'<parent link="base"/><child link="l1"/><limit {limit}/></joint></robot>')
    return path


@pytest.mark.parametrize("kwargs,words", [
    ({"origin": "1e308 0 0"}, "joint 'j1' origin xyz"),
    ({"origin": "0 0 nan"}, "joint 'j1' origin xyz"),
    ({"origin": "0 0"}, "joint 'j1' origin xyz"),
    ({"limit": 'lower="-1e300" upper="1" velocity="1" effort="1"'}, "limit lower"),
    ({"limit": 'lower="-1" upper="1" velocity="1e300" effort="1"'}, "limit velocity"),
    ({"limit": 'lower="-1" upper="1" velocity="1" effort="-5"'}, "limit effort"),
    ({"extra": '<inertial><mass value="1e300"/></inertial>'}, "link 'l1' mass"),
    ({"extra": '<collision><origin xyz="0 0 0" rpy="1e100 0 0"/><geometry><sphere radius="0.1"/></geometry>'
               '</collision>'}, "link 'l1' origin rpy"),
    ({"extra": '<collision><geometry><box size="1e200 1 1"/></geometry></collision>'}, "link 'l1' box size"),
    ({"extra": '<collision><geometry><sphere radius="1e200"/></geometry></collision>'}, "link 'l1' sphere radius"),
])
def test_urdf_quantities_are_bounded(tmp_path: Path, kwargs: dict[str, str], words: str) -> None:
    from hsc.urdf_model import UrdfModel

    with pytest.raises(ModelError, match=words) as info:
        UrdfModel.load(_urdf(tmp_path, **kwargs))
    assert "\n" not in str(info.value)


def test_a_plain_urdf_still_loads(tmp_path: Path) -> None:
    from hsc.urdf_model import UrdfModel

    model = UrdfModel.load(_urdf(tmp_path, extra='<inertial><mass value="1.5"/><inertia ixx="0.1" iyy="0.1" '
                                                 'izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'))
    assert [j.name for j in model.joints()] == ["j1"]


@pytest.mark.parametrize("q", [[1e308, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1e4]])
def test_absurd_q_is_refused(system, q: list[float]) -> None:
    with pytest.raises(InvalidConfiguration, match=r"q of arm 'A' must be 6 finite numbers of magnitude <= 1000"):
        system.arm_a.kinematics(np.array(q, dtype=float))


def test_a_complex_q_is_refused_not_cut(system) -> None:
    q = np.zeros(6, dtype=complex)
    q[0] = 0.1 + 2j
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # NumPy's ComplexWarning would be an error here
        with pytest.raises(InvalidConfiguration, match="real numbers, got complex"):
            system.arm_a.kinematics(q)
        with pytest.raises(InvalidConfiguration, match="real numbers"):
            system.arm_a.check_q(q.astype(np.complex64))


@pytest.mark.parametrize("q", ["1e308,0,0,0,0,0", "1e5,0,0,0,0,0", "nan,0,0,0,0,0"])
def test_cost_cli_refuses_absurd_q(capsys, q: str) -> None:
    line = one_line_error(capsys, ["cost", "--q-a", q, "--json"])
    assert "--q-a of arm 'A'" in line


def test_cost_json_is_strict_json(capsys) -> None:
    """Every number hsc cost --json prints is finite: Infinity and NaN are not JSON."""
    from hsc.cli import main

    assert main(["cost", "--config", "home", "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out, parse_constant=lambda name: pytest.fail(f"{name} in hsc cost --json"))
    assert math.isfinite(data["H"])


def test_cost_json_refuses_a_non_finite_number(capsys, monkeypatch) -> None:
    """Were a number non-finite after all, hsc cost --json says so in one line instead of writing Infinity."""
    import dataclasses

    import hsc.cli.cost as cost_cli

    real = cost_cli.paper_system

    def with_infinite_h(**kwargs):
        system = real(**kwargs)
        evaluate = system.cost.evaluate_q
        monkeypatch.setattr(system.cost, "evaluate_q",
                            lambda q_a, q_b: dataclasses.replace(evaluate(q_a, q_b), value=math.inf))
        return system

    monkeypatch.setattr(cost_cli, "paper_system", with_infinite_h)
    assert "non-finite" in one_line_error(capsys, ["cost", "--config", "home", "--json"])
