"""[transfer] colormap + opacity (expanded to points), range = "percentile", [camera] zoom."""
import json

import numpy as np
import pytest
from conftest import data_scene, psnr, synthetic_scene

from host.cli import main
from host.render.run import run_scene
from host.scene.scene import parse_scene
from host.scene.transfer import COLORMAP_SAMPLES, COLORMAP_TOLERANCE, EXAMPLE_COLORMAPS, expand_colormap

SHELL = 'dims = [6, 13, 7]\nscalar = "analytic"'
OPACITY = [[0.0, 0.0], [0.3, 2.0], [0.3, 5.0], [0.55, 1.0], [1.0, 20.0]]     # with a step at 0.3


def _render(text, **kw):
    return run_scene(parse_scene(text, "t.toml"), progress=False, **kw)


def _points_toml(points) -> str:
    return "points = [" + ", ".join("[" + ", ".join(repr(x) for x in row) + "]" for row in points) + "]\n"


@pytest.mark.parametrize("name", EXAMPLE_COLORMAPS)
def test_expansion_samples_matplotlib_and_keeps_the_opacity_table(name):
    from matplotlib import colormaps
    pts = np.array(expand_colormap(name, OPACITY))
    t = pts[:, 0]
    assert t[0] == 0.0 and t[-1] == 1.0 and np.all(np.diff(t) >= 0)
    grid = np.linspace(0.0, 1.0, COLORMAP_SAMPLES)
    on_grid = np.isin(t, grid)
    assert np.array_equal(pts[on_grid, 1:4], np.asarray(colormaps[name](t[on_grid]))[:, :3])
    # every opacity row is there, in order, with its own sigma (the step at 0.3 included)
    rows = [tuple(r) for r in pts[:, [0, 4]]]
    assert [r for r in rows if r[0] in {0.0, 0.3, 0.55, 1.0} and r in {tuple(o) for o in OPACITY}] == \
        [tuple(o) for o in OPACITY]
    off = ~np.isin(t, [o[0] for o in OPACITY])
    ot, osig = np.array(OPACITY).T
    assert np.allclose(pts[off, 4], np.interp(t[off], ot, osig), rtol=0, atol=1e-12)
    # between samples the colour is the piecewise-linear interpolation, within the stated tolerance
    dense = np.linspace(0.0, 1.0, 2001)
    approx = np.stack([np.interp(dense, t, pts[:, c]) for c in (1, 2, 3)], axis=-1)
    assert np.abs(approx - np.asarray(colormaps[name](dense))[:, :3]).max() <= COLORMAP_TOLERANCE


def _colormap_and_points_scenes(base: str):
    cmap = base + '[transfer]\nrange = [0.0, 1.0]\ncolormap = "viridis"\nopacity = ' + json.dumps(OPACITY) + "\n"
    expanded = parse_scene(cmap, "t.toml").transfer_points
    points = base + "[transfer]\nrange = [0.0, 1.0]\n" + _points_toml(expanded)
    return cmap, points


def test_a_colormap_scene_renders_bit_identical_to_the_points_it_expands_to():
    cam = dict(projection="perspective", width=40, height=40)
    cmap, points = _colormap_and_points_scenes(synthetic_scene("spherical_shell", SHELL, cam))
    a, sa = _render(cmap)
    b, sb = _render(points)
    assert a[..., 3].max() > 0.1 and np.array_equal(a, b)
    assert sa["scene"]["transfer"]["colormap"] == "viridis" and "colormap" not in sb["scene"]["transfer"]
    assert sa["scene"]["transfer"]["points"] == sb["scene"]["transfer"]["points"]
    ra, _ = _render(cmap, method="raycast")
    rb, _ = _render(points, method="raycast")
    assert np.array_equal(ra, rb)


def test_a_colormap_data_scene_renders_bit_identical_to_its_points():
    cmap, points = _colormap_and_points_scenes(data_scene("bluntfin", dict(width=32, height=32)))
    a, _ = _render(cmap)
    b, _ = _render(points)
    assert a[..., 3].max() > 0.05 and np.array_equal(a, b)


def _node_values(text):
    from host.geometry.loaders import load_grid, scene_scalars
    s = parse_scene(text, "t.toml")
    return scene_scalars([load_grid(g) for g in s.grids], s.grids)[0]


@pytest.mark.parametrize("table, how, pct", [("", "minmax", None), ('range = "minmax"\n', "minmax", None),
                                             ('range = "percentile"\n', "percentile 1-99", (1, 99)),
                                             ('range = "percentile"\npercentiles = [5, 90]\n', "percentile 5-90",
                                              (5, 90))])
def test_data_ranges_and_the_stats_say_which(table, how, pct):
    base = synthetic_scene("spherical_shell", SHELL, dict(width=16, height=16))
    _, stats = _render(base + "[transfer]\n" + table)
    values = _node_values(base)
    want = [values.min(), values.max()] if pct is None else np.percentile(values, pct)
    assert stats["scene"]["transfer"]["range"] == pytest.approx(list(want), abs=0, rel=0)
    assert stats["scene"]["transfer"]["range_from"] == how
    _, fixed = _render(base + "[transfer]\nrange = [0.1, 0.7]\n")
    assert fixed["scene"]["transfer"]["range"] == [0.1, 0.7] and fixed["scene"]["transfer"]["range_from"] == "scene"


def test_percentile_range_is_robust_to_a_few_extreme_nodes(tmp_path):
    from conftest import box_nodes, write_plot3d
    nodes = box_nodes((6, 6, 6))
    nodes[-1, 0] = 100.0                # one corner node far out: scalar "x" has max 100, the rest <= 5
    write_plot3d(tmp_path / "g.xyz", nodes, (6, 6, 6))
    base = f'[grid]\nfile = "{tmp_path / "g.xyz"}"\nscalar = "x"\n[camera]\nwidth = 16\nheight = 16\n'
    _, plain = _render(base)
    _, robust = _render(base + '[transfer]\nrange = "percentile"\n')
    assert plain["scene"]["transfer"]["range"] == [0.0, 100.0]
    assert robust["scene"]["transfer"]["range"] == [0.0, 5.0]


def test_zoom_shows_the_centre_of_the_unzoomed_image():
    for projection in ("orthographic", "perspective"):
        base = synthetic_scene("spherical_shell", SHELL, dict(projection=projection, width=64, height=64),
                               dict(z_bits="float"))
        full, _ = _render(base)
        one, _ = _render(base.replace("height = 64\n", "height = 64\nzoom = 1.0\n"))
        assert np.array_equal(one, full), "zoom = 1 is SPEC's framing, bit for bit"
        half = synthetic_scene("spherical_shell", SHELL, dict(projection=projection, width=32, height=32, zoom=2.0),
                               dict(z_bits="float"))
        zoomed, _ = _render(half)
        assert zoomed[..., 3].max() > 0.1
        assert psnr(zoomed, full[16:48, 16:48]) >= 60.0, projection


BAD = {
    "unknown colormap": ('colormap = "virdis"', "is not a matplotlib colormap; did you mean 'viridis'"),
    "colormap not a string": ("colormap = 3", "should be a string"),
    "points and colormap": ('colormap = "viridis"\npoints = [[0.0, 0, 0, 0, 1]]', "not both"),
    "opacity without colormap": ("opacity = [[0.0, 1.0]]", "opacity goes with colormap"),
    "opacity t falls": ('colormap = "viridis"\nopacity = [[0.5, 1.0], [0.2, 2.0]]', "should not decrease"),
    "opacity t out of range": ('colormap = "viridis"\nopacity = [[0.0, 1.0], [1.5, 2.0]]', "lie in [0, 1]"),
    "negative sigma": ('colormap = "viridis"\nopacity = [[0.0, -1.0]]', "should be >= 0"),
    "non-finite sigma": ('colormap = "viridis"\nopacity = [[0.0, inf]]', "2 finite numbers"),
    "nan t": ('colormap = "viridis"\nopacity = [[nan, 1.0]]', "2 finite numbers"),
    "opacity shape": ('colormap = "viridis"\nopacity = [[0.0, 1.0, 2.0]]', "[t, sigma] pairs"),
    "empty opacity": ('colormap = "viridis"\nopacity = []', "[t, sigma] pairs"),
    "too many opacity rows": ('colormap = "viridis"\nopacity = [' + ", ".join(["[0.5, 1.0]"] * 1025) + "]",
                              "opacity has 1025 rows; at most 1024"),
    "bad range word": ('range = "auto"', '"minmax" or "percentile"'),
    "percentiles without percentile": ("percentiles = [1, 99]", 'percentiles is for range = "percentile"'),
    "bad percentiles": ('range = "percentile"\npercentiles = [99, 1]', "0 <= low < high <= 100"),
    "zoom": (None, "zoom = 0.0 should be between 0.1 and 100"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_transfer_tables_are_one_line_errors(case, tmp_path, capsys):
    body, expect = BAD[case]
    grid = '[grid]\nsynthetic = "warped_box"\ndims = [4, 4, 4]\n'
    text = grid + ("[camera]\nzoom = 0.0\n" if body is None else f"[transfer]\n{body}\n")
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    code = main(["render", str(scene), "-o", str(tmp_path / "o.exr"), "--png", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and err.startswith("dzsim: error: s.toml [") and expect in err, err
    if case == "unknown colormap":
        assert "for example viridis, cividis" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_region_primitive_takes_a_colormap_but_not_a_percentile_range():
    from host.errors import DzsimError
    from host.scene.items import parse_transfer_table
    rng, points = parse_transfer_table({"range": [0.0, 2.0], "colormap": "cividis"}, "p [primitives.transfer]")
    assert rng == (0.0, 2.0) and points == expand_colormap("cividis")
    with pytest.raises(DzsimError, match=r"p \[primitives.transfer\]: range = \"percentile\" is for the scene"):
        parse_transfer_table({"range": "percentile", "colormap": "cividis"}, "p [primitives.transfer]")
