"""The exact fast path (render's default): the same EXR bytes and layer dumps as the literal peel,
on every scene type, and the same results with 1 and with all threads."""
import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
from conftest import data_scene, synthetic_scene

from host.render import output
from host.cli import main
from host.render.run import exact_fidelity, run_scene
from host.scene.scene import load_scene, parse_scene
from microcode import builtin_program

ROOT = Path(__file__).resolve().parents[1]


def _render(scene, fidelity, layers=None):
    if layers is not None:
        layers.mkdir()          # run_scene writes layers into an existing folder (a command's OutputSet temporary)
    return run_scene(scene, fidelity=fidelity, layers_dir=layers, progress=False)


def _same_exr(a, b, tmp_path):
    pa, pb = tmp_path / "a.exr", tmp_path / "b.exr"
    output.write_image(pa, a)
    output.write_image(pb, b)
    return pa.read_bytes() == pb.read_bytes()


SYNTHETIC = [
    ("warped_box", "dims = [6, 7, 5]", dict(projection="orthographic", azimuth=30.0, elevation=20.0),
     dict(z_bits=24)),
    ("warped_box", "dims = [5, 6, 7]", dict(projection="perspective", azimuth=200.0, elevation=-35.0),
     dict(z_bits="float", order="back_to_front")),
    ("spherical_shell", "dims = [6, 13, 7]", dict(projection="perspective", azimuth=75.0, elevation=10.0),
     dict(z_bits=16, thickness="exact")),
    ("spherical_shell", "dims = [5, 9, 6]", dict(projection="orthographic", azimuth=140.0, elevation=50.0),
     dict(z_bits=24, order="back_to_front")),
    ("warped_box_tets", "dims = [5, 5, 5]", dict(projection="perspective", azimuth=10.0, elevation=30.0),
     dict(z_bits=24)),
    ("spherical_shell_tets", "dims = [5, 9, 5]", dict(projection="orthographic", azimuth=300.0, elevation=-20.0),
     dict(z_bits="float", thickness="exact", order="back_to_front")),
]


@pytest.mark.parametrize("case", range(len(SYNTHETIC)))
def test_fast_path_image_is_the_peels_bit_for_bit(case, tmp_path):
    name, keys, cam, render = SYNTHETIC[case]
    scene = parse_scene(synthetic_scene(name, keys, dict(width=40, height=36, **cam), render), "t.toml")
    peel, ps = _render(scene, "functional")
    fast, fs = _render(scene, "exact")
    assert fs["fidelity"] == "layers" and ps["fidelity"] == "functional"
    assert peel[..., 3].max() > 0.01
    assert _same_exr(peel, fast, tmp_path)
    assert fs["passes"] == ps["passes"] and fs["fragments_per_pass"] == ps["fragments_per_pass"]
    assert fs["composite"] == ps["composite"]
    # the layers level's pixel writes per pass never exceed the peel's writes
    assert all(f <= p for f, p in zip(fs["writes_per_pass"], ps["writes_per_pass"]))


def test_fast_path_layer_dumps_are_the_peels(tmp_path):
    scene = parse_scene(synthetic_scene("spherical_shell", "dims = [5, 9, 6]", dict(width=32, height=28),
                                        dict(z_bits=24)), "t.toml")
    a, _ = _render(scene, "functional", tmp_path / "peel")
    b, _ = _render(scene, "exact", tmp_path / "fast")
    names = sorted(p.name for p in (tmp_path / "peel").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "fast").iterdir()) and len(names) > 3
    for n in names:
        assert (tmp_path / "peel" / n).read_bytes() == (tmp_path / "fast" / n).read_bytes(), n
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("scene_file", ["triangle_soup.toml", "uses_multigrid.toml", "uses_transparency.toml",
                                        "uses_beam.toml"])
def test_fast_path_on_soup_and_mixed_scenes(scene_file, tmp_path):
    scene = load_scene(str(ROOT / "scenes" / scene_file))
    scene = dataclasses.replace(scene, camera={**scene.camera, "width": 32, "height": 32})
    if scene.is_soup:       # fewer triangles for 32x32, peeled by the double-Z program (the file's is classic)
        grid = dataclasses.replace(scene.grids[0], keys={**scene.grids[0].keys, "count": 60, "pixels": 40.0})
        scene = dataclasses.replace(scene, grids=[grid]).with_render(program="double_z")
    peel, ps = _render(scene, "functional")
    fast, fs = _render(scene, "exact")
    assert fs["fidelity"] == "layers"
    assert _same_exr(peel, fast, tmp_path)
    assert fs["passes"] == ps["passes"] and fs["fragments_total"] == ps["fragments_total"]


def test_programs_the_layers_level_does_not_model_use_the_peel():
    assert exact_fidelity(builtin_program("double_z_front_to_back")) == "layers"
    assert exact_fidelity(builtin_program("double_z_back_to_front")) == "layers"
    assert exact_fidelity(builtin_program("classic")) == "functional"
    assert exact_fidelity(builtin_program("double_z_front_to_back"), "raycast") == "functional"


def test_bluntfin_fast_path_is_the_peel():
    scene = parse_scene(data_scene("bluntfin", dict(projection="orthographic", azimuth=30.0, elevation=20.0,
                                                    width=48, height=48), dict(z_bits=24)), "t.toml")
    peel, ps = _render(scene, "functional")
    fast, fs = _render(scene, "exact")
    assert peel.tobytes() == fast.tobytes() and fs["passes"] == ps["passes"] > 20


@pytest.mark.parametrize("fidelity", ["exact", "functional"])
def test_results_do_not_depend_on_the_thread_count(fidelity, monkeypatch):
    most = numba.config.NUMBA_NUM_THREADS
    if most < 2:
        pytest.skip("one core: nothing to compare")
    monkeypatch.setattr("hwsim.kernels.PARALLEL_MIN", 0)      # the parallel variants, on this small scene too
    scene = parse_scene(synthetic_scene("spherical_shell", "dims = [6, 13, 7]", dict(width=48, height=40),
                                        dict(z_bits=24)), "t.toml")
    runs = []
    try:
        for n in (1, most):
            numba.set_num_threads(n)
            runs.append(_render(scene, fidelity))
            runs.append(run_scene(scene, method="raycast", progress=False))
    finally:
        numba.set_num_threads(most)
    (a, sa), (ra, rsa), (b, sb), (rb, rsb) = runs
    assert a.tobytes() == b.tobytes() and sa["composite"] == sb["composite"]
    assert ra.tobytes() == rb.tobytes() and rsa["raycast"] == rsb["raycast"]


def test_threads_from_the_environment_and_the_option(tmp_path):
    env = {**os.environ, "DZSIM_THREADS": "1"}
    code = ("import numba; from host.threads import set_threads, threading_layer; "
            "print(set_threads(), threading_layer(), numba.get_num_threads())")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    n, layer, now = out.stdout.split()
    assert n == now == "1" and layer in ("tbb", "omp", "workqueue")


def test_bad_thread_counts_are_one_line_errors(tmp_path, capsys):
    most = numba.config.NUMBA_NUM_THREADS
    for bad in ("0", "two", str(most + 1)):
        assert main(["render", "-o", str(tmp_path / "x.exr"), "--threads", bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--threads" in err
    assert not (tmp_path / "x.exr").exists()
    numba.set_num_threads(most)


def test_pixel_sort_is_stable_and_in_peel_order():
    from hwsim.layers import _sort_pixel
    rng = np.random.default_rng(3)
    for trial in range(600):
        n = int(rng.integers(0, 120))
        d = [rng.integers(0, 10, n).astype(float), rng.random(n),
             np.concatenate([np.arange(n // 2, 0, -1), np.arange(n - n // 2)]).astype(float)][trial % 3]
        f = np.arange(n, dtype=np.uint32)
        for descending in (False, True):
            dd, ff = d.copy(), f.copy()
            _sort_pixel(dd, ff, 0, n, descending, np.empty(n), np.empty(n, np.uint32), np.empty(n + 1, np.int64))
            order = np.lexsort((f, -d if descending else d))          # depth, then draw order
            assert np.array_equal(dd, d[order]) and np.array_equal(ff, f[order])


@pytest.mark.parametrize("nonconforming", [True, False])
def test_fast_path_crosses_seams_and_uses_cell_data(nonconforming, tmp_path):
    """composite_lists' fold crosses a non-conforming seam (seam_partner) and takes a VTK cell array's
    value per segment, as composite_layer's does: the same image bytes as the literal peel."""
    import meshio
    from test_meshes import _seam_mesh, scene
    g = _seam_mesh(nonconforming)
    cell_data = {"c": [np.linspace(0.0, 1.0, len(c)) for _, c in g.cells]}
    path = tmp_path / "seam.vtu"
    meshio.write(path, meshio.Mesh(g.points, list(g.cells), point_data=g.point_data, cell_data=cell_data))
    for scalar in ("s", "c"):
        sc = scene(tmp_path, path, scalar, "perspective", size=40)
        peel, ps = _render(sc, "functional")
        fast, fs = _render(sc, "exact")
        assert fs["fidelity"] == "layers" and ps["composite"]["empty_segments"] == 0
        assert ps["nonconforming_seam_faces"] == (36 if nonconforming else 0)
        assert fast.tobytes() == peel.tobytes() and fs["composite"] == ps["composite"], scalar
