"""Shared helpers of the additional-uses tests (surfaces, multigrid, primitives)."""
from __future__ import annotations

import numpy as np
from conftest import psnr

from host.cli import main
from host.render.run import run_scene
from host.scene.scene import parse_scene

CAMERA = '[camera]\nwidth = {w}\nheight = {h}\nazimuth = {az}\nelevation = {el}\nprojection = "{proj}"\n'


def scene(body: str, tmp_path=None, w=48, h=48, az=30.0, el=20.0, proj="orthographic", render='z_bits = "float"'):
    text = body + "\n" + CAMERA.format(w=w, h=h, az=az, el=el, proj=proj) + f"[render]\n{render}\n"
    if tmp_path is not None:
        p = tmp_path / "scene.toml"
        p.write_text(text)
        return parse_scene(text, str(p))
    return parse_scene(text, "test.toml")


def render(s, **kw):
    return run_scene(s, progress=False, **kw)


def reference(s):
    return run_scene(s, method="raycast", progress=False)[0]


def check_against_reference(s, floor=50.0, min_alpha=0.05):
    img, stats = render(s)
    ref = reference(s)
    assert img[..., 3].max() > min_alpha, "the view should show something"
    assert psnr(img, ref) >= floor, psnr(img, ref)
    return img, ref, stats


def cli(args, capsys):
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err.strip()


def assert_clean_failure(code, err, folder, expect):
    assert code != 0
    assert len(err.splitlines()) == 1, err
    assert expect in err, err
    leftovers = [p.name for p in folder.iterdir() if p.suffix in (".exr", ".json", ".png") or p.name.startswith(".")]
    assert leftovers == [], leftovers


WARPED = '[[grids]]\nsynthetic = "warped_box"\ndims = [{n}, {n}, {n}]\nscalar = "analytic"\n'


def warped(n=6, extra=""):
    return WARPED.format(n=n) + extra + "\n"


def box_iblank_hole(dims, lo, hi, warp=0.15):
    """IBLANK (0 in a hole, 1 elsewhere) of a warped_box whose nodes lie strictly inside [lo, hi]^3."""
    from host.geometry import synthetic
    g = synthetic.warped_box(dims=dims, warp=warp)
    xyz = g.blocks[0].xyz
    inside = np.all((xyz > lo) & (xyz < hi), axis=1)
    return np.where(inside, 0, 1).astype(np.int32)
