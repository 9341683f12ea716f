"""One look for every figure hsc writes: readable sizes, real text in vector files, 300 dpi bitmaps.

``style()`` selects matplotlib's Agg backend (no display needed) and sets the parameters;
``save_figure(fig, stem)`` writes ``stem.pdf``, ``stem.svg`` and ``stem.png`` through temporary
names. PDF fonts are embedded as TrueType (Type 42) and SVG text stays text, so the words of a
figure can be searched, selected and edited in a paper's source.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

PNG_DPI = 300
FORMATS = ("pdf", "svg", "png")
RC: dict[str, Any] = {
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "svg.fonttype": "none",
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "savefig.bbox": "tight",
}


def style() -> Any:
    """matplotlib.pyplot with the Agg backend and :data:`RC` applied."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(RC)  # type: ignore[arg-type]
    return plt


def save_figure(fig: Any, stem: str | Path, formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Write ``fig`` as ``stem.<format>`` for each format (PNG at :data:`PNG_DPI`); returns the paths."""
    stem = Path(stem)
    written = []
    for fmt in formats:
        path = stem.with_name(f"{stem.name}.{fmt}")
        tmp = stem.with_name(f"{stem.name}.part.{fmt}")
        fig.savefig(tmp, dpi=PNG_DPI if fmt == "png" else None, format=fmt)
        os.replace(tmp, path)
        written.append(path)
    return written
