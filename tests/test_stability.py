"""Where methods fail: ties, thin cells, Z precision, holes, concave grids, a close eye, degenerate
cells, the id limit, empty and single-cell grids.  Every case terminates, produces no NaN or inf,
and either stays within the stated bound or is a clear error; the ray caster runs the same cases.

Stated bounds (PSNR against the float-z, exact-thickness peel unless said otherwise):
  peel vs ray caster at float z      >= 50 dB
  16-bit z on thin cells              >= 35 dB (a cell thinner than one Z step is lost: its faces tie)
  24-bit z on thin cells              >= 50 dB
"""
import numpy as np
import pytest
from conftest import box_nodes, psnr, synthetic_scene, write_plot3d

from host.errors import DzsimError
from host.render.run import run_scene
from host.scene.scene import parse_scene

CAM = dict(projection="orthographic", azimuth=30.0, elevation=25.0, width=48, height=48)


def _scene(tmp_path, xyz, dims, iblank=None, camera=None, render=None, extra=""):
    write_plot3d(tmp_path / "g.bin", xyz, dims, iblank)
    cam = {**CAM, **(camera or {})}
    text = ('[grid]\nfile = "g.bin"\nscalar = "x"\n[camera]\n' + "".join(f"{k} = {v!r}\n".replace("'", '"')
            for k, v in cam.items()) + "[render]\n" + "".join(
            f"{k} = {v!r}\n".replace("'", '"') for k, v in {"z_bits": "float", **(render or {})}.items())
            + '[transfer]\npoints = [[0.0, 0.2, 0.4, 0.9, 2.0], [1.0, 1.0, 0.6, 0.2, 6.0]]\n' + extra)
    (tmp_path / "s.toml").write_text(text)
    return parse_scene(text, str(tmp_path / "s.toml"))


def _both(scene, **kw):
    peel, ps = run_scene(scene, progress=False, **kw)
    ray, rs = run_scene(scene, method="raycast", progress=False)
    for img in (peel, ray):
        assert np.isfinite(img).all() and img.min() >= -1e-12 and img[..., 3].max() <= 1 + 1e-12
    return peel, ps, ray, rs


def test_coincident_grids_tie_and_the_strict_compare_drops_one(tmp_path):
    # grid 2 lies wholly inside grid 1, so the overset rule would discard it: keep its faces to make them tie
    base = synthetic_scene("warped_box", "dims = [5, 5, 5]", CAM, dict(z_bits=24, discard_irrelevant=False))
    twice = base.replace('[grid]\nsynthetic = "warped_box"\ndims = [5, 5, 5]\n',
                         '[[grids]]\nsynthetic = "warped_box"\ndims = [5, 5, 5]\n'
                         '[[grids]]\nsynthetic = "warped_box"\ndims = [5, 5, 5]\n')
    one, s1 = run_scene(parse_scene(base, "a.toml"), fidelity="layers", progress=False)
    two, s2 = run_scene(parse_scene(twice, "b.toml"), fidelity="layers", progress=False)
    assert s1["passes"] == s2["passes"]                      # no extra layers: every face of grid 2 ties
    assert s2["dropped_ties"] >= s2["fragments_per_pass"][0] // 2
    assert s1["dropped_ties"] == 0
    assert np.isfinite(two).all() and psnr(one, two) >= 60.0


@pytest.mark.parametrize("bits,floor_db", [(16, 35.0), (24, 50.0)])
def test_cells_thinner_than_one_z_step(tmp_path, bits, floor_db):
    dims = (4, 4, 6)
    xyz = box_nodes(dims)
    thin = 1e-6 * 5.0                                        # far below a 16-bit step of the ~7-unit depth range
    xyz[:, 2] = np.where(xyz[:, 2] >= 3, xyz[:, 2] - 1 + thin, xyz[:, 2])   # planes k = 2 and 3 nearly coincide
    scene = _scene(tmp_path, xyz, dims, camera=dict(azimuth=10.0, elevation=60.0))
    ref, rs = run_scene(scene.with_render(thickness="exact"), progress=False)
    img, s = run_scene(scene.with_render(z_bits=bits), fidelity="layers", progress=False)
    assert np.isfinite(img).all()
    assert psnr(ref, img) >= floor_db
    if bits == 16:
        assert s["dropped_ties"] > 0 and s["composite"]["layers"] < rs["composite"]["layers"]
    peel, _, ray, _ = _both(scene)
    assert psnr(peel, ray) >= 50.0


def test_grid_with_a_hole_and_concave_boundary(tmp_path):
    # a C-shaped shell: 270 degrees of azimuth (concave), with its cavity (a hole)
    text = synthetic_scene("spherical_shell", "dims = [5, 19, 9]\nsweep = 270.0", dict(CAM, projection="perspective"),
                           dict(z_bits="float"))
    peel, ps, ray, rs = _both(parse_scene(text, str(tmp_path / "s.toml")))
    assert psnr(peel, ray) >= 50.0
    assert ps["composite"]["empty_segments"] > 0 and rs["raycast"]["reentry_searches"] > rs["raycast"]["rays_hit"]


def test_perspective_with_the_eye_close_to_the_grid(tmp_path):
    xyz = box_nodes((5, 5, 5))
    scene = _scene(tmp_path, xyz, (5, 5, 5), camera=dict(projection="perspective", fov=150.0))
    peel, ps, ray, rs = _both(scene)
    assert psnr(peel, ray) >= 50.0
    with pytest.raises(DzsimError, match="behind the eye"):
        run_scene(scene.with_render(depth_margin=50.0), progress=False)


def test_degenerate_zero_volume_cells(tmp_path):
    dims = (5, 4, 4)
    xyz = box_nodes(dims)
    xyz[:, 0] = np.where(xyz[:, 0] >= 3, xyz[:, 0] - 1, xyz[:, 0])     # planes i = 2 and 3 coincide: zero volume
    scene = _scene(tmp_path, xyz, dims)
    peel, ps, ray, rs = _both(scene)
    assert psnr(peel, ray) >= 50.0
    assert ps["passes"] < 1 + 12                                      # the coincident faces tie


def test_inverted_cell_is_a_clear_error(tmp_path):
    dims = (4, 4, 4)
    xyz = box_nodes(dims)
    i = np.arange(len(xyz)) % 4
    xyz[i == 1, 0], xyz[i == 2, 0] = 2.0, 1.0               # swap the planes i = 1 and 2: the cells between fold
    scene = _scene(tmp_path, xyz, dims)
    with pytest.raises(DzsimError, match="inverted"):
        run_scene(scene, progress=False)


def test_ids_at_the_id_buffer_limit(tmp_path):
    from host.faces.table import face_table
    from host.geometry.plot3d import load_plot3d
    dims = (6, 5, 4)
    scene = _scene(tmp_path, box_nodes(dims), dims)
    max_id = face_table([load_plot3d(tmp_path / "g.bin")]).max_id
    bits = int(max_id).bit_length()
    img, s = run_scene(scene, overrides=[f"memory.id_bits={bits}"], progress=False)   # max_id <= 2^bits - 1
    assert np.isfinite(img).all() and s["passes"] > 1
    with pytest.raises(DzsimError, match=f"{bits - 1}-bit id buffer"):
        run_scene(scene, overrides=[f"memory.id_bits={bits - 1}"], progress=False)


def test_single_cell_grid_is_exact(tmp_path):
    xyz = box_nodes((2, 2, 2))
    scene = _scene(tmp_path, xyz, (2, 2, 2), camera=dict(azimuth=0.0, elevation=0.0),
                   extra="")
    peel, ps, ray, rs = _both(scene)
    assert ps["passes"] == 3 and psnr(peel, ray) >= 100.0
    covered = peel[..., 3] > 0
    assert covered.sum() > 100


def test_empty_scene_all_cells_blanked(tmp_path):
    dims = (4, 4, 4)
    scene = _scene(tmp_path, box_nodes(dims), dims, iblank=np.zeros(64, int))
    peel, ps, ray, rs = _both(scene)
    assert peel.max() == 0.0 and ray.max() == 0.0 and ps["passes"] > 1
