"""Interactive teleoperation in the browser (``hsc teleop``, docs/teleop.md).

Modules, each with one job:

- :mod:`~hsc.teleop.mapping`: gizmo displacement -> hand set-point -> rate map u_m (pure);
- :mod:`~hsc.teleop.watchdog`: dead-man timing of the holder's signs of life (pure);
- :mod:`~hsc.teleop.arbiter`: one holder of the handle at a time (pure);
- :mod:`~hsc.teleop.tuning`: validated live parameter changes and parameter files (pure);
- :mod:`~hsc.teleop.geometry`, :mod:`~hsc.teleop.feature_view`: what the page draws (pure);
- :mod:`~hsc.teleop.session`: plant + controller + master device of one session, one tick at a time;
- :mod:`~hsc.teleop.loop`: the real-time control thread;
- :mod:`~hsc.teleop.spacemouse`: optional SpaceMouse input;
- :mod:`~hsc.teleop.app`: the viser web app (scene, GUI, tabs, heartbeat, display thread).

The web app needs the ``viser`` package; everything else imports without it.
"""

from __future__ import annotations

from hsc.extras import require

require("sim", "hsc.teleop (the plant behind the page)")
require("teleop", "hsc teleop")


from hsc.teleop.arbiter import HandleArbiter
from hsc.teleop.mapping import HandleMapping, HandlePose
from hsc.teleop.session import Snapshot, TeleopConfig, TeleopSession
from hsc.teleop.tuning import TUNABLES, Tuning, TuningResult
from hsc.teleop.watchdog import Watchdog

__all__ = ["TUNABLES", "HandleArbiter", "HandleMapping", "HandlePose", "Snapshot", "TeleopConfig", "TeleopSession",
           "Tuning", "TuningResult", "Watchdog"]
