"""Order-independent transparency for polygon surfaces (docs/additional-uses.md): the full front-to-back
ordering and the paper's optimized one (opaque first, then back to front bounded by the opaque depth),
both against the per-pixel sorted reference."""
import numpy as np
import pytest
from conftest import psnr
from uses_helpers import assert_clean_failure, check_against_reference, cli, reference, render, scene, warped

SURFACES = """
[[surfaces]]
synthetic = "box"
centre = [0.0, 0.0, 0.0]
size = [1.0, 0.8, 0.6]
color = [0.2, 0.4, 1.0]
opacity = 1.0
[[surfaces]]
synthetic = "sphere"
centre = [0.3, 0.2, 0.3]
radius = 0.6
segments = 20
color = [1.0, 0.3, 0.2]
opacity = 0.35
[[surfaces]]
synthetic = "plane"
centre = [0.0, 0.0, 0.1]
normal = [0.2, 0.1, 1.0]
size = 1.8
color = [0.2, 1.0, 0.3]
opacity = 0.5
[[surfaces]]
synthetic = "sphere"
centre = [-0.5, -0.3, 0.2]
radius = 0.25
color = [0.9, 0.9, 0.9]
opacity = 1.0
"""


@pytest.mark.parametrize("proj,az,el", [("orthographic", 30.0, 20.0), ("perspective", 200.0, -35.0)])
def test_full_and_optimized_transparency_match_the_sorted_reference(proj, az, el):
    s = scene(SURFACES, w=64, h=64, az=az, el=el, proj=proj)
    full, fstats, = render(s)
    opt, ostats = render(s.with_render(transparency="optimized"))
    ref = reference(s)
    assert full[..., 3].max() > 0.5
    assert psnr(full, ref) >= 50.0
    assert psnr(opt, ref) >= 50.0
    assert psnr(full, opt) >= 60.0
    t = ostats["transparency"]
    assert t["opaque_passes"] == 1 and ostats["passes"] == 1 + t["transparent_passes"]
    assert ostats["passes"] < fstats["passes"]
    assert ostats["fragments_total"] < fstats["fragments_total"]


def test_back_to_front_full_ordering_and_fixed_point_depth():
    s = scene(SURFACES, w=48, h=48)
    full, _ = render(s)
    btf, _ = render(s.with_render(order="back_to_front"))
    assert psnr(full, btf) >= 60.0
    f24, _ = render(s.with_render(z_bits=24))
    o24, _ = render(s.with_render(z_bits=24, transparency="optimized"))
    assert psnr(f24, o24) >= 50.0 and psnr(f24, full) >= 50.0


def test_cycle_level_costs_of_both_ways():
    s = scene(SURFACES, w=32, h=32)
    full, fstats = render(s, fidelity="cycle")
    opt, ostats = render(s.with_render(transparency="optimized"), fidelity="cycle")
    func, _ = render(s)
    assert psnr(full, func) >= 100.0 and psnr(opt, func) >= 60.0
    assert ostats["cycles"] < fstats["cycles"]
    t = ostats["transparency"]
    assert t["opaque_cycles"] + t["transparent_cycles"] == ostats["cycles"]


def test_surface_from_vtk_file(tmp_path):
    import meshio
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0.8]], float)
    meshio.write(tmp_path / "pyr.vtk", meshio.Mesh(pts, [("quad", np.array([[0, 1, 2, 3]])),
                                                         ("triangle", np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4],
                                                                                [3, 0, 4]]))]))
    body = ('[[surfaces]]\nfile = "pyr.vtk"\ncolor = [0.9, 0.6, 0.1]\nopacity = 0.6\n'
            '[[surfaces]]\nsynthetic = "plane"\ncentre = [0.5, 0.5, 0.3]\nsize = 1.4\nopacity = 0.3\n')
    s = scene(body, tmp_path)
    img, ref, stats = check_against_reference(s)
    assert stats["uses"]["items"][0]["ids"] == [1, 6]       # a quad as two triangles, then four triangles
    opt, _ = render(s.with_render(transparency="optimized"))
    assert psnr(opt, ref) >= 50.0


def test_transparent_surface_inside_a_volume():
    body = warped(6) + ('[[surfaces]]\nsynthetic = "sphere"\ncentre = [0.5, 0.5, 0.5]\nradius = 0.3\n'
                        'color = [1.0, 0.2, 0.2]\nopacity = 0.4\n'
                        '[[surfaces]]\nsynthetic = "plane"\ncentre = [0.5, 0.5, 0.5]\nnormal = [1.0, 0.3, 0.2]\n'
                        'size = 0.7\ncolor = [0.1, 0.1, 1.0]\nopacity = 1.0\n')
    for proj in ("orthographic", "perspective"):
        check_against_reference(scene(body, proj=proj))


@pytest.mark.parametrize("body,expect", [
    ('[[surfaces]]\nsynthetic = "torus"\n', "expected one of 'sphere', 'box', 'plane'"),
    ('[[surfaces]]\nsynthetic = "plane"\nopacity = 1.5\n', "opacity = 1.5 should be between 0 and 1"),
    ('[[surfaces]]\nsynthetic = "plane"\nradius = 1.0\n', "unknown key 'radius'"),
    ('[[surfaces]]\nfile = "none.vtk"\n', "does not exist"),
    ('[[surfaces]]\nsynthetic = "plane"\n[[surfaces]]\nsynthetic = "box"\nfirst_id = 2\n', "overlap ids 1..2"),
    (warped(4) + '[[surfaces]]\nsynthetic = "plane"\n[render]\ntransparency = "optimized"\n',
     "transparency = \"optimized\" is for polygon scenes"),
])
def test_bad_surfaces_are_one_line_errors(body, expect, tmp_path, capsys):
    p = tmp_path / "scene.toml"
    p.write_text(body + "[camera]\nwidth = 16\nheight = 16\n")
    code, err = cli(["render", p, "-o", tmp_path / "o.exr", "--stats", tmp_path / "s.json"], capsys)
    assert_clean_failure(code, err, tmp_path, expect)


def test_every_unit_level_gives_the_same_optimized_image():
    from hwsim.unit import FIDELITIES
    s = scene(SURFACES, w=32, h=32).with_render(transparency="optimized")
    base, bstats = render(s)
    for fid in FIDELITIES:
        img, stats = render(s, fidelity=fid)
        assert psnr(img, base) >= 60.0, fid
        bound = stats["transparency"]["bound"]
        assert bound == ("host_discard" if fid == "layers" else "previous_z")
        assert stats["passes"] >= bstats["passes"]
