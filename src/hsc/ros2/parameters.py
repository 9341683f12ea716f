"""``hsc run``'s ROS 2 parameters: the ``--ros2-config`` options as node parameters of the same names.

Every option of a ``--ros2-config`` section is also the parameter ``<section>.<key>`` of the node
``hsc`` (``arm_a.state_topic``, ``device.clutch_button``, ...). The file's values are declared as the
parameters' values, and the command line's ``--ros-args -p arm_a.state_topic:=/left/joint_states``
or ``--params-file FILE`` (YAML, ``hsc: ros__parameters: arm_a: state_topic: ...``) win over them,
as ROS 2 parameter overrides win over a node's own values. ``ros2 param list /hsc`` then shows what
the run uses. A TOML value a parameter cannot hold (a table, a list of lists such as a 3x3 matrix,
a list of mixed types) stays a file-only option. Unknown sections or keys are refused by the
backends in one line, as for the file.

Remaps (``-r /arm_a/joint_states:=/left/joint_states``) need nothing here: rcl applies them to every
topic the node creates. ``use_sim_time`` is rclpy's own parameter: the header stamps hsc sends then
follow ``/clock``; the loop's timing stays on the monotonic clock.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from hsc.errors import InvalidParameter

__all__ = ["ROS_ARGS", "merge_parameters", "parameter_value", "split_ros_args"]

ROS_ARGS = "--ros-args"
_BUILT_IN = {"use_sim_time", "start_type_description_service"}  # rclpy's own parameters of every node


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(hsc's arguments, the ROS arguments): everything from the first ``--ros-args`` on is ROS's."""
    argv = list(argv)
    if ROS_ARGS not in argv:
        return argv, []
    k = argv.index(ROS_ARGS)
    return argv[:k], argv[k:]


def parameter_value(value: Any) -> Any:
    """``value`` as a ROS 2 parameter value (bool, int, float, str, or a list of one of them), or None
    when a parameter cannot hold it."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)) and value:
        kinds = {type(v) for v in value}
        if kinds <= {int, float} and bool not in kinds and len(kinds) == 2:
            return [float(v) for v in value]
        if len(kinds) == 1 and kinds <= {bool, int, float, str}:
            return list(value)
    return None


def _plain(value: Any) -> Any:
    """A parameter's value as TOML would have given it (arrays as lists)."""
    if isinstance(value, (bool, int, float, str)):
        return value
    return list(value)


def merge_parameters(node: Any, options: Mapping[str, Mapping[str, Any]],
                     sections: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Declare ``<section>.<key>`` for each option of ``options`` (the --ros2-config tables) on the
    rclpy ``node`` and return the options with every ``<section>.<key>`` parameter the node has
    (overrides from the command line included) in place of the file's. A parameter named after a
    section that does not exist gets one line."""
    from rclpy.parameter import Parameter

    for section, table in options.items():
        for key, value in table.items():
            name = f"{section}.{key}"
            ros_value = parameter_value(value)
            if ros_value is None or node.has_parameter(name):  # already given on the command line: it wins
                continue
            node.declare_parameter(name, ros_value)
    merged = {section: dict(table) for section, table in options.items()}
    for name, parameter in node.get_parameters_by_prefix("").items():
        if name in _BUILT_IN or parameter.type_ == Parameter.Type.NOT_SET:
            continue
        section, _, key = name.partition(".")
        if not key or section not in sections:
            raise InvalidParameter(f"ROS parameter {name!r} is not an option of hsc run: use <section>.<key> with a "
                                   f"section among {', '.join(sections)} (docs/ros2.md, \"Parameters\")")
        merged.setdefault(section, {})[key] = _plain(parameter.value)
    return merged
