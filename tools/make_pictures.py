"""Regenerate the pictures of the README and the docs (docs/figures/pictures/).

    python tools/make_pictures.py                      # the real thing: a 2-subject virtual study
    python tools/make_pictures.py --out DIR --quick    # the same pipeline on a synthetic study (tests)

Writes, each as PNG (300 dpi) and, for plots, PDF and SVG:
  scene.png         the paper's scene from the overview camera, arms at "pregrasp" (MuJoCo, offscreen)
  camera_b.png      what arm B's camera sees there
  spheres.*         the sphere models of both arms over the links' axes (the paper's Fig. 2e)
  fig5.*            Fig. 5 of a small virtual study (hsc analyze)
  fig6.*            Fig. 6 of one trial of it (the trial plot)
Rendering needs an OpenGL backend (MUJOCO_GL=egl on a headless machine); without one the two
renders are skipped with a message and the rest is still written.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "docs" / "figures" / "pictures"
SYNTHETIC = "hsc.study.synthetic:synthetic_trial"


def renders(out: Path, width: int, height: int) -> list[Path]:
    from PIL import Image

    from hsc.sim import CAMERA_NAME, Plant, render, renderer_available
    from hsc.trial import STUDY_PARAMS

    ok, reason = renderer_available()
    if not ok:
        print(f"make_pictures: no renders ({reason})", file=sys.stderr)
        return []
    import hsc

    system = hsc.paper_system(params=STUDY_PARAMS)
    plant = Plant(system)
    plant.reset(*system.configuration("pregrasp"))
    written = []
    views = (("scene", None, (width, height)), ("camera_b", CAMERA_NAME, (width // 2, height // 2)))
    for name, camera, size in views:
        image = render(plant, camera=camera, width=size[0], height=size[1])
        path = out / f"{name}.png"
        Image.fromarray(image).save(path, dpi=(300, 300))
        written.append(path)
    return written


def spheres(out: Path) -> list[Path]:
    """Both arms' sphere models at "pregrasp", three views, with the chain of joint origins."""
    import hsc
    from hsc.plot_style import save_figure, style

    plt = style()
    system = hsc.paper_system()
    q_a, q_b = system.configuration("pregrasp")
    fig = plt.figure(figsize=(7.0, 2.6), constrained_layout=True)
    views = (("front (x-z)", 0, 2), ("side (y-z)", 1, 2), ("top (x-y)", 0, 1))
    for k, (title, i, j) in enumerate(views):
        ax = fig.add_subplot(1, 3, k + 1)
        # the colours of the MuJoCo scene: A orange, B blue
        for arm, q, color in ((system.arm_a, q_a, "tab:orange"), (system.arm_b, q_b, "tab:blue")):
            kin = arm.kinematics(q)
            for centre, radius in zip(kin.sphere_centres, kin.sphere_radii, strict=True):
                ax.add_patch(plt.Circle((centre[i], centre[j]), radius, color=color, alpha=0.25, lw=0.3))
            ax.plot(kin.sphere_centres[:, i], kin.sphere_centres[:, j], ".", color=color, ms=1.5)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_title(title)
        ax.set_xlabel("xyz"[i] + " [m]")
        ax.set_ylabel("xyz"[j] + " [m]")
    n_a, n_b = system.arm_a.sphere_radii.size, system.arm_b.sphere_radii.size
    fig.suptitle(f"sphere models at pregrasp: arm A (orange, {n_a} spheres), arm B (blue, {n_b})", fontsize=8)
    written = save_figure(fig, out / "spheres")
    plt.close(fig)
    return written


def study_figures(out: Path, quick: bool, work: Path) -> list[Path]:
    """A 2-subject study (real trials, or synthetic with --quick), its Fig. 5 and one trial's Fig. 6."""
    from hsc.study import analyze_folder, run_study
    from hsc.study.store import StudyStore
    from hsc.trial_io import plot_trial, read_series

    folder = work / "study"
    run_study(folder, 2, seed=0, trial_fn=SYNTHETIC if quick else None, workers=2,
              executor="serial" if quick else "local", progress=not quick, timeout=60.0)
    report = work / "report"
    analyze_folder(folder, report)
    written = []
    for suffix in ("pdf", "svg", "png"):
        target = out / f"fig5.{suffix}"
        shutil.copyfile(report / f"fig5.{suffix}", target)
        written.append(target)
    with StudyStore.open(folder, readonly=True) as store:
        trial = next(t for t in store.trials() if t["condition"] == "SHR")
        series = read_series(store.trials_dir / trial["series_file"])
    plot_trial(series, out / "fig6.png", title=f"SHR, subject {trial['subject']} of the study")
    written += [out / f"fig6.{suffix}" for suffix in ("png", "pdf", "svg")]
    return written


def main(argv: list[str] | None = None) -> list[Path]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--quick", action="store_true", help="synthetic study and small renders (for tests)")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    work = out / ".work"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    width, height = (320, 240) if args.quick else (1280, 960)
    written = renders(out, width, height) + spheres(out) + study_figures(out, args.quick, work)
    shutil.rmtree(work)
    for path in written:
        print(f"  {path.relative_to(out)}  {path.stat().st_size / 1024:.0f} kB")
    return written


if __name__ == "__main__":
    main()
