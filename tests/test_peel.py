"""The peel (SPEC §5): layers in depth order, passes = 1 + greatest depth complexity, both orders."""
import numpy as np
import pytest

from host.geometry import synthetic
from host.render.camera import make_camera
from host.render.driver import run_peel, screen_triangles
from host.faces.table import face_table
from hwsim.config import load_config
from hwsim.setup import TRIANGLE_DTYPE, setup_triangles
from hwsim.span_generator import coverage, fragment_depth, row_range, row_span
from hwsim.unit import Unit
from microcode import assemble, builtin_program
from microcode.execute import execute, relation_index, truth_table


def _scene_tris(name="warped_box", view=0, w=48, h=40, **keys):
    grid = synthetic.GENERATORS[name](**keys)
    faces = face_table([grid])
    rng = np.random.default_rng(view)
    cam = make_camera(faces.nodes, "perspective" if view % 2 else "orthographic",
                      azimuth=rng.uniform(0, 360), elevation=rng.uniform(-70, 70), width=w, height=h)
    return screen_triangles(faces, cam)


def _layers(tris, w, h, z_bits="float", order="front_to_back", program=None):
    unit = Unit(load_config(), program or builtin_program(f"double_z_{order}"), w, h, z_bits)
    out = []
    passes = run_peel(unit, tris, on_layer=lambda k, ids, z: out.append((ids.copy(), z.copy())))
    return passes, out


def _brute_force(tris, w, h):
    """Per pixel, every fragment's (depth, id), sorted: the exact layers by another path."""
    s = setup_triangles(tris, 16)
    one = 1 << 16
    frags = [[[] for _ in range(w)] for _ in range(h)]
    for t in range(s.count):
        if s.area2[t] == 0:
            continue
        first, last = row_range(s.Y, t, one, h)
        for py in range(first, last + 1):
            lo, hi = row_span(s.X, s.Y, s.bias, t, py, one, w)
            for px in range(lo, hi + 1):
                frags[py][px].append((fragment_depth(s.X, s.Y, s.Z, s.area2, t, px, py, one), int(s.ids[t])))
    return frags


@pytest.mark.parametrize("view", range(4))
@pytest.mark.parametrize("name", ["warped_box", "spherical_shell"])
def test_passes_are_one_plus_depth_complexity(name, view):
    w, h = 48, 40
    tris = _scene_tris(name, view, w, h, dims=(5, 7, 6))
    # depth complexity: distinct fragment depths per pixel (coincident faces, like the shell's seam, tie)
    s = setup_triangles(tris, 16)
    frags = _brute_force(tris, w, h)
    complexity = np.array([[len({z for z, _ in frags[py][px]}) for px in range(w)] for py in range(h)])
    if name == "spherical_shell":
        assert (coverage(s.X, s.Y, s.bias, s.area2, w, h, 1 << 16) > complexity).any()
    passes, layers = _layers(tris, w, h)
    assert len(passes) == 1 + complexity.max()
    assert not passes[-1].modified and all(p.modified for p in passes[:-1])
    count = sum((ids > 0).astype(int) for ids, _ in layers)
    assert (count == complexity).all()


@pytest.mark.parametrize("order", ["front_to_back", "back_to_front"])
def test_layers_are_the_sorted_fragments(order):
    w, h = 24, 20
    tris = _scene_tris("warped_box", 3, w, h, dims=(4, 4, 4))
    _, layers = _layers(tris, w, h, order=order)
    frags = _brute_force(tris, w, h)
    for py in range(h):
        for px in range(w):
            want = sorted(frags[py][px], reverse=order == "back_to_front")
            got = [(z[py, px], ids[py, px]) for ids, z in layers if ids[py, px]]
            assert [g[1] for g in got] == [f[1] for f in want]
            assert [g[0] for g in got] == pytest.approx([f[0] for f in want], abs=0)


def test_ties_keep_the_first_face_drawn_and_drop_the_other():
    # two coincident triangles (same depth) and one behind: the second coincident one never appears
    tri = [(1.0, 1.0), (9.0, 1.0), (1.0, 9.0)]
    t = np.zeros(3, TRIANGLE_DTYPE)
    t["x"] = [[p[0] for p in tri]] * 3
    t["y"] = [[p[1] for p in tri]] * 3
    t["z"] = [[0.3] * 3, [0.3] * 3, [0.7] * 3]
    t["id"] = [1, 2, 3]
    for z_bits in ("float", 16):
        passes, layers = _layers(t, 10, 10, z_bits)
        assert len(passes) == 3
        assert set(np.unique(layers[0][0])) == {0, 1} and set(np.unique(layers[1][0])) == {0, 3}


def test_z_precision_merges_faces_closer_than_one_step():
    t = np.zeros(2, TRIANGLE_DTYPE)
    t["x"] = [[1.0, 9.0, 1.0]] * 2
    t["y"] = [[1.0, 1.0, 9.0]] * 2
    step16 = 1.0 / ((1 << 16) - 3)
    t["z"] = [[0.5] * 3, [0.5 + 0.2 * step16] * 3]
    t["id"] = [1, 2]
    assert len(_layers(t, 10, 10, "float")[0]) == 3
    assert len(_layers(t, 10, 10, 16)[0]) in (2, 3)       # same code (tie) unless a bin edge falls between
    t["z"][1] = 0.5 + 2.0 * step16
    assert len(_layers(t, 10, 10, 16)[0]) == 3


def test_classic_program_is_one_pass_of_the_nearest_face():
    w, h = 32, 32
    tris = _scene_tris("warped_box", 1, w, h, dims=(4, 4, 4))
    passes, layers = _layers(tris, w, h, program=builtin_program("classic"))
    assert len(passes) == 1
    _, ftb = _layers(tris, w, h)
    assert (layers[0][0] == ftb[0][0]).all()


def test_truth_table_equals_executing_the_program():
    rng = np.random.default_rng(0)
    for name in ("classic", "double_z_front_to_back", "double_z_back_to_front"):
        p = builtin_program(name)
        table = truth_table(p)
        for z, zb, pz in rng.integers(0, 4, (300, 3)).astype(float):
            assert table[relation_index(z, zb, pz)] == execute(p.code, z, zb, pz)


def test_a_user_program_changes_the_images():
    # '<=' instead of '<' on Z_buffer keeps the LAST of tied faces: the program defines the function.
    text = builtin_program("double_z_front_to_back").source
    src = open(text).read().replace("clt c0, z, zb", "cle c0, z, zb")
    tri = [(1.0, 1.0), (9.0, 1.0), (1.0, 9.0)]
    t = np.zeros(2, TRIANGLE_DTYPE)
    t["x"], t["y"] = [[p[0] for p in tri]] * 2, [[p[1] for p in tri]] * 2
    t["z"] = 0.4
    t["id"] = [1, 2]
    _, layers = _layers(t, 10, 10, "float", program=assemble(src, "le.mc"))
    assert set(np.unique(layers[0][0])) == {0, 2}


@pytest.mark.parametrize("z_bits", ["float", 16])
def test_fragment_stream_replay_equals_rasterizing_every_pass(z_bits):
    w, h = 40, 36
    tris = _scene_tris("spherical_shell", 2, w, h, dims=(5, 9, 5))
    runs = []
    for limit in (None, 0):
        unit = Unit(load_config(), builtin_program("double_z_back_to_front"), w, h, z_bits)
        if limit is not None:
            unit.fragment_cache_limit = limit
        out = []
        passes = run_peel(unit, tris, on_layer=lambda k, ids, z: out.append((ids.copy(), z.copy())))
        runs.append((passes, out))
    (pa, la), (pb, lb) = runs
    assert [(p.fragments, p.z_writes, p.id_writes) for p in pa] == [(p.fragments, p.z_writes, p.id_writes) for p in pb]
    assert all((a[0] == b[0]).all() and (a[1] == b[1]).all() for a, b in zip(la, lb))


@pytest.mark.parametrize("z_bits", ["float", 16, 24])
@pytest.mark.parametrize("order", ["front_to_back", "back_to_front"])
@pytest.mark.parametrize("name", ["warped_box", "spherical_shell"])
def test_sorted_layers_level_gives_the_peels_layers(name, order, z_bits):
    from hwsim.layers import LayersUnit
    w, h = 40, 36
    tris = _scene_tris(name, 5, w, h, dims=(5, 9, 6))
    _, peel = _layers(tris, w, h, z_bits, order)
    unit = LayersUnit(load_config(), builtin_program(f"double_z_{order}"), w, h, z_bits)
    fast = []
    run_peel(unit, tris, on_layer=lambda k, ids, z: fast.append((ids.copy(), z.copy())))
    assert len(fast) == len(peel)
    for (ia, za), (ib, zb) in zip(peel, fast):
        assert (ia == ib).all() and (za == zb).all()
    if name == "spherical_shell":
        assert unit.dropped_ties > 0          # the seam's coincident faces tie


def test_sorted_layers_level_refuses_other_programs():
    from hwsim.layers import LayersUnit
    from microcode.errors import UserError
    with pytest.raises(UserError, match="double-Z function"):
        LayersUnit(load_config(), builtin_program("classic"), 8, 8, 24)
