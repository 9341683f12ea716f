"""What the threads tell a teleoperation session, recorded under a lock for its next tick.

The page's callbacks, the heartbeat, the SpaceMouse reader and the program itself call these
methods from any thread. They only record: who holds the handle (:class:`HandleArbiter`), the
signs of life (:class:`Watchdog`), the holder's handle displacement, the buttons, and changes
(parameters, condition, ghost, reset) that the control thread applies at the start of its next
tick (:meth:`hsc.teleop.session.TeleopSession.tick`), so the controller, arms and plant are only
touched by that thread.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from hsc.conditions import Condition
from hsc.control.autonomy import autonomy_level
from hsc.devices.profiles import DeviceProfile
from hsc.errors import InvalidConfiguration
from hsc.params import SystemParams
from hsc.teleop.arbiter import HandleArbiter
from hsc.teleop.mapping import HandlePose
from hsc.teleop.param_files import ParamFolder
from hsc.teleop.tuning import Tuning, TuningResult
from hsc.teleop.watchdog import Watchdog

__all__ = ["GHOST", "SessionInput"]

GHOST = "ghost"  # holder name of the simulated operator


class SessionInput:
    """The input state of a session and its thread-safe setters (module docstring).

    Args:
        condition: the study condition to start in.
        tuning: the parameters in force and their validated changes.
        watchdog_timeout: longest accepted silence of the holder [s].
    """

    def __init__(self, condition: Condition, tuning: Tuning, watchdog_timeout: float) -> None:
        self._lock = threading.RLock()  # input state and pending changes
        self.tuning = tuning
        self.arbiter = HandleArbiter()
        self.watchdog = Watchdog(watchdog_timeout)
        self._condition = condition
        self._displacement = HandlePose.zero()
        self._gripper_closed = False
        self._spring = False
        self._ghost = False
        self._show_spheres = False
        self._pending_rebuild = False  # controller, devices, ghost from the parameters in force
        self._pending_reset = False
        self._message = "ready"
        self._grab_time = -math.inf  # [s] monotonic, for the cue fade-in

    @staticmethod
    def _now(now: float | None) -> float:
        return time.monotonic() if now is None else float(now)

    def grab(self, who: str, now: float | None = None) -> bool:
        """Take the handle (refused while someone else, or the ghost, holds it)."""
        with self._lock:
            was = self.arbiter.holder
            ok = self.arbiter.grab(who)
            if ok and was != who:
                self._displacement = HandlePose.zero()
                self.watchdog.arm(self._now(now))
                self._grab_time = self._now(now)
                self._message = f"{who} holds the handle"
            elif not ok:
                self._message = f"{who}: the handle is held by {self.arbiter.holder}"
            return ok

    def release(self, who: str) -> bool:
        """Let go (the stick recentres, u_m -> 0). Ignored unless ``who`` holds the handle."""
        with self._lock:
            if who == GHOST or not self.arbiter.release(who):
                return False
            self.watchdog.disarm()
            self._displacement = HandlePose.zero()
            self._message = f"{who} released the handle"
            return True

    def disconnect(self, who: str) -> None:
        """``who`` is gone (tab closed): release whatever it held."""
        if self.release(who):
            with self._lock:
                self._message = f"{who} disconnected; handle released, arms stopped"

    def update_handle(self, who: str, displacement: HandlePose, now: float | None = None) -> bool:
        """New gizmo displacement from its rest pose (world axes: [scene m], [rad]) from the holder.

        Returns False (ignored) if ``who`` does not hold the handle.

        Raises:
            InvalidConfiguration: non-finite or wrongly shaped input. The displacement is then
                set to zero and the watchdog is *not* fed, so a page sending garbage stops the arm.
        """
        with self._lock:
            if not self.arbiter.holds(who) or who == GHOST:
                return False
            try:
                p = np.array(displacement.position, dtype=float)
                r = np.array(displacement.rotation, dtype=float)
                if p.shape != (3,) or r.shape != (3,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
                    raise InvalidConfiguration(f"handle displacement must be 3 + 3 finite numbers, got "
                                               f"{displacement!r}")
            except (TypeError, ValueError, AttributeError) as exc:
                self.drop_input(who, f"bad handle input from {who}: {exc}")
                raise InvalidConfiguration(str(exc)) from exc
            self._displacement = HandlePose(p, r)
            self.watchdog.feed(self._now(now))
            return True

    def drop_input(self, who: str, reason: str) -> None:
        """Discard ``who``'s input (bad sample): the stick recentres, the watchdog is not fed."""
        with self._lock:
            if self.arbiter.holds(who):
                self._displacement = HandlePose.zero()
            self._message = reason

    def heartbeat(self, who: str, now: float | None = None) -> None:
        """A sign of life of ``who`` (its browser answered); feeds the watchdog if it holds the handle."""
        with self._lock:
            if self.arbiter.holds(who):
                self.watchdog.feed(self._now(now))

    def set_gripper(self, closed: bool) -> None:
        with self._lock:
            self._gripper_closed = bool(closed)

    def set_spring(self, on: bool) -> None:
        """With the spring the cue f_m acts on the device handle (and so on u_m)."""
        with self._lock:
            self._spring = bool(on)

    def set_show_spheres(self, on: bool) -> None:
        with self._lock:
            self._show_spheres = bool(on)

    def set_ghost(self, on: bool, who: str | None = None) -> bool:
        """Let the simulated operator drive, or stop it; returns whether the change was made.

        ``who`` is the tab asking (None: the program itself, e.g. ``hsc teleop --ghost``). A tab may
        switch the ghost on only while the handle is free or its own: otherwise ticking the ghost,
        unticking it and grabbing would take the handle from the tab holding it.
        """
        with self._lock:
            on = bool(on)
            if on == self._ghost:
                return True
            holder = self.arbiter.holder
            if on and who is not None and holder is not None and holder != who:
                self._message = f"{who}: ghost refused, the handle is held by {holder}"
                return False
            if on:
                old = self.arbiter.force_release()
                self.arbiter.grab(GHOST)
                self.watchdog.disarm()
                self._message = "ghost operator drives" + (f" (took the handle from {old})" if old else "")
            else:
                self.arbiter.release(GHOST)
                self._message = "ghost operator stopped"
            self._ghost = on
            self._pending_rebuild = True
            return True

    def set_condition(self, name: str) -> Condition:
        """Switch the study condition (InvalidParameter lists the valid names)."""
        cond = Condition.parse(name)
        with self._lock:
            if cond != self._condition:
                self._condition = cond
                self._pending_rebuild = True
                self._message = f"condition {cond.name}"
        return cond

    @property
    def autonomy(self) -> str:
        """The autonomy level in force near the object (``control.autonomy``, hsc.control.autonomy)."""
        return self.tuning.params.control.autonomy

    def set_autonomy(self, name: str) -> str:
        """Switch arm A's autonomy level near the object (InvalidParameter lists the valid names); in
        force from the next tick, like a parameter change."""
        level = autonomy_level(name).name
        with self._lock:
            if self.tuning.set_autonomy(level):
                self._pending_rebuild = True
                self._message = f"autonomy {level}"
        return level

    def request_reset(self) -> None:
        """Arms to home, objects to their layout poses, gripper open (at the next tick)."""
        with self._lock:
            self._pending_reset = True

    def apply_tuning(self, key: str, value: object) -> TuningResult:
        """Validated change of one parameter (hsc.teleop.tuning); in force from the next tick."""
        with self._lock:
            result = self.tuning.apply(key, value)
            if result.ok:
                self._pending_rebuild = True
            self._message = result.message
            return result

    def save_params(self, path: str | Path) -> Path:
        """Write the parameters in force to ``path`` (library use: anywhere it is told)."""
        with self._lock:
            out = self.tuning.save(path)
            self._message = f"saved {out.name}"
            return out

    def save_params_into(self, folder: ParamFolder, name: str) -> Path:
        """Write the parameters in force as ``name`` of ``folder`` (new files or the session's own only)."""
        with self._lock:
            out = folder.write(name, self.tuning.checked_toml())
            self._message = f"saved {out.name}"
            return out

    def load_params(self, path: str | Path) -> SystemParams:
        """Load a parameter file (InvalidParameter leaves everything as it was)."""
        with self._lock:
            params = self.tuning.load(path)
            self._pending_rebuild = True
            self._message = f"loaded {Path(path).name}"
            return params

    @property
    def condition(self) -> Condition:
        return self._condition

    @property
    def ghost(self) -> bool:
        return self._ghost

    @property
    def spring(self) -> bool:
        return self._spring

    @property
    def holder(self) -> str | None:
        return self.arbiter.holder

    @property
    def message(self) -> str:
        return self._message

    @property
    def profile(self) -> DeviceProfile:
        return self.tuning.profile

