"""PNG previews over --background, --figure, dzsim layers --figure and dzsim gallery."""
import json

import numpy as np
import pytest
from conftest import require_data

from host.cli import main
from host.render.output import DEFAULT_BACKGROUND, read_rgba

SCENE = ('[grid]\nsynthetic = "spherical_shell"\ndims = [6, 13, 7]\nscalar = "analytic"\n'
         '[camera]\nprojection = "perspective"\nwidth = 40\nheight = 32\n'
         '[transfer]\nrange = "percentile"\ncolormap = "viridis"\nopacity = [[0.0, 0.0], [0.5, 3.0], [1.0, 12.0]]\n')


def _run(args, capsys):
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err.strip()


def _scene(tmp_path):
    p = tmp_path / "scene.toml"
    p.write_text(SCENE)
    return p


def _png(path):
    from matplotlib.image import imread
    return imread(str(path))            # floats k / 255


@pytest.mark.parametrize("background, rgb", [("white", (1.0, 1.0, 1.0)), ("0.32,0.34,0.43", DEFAULT_BACKGROUND),
                                             ("black", (0.0, 0.0, 0.0)), ("#336699", (0.2, 0.4, 0.6))])
def test_png_is_the_exr_over_the_background(tmp_path, capsys, background, rgb):
    code, err = _run(["render", _scene(tmp_path), "-o", tmp_path / "o.exr", "--png", "--background", background,
                      "--quiet"], capsys)
    assert code == 0, err
    exr = read_rgba(tmp_path / "o.exr").astype(np.float64)
    png = _png(tmp_path / "o.png")
    assert png.shape == (32, 40, 3), "an opaque preview has no alpha channel"
    want = exr[..., :3] + (1.0 - exr[..., 3:]) * np.array(rgb)
    assert exr[..., 3].max() > 0.3 and exr[..., 3].min() == 0.0
    assert np.abs(png - want).max() <= 1.0 / 255 + 1e-9


def test_png_with_background_none_is_straight_alpha(tmp_path, capsys):
    code, err = _run(["render", _scene(tmp_path), "-o", tmp_path / "o.exr", "--png", "--background", "none",
                      "--quiet"], capsys)
    assert code == 0, err
    exr = read_rgba(tmp_path / "o.exr").astype(np.float64)
    png = _png(tmp_path / "o.png")
    assert png.shape == (32, 40, 4)
    assert np.abs(png[..., 3] - exr[..., 3]).max() <= 0.5 / 255 + 1e-9
    # straight colour times alpha gives back the premultiplied colour (rounding of both)
    assert np.abs(png[..., :3] * png[..., 3:] - exr[..., :3]).max() <= 1.0 / 255 + 1e-9
    seen = exr[..., 3] > 0.2
    straight = exr[..., :3][seen] / exr[..., 3][seen][:, None]
    assert np.abs(png[..., :3][seen] - straight).max() <= 0.5 / 255 + 1e-6


@pytest.mark.parametrize("value", ["1,2,3", "0.5,0.5", "chartreux", "a,b,c"])
def test_bad_background_is_a_one_line_error(tmp_path, capsys, value):
    code, err = _run(["render", _scene(tmp_path), "-o", tmp_path / "o.exr", "--png", "--background", value,
                      "--quiet"], capsys)
    assert code == 2 and "\n" not in err and "--background" in err and value in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]


def test_figure_has_a_labelled_colour_bar_with_opacity_and_a_caption(tmp_path, capsys):
    from host.render.figures import image_figure
    from host.render.run import run_scene
    from host.scene.scene import load_scene
    image, stats = run_scene(load_scene(_scene(tmp_path)), progress=False)
    fig = image_figure(image, stats)
    texts = [t.get_text() for t in fig.texts]
    assert any(f"{stats['passes']} passes" in t and f"{stats['faces']:,} faces" in t for t in texts), texts
    bars = [ax for ax in fig.axes if getattr(ax, "_colorbar", None) is not None]
    assert len(bars) == 1
    label = bars[0].get_xlabel()
    assert label.startswith("analytic; range [") and "percentile 1-99" in label and "colormap viridis" in label
    assert [t.get_text() for t in bars[0].get_xticklabels() if t.get_text()], "the colour bar has tick labels"
    sigma_axes = [ax for ax in fig.axes if ax.get_ylabel() == "sigma"]
    assert len(sigma_axes) == 1
    ys = np.concatenate([ln.get_ydata() for ln in sigma_axes[0].get_lines()])
    assert ys.max() == pytest.approx(12.0) and ys.min() == pytest.approx(0.0)
    code, err = _run(["render", _scene(tmp_path), "-o", tmp_path / "o.exr", "--figure", tmp_path / "f.png",
                      "--quiet"], capsys)
    assert code == 0, err
    assert _png(tmp_path / "f.png").shape[0] > 300


def test_scalar_labels_name_units_where_known():
    from host.render.figures import scalar_label
    rec = lambda name: {"scene": {"grids": [{"scalar": name}]}}     # noqa: E731
    assert scalar_label(rec("density")) == "density (nondimensional)"
    assert scalar_label(rec("q3")) == "q3 (nondimensional)"
    assert scalar_label(rec("x")) == "x (grid units)"
    assert scalar_label(rec("Pressure")) == "Pressure"


def test_layers_figure_shows_depth_complexity_whose_maximum_sets_the_passes(tmp_path, capsys):
    from host.render.figures import depth_complexity, layers_figure, read_layers
    code, err = _run(["render", _scene(tmp_path), "-o", tmp_path / "o.exr", "--stats", tmp_path / "s.json",
                      "--layers", tmp_path / "L", "--quiet"], capsys)
    assert code == 0, err
    stats = json.loads((tmp_path / "s.json").read_text())
    ids, z = read_layers(tmp_path / "L")
    dc = depth_complexity(ids)
    assert ids.shape == (stats["passes"], 32, 40)
    assert int(dc.max()) + 1 == stats["passes"]
    assert int(dc.sum()) == stats["composite"]["layers"]
    fig = layers_figure(ids, z, first=6)
    hist = [ax for ax in fig.axes if ax.get_xlabel() == "layers per pixel"]
    assert len(hist) == 1
    heights = [p.get_height() for p in hist[0].patches]
    assert sum(heights) == int((dc > 0).sum()) and len(heights) == int(dc.max())
    mosaic = [ax for ax in fig.axes if ax.get_title().startswith("pass ")]
    assert len(mosaic) == 6
    code, err = _run(["layers", tmp_path / "L", "--figure", tmp_path / "lay.png"], capsys)
    assert code == 0 and f"{stats['passes']} passes, depth complexity max {int(dc.max())}" in err, err
    assert (tmp_path / "lay.png").stat().st_size > 0


BAD_LAYERS = {"missing": "not a folder", "empty": "no pass_NNN.exr files", "gap": "pass_001.exr is missing",
              "rgba": "expected channels id and z", "sizes": "differs from pass_000.exr",
              "junk": "cannot read it as OpenEXR"}


def _bad_layer_dir(tmp_path, case):
    from host.render.output import write_image, write_layer
    d = tmp_path / case
    if case == "missing":
        return d
    d.mkdir()
    for k, shape in {"gap": {0: (4, 4), 2: (4, 4)}, "sizes": {0: (4, 4), 1: (5, 4)}}.get(case, {}).items():
        write_layer(d / f"pass_{k:03d}.exr", np.full(shape, k == 0, np.uint32), np.zeros(shape))
    if case == "rgba":
        write_image(d / "pass_000.exr", np.zeros((4, 4, 4)))
    if case == "junk":
        (d / "pass_000.exr").write_bytes(b"not an exr")
    return d


@pytest.mark.parametrize("case", BAD_LAYERS)
def test_bad_layer_folders_are_one_line_errors(tmp_path, capsys, case):
    code, err = _run(["layers", _bad_layer_dir(tmp_path, case), "--figure", tmp_path / "f.png"], capsys)
    assert code == 2 and "\n" not in err and BAD_LAYERS[case] in err, err
    assert not (tmp_path / "f.png").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_gallery_default_image_is_what_the_readme_first_command_writes(tmp_path, capsys):
    from host.studies.gallery import run_gallery
    [(path, line)] = list(run_gallery(tmp_path / "g", names=("default",)))
    assert path.name == "default.png" and "passes" in line
    code, err = _run(["render", "-o", tmp_path / "default.exr", "--png", "--quiet"], capsys)
    assert code == 0, err
    assert np.array_equal(_png(path), _png(tmp_path / "default.png"))


def test_gallery_renders_every_data_set(tmp_path, capsys):
    require_data("bluntfin/bluntfinxyz.bin")
    code, err = _run(["gallery", tmp_path / "g", "--size", "24"], capsys)
    assert code == 0, err
    names = sorted(p.name for p in (tmp_path / "g").iterdir())
    assert names == ["bluntfin.png", "bluntfin_figure.png", "bluntfin_layers.png", "combustor.png", "default.png",
                     "oxygen_post.png", "post_tets.png"]
    for n in ("bluntfin.png", "combustor.png", "default.png", "oxygen_post.png", "post_tets.png"):
        img = _png(tmp_path / "g" / n)
        assert max(img.shape[:2]) == 24 and img.shape[2] == 3 and img.std() > 0.01, n
