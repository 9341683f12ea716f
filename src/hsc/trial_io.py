"""Writing a trial's outputs: metrics.json, the time series as Parquet, a Fig. 6-like plot and
an optional MP4 and an MCAP log (format of every file in docs/outputs.md).

Files are written to a temporary name and renamed into place, so a reader never sees a
half-written file.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hsc.errors import HscError

METRICS_FILE = "metrics.json"
SERIES_FILE = "timeseries.parquet"
PLOT_FILE = "trial.png"
VIDEO_FILE = "trial.mp4"
MCAP_FOLDER = "trial_mcap"  # a rosbag2 folder with one .mcap (hsc.mcap_log)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via ``path.part``, fsync, rename: never a half-written file."""
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no inf/NaN; None means "not defined" (e.g. no first motion)
    return value


def write_metrics(metrics: Mapping[str, Any], directory: Path) -> Path:
    path = Path(directory) / METRICS_FILE
    text = json.dumps({k: _jsonable(v) for k, v in metrics.items()}, indent=2, sort_keys=True)
    atomic_write_bytes(path, (text + "\n").encode())
    return path


def series_table(series: Mapping[str, np.ndarray], metadata: Mapping[str, Any] | None = None):  # -> pyarrow.Table
    """Columns of a trial's series as a flat table: an (N, k) array becomes k columns
    ``name_0 .. name_{k-1}``; strings and booleans stay as they are.

    Every field carries its ``unit``, ``description``, ``frame`` and (vectors) ``component``
    (joint names from ``metadata``) as field metadata (hsc.series_schema); ``metadata``
    (hsc.series_schema.trial_metadata) goes into the schema metadata under ``hsc``.
    """
    import pyarrow as pa

    from hsc.series_schema import column_info, component_names, encode_metadata

    meta = dict(metadata or {})
    fields, arrays = [], []
    lengths = {len(v) for v in series.values()}
    if len(lengths) > 1:
        raise HscError(f"time-series columns have different lengths: {sorted(lengths)}")

    def add(name: str, array: Any, info: Any, component: str | None) -> None:
        field_meta = {} if info is None else {"unit": info.unit, "description": info.description,
                                              "frame": info.frame}
        if component is not None:
            field_meta["component"] = component
        arrays.append(array)
        fields.append(pa.field(name, array.type, metadata={k: v for k, v in field_meta.items() if v} or None))

    for name, values in series.items():
        array = np.asarray(values)
        info = column_info(name)
        if array.ndim == 2:
            names = component_names(info, array.shape[1], meta) if info else [str(k) for k in range(array.shape[1])]
            for k in range(array.shape[1]):
                add(f"{name}_{k}", pa.array(array[:, k]), info, names[k])
        elif array.dtype.kind in "US":
            add(name, pa.array(array.astype(str).tolist(), type=pa.string()), info, None)
        else:
            add(name, pa.array(array), info, None)
    schema = pa.schema(fields, metadata={"hsc": encode_metadata(meta)} if meta else None)
    return pa.Table.from_arrays(arrays, schema=schema)


def write_series(series: Mapping[str, np.ndarray], directory: Path, metadata: Mapping[str, Any] | None = None) -> Path:
    import pyarrow.parquet as pq

    path = Path(directory) / SERIES_FILE
    tmp = path.with_name(path.name + ".part")
    pq.write_table(series_table(series, metadata), tmp, compression="zstd")
    os.replace(tmp, path)
    return path


def read_metadata(path: Path) -> dict[str, Any]:
    """The trial metadata (hsc.series_schema.trial_metadata) of a Parquet series, {} when it has none."""
    import pyarrow.parquet as pq

    raw = (pq.read_schema(path).metadata or {}).get(b"hsc")
    return json.loads(raw) if raw else {}


def read_series(path: Path) -> dict[str, np.ndarray]:
    """Read a Parquet time series back into arrays (vector columns re-stacked)."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    flat = {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
    out: dict[str, np.ndarray] = {}
    for name in table.column_names:
        stem, _, index = name.rpartition("_")
        if stem and index.isdigit() and f"{stem}_0" in flat:
            if stem not in out:
                k = 0
                parts = []
                while f"{stem}_{k}" in flat:
                    parts.append(flat[f"{stem}_{k}"])
                    k += 1
                out[stem] = np.column_stack(parts)
        else:
            out[name] = flat[name]
    return out


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """[start, end) times of the runs where ``mask`` is true (end: the next tick)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return [(float(t[i]), float(t[j - 1]) + dt) for i, j in zip(edges[::2], edges[1::2], strict=True)]


def plot_trial(series: Mapping[str, np.ndarray], path: Path, title: str = "") -> Path:
    """Fig. 6-like plot of one trial: d_min and H on top, |f_m| and |v_B| below, with the near
    phase, the clutch, the closed gripper and the A-B collisions shaded or marked and the
    operator's task phases named along the top. Writes ``path`` (PNG, 300 dpi) and the same stem
    as PDF and SVG (real text; hsc.plot_style); returns ``path``."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import LogLocator

    from hsc.plot_style import save_figure, style

    plt = style()
    t = np.asarray(series["t"], dtype=float)
    f_norm = np.linalg.norm(np.asarray(series["f_m"])[:, :3], axis=1)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 4.4), sharex=True, constrained_layout=True)
    shading: list[Any] = []  # legend handles
    if "mode" in series:
        near = np.asarray(series["mode"]).astype(str) == "near"
        for ax in (top, bottom):
            for a, b in _spans(t, near):
                ax.axvspan(a, b, color="tab:green", alpha=0.10, lw=0)
        shading.append(Patch(color="tab:green", alpha=0.25, label="near phase (eq 11)"))
    if "clutch" in series:
        for ax in (top, bottom):
            for a, b in _spans(t, np.asarray(series["clutch"], dtype=bool)):
                ax.axvspan(a, b, color="0.5", alpha=0.18, lw=0)
        shading.append(Patch(color="0.5", alpha=0.35, label="clutch"))
    if "gripper_closed" in series:
        for a, b in _spans(t, np.asarray(series["gripper_closed"], dtype=bool)):
            bottom.axvspan(a, b, ymin=0.0, ymax=0.04, color="tab:brown", lw=0)
        shading.append(Patch(color="tab:brown", label="gripper closed"))
    if "collisions" in series:
        hits = np.flatnonzero(np.diff(np.asarray(series["collisions"], dtype=float)) > 0) + 1
        for k in hits:
            for ax in (top, bottom):
                ax.axvline(t[k], color="tab:red", lw=0.8, ls="--")
        if hits.size:
            shading.append(Line2D([], [], color="tab:red", lw=0.8, ls="--", label="A-B collision"))
    top.plot(t, series["d_min"], color="tab:blue", lw=1.0)
    top.set_ylabel("d_min [m]", color="tab:blue")
    top_h = top.twinx()
    h = np.maximum(np.asarray(series["H"], dtype=float), 1e-6)
    top_h.plot(t, h, color="tab:red", lw=1.0)
    top_h.set_yscale("log")
    top_h.yaxis.set_major_locator(LogLocator(base=10.0, numticks=8))
    top_h.set_ylabel("H [J]", color="tab:red")
    top_h.spines["right"].set_visible(True)
    bottom.plot(t, f_norm, color="tab:green", lw=1.0)
    bottom.set_ylabel("|f_m| [N]", color="tab:green")
    bottom_v = bottom.twinx()
    bottom_v.plot(t, series["speed_b"], color="tab:purple", lw=1.0)
    bottom_v.set_ylabel("|v_B| [m/s]", color="tab:purple")
    bottom_v.spines["right"].set_visible(True)
    bottom.set_xlabel("t [s]")
    if "phase" in series:
        phases = np.asarray(series["phase"]).astype(str)
        starts: list[int] = [0, *(np.flatnonzero(phases[1:] != phases[:-1]) + 1).tolist()]
        for start in starts:
            top.axvline(t[start], color="0.3", lw=0.4, ls=":")
            top.annotate(phases[start], (t[start], 1.0), xycoords=("data", "axes fraction"), xytext=(2, 2),
                         textcoords="offset points", fontsize=6, rotation=90, va="bottom", ha="left")
    for ax in (top, bottom):
        ax.grid(alpha=0.25)
    if shading:
        bottom.legend(handles=shading, loc="upper right", ncol=len(shading), frameon=False, fontsize=6)
    if title:
        fig.suptitle(title, fontsize=8)
    path = Path(path)
    save_figure(fig, path.with_suffix(""), formats=("png", "pdf", "svg"))
    plt.close(fig)
    return path


class VideoRecorder:
    """A ``frame_callback`` for :func:`hsc.trial.run_trial` that renders the scene offscreen at
    ``fps`` and writes an MP4 at the end. ``available`` / ``reason`` say whether an OpenGL
    backend exists; without one, nothing is recorded and :meth:`save` returns None."""

    def __init__(self, fps: float = 25.0, width: int = 640, height: int = 480, camera: str | None = None) -> None:
        from hsc.extras import require
        from hsc.sim.render import renderer_available

        require("video", "a trial's MP4")

        self.fps, self.width, self.height, self.camera = fps, width, height, camera
        self.available, self.reason = renderer_available()
        self.frames: list[np.ndarray] = []
        self._next_t = 0.0

    def __call__(self, plant: Any, t: float) -> None:
        if not self.available or t + 1e-9 < self._next_t:
            return
        from hsc.sim.render import render

        self.frames.append(render(plant, camera=self.camera, width=self.width, height=self.height))
        self._next_t += 1.0 / self.fps

    def save(self, path: Path) -> Path | None:
        if not self.available or not self.frames:
            return None
        import imageio.v2 as imageio

        path = Path(path)
        tmp = path.with_name(path.stem + ".part" + path.suffix)
        with imageio.get_writer(tmp, fps=self.fps, codec="libx264", macro_block_size=1, format="FFMPEG") as writer:
            for frame in self.frames:
                writer.append_data(frame)  # type: ignore[attr-defined, unused-ignore]
        os.replace(tmp, path)
        return path
