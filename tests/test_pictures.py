"""tools/make_pictures.py: the pipeline that regenerates the README's and the docs' pictures."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from PIL import Image

SCRIPT = Path(__file__).resolve().parents[1] / "tools" / "make_pictures.py"


def test_make_pictures_writes_every_picture(tmp_path):
    spec = importlib.util.spec_from_file_location("make_pictures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    written = module.main(["--out", str(tmp_path), "--quick"])
    names = {p.name for p in written}
    for stem in ("spheres", "fig5", "fig6"):
        assert {f"{stem}.png", f"{stem}.pdf", f"{stem}.svg"} <= names, stem
    from hsc.sim import renderer_available

    if renderer_available()[0]:
        assert {"scene.png", "camera_b.png"} <= names
        scene = Image.open(tmp_path / "scene.png")
        assert scene.size == (320, 240)
        pixels = scene.convert("L").getextrema()
        assert pixels[1] - pixels[0] > 50  # not a blank frame
    assert not (tmp_path / ".work").exists()
    assert "near phase" in (tmp_path / "fig6.svg").read_text()
