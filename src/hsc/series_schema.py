"""What each column of a trial's time series means: unit, frame, components, and the trial's metadata.

One place for the meaning of the per-tick log (:class:`hsc.loop.TickLog` plus the trial's own
columns), used to annotate ``timeseries.parquet`` (field metadata ``unit``, ``frame``,
``component``, ``description``; schema metadata ``hsc`` = JSON of :func:`trial_metadata`) and the
MCAP log, so tools that read those files need no other document. Frames: W world, M the
master's workspace frame (docs/frames-and-units.md).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")
WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")
JOINTS_A, JOINTS_B = "joints_a", "joints_b"  # components named by the arm's joints (trial_metadata)


@dataclass(frozen=True, slots=True)
class ColumnInfo:
    unit: str  # SI unit, "1" for dimensionless, "" for text / flags
    description: str
    frame: str = ""  # W, M or "" (not a vector in space)
    components: tuple[str, ...] | str = ()  # names of the k columns of a vector, or JOINTS_A / JOINTS_B


COLUMNS: dict[str, ColumnInfo] = {
    "t": ColumnInfo("s", "time of the tick (simulated time in a simulation)"),
    "q_a": ColumnInfo("rad", "arm A's measured joint positions", components=JOINTS_A),
    "q_b": ColumnInfo("rad", "arm B's measured joint positions", components=JOINTS_B),
    "u_m": ColumnInfo("m/s, rad/s", "handle twist given to the controller (zero while clutched)", "M", TWIST),
    "f_cmd": ColumnInfo("N, N m", "wrench the loop wrote to the device (after the tank)", "M", WRENCH),
    "f_m": ColumnInfo("N, N m", "wrench the device rendered, mean over the period (zero while clutched)", "M",
                      WRENCH),
    "f_h": ColumnInfo("N, N m", "the operator's hand wrench on the handle, mean over the period", "M", WRENCH),
    "qdot_a_cmd": ColumnInfo("rad/s", "arm A's joint velocities sent (after the rate limits)", components=JOINTS_A),
    "qdot_b_cmd": ColumnInfo("rad/s", "arm B's joint velocities sent (after the rate limits)", components=JOINTS_B),
    "H": ColumnInfo("J", "the constraint cost H (eq 6 with h_E)"),
    "d_min": ColumnInfo("m", "smallest distance between the two arms' spheres"),
    "speed_b": ColumnInfo("m/s", "speed of arm B's camera", "W"),
    "mode": ColumnInfo("", "arm A's mode: teleop (eq 8), far (eq 13) or near (eq 11)"),
    "status": ColumnInfo("", "hsc.control.ControlStatus bits of the tick"),
    "device_lost": ColumnInfo("", "the master's sample was stale: zero twist and cue, arm A stopped"),
    "phase": ColumnInfo("", "the simulated operator's task phase"),
    "gripper_closed": ColumnInfo("", "gripper command (true: close)"),
    "clutch": ColumnInfo("", "the operator holds the clutch"),
    "collisions": ColumnInfo("1", "A-B contact events so far (cumulative)"),
    "cue_work": ColumnInfo("J", "work of the cue on the hand over the period (energy tank, hsc.tank)"),
    "tank_energy": ColumnInfo("J", "energy in the cue's tank"),
    "tank_dissipated": ColumnInfo("J", "energy the tank has taken from the handle's damping so far"),
    "tank_withheld": ColumnInfo("J", "cue energy the tank refused so far"),
    "tank_scale": ColumnInfo("1", "factor the tank applied to the cue this period"),
}
COST_TERM = ColumnInfo("J", "one term of H")  # the H_<term> columns


def column_info(name: str) -> ColumnInfo | None:
    """The meaning of a series key, or None for a key this module does not know."""
    if name in COLUMNS:
        return COLUMNS[name]
    if name.startswith("H_"):
        return ColumnInfo(COST_TERM.unit, f"the term {name[2:]} of H")
    return None


def component_names(info: ColumnInfo, width: int, metadata: Mapping[str, Any]) -> list[str]:
    """Names of the ``width`` columns of a vector key (joint names from ``metadata``), else indices."""
    names: Sequence[str] = ()
    if info.components == JOINTS_A:
        names = metadata.get("joint_names_a", ())
    elif info.components == JOINTS_B:
        names = metadata.get("joint_names_b", ())
    elif isinstance(info.components, tuple):
        names = info.components
    return list(names) if len(names) == width else [str(k) for k in range(width)]


def trial_metadata(metrics: Mapping[str, Any], joint_names_a: Sequence[str] = (),
                   joint_names_b: Sequence[str] = (), control_period: float | None = None) -> dict[str, Any]:
    """The trial's identity for the file headers: condition, subject, seed, package version,
    parameter hash, success and reason, the arms' joint names, the control period [s]."""
    keys = ("condition", "subject", "seed", "version", "param_hash", "success", "reason")
    meta: dict[str, Any] = {k: metrics[k] for k in keys if k in metrics}
    meta["joint_names_a"], meta["joint_names_b"] = list(joint_names_a), list(joint_names_b)
    if control_period is not None:
        meta["control_period"] = float(control_period)
    meta["frames"] = {"W": "world", "M": "the master's workspace frame (R_world_master maps it to W)"}
    return meta


def encode_metadata(meta: Mapping[str, Any]) -> bytes:
    return json.dumps(dict(meta), sort_keys=True, default=str).encode()
