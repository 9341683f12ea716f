"""One trial metric as a row of the ``metrics`` table: its type, its value and its text, and back."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from hsc.study.store.errors import StudyDatabaseDamaged, damaged
from hsc.study.store.schema import DB_FILE


def encode_metric(value: Any) -> tuple[str, float | int | None, str | None]:
    """(type, value, text) of one metric for the ``metrics`` table (NaN is stored as NULL)."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None:
        return "null", None, None
    if isinstance(value, bool):
        return "bool", int(value), None
    if isinstance(value, int):
        if -(2**63) <= value < 2**63:
            return "int", value, None
        return "json", None, json.dumps(value)
    if isinstance(value, float):
        return "float", (None if math.isnan(value) else value), None
    if isinstance(value, str):
        return "str", None, value
    return "json", None, json.dumps(value, default=str)


def decode_metric(kind: str, value: float | int | None, text: str | None, where: str = "a metric") -> Any:
    """The value :func:`encode_metric` stored; a stored value of another type than its ``kind``
    (a damaged or hand-edited database) raises StudyDatabaseDamaged naming ``where``."""
    def wrong() -> StudyDatabaseDamaged:
        shown = repr(value if text is None else text)
        return damaged(DB_FILE, f"{where} of type {kind} holds {shown[:40]}")

    if kind == "bool":
        if value not in (0, 1) or isinstance(value, float | str | bytes):
            raise wrong()
        return bool(value)
    if kind == "int":
        if value is not None and not isinstance(value, int):
            raise wrong()
        return value
    if kind == "float":
        if value is not None and not isinstance(value, int | float):
            raise wrong()
        return math.nan if value is None else float(value)
    if kind == "str":
        if not isinstance(text, str):
            raise wrong()
        return text
    if kind == "json":
        try:
            return json.loads(text) if text is not None else None
        except (TypeError, ValueError):
            raise wrong() from None
    return None
