"""Interactive teleoperation in the browser (``hsc teleop``, docs/teleop.md).

Modules, each with one job:

- :mod:`~hsc.teleop.mapping`: gizmo displacement -> hand set-point -> rate map u_m (pure);
- :mod:`~hsc.teleop.watchdog`: dead-man timing of the holder's signs of life (pure);
- :mod:`~hsc.teleop.arbiter`: one holder of the handle at a time (pure);
- :mod:`~hsc.teleop.tuning`: validated live parameter changes and parameter files (pure);
- :mod:`~hsc.teleop.geometry`, :mod:`~hsc.teleop.feature_view`: what the page draws (pure);
- :mod:`~hsc.teleop.config`: the settings of a session (watchdog timeout, rates, mapping, ...);
- :mod:`~hsc.teleop.session_input`: what the threads tell a session (holder, signs of life, handle,
  buttons, pending changes), recorded under a lock for the next tick;
- :mod:`~hsc.teleop.session`: plant + controller + master device of one session, one tick at a time;
- :mod:`~hsc.teleop.snapshot`: the state after a tick, for display and tests;
- :mod:`~hsc.teleop.loop`: the real-time control thread;
- :mod:`~hsc.teleop.spacemouse`: optional SpaceMouse input;
- :mod:`~hsc.teleop.access`, :mod:`~hsc.teleop.param_files`: the access token, Host and Origin
  checks, and the parameter files the page may write;
- :mod:`~hsc.teleop.app`: the viser web app (server, heartbeat, display thread) with its parts
  :mod:`~hsc.teleop.page_scene` (3D scene), :mod:`~hsc.teleop.page_controls` (shared controls),
  :mod:`~hsc.teleop.page_tabs` (each tab's handle) and :mod:`~hsc.teleop.gui_values`.

The web app (``app``, ``page_scene``, ``page_controls``) needs the ``viser`` package; everything
else imports without it.
"""

from __future__ import annotations

from hsc.extras import require

require("sim", "hsc.teleop (the plant behind the page)")
require("teleop", "hsc teleop")


from hsc.teleop.arbiter import HandleArbiter
from hsc.teleop.config import TeleopConfig
from hsc.teleop.mapping import HandleMapping, HandlePose
from hsc.teleop.session import TeleopSession
from hsc.teleop.snapshot import Snapshot
from hsc.teleop.tuning import TUNABLES, Tuning, TuningResult
from hsc.teleop.watchdog import Watchdog

__all__ = ["TUNABLES", "HandleArbiter", "HandleMapping", "HandlePose", "Snapshot", "TeleopConfig", "TeleopSession",
           "Tuning", "TuningResult", "Watchdog"]
