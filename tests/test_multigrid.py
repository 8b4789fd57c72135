"""Multiple intersecting grids and I-blanking priority (docs/additional-uses.md), against the per-pixel
sorted reference (host.reference.sorted_reference) and the single-grid compositor."""
import numpy as np
import pytest
from conftest import psnr
from uses_helpers import (assert_clean_failure, box_iblank_hole, check_against_reference, cli, render, scene,
                          warped)

from host.render.driver import build_unit, resolve_config, resolve_program, run_peel

OVERLAP = warped(6) + warped(5, 'translate = [0.45, 0.35, 0.3]\nscale = 0.8\n')


@pytest.mark.parametrize("proj", ["orthographic", "perspective"])
@pytest.mark.parametrize("prio", [None, 0, 1])
def test_overlapping_grids_match_sorted_reference(prio, proj):
    body = OVERLAP if prio is None else OVERLAP + f"priority = {prio}\n"
    s = scene(body, proj=proj)
    img, ref, stats = check_against_reference(s)
    btf, bstats = render(s.with_render(order="back_to_front"))
    assert psnr(img, btf) >= 60.0
    assert stats["passes"] == bstats["passes"]
    u = stats["uses"]
    assert u["grids"][0]["ids"][0] == 1 and u["grids"][1]["ids"][0] == u["grids"][0]["ids"][1] + 1


def test_priority_decides_the_overlap():
    a, _ = render(scene(OVERLAP + "priority = 1\n"))
    b, _ = render(scene(OVERLAP + "priority = -1\n"))
    assert psnr(a, b) < 45.0, "which grid wins the overlap should show"


def test_disjoint_grids_equal_the_single_grid_compositor():
    """Grids that do not overlap: the mixed compositor gives the SPEC §5 image of the old path."""
    body = warped(5) + warped(4, "translate = [1.6, 0.2, 0.1]\n")
    s = scene(body, w=56, h=40)
    img, stats = render(s)
    # old path: the same two grids (moved by editing nodes) through the single-grid compositor
    from host.render.composite import GridCompositor, LayerDepth
    from host.render.driver import prepare
    from hwsim.zunit import DepthFormat
    config = resolve_config(s)
    prep = prepare(s, config)
    origin, direction = prep.camera.rays()
    f = prep.ids.table
    comp = GridCompositor(f, prep.scalar, prep.transfer_points, prep.transfer_lo, prep.transfer_hi, prep.diagonal,
                          origin, direction, False, True,
                          LayerDepth(DepthFormat.parse(s.render["z_bits"]), prep.camera))
    run_peel(build_unit(prep, config, resolve_program(s), "functional"), prep.triangles, comp)
    assert img[..., 3].max() > 0.05
    assert psnr(img, comp.rgba) >= 60.0
    assert stats["uses"]["overridden_cells"] == 0 and stats["uses"]["faces_discarded"] == 0


def test_overset_iblank_hole_and_priority(tmp_path):
    """An overset pair: a coarse background grid with an IBLANK hole where a finer, higher-priority grid sits."""
    np.save(tmp_path / "hole.npy", box_iblank_hole((9, 9, 9), 0.3, 0.7))
    body = (warped(9, 'iblank = "hole.npy"\n')
            + warped(6, "translate = [0.25, 0.25, 0.25]\nscale = 0.5\npriority = 2\n"))
    s = scene(body, tmp_path)
    img, ref, stats = check_against_reference(s)
    u = stats["uses"]
    assert u["blanked_cells"] > 0 and u["faces_discarded"] > 0
    full, fstats = render(s.with_render(discard_irrelevant=False))
    assert fstats["uses"]["faces_discarded"] == 0
    assert psnr(img, full) >= 60.0, "discarding irrelevant faces must not change the image"
    assert stats["fragments_total"] < fstats["fragments_total"]
    assert stats["passes"] <= fstats["passes"]


def test_priority_override_discards_faces_without_iblank():
    """Without IBLANK, cells of the lower grid inside the higher one are overridden and their faces dropped."""
    body = warped(9) + warped(6, "translate = [0.25, 0.25, 0.25]\nscale = 0.5\npriority = 1\n")
    s = scene(body)
    img, ref, stats = check_against_reference(s)
    u = stats["uses"]
    assert u["overridden_cells"] > 0 and u["faces_discarded"] > 0
    full, fstats = render(s.with_render(discard_irrelevant=False))
    assert psnr(img, full) >= 60.0
    assert stats["fragments_total"] < fstats["fragments_total"]


def test_overset_on_shared_data_block_with_generated_patch(tmp_path):
    """Blunt Fin (shared data) with a finer generated patch of higher priority placed inside it."""
    from conftest import require_data
    xyz = require_data("bluntfin/bluntfinxyz.bin")
    q = require_data("bluntfin/bluntfinq.bin")
    from host.geometry.plot3d import load_plot3d
    g = load_plot3d(xyz, q)
    nodes = np.concatenate([b.xyz for b in g.blocks])
    lo, hi = nodes.min(axis=0), nodes.max(axis=0)
    centre = lo + (hi - lo) * np.array([0.55, 0.5, 0.35])
    size = float(np.min(hi - lo)) * 0.35
    t = centre - size / 2
    body = (f'[[grids]]\nfile = "{xyz}"\nq = "{q}"\nscalar = "density"\n'
            f'[[grids]]\nsynthetic = "warped_box"\ndims = [6, 6, 6]\nwarp = 0.0\nscalar = "x"\n'
            f'translate = [{t[0]}, {t[1]}, {t[2]}]\nscale = {size}\npriority = 1\n'
            '[transfer]\nrange = [0.2, 5.0]\npoints = [[0.0, 0.1, 0.2, 0.8, 0.0], [1.0, 1.0, 0.4, 0.1, 30.0]]\n')
    s = scene(body, w=40, h=40, az=40.0, el=25.0)
    img, ref, stats = check_against_reference(s, min_alpha=0.01)
    assert stats["uses"]["overridden_cells"] > 0


@pytest.mark.parametrize("case,expect", [
    ("iblank_size", "has 64 values but the grid has 216 nodes"),
    ("iblank_missing", "does not exist"),
    ("priority_type", "priority = 'high' should be an integer"),
    ("overlap_ids", "overlap ids"),
    ("soup_mix", "cannot be combined"),
])
def test_bad_multigrid_scenes_are_one_line_errors(case, expect, tmp_path, capsys):
    np.save(tmp_path / "small.npy", np.ones(64, np.int32))
    body = {
        "iblank_size": warped(6, 'iblank = "small.npy"\n'),
        "iblank_missing": warped(6, 'iblank = "none.npy"\n'),
        "priority_type": warped(6, 'priority = "high"\n'),
        "overlap_ids": warped(6) + '[[surfaces]]\nsynthetic = "plane"\nfirst_id = 10\n',
        "soup_mix": '[[grids]]\nsynthetic = "triangle_soup"\ncount = 10\n[[surfaces]]\nsynthetic = "plane"\n',
    }[case]
    p = tmp_path / "scene.toml"
    p.write_text(body + "[camera]\nwidth = 16\nheight = 16\n")
    code, err = cli(["render", p, "-o", tmp_path / "o.exr", "--stats", tmp_path / "s.json", "--png"], capsys)
    assert_clean_failure(code, err, tmp_path, expect)


SCENES = ["uses_transparency", "uses_multigrid", "uses_overset", "uses_beam"]


@pytest.mark.parametrize("name", SCENES)
def test_example_scenes_match_the_sorted_reference(name):
    from dataclasses import replace
    from pathlib import Path
    from host.scene.scene import load_scene
    from uses_helpers import reference
    path = Path(__file__).resolve().parents[1] / "scenes" / f"{name}.toml"
    s = load_scene(path)
    if s.grids and s.grids[0].file is not None:
        from conftest import require_data
        require_data("bluntfin/bluntfinxyz.bin")
    s = replace(s, camera={**s.camera, "width": 40, "height": 40}).with_render(z_bits="float")
    img, stats = render(s)
    assert img[..., 3].max() > 0.05
    assert psnr(img, reference(s)) >= 50.0
    if s.surfaces:
        opt, _ = render(s.with_render(transparency="optimized"))
        assert psnr(opt, img) >= 60.0


def test_mixed_scenes_through_render_and_simulate(tmp_path, capsys):
    import json
    from pathlib import Path
    scenes = Path(__file__).resolve().parents[1] / "scenes"
    code, err = cli(["render", scenes / "uses_transparency.toml", "-o", tmp_path / "t.exr", "--stats",
                     tmp_path / "t.json", "--layers", tmp_path / "L", "--quiet"], capsys)
    assert code == 0, err
    stats = json.loads((tmp_path / "t.json").read_text())
    assert stats["uses"]["transparency"] == "full" and len(list((tmp_path / "L").iterdir())) == stats["passes"]
    code, err = cli(["simulate", scenes / "uses_overset.toml", "--fidelity", "analytic", "--stats",
                     tmp_path / "o.json", "--quiet"], capsys)
    assert code == 0, err
    stats = json.loads((tmp_path / "o.json").read_text())
    assert stats["cycles"] > 0 and stats["uses"]["faces_discarded"] > 0


def test_one_grid_is_the_id_tables_simplest_case():
    """prepare() builds one id table for every scene: a scene of one grid is its grid faces only (kind
    KIND_GRID, nothing discarded) and gets the single-grid compositor; a mixed scene the mixed one."""
    from host.faces.ids import KIND_GRID
    from host.render.composite import GridCompositor
    from host.render.driver import compositor_for, prepare
    from host.render.mixed import MixedCompositor
    one = scene(warped(5).replace("[[grids]]", "[grid]"))
    assert not one.is_mixed
    p = prepare(one, resolve_config(one))
    assert p.faces is p.ids.table and p.discarded == 0 and p.total_faces == p.faces.n_faces
    assert set(p.ids.kind[p.faces.valid]) == {KIND_GRID} and not p.ids.kind[~p.faces.valid].any()
    assert isinstance(compositor_for(p), GridCompositor)
    two = scene(OVERLAP)
    q = prepare(two, resolve_config(two))
    assert isinstance(compositor_for(q), MixedCompositor)
    assert q.total_faces == q.ids.table.n_faces >= q.faces.n_faces == q.total_faces - q.discarded
