"""`dzsim gallery DIR`: the README's images, from the built-in default scene and the example scenes of
the shared data sets (docs/transfer.md, "Gallery"; `docs/gallery/` is its committed output).
"""
from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

from host.errors import DzsimError
from host.render.figures import depth_complexity, image_figure, layers_figure, read_layers
from host.render.output import DEFAULT_BACKGROUND, OutputSet, save_figure, write_png
from host.render.run import run_scene
from host.scene.scene import load_scene

SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
GALLERY = ("default", "bluntfin", "combustor", "oxygen_post", "post_tets")
FIGURES = ("bluntfin",)


def run_gallery(folder, size: int = 256, background=DEFAULT_BACKGROUND, names=GALLERY):
    """Render each of `names` (GALLERY scenes) to FOLDER/NAME.png; yields (path, one-line summary) as each
    is rendered.  The files appear together when the generator finishes."""
    if not 16 <= size <= 2048:
        raise DzsimError(f"--size {size}: expected 16 to 2048 pixels")
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise DzsimError(f"{out}: exists and is not a folder")
    scenes = [(name, load_scene(None if name == "default" else SCENES_DIR / f"{name}.toml")) for name in names]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DzsimError(f"{out}: cannot create the folder's parents ({e.strerror})") from None
    files = [f"{n}.png" for n in names] + [f"{n}_{kind}.png" for n in names if n in FIGURES
                                           for kind in ("figure", "layers")]
    with OutputSet() as outs:       # the gallery's files appear together, when every scene has rendered
        tmp = dict(zip(files, outs.files_in(out, files, "gallery")))
        for name, scene in scenes:
            w, h = scene.camera["width"], scene.camera["height"]
            scale = size / max(w, h)
            scene = replace(scene, camera={**scene.camera, "width": max(1, round(w * scale)),
                                           "height": max(1, round(h * scale))})
            with tempfile.TemporaryDirectory() as layers_tmp:
                layers = Path(layers_tmp) if name in FIGURES else None
                image, stats = run_scene(scene, progress=False, layers_dir=layers)
                write_png(tmp[f"{name}.png"], image, background)
                tr = stats["scene"]["transfer"]
                yield out / f"{name}.png", (f"{stats['passes']} passes, {stats['faces']:,} faces, range "
                                            f"[{tr['range'][0]:.4g}, {tr['range'][1]:.4g}] ({tr['range_from']}), "
                                            f"{stats['wall_seconds']:.1f} s")
                if layers is not None:
                    save_figure(tmp[f"{name}_figure.png"], image_figure(image, stats, background, wall_time=False))
                    yield out / f"{name}_figure.png", "the image with its transfer function's colour bar"
                    ids, z = read_layers(layers)
                    save_figure(tmp[f"{name}_layers.png"], layers_figure(ids, z, title=f"{name}.toml"))
                    yield out / f"{name}_layers.png", f"depth complexity max {int(depth_complexity(ids).max())}"
