"""How report.md writes numbers: one place for the sections of hsc.study.report."""

from __future__ import annotations

__all__ = ["number", "p_value"]


def number(value: float | None, digits: int = 3) -> str:
    """``digits`` significant digits; "-" for a missing value, "inf" for an infinite one."""
    if value is None:
        return "-"
    return "inf" if value == float("inf") else f"{value:.{digits}g}"


def p_value(value: float | None) -> str:
    """A p value with three decimals, "< 0.001" below that; "-" when missing."""
    if value is None:
        return "-"
    return "< 0.001" if value < 0.001 else f"{value:.3f}"
