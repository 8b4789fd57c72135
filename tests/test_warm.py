"""Warm renders: the view-independent part of prepare (host.render.driver.load) kept and reused, for the
same camera or another, gives the cold run_scene's image and stats bit for bit."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from conftest import data_scene, synthetic_scene

from host import api
from host.errors import DzsimError
from host.render.driver import load, resolve_config
from host.render.run import run_scene
from host.scene.scene import load_scene, parse_scene

ROOT = Path(__file__).resolve().parents[1]
TIMES = ("wall_seconds", "prepare_seconds", "stage_wall_seconds")


def _untimed(stats: dict) -> dict:
    return {k: v for k, v in stats.items() if k not in TIMES}


def _same(a, b) -> None:
    (ia, sa), (ib, sb) = a, b
    assert ia.tobytes() == ib.tobytes()
    assert _untimed(sa) == _untimed(sb)


def _scenes():
    yield parse_scene(synthetic_scene("warped_box", "dims = [6, 7, 5]",
                                      dict(width=40, height=36, projection="orthographic", azimuth=30.0,
                                           elevation=20.0), dict(z_bits=24)), "a.toml")
    yield parse_scene(synthetic_scene("spherical_shell_tets", "dims = [5, 9, 5]",
                                      dict(width=32, height=40, projection="perspective", azimuth=300.0),
                                      dict(z_bits="float", thickness="exact", order="back_to_front")), "b.toml")
    for name in ("uses_multigrid.toml", "uses_transparency.toml", "triangle_soup.toml", "uses_overset.toml"):
        scene = load_scene(str(ROOT / "scenes" / name))
        yield dataclasses.replace(scene, camera={**scene.camera, "width": 32, "height": 32})


SCENES = list(_scenes())


@pytest.mark.parametrize("case", range(len(SCENES)))
@pytest.mark.parametrize("fidelity", ["exact", "functional"])
def test_warm_render_is_the_cold_one(case, fidelity):
    scene = SCENES[case]
    kept = load(scene, resolve_config(scene))
    cold = run_scene(scene, fidelity=fidelity, progress=False)
    _same(run_scene(scene, fidelity=fidelity, progress=False, kept=kept), cold)
    _same(run_scene(scene, fidelity=fidelity, progress=False, kept=kept), cold)     # kept is not spent


@pytest.mark.parametrize("case", [0, 1, 2])
def test_another_camera_on_the_kept_part_is_its_cold_render(case):
    scene = SCENES[case]
    kept = load(scene, resolve_config(scene))
    other = dataclasses.replace(scene, camera={**scene.camera, "azimuth": scene.camera["azimuth"] + 75.0,
                                               "elevation": -25.0, "width": 28, "height": 30, "zoom": 1.3})
    cold = run_scene(other, fidelity="exact", progress=False)
    assert cold[0][..., 3].max() > 0.01
    _same(run_scene(other, fidelity="exact", progress=False, kept=kept), cold)


def test_bluntfin_warm_views():
    scene = parse_scene(data_scene("bluntfin", dict(projection="orthographic", azimuth=30.0, elevation=20.0,
                                                    width=40, height=40), dict(z_bits=24)), "t.toml")
    renderer = api.SceneRenderer(scene)
    _same(renderer.render(), run_scene(scene, fidelity="exact", progress=False))
    cam = {"azimuth": 120.0, "projection": "perspective", "width": 36}
    other = dataclasses.replace(scene, camera={**scene.camera, **cam})
    _same(renderer.render(cam), run_scene(other, fidelity="exact", progress=False))


def test_kept_part_of_another_scene_is_an_error():
    a, b = SCENES[0], SCENES[1]
    kept = load(a, resolve_config(a))
    with pytest.raises(DzsimError, match="only the \\[camera\\] table may differ"):
        run_scene(b, progress=False, kept=kept)
    with pytest.raises(DzsimError, match="only the \\[camera\\] table may differ"):
        run_scene(a.with_render(z_bits=16), progress=False, kept=kept)
    with pytest.raises(DzsimError, match="only the \\[camera\\] table may differ"):
        run_scene(a, progress=False, kept=kept, overrides=["memory.id_bits=20"])


def test_scene_renderer_checks_the_camera():
    renderer = api.SceneRenderer(SCENES[0])
    with pytest.raises(DzsimError, match="elevation = 95.0"):
        renderer.render({"elevation": 95.0})
    with pytest.raises(DzsimError, match="unknown|expected"):
        renderer.render({"azimut": 10.0})
    with pytest.raises(DzsimError, match="expected a dict"):
        renderer.render([1, 2])
    image, _ = renderer.render({"width": 20, "height": 10})
    assert image.shape == (10, 20, 4) and np.isfinite(image).all()
