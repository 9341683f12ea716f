"""A starting cell for any two arms: ``hsc layout init --arm-a URDF --tool-a FRAME [--arm-b URDF --tool-b FRAME]``.

The cell is the paper's (docs/scene-layout.md): a floor, a belt 2 m long, 0.4 m wide, its top at
z = 0.2 m, the object A grasps (a 5 cm cube) and B's target (a 4 x 4 x 12 cm parallelepiped) where
the paper has them, with ``[roles]`` naming the two. What depends on the arms:

- **Bases.** A stands on the -y side of the belt facing it (base x axis along +y), B on the +y side
  facing it, 0.2 m apart along the belt as in the paper. Each base is set back from the object by
  0.6 of the arm's reach (the largest distance of its tool frame from its base over 256 sampled
  configurations; then 0.5, 0.4, 0.3 until both homes below are found; then 0.7 and 0.8, for a
  long arm whose elbow folds into the belt or the floor nearer; then A's base raised 0.2 and
  0.4 m at 0.6-0.3, for a short arm, the file saying A stands on a pedestal that high, which the
  cell does not model: ``PLACEMENTS``), and at least 0.35 m from the belt's centre line (0.15 m
  clear of its edge).
  Without ``--arm-b`` B is the paper's Viper 650 with its camera at the paper's pose.
- **home** by inverse kinematics (:mod:`hsc.ik`): A's tool frame 0.15 m above the cube with its z
  axis pointing down (rotation about the vertical left free; if that is not clear, 0.15-0.2 m
  back toward A and 0.2-0.3 m up, ``A_HOME_OFFSETS``); B's tool frame (its camera, z
  forward) 0.3 m above the target looking down; each the solution nearest the middle of the
  joint ranges among those with the cost H finite, no term violated and every sphere of the
  arm above the belt top and the floor (20 random restarts, seed 0). The paper's Viper 650 keeps
  the paper's ``home``.
- **Roles.** A needs at least 6 joints on its chain, B at least 5 and a chain long enough to hold its
  camera above the target from the nearest base allowed (:mod:`hsc.arm_roles`); an arm that cannot
  is refused in one line before anything is placed.
- **Command limits.** Each joint gets the paper's acceleration and jerk limits in
  ``joint_limits`` (ControlParams' defaults: 7.5 rad/s^2, 375 rad/s^3 for the first three joints,
  15 and 750 for the others), sized to the arm whatever its number of joints.
- **Fingers.** Joints of A off its tool chain (a gripper) are locked open (upper limit) and
  their links left out of h_E, as the paper's fingers are (they touch what lies on the belt).
  When A's URDF has none (a bare flange such as the UR5's ``tool0``), the cell says
  ``gripper = "auto"``: the paper's parallel gripper is mounted on the tool frame
  (:mod:`hsc.tool_mount`), A's tool frame is then its ``gripper_tcp``, and its fingers are
  locked open and left out of h_E the same way.

The user edits the file afterwards (positions, objects, more configurations).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hsc.arm import Arm
from hsc.arm_roles import require_role
from hsc.cell_geometry import B_ABOVE, BELT_TOP, CUBE, MIN_SETBACK, TARGET
from hsc.errors import HscError, LayoutError
from hsc.ik import solve_tool_pose_restarts
from hsc.layout import PAPER_LAYOUT, load_layout
from hsc.robots import ROBOTS_DIR
from hsc.tool_mount import finger_joints, mounted_urdf
from hsc.urdf_model import UrdfModel

SETBACK_SHARES = (0.6, 0.5, 0.4, 0.3)  # base set back from the object by this share of the reach, tried in turn
# (setback share, height [m] of A's base) tried in turn: the shares above on the floor, then a long arm set
# further back (its elbow folds into the belt or the floor nearer), then A on a pedestal (a short arm)
PLACEMENTS = (*((share, 0.0) for share in SETBACK_SHARES), (0.7, 0.0), (0.8, 0.0),
              *((share, height) for height in (0.2, 0.4) for share in SETBACK_SHARES))
# [m] home: A's tool frame from the cube (tried in turn: above it, then back toward A and higher, clear of
# B's camera), B's above the target
A_HOME_OFFSETS = ((0.0, 0.0, 0.15), (0.0, -0.15, 0.2), (0.0, -0.2, 0.3), (-0.15, -0.2, 0.3))
PAPER_B = {"urdf": "viper650.urdf", "spheres": "viper650_spheres.toml", "tool_frame": "camera_optical",
           "flange_frame": "flange", "base_xyz": [0.2, 0.55, 0.0], "base_rpy": [0.0, 0.0, -math.pi / 2]}


@dataclass(frozen=True)
class ArmChoice:
    urdf: Path
    tool: str


def reach(arm: Arm, samples: int = 256, seed: int = 0) -> float:
    """Largest distance [m] of the tool frame from the base origin over random configurations."""
    rng = np.random.default_rng(seed)
    base = arm.T_world_base[:3, 3]
    return max(float(np.linalg.norm(arm.tool_pose(arm.random_configuration(rng))[:3, 3] - base))
               for _ in range(samples))


def _rate_table(arm: Arm) -> dict[str, dict[str, float]]:
    """Command limits per joint, the paper's defaults (ControlParams): 7.5 rad/s^2 and 375 rad/s^3 for
    the first three joints, 15 and 750 for the others."""
    return {name: {"acceleration": 7.5 if k < 3 else 15.0, "jerk": 375.0 if k < 3 else 750.0}
            for k, name in enumerate(arm.joint_names)}


def _down(position: np.ndarray) -> np.ndarray:
    """Tool pose at ``position`` with its z axis along -world z (x along world x)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = position
    return T


def _home(arm: Arm, target: np.ndarray, clear: Callable[[np.ndarray], bool]) -> np.ndarray:
    """IK to ``target`` pointing down, nearest the middle of the ranges among solutions ``clear`` accepts."""
    mid = arm.mid_configuration()

    def score(q: np.ndarray) -> float:
        return float(np.linalg.norm(q - mid)) + (0.0 if clear(q) else 1e6)

    weights = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])  # rotation about world z free
    q = solve_tool_pose_restarts(arm, _down(target), mid, restarts=20, seed=0, score=score, weights=weights)
    if not clear(q):
        raise LayoutError(f"arm {arm.name}: no home configuration found that clears the belt and the other arm; "
                          "place the base by hand")
    return q


def _relative(path: Path, folder: Path) -> str:
    """``path`` relative to the layout's folder when it lies inside it, else absolute."""
    path, folder = path.resolve(), folder.resolve()
    return os.path.relpath(path, folder) if path.is_relative_to(folder) else str(path)


def _toml_value(v: object) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float | int):
        return repr(float(v))
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {v!r}")


def _table(name: str, values: dict[str, object]) -> list[str]:
    return [f"[{name}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items()), ""]


def init_cell(arm_a: ArmChoice, out: Path, arm_b: ArmChoice | None = None) -> str:
    """The TOML text of a starting cell (module docstring); URDF paths relative to ``out``'s folder."""
    folder = out.absolute().parent
    urdf_a = UrdfModel.load(arm_a.urdf)
    fingers = finger_joints(urdf_a, arm_a.tool) if arm_a.tool in urdf_a.links else ()
    gripper = "urdf"
    model_a = urdf_a
    tool_a = arm_a.tool
    if arm_a.tool in urdf_a.links and not fingers:  # a bare flange: mount the parallel gripper (hsc.tool_mount)
        gripper = "auto"
        model_a, tool_a = mounted_urdf(urdf_a, arm_a.tool, gripper=gripper)
        fingers = finger_joints(model_a, tool_a)
    locked = {j.name: (j.upper if math.isfinite(j.upper) else 0.0) for j in fingers}
    a0 = Arm.from_urdf(model_a, tool_frame=tool_a, name="A", locked_joints=locked)
    require_role(a0, "A", str(arm_a.urdf))  # one line when the arm cannot do A's part (hsc.arm_roles)
    b0 = Arm.from_urdf(arm_b.urdf, tool_frame=arm_b.tool, name="B") if arm_b is not None else None
    if b0 is not None and arm_b is not None:
        require_role(b0, "B", str(arm_b.urdf))
    reach_a, reach_b = reach(a0), (reach(b0) if b0 is not None else 0.0)
    failure: HscError | None = None
    for share, height in PLACEMENTS:  # nearer the belt, then further, then A raised, until both homes are found
        table_a: dict[str, object] = {"urdf": _relative(arm_a.urdf, folder), "tool_frame": arm_a.tool,
                                      "base_xyz": [CUBE[0] - 0.2, -max(share * reach_a, MIN_SETBACK), height],
                                      "base_rpy": [0.0, 0.0, math.pi / 2]}
        if gripper != "urdf":
            table_a["gripper"] = gripper
        table_a["joint_limits"] = _rate_table(a0)
        if locked:
            table_a["locked_joints"] = locked
            table_a["environment_exclude_links"] = [j.child for j in fingers]
        if arm_b is None:
            table_b: dict[str, object] = {**PAPER_B, "urdf": _relative(ROBOTS_DIR / "viper650.urdf", folder),
                                          "spheres": _relative(ROBOTS_DIR / "viper650_spheres.toml", folder)}
        else:
            table_b = {"urdf": _relative(arm_b.urdf, folder), "tool_frame": arm_b.tool,
                       "base_xyz": [TARGET[0] + 0.08, max(share * reach_b, MIN_SETBACK), 0.0],
                       "base_rpy": [0.0, 0.0, -math.pi / 2], "joint_limits": _rate_table(b0)}  # type: ignore[arg-type]
        paper = PAPER_LAYOUT.read_text()
        scene = paper[paper.index("[[obstacle]]"):paper.index("# Named configurations")].rstrip()
        pedestal = [f"# A's base stands {height} m above the floor: mount it on a pedestal that high (the cell has "
                    "no pedestal geometry)."] if height > 0 else []
        head = ['# hsc starting cell (hsc layout init): the paper\'s belt and objects, bases and "home" placed for',
                "# these arms; edit freely (docs/scene-layout.md).", *pedestal, 'name = "cell"', "",
                *_table("roles", {"grasp": "cube", "target": "parallelepiped"}),
                *_table("arm_a", table_a), *_table("arm_b", table_b), scene, ""]
        draft = "\n".join(head)
        try:
            home = _find_home(draft, folder, arm_b is None)
        except HscError as exc:
            failure = exc
            continue
        return draft + "\n".join(_table("configuration.home", {"q_a": [round(float(v), 6) for v in home[0]],
                                                                 "q_b": [round(float(v), 6) for v in home[1]]}))
    raise LayoutError(f"no starting cell found for these arms ({failure}); write the layout by hand "
                      "(docs/scene-layout.md)")


def _find_home(draft: str, folder: Path, paper_b: bool) -> tuple[np.ndarray, np.ndarray]:
    from hsc.system import system_from_layout

    probe = folder / ".hsc_layout_init.toml"
    probe.write_text(draft)
    try:
        layout = load_layout(probe)
    finally:
        probe.unlink()
    system = system_from_layout(layout)
    a, b = system.arm_a, system.arm_b
    paper_home = load_layout().configurations["home"][1]

    def clear_of_belt(arm: Arm, q: np.ndarray) -> bool:
        kin = arm.kinematics(q)
        moving = arm.sphere_in_environment  # moving spheres that h_E watches (not the fingers, nor the auto-excluded)
        above = kin.sphere_centres[moving, 2] - kin.sphere_radii[moving]
        over_belt = np.abs(kin.sphere_centres[moving, 1]) < 0.2 + kin.sphere_radii[moving]
        return bool(np.all(above[over_belt] > BELT_TOP) and np.all(above > 0.0))

    q_b = paper_home if paper_b else _home(b, TARGET + [0.0, 0.0, B_ABOVE], lambda q: clear_of_belt(b, q))

    def clear_a(q: np.ndarray) -> bool:
        if not clear_of_belt(a, q):
            return False
        e = system.cost.evaluate_q(q, q_b)
        return bool(math.isfinite(e.value) and not e.any_violated)

    failure: HscError | None = None
    for offset in A_HOME_OFFSETS:
        try:
            return _home(a, CUBE + np.array(offset), clear_a), q_b
        except HscError as exc:
            failure = exc
    assert failure is not None
    raise failure


def write_cell(arm_a: ArmChoice, out: Path, arm_b: ArmChoice | None = None) -> Path:
    """Write :func:`init_cell` to ``out`` (refusing to overwrite) and check it loads for a trial."""
    if out.exists():
        raise LayoutError(f"{out} exists; choose another --out (hsc layout init does not overwrite)")
    text = init_cell(arm_a, out, arm_b)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    except OSError as exc:
        raise HscError(f"cannot write {out}: {exc.strerror or exc}") from exc
    return out


__all__ = ["ArmChoice", "init_cell", "reach", "write_cell"]
