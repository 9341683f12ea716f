"""The settings of a teleoperation session (``hsc teleop``'s options, docs/teleop.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hsc.conditions import Condition
from hsc.errors import InvalidParameter
from hsc.params import SystemParams
from hsc.sim.config import SimRates
from hsc.teleop.mapping import HandleMapping

__all__ = ["DEFAULT_WATCHDOG_TIMEOUT", "MAX_WATCHDOG_TIMEOUT", "TeleopConfig"]

DEFAULT_WATCHDOG_TIMEOUT = 0.25  # [s] longest accepted silence of the browser holding the handle
# [s] the longest one may ask for: arm A at its joint-rate limits for 2 s is already ~0.5 m of unattended
# motion, and a larger value would in effect switch the stall stop off
MAX_WATCHDOG_TIMEOUT = 2.0


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of a session.

    Args:
        condition: initial study condition ("SHR", ..., "T").
        params: gains and cost (default: the study's, :data:`hsc.trial.STUDY_PARAMS`).
        rates: loop rates (default 100 Hz control, 1 kHz master, 1 kHz physics).
        mapping: the virtual handle (:class:`~hsc.teleop.mapping.HandleMapping`).
        watchdog_timeout: longest silence of the holder [s] (default :data:`DEFAULT_WATCHDOG_TIMEOUT`,
            at least one control period, at most :data:`MAX_WATCHDOG_TIMEOUT`). A browser answers at
            its frame rate, so the heartbeat round trip is 17 ms at best (60 Hz) and 0.1-0.3 s with
            software WebGL (docs/teleop.md).
        stop_b_on_loss: also stop arm B while nobody drives (default: B stays autonomous).
        subject, seed: the simulated participant of the "ghost" option.
        history_seconds: length of the H / d_min plots [s].
    """

    condition: str = "SHR"
    params: SystemParams | None = None
    rates: SimRates = field(default_factory=SimRates)
    mapping: HandleMapping = field(default_factory=HandleMapping)
    watchdog_timeout: float | None = None
    stop_b_on_loss: bool = False
    subject: int = 0
    seed: int = 0
    history_seconds: float = 10.0

    def __post_init__(self) -> None:
        Condition.parse(self.condition)
        if self.watchdog_timeout is not None and not (
                isinstance(self.watchdog_timeout, int | float) and math.isfinite(self.watchdog_timeout)
                and 0 < self.watchdog_timeout <= MAX_WATCHDOG_TIMEOUT):
            raise InvalidParameter(f"watchdog_timeout must be a number in (0, {MAX_WATCHDOG_TIMEOUT:g}] [s], got "
                                   f"{self.watchdog_timeout!r}")
        if not (isinstance(self.history_seconds, int | float) and 0 < self.history_seconds <= 600):
            raise InvalidParameter(f"history_seconds must be in (0, 600] [s], got {self.history_seconds!r}")

    @property
    def timeout(self) -> float:
        """The watchdog timeout in force [s]: never shorter than one control period."""
        wanted = DEFAULT_WATCHDOG_TIMEOUT if self.watchdog_timeout is None else float(self.watchdog_timeout)
        return max(wanted, self.rates.control_dt)

