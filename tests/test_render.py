"""Peel against the reference ray caster, and front-to-back against back-to-front, on the shared data."""
import numpy as np
import pytest
from conftest import data_scene, psnr, synthetic_scene

from host.render.run import run_scene
from host.scene.scene import parse_scene

VIEWS = [dict(azimuth=35.0, elevation=25.0), dict(azimuth=200.0, elevation=-40.0)]
DATA = ["bluntfin", "combustor", "oxygen_post", "post_tets"]


def _scene(text):
    return parse_scene(text, "test.toml")


def _render(scene, **kw):
    return run_scene(scene, progress=False, **kw)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("view", range(len(VIEWS)))
@pytest.mark.parametrize("name", DATA)
def test_peel_matches_ray_caster_and_orders_agree(name, view, projection):
    cam = dict(projection=projection, width=64, height=64, **VIEWS[view])
    scene = _scene(data_scene(name, cam, dict(z_bits="float")))
    peel, stats = _render(scene)
    ray, rstats = _render(scene, method="raycast")
    btf, bstats = _render(scene.with_render(order="back_to_front"))
    assert peel[..., 3].max() > 0.05, "the view should show something"
    assert psnr(peel, ray) >= 50.0
    assert psnr(peel, btf) >= 60.0
    assert stats["passes"] == bstats["passes"]
    assert rstats["raycast"]["gave_up"] == 0


@pytest.mark.parametrize("name", ["spherical_shell", "warped_box_tets", "spherical_shell_tets"])
def test_synthetic_grids_with_holes_and_seams(name):
    scene = _scene(synthetic_scene(name, "dims = [6, 13, 7]", dict(projection="perspective", width=64, height=64),
                                   dict(z_bits="float", thickness="exact")))
    peel, _ = _render(scene)
    ray, r = _render(scene, method="raycast")
    assert psnr(peel, ray) >= 50.0
    if "shell" in name:
        assert r["raycast"]["reentry_searches"] > r["raycast"]["rays_hit"]   # rays leave into the cavity


def test_fixed_point_z_stays_close_to_float():
    cam = dict(width=64, height=64)
    base = _scene(data_scene("bluntfin", cam, dict(z_bits="float")))
    ref, _ = _render(base)
    for bits, floor_db in ((32, 100.0), (24, 80.0), (16, 50.0)):
        img, _ = _render(base.with_render(z_bits=bits))
        assert psnr(ref, img) >= floor_db, bits


def test_exact_thickness_equals_zbuffer_at_float():
    scene = _scene(data_scene("combustor", dict(width=48, height=48), dict(z_bits="float")))
    a, _ = _render(scene)
    b, _ = _render(scene.with_render(thickness="exact"))
    assert psnr(a, b) >= 100.0


def test_blanked_cells_contribute_nothing(tmp_path):
    from host.geometry import synthetic
    from host.geometry.grid import StructuredBlock, StructuredGrid
    from host.render.driver import Prepared, compositor_for, run_peel, screen_triangles
    from host.faces.table import face_table
    from host.render.camera import make_camera
    from hwsim.config import load_config
    from hwsim.unit import Unit
    from microcode import builtin_program
    g = synthetic.warped_box(dims=(6, 6, 6))
    b = g.blocks[0]
    images = []
    for blank in (False, True):
        ib = np.ones(b.n_nodes, np.int32)
        if blank:
            ib[:] = 0
        grid = StructuredGrid((StructuredBlock(b.dims, b.xyz, ib, None, None, b.fields),))
        faces = face_table([grid])
        cam = make_camera(faces.nodes, width=32, height=32)
        scene = _scene(synthetic_scene("warped_box", "", dict(width=32, height=32), dict(z_bits="float")))
        prep = Prepared(scene, faces, b.fields["analytic"], cam, screen_triangles(faces, cam), 0.0, 1.0,
                        np.array(scene.transfer_points))
        comp = compositor_for(prep)
        run_peel(Unit(load_config(), builtin_program("double_z_front_to_back"), 32, 32, "float"), prep.triangles, comp)
        images.append(comp.rgba.copy())
    assert images[0][..., 3].max() > 0.1 and images[1].max() == 0.0


def test_camera_rays_are_the_spec_formula_bit_for_bit():
    """Camera.rays (a kernel) against SPEC §4's per-pixel formula in numpy, both projections, odd sizes,
    zoom: the same origins and directions bit for bit."""
    from host.render.camera import make_camera
    rng = np.random.default_rng(1)
    nodes = rng.random((100, 3)) * [3, 1, 2]

    def formula(self):
        s = self.pixel_size
        px = np.arange(self.width) + 0.5 - self.width / 2
        py = self.height / 2 - (np.arange(self.height) + 0.5)
        u = (px * s)[None, :, None]
        w = (py * s)[:, None, None]
        if self.projection == "orthographic":
            origin = self.eye + u * self.right + w * self.up
            direction = np.broadcast_to(self.view, origin.shape).copy()
        else:
            k = self._tan_scale
            direction = self.view + (u * k) * self.right + (w * k) * self.up
            origin = np.broadcast_to(self.eye, direction.shape).copy()
        return origin, direction
    for proj in ("orthographic", "perspective"):
        for (wd, ht) in ((256, 256), (37, 19), (512, 300)):
            for az, el, zoom in ((30, 20, 1.0), (-117, 63, 2.5)):
                cam = make_camera(nodes, proj, az, el, 30.0, wd, ht, 0.0, "x", zoom)
                a, b = formula(cam), cam.rays()
                assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]), (proj, wd, ht, az)
