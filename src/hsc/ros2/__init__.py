"""ROS 2 side of hsc (docs/ros2.md): a node helper, the status publisher of ``hsc run``, the
``hsc sim-robot`` node serving the MuJoCo plant behind ros2_control-style topics, and a stand-in
device node driven by the simulated participant.

Nothing here is imported by the core: ``import hsc`` works without ROS 2. The modules of this
package import ``rclpy`` and the message packages only when a node is made
(:func:`require_rclpy`), and say what to install when they are missing (``pip install
'haptic-shared-control[ros2]'``).
"""

from __future__ import annotations

import os
from typing import Any

from hsc.errors import DeviceUnavailable
from hsc.extras import install_hint

__all__ = ["INSTALL_HINT", "loopback_by_default", "require_rclpy"]

INSTALL_HINT = (f"{install_hint('ros2')} (the ROS 2 wheels ros-rclpy, ros-rmw-fastrtps-cpp and the message "
                "packages)")


def loopback_by_default(env: dict[str, str] | os._Environ[str] | None = None) -> None:
    """Keep discovery on this machine unless the user chose otherwise.

    Sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` when neither it nor the older
    ``ROS_LOCALHOST_ONLY`` is set (in ``env``, default ``os.environ``, read by rcl at init). A lab
    that runs hsc on another machine than its robot exports ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``.
    """
    env = os.environ if env is None else env
    if "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env and "ROS_LOCALHOST_ONLY" not in env:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def require_rclpy() -> Any:
    """Import and return ``rclpy``, or raise :class:`hsc.errors.DeviceUnavailable` saying what to install.

    The wheels find their shared libraries through ``LD_LIBRARY_PATH``, which their start-up hook
    (installed with them) sets by restarting the interpreter once; an interpreter started without
    site hooks (``python -S``/``-I``) cannot load them, and the error says so.
    """
    try:
        import geometry_msgs.msg  # noqa: F401
        import rclpy
        import rclpy.executors  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
        import std_msgs.msg  # noqa: F401
    except ImportError as exc:
        raise DeviceUnavailable(f"ROS 2 is not available ({_first_line(exc)}); {INSTALL_HINT}") from exc
    return rclpy


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
