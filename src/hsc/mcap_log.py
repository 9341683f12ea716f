"""A trial's time series as a rosbag2 with MCAP storage and standard ROS 2 message types.

``write_mcap(series, folder, metadata)`` writes ``folder/`` (``metadata.yaml`` + one ``.mcap``):
``ros2 bag play folder`` replays it and Foxglove opens the ``.mcap`` directly. Message types
are ROS 2 Kilted's (the distribution the ``[ros2]`` extra installs), serialised as CDR by the
``rosbags`` library; ROS 2 itself is not needed to write or read the log.

Topics, one message per control tick, stamped with the tick's time t (simulated seconds from
the trial's start; docs/outputs.md):

    /arm_a/joint_states, /arm_b/joint_states   sensor_msgs/JointState  position = q [rad], by joint name
    /arm_a/joint_velocity_command, ...b...      sensor_msgs/JointState  velocity = qdot_cmd [rad/s]
    /master/twist                               geometry_msgs/TwistStamped  u_m, frame "master" [m/s, rad/s]
    /master/wrench_command                      geometry_msgs/WrenchStamped f_cmd, frame "master" [N, N m]
    /master/wrench_rendered, /operator/hand_wrench   f_m, f_h (trials), frame "master"
    /hsc/<name>                                 std_msgs/Float64  each scalar numeric column (H, H_<term>,
                                                d_min, speed_b, collisions, the tank's columns) in its
                                                hsc.series_schema unit
    /hsc/status                                 diagnostic_msgs/DiagnosticStatus  level OK or WARN (a
                                                ControlStatus flag set), message = mode, values = the
                                                flag names, phase, clutch, gripper, device_lost

The trial's identity (hsc.series_schema.trial_metadata) goes into the bag's custom data under
``hsc``.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hsc.errors import HscError
from hsc.extras import require
from hsc.file_input import read_text_input
from hsc.series_schema import encode_metadata

FRAME_MASTER = "master"
_VECTOR_TOPICS = {  # series key -> (topic, message kind)
    "u_m": ("/master/twist", "twist"),
    "f_cmd": ("/master/wrench_command", "wrench"),
    "f_m": ("/master/wrench_rendered", "wrench"),
    "f_h": ("/operator/hand_wrench", "wrench"),
}
_STATUS_KEYS = ("phase", "clutch", "gripper_closed", "device_lost")


def _typestore() -> Any:
    require("mcap", "an MCAP log")
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


def _flag_names(bits: int) -> str:
    from hsc.control.status import ControlStatus

    return ",".join(f.name or "" for f in ControlStatus if f and f.value & bits)


def write_mcap(series: Mapping[str, np.ndarray], folder: str | Path, metadata: Mapping[str, Any]) -> Path:
    """Write the bag folder (module docstring) and return the path of its ``.mcap`` file.

    ``metadata`` needs ``joint_names_a`` and ``joint_names_b`` (hsc.series_schema.trial_metadata).
    An existing ``folder`` is replaced only when it is a bag this function wrote (it holds a
    ``metadata.yaml`` and ``.mcap`` files and nothing else); the bag is built under a temporary
    name and renamed, so a reader never sees half a log.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _typestore()
    folder = Path(folder)
    names_a, names_b = list(metadata.get("joint_names_a", ())), list(metadata.get("joint_names_b", ()))
    t = np.asarray(series["t"], dtype=float)
    for key, names in (("q_a", names_a), ("q_b", names_b)):
        if np.asarray(series[key]).shape[1] != len(names):
            raise HscError(f"{key} has {np.asarray(series[key]).shape[1]} joints but the metadata names {len(names)}")
    if folder.exists() and not _is_own_bag(folder):
        raise HscError(f"{folder} exists and is not an MCAP log written by hsc; choose another folder")
    # built as <parent>/.<name>.part/<name> and moved: the .mcap inside is named after the final folder
    staging = folder.with_name(f".{folder.name}.part")
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    tmp = staging / folder.name
    Time = ts.types["builtin_interfaces/msg/Time"]
    Header = ts.types["std_msgs/msg/Header"]
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    TwistStamped, Twist = ts.types["geometry_msgs/msg/TwistStamped"], ts.types["geometry_msgs/msg/Twist"]
    WrenchStamped, Wrench = ts.types["geometry_msgs/msg/WrenchStamped"], ts.types["geometry_msgs/msg/Wrench"]
    Float64 = ts.types["std_msgs/msg/Float64"]
    DiagnosticStatus = ts.types["diagnostic_msgs/msg/DiagnosticStatus"]
    KeyValue = ts.types["diagnostic_msgs/msg/KeyValue"]
    empty = np.zeros(0)

    def header(k: int, frame: str) -> Any:
        sec = int(np.floor(t[k]))
        return Header(stamp=Time(sec=sec, nanosec=int(round((t[k] - sec) * 1e9)) % 1_000_000_000), frame_id=frame)

    scalars = [key for key, values in series.items() if key != "t" and np.asarray(values).ndim == 1
               and np.asarray(values).dtype.kind in "fiu" and key != "status"]
    with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.set_custom_data("hsc", encode_metadata(metadata).decode())
        conn: dict[str, Any] = {}

        def connection(topic: str, msgtype: str) -> Any:
            if topic not in conn:
                conn[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            return conn[topic]

        def write(topic: str, msgtype: str, k: int, message: Any) -> None:
            stamp_ns = int(round(t[k] * 1e9))
            writer.write(connection(topic, msgtype), stamp_ns, ts.serialize_cdr(message, msgtype))

        for k in range(len(t)):
            for arm, names in (("a", names_a), ("b", names_b)):
                q = np.asarray(series[f"q_{arm}"][k], dtype=float)
                write(f"/arm_{arm}/joint_states", "sensor_msgs/msg/JointState", k,
                      JointState(header=header(k, "world"), name=names, position=q, velocity=empty, effort=empty))
                if f"qdot_{arm}_cmd" in series:
                    v = np.asarray(series[f"qdot_{arm}_cmd"][k], dtype=float)
                    write(f"/arm_{arm}/joint_velocity_command", "sensor_msgs/msg/JointState", k,
                          JointState(header=header(k, "world"), name=names, position=empty, velocity=v, effort=empty))
            for key, (topic, kind) in _VECTOR_TOPICS.items():
                if key not in series:
                    continue
                x = [float(v) for v in series[key][k]]
                if kind == "twist":
                    write(topic, "geometry_msgs/msg/TwistStamped", k, TwistStamped(
                        header=header(k, FRAME_MASTER), twist=Twist(linear=Vector3(*x[:3]), angular=Vector3(*x[3:]))))
                else:
                    write(topic, "geometry_msgs/msg/WrenchStamped", k, WrenchStamped(
                        header=header(k, FRAME_MASTER), wrench=Wrench(force=Vector3(*x[:3]), torque=Vector3(*x[3:]))))
            for key in scalars:
                write(f"/hsc/{key}", "std_msgs/msg/Float64", k, Float64(data=float(series[key][k])))
            if "status" in series:
                bits = int(series["status"][k])
                values = [KeyValue(key="flags", value=_flag_names(bits)), KeyValue(key="bits", value=str(bits))]
                values += [KeyValue(key=key, value=str(series[key][k])) for key in _STATUS_KEYS if key in series]
                mode = str(series["mode"][k]) if "mode" in series else ""
                write("/hsc/status", "diagnostic_msgs/msg/DiagnosticStatus", k, DiagnosticStatus(
                    level=DiagnosticStatus.WARN if bits else DiagnosticStatus.OK, name="hsc", message=mode,
                    hardware_id="hsc", values=values))
    if folder.exists():
        shutil.rmtree(folder)
    tmp.rename(folder)
    staging.rmdir()
    files = sorted(folder.glob("*.mcap"))
    return files[0]


def _is_own_bag(folder: Path) -> bool:
    if not folder.is_dir():
        return False
    names = {p.name for p in folder.iterdir()}
    return "metadata.yaml" in names and all(n == "metadata.yaml" or n.endswith(".mcap") for n in names)


def read_custom_metadata(folder: str | Path) -> dict[str, Any]:
    """The trial metadata a bag written by :func:`write_mcap` carries in its metadata.yaml ({} when none)."""
    from ruamel.yaml import YAML  # rosbags' own YAML library

    info = YAML(typ="safe").load(read_text_input(Path(folder) / "metadata.yaml", "bag metadata", HscError))
    raw = (info.get("rosbag2_bagfile_information", {}).get("custom_data") or {}).get("hsc")
    return json.loads(raw) if raw else {}
