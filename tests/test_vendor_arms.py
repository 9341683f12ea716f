"""Every serial arm of example-robot-data as it ships (docs/sphere-models.md, "Every serial arm of
example-robot-data"): listed from the package, each arm's sphere model against its collision meshes
read independently of hsc, the arms that cannot do the task refused in one line, and the table of
the docs checked against what hsc does now.

``layout init`` for every arm and the SHR trials run only with ``HSC_SLOW_TESTS=1`` (marker
``slow``: ``HSC_SLOW_TESTS=1 python -m pytest -m slow tests/test_vendor_arms.py``; about 10 s per
layout and 20-90 s per trial); the default run makes one cell and trial (the Kinova Jaco 2, whose
meshes are all Collada).
"""

from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from vendor_robots import SerialArm, robots_dir, serial_arms

from hsc.cli import main
from hsc.errors import HscError, LayoutError
from hsc.layout import load_layout
from hsc.robots import ROBOTS_DIR
from hsc.urdf_model import UrdfModel, resolve_uri

trimesh = pytest.importorskip("trimesh")

DOCS = Path(__file__).resolve().parents[1] / "docs" / "sphere-models.md"
OUTSIDE_LIMIT = 0.010  # [m] the bound on the collision surface outside the spheres
ARMS = serial_arms() if robots_dir() is not None else []
BY_NAME = {arm.name: arm for arm in ARMS}
_SLOW_SKIP = pytest.mark.skipif(os.environ.get("HSC_SLOW_TESTS") != "1", reason="slow: set HSC_SLOW_TESTS=1")


def slow(test):  # marked (pytest -m slow selects it) and skipped unless HSC_SLOW_TESTS=1
    return pytest.mark.slow(_SLOW_SKIP(test))


def _table() -> dict[str, list[str]]:
    """The rows of the docs' table of arms, by URDF stem: the cells after the first."""
    text = DOCS.read_text()
    section = text[text.index("## Every serial arm of example-robot-data"):]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 9 and cells[0].endswith(".urdf"):
            rows[Path(cells[0]).stem] = cells[1:]
    return rows


TABLE = _table()


def test_the_package_is_listed_by_its_urdfs_and_the_table_covers_every_arm() -> None:
    if not ARMS:
        pytest.skip("example-robot-data is not installed")
    names = set(BY_NAME)
    # the arms the issue names, found by the rule (not by hand)
    assert {"ur3_robot", "ur5_robot", "ur10_robot", "panda", "kinova", "xarm7", "z1", "so100", "so101"} <= names
    # robots that branch before or inside their chain are not serial arms
    assert not names & {"solo12", "talos_full_v2", "tiago", "baxter", "anymal", "allegro_right_hand", "go2", "ur3"}
    tools = {n: (BY_NAME[n].tool, BY_NAME[n].joints) for n in ("z1", "so100", "so101", "panda", "ur5_robot", "kinova")}
    assert tools == {"z1": ("gripperStator", 6), "so100": ("gripper", 5), "so101": ("gripper_frame_link", 5),
                     "panda": ("panda_hand_tcp", 7), "ur5_robot": ("tool0", 6), "kinova": ("j2s6s200_end_effector", 6)}
    assert set(TABLE) == names  # one row per listed arm, none more
    for name, row in TABLE.items():
        assert row[0] == BY_NAME[name].tool, name


def _collision_meshes(urdf: Path) -> dict[str, list[np.ndarray]]:
    """Per link, points [m] sampled on each collision mesh as trimesh reads the file itself (a
    Collada file's <unit meter> applied by hand, its up axis not), placed by the collision <origin>
    and <mesh scale>: an independent reading of the geometry hsc converts and MuJoCo compiles."""
    root = ET.parse(urdf).getroot()
    out: dict[str, list[np.ndarray]] = {}
    for link in root.findall("link"):
        for collision in link.findall("collision"):
            mesh = collision.find("geometry/mesh")
            if mesh is None:
                continue
            path = resolve_uri(str(mesh.get("filename")), urdf.parent)
            loaded = trimesh.load(path, force="mesh", process=False)
            meter = 1.0
            if path.suffix.lower() == ".dae":
                found = re.search(r"<unit[^>]*meter=\"([^\"]+)\"", path.read_text(errors="replace"))
                meter = float(found.group(1)) if found else 1.0
            points = trimesh.sample.sample_surface(loaded, 3000, seed=1)[0] * meter
            points = np.concatenate([points, np.asarray(loaded.vertices) * meter])
            scale = np.array([float(v) for v in (mesh.get("scale") or "1 1 1").split()])
            origin = collision.find("origin")
            xyz = np.array([float(v) for v in ((origin.get("xyz") if origin is not None else None) or "0 0 0").split()])
            rpy = [float(v) for v in ((origin.get("rpy") if origin is not None else None) or "0 0 0").split()]
            R = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")[:3, :3]
            out.setdefault(str(link.get("name")), []).append((points * scale) @ R.T + xyz)
    return out


@pytest.mark.parametrize("name", sorted(BY_NAME))
def test_spheres_cover_the_collision_meshes(name: str) -> None:
    """Every sampled point of every collision mesh (read by trimesh from the file, not through hsc)
    lies at most 10 mm outside the link's spheres, and the docs' row has the model's sphere count."""
    from hsc.sphere_fit import coverage, outside_distance
    from hsc.spheres import spheres_from_urdf

    arm = BY_NAME[name]
    row = TABLE.get(name)  # a missing row fails the listing test
    if row is not None and row[2] == "-":  # hsc refuses the URDF itself: the documented line
        with pytest.raises(HscError) as caught:
            UrdfModel.load(arm.urdf)
        assert row[4].removeprefix("refused: ") in str(caught.value) and "\n" not in str(caught.value)
        return
    urdf = UrdfModel.load(arm.urdf)
    model = spheres_from_urdf(urdf).model
    spheres = {ls.link: (ls.centres, ls.radii) for ls in model.links}
    worst = 0.0
    for link, clouds in _collision_meshes(arm.urdf).items():
        centres, radii = spheres[link]
        for points in clouds:
            worst = max(worst, float(outside_distance(points, centres, radii).max()))
    own = coverage(urdf.link_shapes(), spheres)  # hsc's own check: primitives too
    worst = max([worst, *(c.worst_outside for c in own.values())])
    assert worst <= OUTSIDE_LIMIT, f"{name}: {1000 * worst:.1f} mm outside"
    if row is not None:
        assert int(row[2]) == model.count, f"{name}: the docs say {row[2]} spheres, the model has {model.count}"
        assert float(row[3]) >= round(1000 * worst, 1) - 0.05


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one error line hsc printed (its logged notes, ``hsc: INFO: ...``, aside)."""
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("hsc: INFO:")]
    assert len(lines) == 1 and "error:" in lines[0] and "Traceback" not in err, err
    return lines[0]


def _refused_as_a() -> list[SerialArm]:
    return [arm for arm in ARMS if arm.joints < 6]


@pytest.mark.parametrize("name", sorted(arm.name for arm in _refused_as_a()))
def test_arms_with_fewer_than_6_joints_are_refused_as_a_in_one_line(name: str, tmp_path: Path, capsys) -> None:
    arm = BY_NAME[name]
    out = tmp_path / "cell.toml"
    assert main(["layout", "init", "--arm-a", str(arm.urdf), "--tool-a", arm.tool, "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert not out.exists()
    assert str(arm.urdf) in line
    documented = TABLE[name][4]
    assert documented.startswith("refused"), documented
    # the documented reason is the one hsc gives (the part the table quotes)
    assert documented.removeprefix("refused: ") in line, (documented, line)


def test_the_so_arms_are_refused_by_hsc_spheres_the_layout_and_the_python_api(tmp_path: Path, capsys) -> None:
    from hsc.arm import Arm
    from hsc.layout_init import ArmChoice, init_cell
    from hsc.sphere_report import sphere_report
    from hsc.system import system_from_layout

    for name in ("so100", "so101"):
        arm = BY_NAME[name]
        assert main(["spheres", str(arm.urdf), "--tool", arm.tool, "--out", str(tmp_path / f"{name}.toml")]) == 2
        line = _one_line(capsys)
        assert "cannot be arm A" in line and "needs at least 6 joints; it has 5" in line
        chain = float(re.search(r"its chain is ([0-9.]+) m long", line).group(1))  # type: ignore[union-attr]
        assert "cannot be arm B" in line and chain < 0.65
        assert not (tmp_path / f"{name}.toml").exists()
        with pytest.raises(LayoutError, match="cannot be arm A"):
            sphere_report(arm.urdf, arm.tool)
        with pytest.raises(LayoutError, match=r"cannot be arm A: .* it has 5 joints on its chain to"):
            init_cell(ArmChoice(arm.urdf, arm.tool), tmp_path / "cell.toml")
        with pytest.raises(LayoutError, match="cannot be arm B"):
            init_cell(ArmChoice(ROBOTS_DIR / "viper850.urdf", "gripper_tcp"), tmp_path / "cell.toml",
                      ArmChoice(arm.urdf, arm.tool))
        assert Arm.from_urdf(arm.urdf, tool_frame=arm.tool).dof == 5  # the arm itself loads
    # a hand-written layout with the SO-100 as A: refused by the Python API too
    paper = (ROBOTS_DIR.parent / "data" / "paper_scene.toml").read_text()
    head, rest = paper.split("[arm_b]", 1)
    arm_a = (f'[arm_a]\nurdf = "{BY_NAME["so100"].urdf}"\ntool_frame = "gripper"\n'
             'base_xyz = [-0.25, -0.45, 0.0]\nbase_rpy = [0.0, 0.0, 1.5707963267948966]\n\n')
    text = head[:head.index("[arm_a]")] + arm_a + "[arm_b]" + rest.replace('urdf = "viper650.urdf"',
                                                                         f'urdf = "{ROBOTS_DIR / "viper650.urdf"}"')
    text = text.replace('spheres = "viper650_spheres.toml"', f'spheres = "{ROBOTS_DIR / "viper650_spheres.toml"}"')
    text = re.sub(r"q_a = \[[^\]]*\]", "q_a = [0.0, 0.0, 0.0, 0.0, 0.0]", text)
    layout_file = tmp_path / "so100_layout.toml"
    layout_file.write_text(text)
    with pytest.raises(HscError, match=r"cannot be arm A: .* it has 5 joints on its chain to 'gripper'"):
        system_from_layout(load_layout(layout_file))


def _cell(arm: SerialArm, folder: Path, role: str) -> tuple[int, Path]:
    out = folder / f"{arm.name}_{role}.toml"
    if role == "a":
        argv = ["layout", "init", "--arm-a", str(arm.urdf), "--tool-a", arm.tool, "--out", str(out)]
    else:
        argv = ["layout", "init", "--arm-a", str(ROBOTS_DIR / "viper850.urdf"), "--tool-a", "gripper_tcp",
                "--arm-b", str(arm.urdf), "--tool-b", arm.tool, "--out", str(out)]
    return main(argv), out


def _check_layout(arm: SerialArm, folder: Path, capsys) -> Path | None:
    """hsc layout init with the arm as A and as B: written, or refused in one line, as the table says."""
    row = TABLE[arm.name]
    cell_a = None
    for role, documented in (("a", row[4]), ("b", row[5])):
        code, out = _cell(arm, folder, role)
        if documented == "ok":
            assert code == 0 and out.is_file(), (arm.name, role, capsys.readouterr().err)
            capsys.readouterr()
            if role == "a":
                cell_a = out
                height = load_layout(out).arm_a.T_world_base[2, 3]
                assert height in (0.0, 0.2, 0.4) and (height > 0) == ("on a pedestal" in out.read_text())
        else:
            assert code == 2, (arm.name, role)
            line = _one_line(capsys)
            assert documented.removeprefix("refused: ") in line, (documented, line)
    return cell_a


def _check_trial(arm: SerialArm, cell: Path, folder: Path) -> None:
    documented = TABLE[arm.name][6]
    out = folder / f"{arm.name}_trial"
    code = main(["trial", "--layout", str(cell), "--condition", "SHR", "--subject", "0", "--seed", "0",
                 "--out", str(out), "--timeout", "60"])
    metrics = json.loads((out / "metrics.json").read_text())
    if documented.startswith("success"):
        assert code == 0 and metrics["success"] and metrics["collisions"] == 0, metrics
        assert f"{metrics['completion_time']:.1f} s" in documented, (documented, metrics["completion_time"])
    else:
        assert documented.startswith("failed") and not metrics["success"], (documented, metrics)
        assert metrics["reason"] in documented


def test_the_kinova_makes_a_cell_as_a_and_b_and_completes_a_trial(tmp_path: Path, capsys) -> None:
    """The default run's one end-to-end arm: all of its meshes are Collada (converted, cached)."""
    arm = BY_NAME.get("kinova")
    if arm is None:
        pytest.skip("example-robot-data is not installed")
    cell = _check_layout(arm, tmp_path, capsys)
    assert cell is not None
    _check_trial(arm, cell, tmp_path)


@slow
@pytest.mark.parametrize("name", sorted(arm.name for arm in ARMS if arm.joints >= 6 and arm.name != "kinova"))
def test_layout_init_and_the_shr_trial_as_the_table_says(name: str, tmp_path: Path, capsys) -> None:
    arm = BY_NAME[name]
    cell = _check_layout(arm, tmp_path, capsys)
    if cell is not None and arm.joints in (6, 7):
        _check_trial(arm, cell, tmp_path)


@pytest.mark.parametrize("name", ["so100", "ur5_robot", "panda", "z1"])
def test_the_chain_length_bounds_the_reach_from_above(name: str) -> None:
    """B's reach refusal uses the chain's length as an upper bound of the tool's distance from the
    base: no configuration may reach further (random ones, and the arm stretched at q = 0)."""
    from hsc.arm import Arm
    from hsc.arm_roles import chain_length

    arm = BY_NAME.get(name)
    if arm is None:
        pytest.skip("example-robot-data is not installed")
    loaded = Arm.from_urdf(arm.urdf, tool_frame=arm.tool)
    bound = chain_length(loaded)
    rng = np.random.default_rng(0)
    qs = [np.clip(np.zeros(loaded.dof), *loaded.sampling_bounds())] + [loaded.random_configuration(rng)
                                                                       for _ in range(500)]
    furthest = max(float(np.linalg.norm(loaded.tool_pose(q)[:3, 3])) for q in qs)
    assert furthest <= bound + 1e-9 and furthest > 0.6 * bound  # an upper bound, and not a loose one
