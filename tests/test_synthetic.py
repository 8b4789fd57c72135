import numpy as np
import pytest

from host.errors import DzsimError
from host.geometry.grid import StructuredGrid, UnstructuredGrid
from host.geometry.synthetic import (GENERATORS, box_field, make, make_triangle_soup, shell_field, spherical_shell,
                            spherical_shell_tets, tetrahedralize, triangle_soup, warped_box, warped_box_tets)


def tet_volumes(grid):
    ((kind, tets),) = grid.cells
    assert kind == "tetra"
    p = grid.points[tets]
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6


def face_counts(tets):
    faces = np.sort(tets[:, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]].reshape(-1, 3), axis=1)
    return np.unique(faces, axis=0, return_counts=True)[1]


def test_warped_box_shapes_and_fields():
    (b,) = warped_box([5, 4, 3], 0.2).blocks
    assert b.dims == (5, 4, 3) and b.xyz.shape == (60, 3) and b.xyz.dtype == np.float64
    assert set(b.fields) == {"x", "y", "z", "analytic"}
    np.testing.assert_array_equal(b.fields["y"], b.xyz[:, 1])
    assert 0 < b.fields["analytic"].min() and b.fields["analytic"].max() <= 1
    np.testing.assert_array_equal(b.fields["analytic"], box_field(b.xyz))
    np.testing.assert_array_equal(b.xyz[[0, 4, 59]], [[0, 0, 0], [1, 0, 0], [1, 1, 1]])   # i fastest


def test_spherical_shell_seam_is_bitwise_and_fields_in_range():
    (b,) = spherical_shell().blocks
    ni, nj, nk = b.dims
    assert b.dims == (9, 33, 17)
    xyz = b.xyz.reshape(nk, nj, ni, 3)
    assert xyz[:, 0].tobytes() == xyz[:, -1].tobytes()
    for name in b.fields:
        f = b.fields[name].reshape(nk, nj, ni)
        assert f[:, 0].tobytes() == f[:, -1].tobytes()
    r = np.linalg.norm(b.xyz, axis=1).reshape(nk, nj, ni)
    np.testing.assert_allclose(r[:, :, 0], 0.5)
    np.testing.assert_allclose(r[:, :, -1], 1.0)
    a = b.fields["analytic"]
    assert a.min() >= 0 and a.max() <= 1 and a.max() > 0.9
    np.testing.assert_allclose(a, shell_field(b.xyz, 0.5, 1.0))


def test_partial_sweep_has_no_seam():
    (b,) = spherical_shell([3, 5, 4], sweep=90.0).blocks
    xyz = b.xyz.reshape(4, 5, 3, 3)
    np.testing.assert_allclose(xyz[:, -1, :, 0], 0.0, atol=1e-15)     # phi = 90 degrees: x = 0
    assert (xyz[:, -1, :, 1] > 0).all()


@pytest.mark.parametrize("grid", [
    lambda: warped_box_tets([2, 2, 2], 0.25), lambda: warped_box_tets([4, 3, 5], -0.25),
    lambda: warped_box_tets(), lambda: spherical_shell_tets([2, 4, 2]), lambda: spherical_shell_tets(),
    lambda: spherical_shell_tets([3, 4, 3], sweep=45.0, polar=[10.0, 170.0]),
])
def test_tets_positive(grid):
    assert tet_volumes(grid()).min() > 0


def test_tetrahedralize_layout_and_conformity():
    box = warped_box([4, 3, 5], 0.25)
    tets = tetrahedralize(box)
    ni, nj, nk = 4, 3, 5
    cells = (ni - 1) * (nj - 1) * (nk - 1)
    assert isinstance(tets, UnstructuredGrid)
    assert tets.cells[0][1].shape == (6 * cells, 4) and tets.cells[0][1].dtype == np.int64
    np.testing.assert_array_equal(tets.points, box.blocks[0].xyz)
    assert set(tets.point_data) == {"x", "y", "z", "analytic"}
    # each hex's 6 tets use exactly its 8 nodes, all sharing the main diagonal; the second hex is i + 1
    for h, base in ((0, 0), (1, 1)):
        nodes = set(tets.cells[0][1][6 * h:6 * h + 6].ravel())
        assert nodes == {base + di + ni * (dj + nj * dk) for di in (0, 1) for dj in (0, 1) for dk in (0, 1)}
        for t in tets.cells[0][1][6 * h:6 * h + 6]:
            assert {base, base + 1 + ni + ni * nj} <= set(t)
    counts = face_counts(tets.cells[0][1])
    assert counts.max() == 2
    boundary = 2 * 2 * ((ni - 1) * (nj - 1) + (nj - 1) * (nk - 1) + (ni - 1) * (nk - 1))
    assert (counts == 1).sum() == boundary


def test_shell_tets_seam_nodes_stay_distinct():
    g = spherical_shell_tets([3, 9, 3])
    assert len(g.points) == 3 * 9 * 3
    counts = face_counts(g.cells[0][1])
    assert counts.max() == 2


def test_generators_and_make():
    assert set(GENERATORS) == {"warped_box", "spherical_shell", "warped_box_tets", "spherical_shell_tets"}
    g = make("warped_box", {"dims": [3, 3, 3], "warp": 0}, "scene.toml [grid]")
    assert isinstance(g, StructuredGrid) and g.blocks[0].dims == (3, 3, 3)
    g = make("spherical_shell_tets", {"dims": [3, 5, 3], "sweep": 180, "polar": [45, 135]}, "s")
    assert isinstance(g, UnstructuredGrid) and len(g.cells[0][1]) == 6 * 2 * 4 * 2


@pytest.mark.parametrize("name,keys,match", [
    ("cube", {}, r"unknown synthetic grid 'cube', expected one of: warped_box, spherical_shell"),
    ("warped_box", {"size": 3}, r"unknown key 'size' .*expected one of: dims, warp"),
    ("warped_box", {"dims": [3, 3]}, r"key 'dims' = \[3, 3\], expected a list of 3 integers"),
    ("warped_box", {"dims": [3, 1, 3]}, r"key 'dims' .*each at least 2"),
    ("warped_box", {"dims": [3, 3.0, 3]}, r"key 'dims'"),
    ("warped_box", {"warp": 0.3}, r"key 'warp' = 0.3, expected a number in \[-0.25, 0.25\]"),
    ("warped_box_tets", {"warp": "big"}, r"key 'warp' = 'big'"),
    ("spherical_shell", {"inner": 1.5}, r"key 'outer' = 1.0, expected a radius greater than inner = 1.5"),
    ("spherical_shell", {"inner": 0}, r"key 'inner' = 0, expected a number in \(0, 1e\+06\]"),
    ("spherical_shell", {"sweep": 400}, r"key 'sweep'"),
    ("spherical_shell", {"polar": [0, 90]}, r"key 'polar' .*0 < from < to < 180"),
    ("spherical_shell_tets", {"polar": [100, 90]}, r"key 'polar'"),
    ("spherical_shell", {"dims": [3, 3, 3]}, r"key 'dims' .*under 180 degrees"),
])
def test_make_errors(name, keys, match):
    with pytest.raises(DzsimError, match=r"^scene\.toml \[grid\]: " + match):
        make(name, keys, "scene.toml [grid]")


def test_direct_calls_validate_too():
    with pytest.raises(DzsimError, match=r"warped_box\(\): key 'warp'"):
        warped_box(warp=1.0)


def soup_areas(s):
    x, y = s["x"], s["y"]
    return 0.5 * np.abs((x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0]))


def test_triangle_soup():
    s = triangle_soup(20000, 50.0, 256, 128, seed=7)
    assert s.shape == (20000,) and s["x"].shape == (20000, 3) and s["id"].dtype == np.uint32
    np.testing.assert_array_equal(s["id"], np.arange(1, 20001))
    assert np.abs(soup_areas(s) - 50.0).max() < 1e-9
    assert (s["x"] >= 0).all() and (s["x"] <= 256).all() and (s["y"] >= 0).all() and (s["y"] <= 128).all()
    z = s["z"]
    assert (z == z[:, :1]).all() and (z > 0.01).all() and (z < 0.99).all()
    np.testing.assert_array_equal(triangle_soup(20000, 50.0, 256, 128, seed=7), s)
    assert not np.array_equal(triangle_soup(20000, 50.0, 256, 128, seed=8)["x"], s["x"])


def test_triangle_soup_big_triangles_and_errors():
    s = triangle_soup(100, 2000.0, 100, 100)
    assert np.abs(soup_areas(s) - 2000.0).max() < 1e-9
    assert (s["x"] >= 0).all() and (s["x"] <= 100).all()
    with pytest.raises(DzsimError, match=r"key 'pixels' = 10000.0, expected at most 3247.6"):
        triangle_soup(10, 10000.0, 100, 100)
    with pytest.raises(DzsimError, match="key 'count' = 0"):
        triangle_soup(0)
    with pytest.raises(DzsimError, match=r"^scene.toml \[grid\]: key 'pixels'"):
        make_triangle_soup({"count": 5, "pixels": -1}, "scene.toml [grid]", 64, 64)
    assert len(make_triangle_soup({"count": 5}, "scene.toml [grid]", 64, 64)) == 5
