"""The example scenes of scenes/ and the built-in default scene: each shows something, and its peel
agrees with the reference ray caster at z_bits = "float" (the same >= 50 dB as tests/test_render.py)."""
from dataclasses import replace
from pathlib import Path

import pytest
from conftest import psnr, require_data

from host.render.run import run_scene
from host.scene.scene import load_scene

SCENES = Path(__file__).resolve().parents[1] / "scenes"
DATA = {"bluntfin": "bluntfin/bluntfinxyz.bin", "combustor": "combustor/combxyz.bin",
        "oxygen_post": "oxygen_post/postxyz.bin", "post_tets": "oxygen_post/post.vtk"}


@pytest.mark.parametrize("name", ["default", *DATA])
def test_example_scene_peel_matches_the_ray_caster(name):
    if name != "default":
        require_data(DATA[name])
    s = load_scene(None if name == "default" else SCENES / f"{name}.toml")
    w, h = s.camera["width"], s.camera["height"]
    s = replace(s, camera={**s.camera, "width": round(48 * w / max(w, h)), "height": round(48 * h / max(w, h))})
    s = s.with_render(z_bits="float")
    peel, stats = run_scene(s, progress=False)
    ray, rstats = run_scene(s, method="raycast", progress=False)
    assert peel[..., 3].max() > 0.3, "the view should show the data"
    assert psnr(peel, ray) >= 50.0
    assert rstats["raycast"]["gave_up"] == 0
