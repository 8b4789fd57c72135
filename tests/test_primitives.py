"""Primitives other than grids (docs/additional-uses.md): beam boundaries as coloured surfaces and as
regions with their own transfer function, rendered with a grid, against the per-pixel sorted reference."""
import numpy as np
import pytest
from conftest import psnr
from uses_helpers import assert_clean_failure, check_against_reference, cli, render, scene, warped

from host.geometry.primitives import primitive_mesh
from host.scene.items import PrimitiveSpec

BEAM = ('[[primitives]]\nshape = "{shape}"\nstart = [-0.1, 0.2, 0.15]\nend = [1.1, 0.75, 0.9]\n{size}\n'
        'segments = 24\n')
CYL = BEAM.format(shape="cylinder", size="radius = 0.18")
CONE = BEAM.format(shape="cone", size="radii = [0.05, 0.35]")
REGION_TF = ('mode = "region"\n[primitives.transfer]\nrange = [0.0, 1.0]\n'
             'points = [[0.0, 0.0, 1.0, 0.2, 2.0], [1.0, 0.1, 1.0, 0.6, 30.0]]\n')


@pytest.mark.parametrize("shape", ["cylinder", "cone"])
def test_primitive_mesh_is_closed_and_outward(shape):
    p = PrimitiveSpec("t", shape, (0.0, 0.0, 0.0), (0.0, 0.0, 2.0), (0.5, 0.5) if shape == "cylinder" else (0.6, 0.0),
                      16, True, "boundary")
    m = primitive_mesh(p)
    pts = m.nodes[m.tris]
    centroid = pts.mean(axis=1)
    # every outward normal points away from a point on the axis inside the solid
    assert np.all(np.einsum("ij,ij->i", m.outward, centroid - np.array([0.0, 0.0, 0.5])) > 0)
    # closed: the divergence theorem gives the solid's volume
    vol = np.einsum("ij,ij->i", pts[:, 0], np.cross(pts[:, 1] - pts[:, 0], pts[:, 2] - pts[:, 0]) *
                    np.sign(np.einsum("ij,ij->i", np.cross(pts[:, 1] - pts[:, 0], pts[:, 2] - pts[:, 0]),
                                      m.outward))[:, None]).sum() / 6
    ring = 0.5 * 16 * np.sin(2 * np.pi / 16)            # area of the 16-gon of unit radius
    expect = ring * 0.25 * 2 if shape == "cylinder" else ring * 0.36 * 2 / 3
    assert abs(vol - expect) < 1e-9


@pytest.mark.parametrize("proj", ["orthographic", "perspective"])
@pytest.mark.parametrize("prim", ["cyl_boundary", "cone_boundary", "cyl_region", "cone_region", "region_value"])
def test_beam_with_grid_matches_sorted_reference(prim, proj):
    body = warped(6) + {
        "cyl_boundary": CYL + "color = [1.0, 0.9, 0.1]\nopacity = 0.35\n",
        "cone_boundary": CONE + "color = [1.0, 0.2, 0.9]\nopacity = 0.5\n",
        "cyl_region": CYL + REGION_TF,
        "cone_region": CONE + REGION_TF,
        "region_value": CONE + "value = 0.5\n" + REGION_TF,
    }[prim]
    s = scene(body, proj=proj)
    img, ref, stats = check_against_reference(s)
    plain, _ = render(scene(warped(6), proj=proj))
    assert psnr(img, plain) < 45.0, "the primitive should show"
    comp = stats["composite"]
    assert (comp["region_pieces"] > 0) == ("region" in prim)
    assert (comp["surface_blends"] > 0) == ("boundary" in prim)


def test_region_outside_the_grid_with_its_own_value():
    """A region with a constant value is a volume of its own, also where no grid is."""
    body = warped(5) + CYL.replace("[1.1, 0.75, 0.9]", "[2.0, 1.5, 1.2]") + "value = 0.8\n" + REGION_TF
    img, ref, stats = check_against_reference(scene(body))
    s2 = scene(body.replace("value = 0.8\n", ""))
    img2, ref2, _ = check_against_reference(s2)
    assert psnr(img, img2) < 45.0


def test_boundary_and_region_together_and_back_to_front():
    body = (warped(6) + CYL + REGION_TF
            + BEAM.format(shape="cone", size="radii = [0.4, 0.1]") + "color = [0.9, 0.9, 0.2]\nopacity = 0.25\n")
    s = scene(body, proj="perspective")
    img, ref, stats = check_against_reference(s)
    btf, _ = render(s.with_render(order="back_to_front"))
    assert psnr(img, btf) >= 60.0
    assert [i["ids"][0] for i in stats["uses"]["items"]] == [stats["uses"]["grids"][0]["ids"][1] + 1,
                                                            stats["uses"]["items"][0]["ids"][1] + 1]


@pytest.mark.parametrize("extra,expect", [
    ('mode = "region"\n', "mode = \"region\" needs a transfer function"),
    ('mode = "region"\ncaps = false\n[primitives.transfer]\npoints = [[0.0, 1.0, 1.0, 1.0, 1.0]]\n',
     "a region must be closed"),
    ('mode = "region"\n[primitives.transfer]\npoints = [[0.5, 1.0, 1.0, 1.0, -1.0]]\n', "sigma"),
    ('color = [1.0, 0.0, 0.0]\n[primitives.transfer]\npoints = [[0.0, 1.0, 1.0, 1.0, 1.0]]\n',
     "transfer is for mode = \"region\""),
    ('mode = "volume"\n', "expected 'boundary' or 'region'"),
])
def test_bad_primitives_are_one_line_errors(extra, expect, tmp_path, capsys):
    p = tmp_path / "scene.toml"
    p.write_text(warped(4) + CYL + extra + "[camera]\nwidth = 16\nheight = 16\n")
    code, err = cli(["render", p, "-o", tmp_path / "o.exr", "--stats", tmp_path / "s.json"], capsys)
    assert_clean_failure(code, err, tmp_path, expect)


@pytest.mark.parametrize("body,expect", [
    ('[[primitives]]\nshape = "sphere"\nstart = [0, 0, 0]\nend = [0, 0, 1]\n', "expected 'cylinder' or 'cone'"),
    ('[[primitives]]\nshape = "cylinder"\nstart = [0, 0, 0]\nend = [0, 0, 0]\nradius = 1.0\n', "zero length"),
    ('[[primitives]]\nshape = "cylinder"\nstart = [0, 0, 0]\nend = [0, 0, 1]\nradii = [1.0, 2.0]\n',
     "a cylinder takes radius"),
    ('[[primitives]]\nshape = "cone"\nstart = [0, 0, 0]\nend = [0, 0, 1]\n', "a cone needs radii"),
])
def test_bad_primitive_geometry(body, expect, tmp_path, capsys):
    p = tmp_path / "scene.toml"
    p.write_text(body + "[camera]\nwidth = 16\nheight = 16\n")
    code, err = cli(["render", p, "-o", tmp_path / "o.exr"], capsys)
    assert_clean_failure(code, err, tmp_path, expect)
