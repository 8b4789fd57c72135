import numpy as np
import pytest

from conftest import require_data
from host.errors import DzsimError
from host.geometry.vtkmesh import load_vtk

POINTS = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)]


def write_vtk(path, points, cells, types, extra=""):
    """A legacy ASCII unstructured-grid file."""
    lines = ["# vtk DataFile Version 2.0", "test", "ASCII", "DATASET UNSTRUCTURED_GRID",
             f"POINTS {len(points)} double", *(" ".join(map(str, p)) for p in points),
             f"CELLS {len(cells)} {sum(len(c) + 1 for c in cells)}",
             *(" ".join(map(str, (len(c), *c))) for c in cells),
             f"CELL_TYPES {len(cells)}", *map(str, types)]
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def test_tetra_mesh_vtk():
    g = load_vtk(require_data("tets/tetraMesh.vtk"))
    assert g.points.shape == (55, 3) and g.points.dtype == np.float64
    ((kind, tets),) = g.cells
    assert kind == "tetra" and tets.shape == (160, 4) and tets.dtype == np.int64
    assert list(g.point_data) == ["scalars"] and g.point_data["scalars"].shape == (55,)


def test_tetrahedron_vtu():
    g = load_vtk(require_data("tets/Tetrahedron.vtu"))
    assert g.points.shape == (35, 3)
    assert g.cells[0][0] == "tetra" and g.cells[0][1].shape == (96, 4)
    assert set(g.point_data) == {"DistanceToCenter", "Polynomial"}
    assert all(v.dtype == np.float64 and v.shape == (35,) for v in g.point_data.values())


def test_post_vtk_binary():
    g = load_vtk(require_data("oxygen_post/post.vtk"))
    assert g.points.shape == (2288, 3)
    assert g.cells[0][0] == "tetra" and g.cells[0][1].shape == (8750, 4)
    assert round(g.point_data["Pressure"].min(), 3) == 0.355 and round(g.point_data["Pressure"].max(), 3) == 1.641


def test_mixed_cells_drop_lower_dimensions_and_vectors_become_magnitudes(tmp_path):
    extra = ("POINT_DATA 5\nSCALARS s int 1\nLOOKUP_TABLE default\n0 1 2 3 4\n"
             "VECTORS v float\n3 4 0 0 0 0 1 0 0 0 1 0 0 0 1\n")
    g = load_vtk(write_vtk(tmp_path / "m.vtk", POINTS, [(0, 1, 2), (0, 1, 2, 3), (1, 2, 3, 4), (4,)],
                           [5, 10, 10, 1], extra))
    assert [k for k, _ in g.cells] == ["tetra"]
    np.testing.assert_array_equal(g.cells[0][1], [[0, 1, 2, 3], [1, 2, 3, 4]])
    np.testing.assert_array_equal(g.point_data["s"], [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(g.point_data["v"], [5, 0, 1, 1, 1])


def test_cells_stay_in_file_order(tmp_path):
    pts = [(i % 2, i // 2 % 2, i // 4) for i in range(8)] + [(0.5, 0.5, 2)]
    g = load_vtk(write_vtk(tmp_path / "o.vtk", pts, [(0, 1, 2, 4), tuple(range(8)), (4, 5, 6, 8)],
                           [10, 12, 10]))
    assert [k for k, _ in g.cells] == ["tetra", "hexahedron", "tetra"]


@pytest.mark.parametrize("name,points,cells,types,match", [
    ("tris.vtk", POINTS, [(0, 1, 2)], [5], "no 3-D cells"),
    ("range.vtk", POINTS, [(0, 1, 2, 7)], [10], "refers to point 7, expected indices 0 to 4"),
    ("nan.vtk", [(0, 0, 0), (1, 0, 0), (0, "nan", 0), (0, 0, 1)], [(0, 1, 2, 3)], [10], "point 2"),
    ("quadratic.vtk", POINTS * 2, [tuple(range(10))], [24], "'tetra10'"),
])
def test_bad_meshes(tmp_path, name, points, cells, types, match):
    path = write_vtk(tmp_path / name, points, cells, types)
    with pytest.raises(DzsimError, match=name.replace(".", r"\.") + ".*" + match):
        load_vtk(path)


@pytest.mark.parametrize("name", ["garbage.vtk", "garbage.vtu"])
def test_garbage(tmp_path, name, capfd):
    path = tmp_path / name
    path.write_text("this is not a mesh\n")
    with pytest.raises(DzsimError, match=name) as e:
        load_vtk(path)
    assert "\n" not in str(e.value)
    assert capfd.readouterr().err == ""


def test_missing_and_wrong_extension(tmp_path):
    with pytest.raises(DzsimError, match="absent.vtu: no such file"):
        load_vtk(tmp_path / "absent.vtu")
    with pytest.raises(DzsimError, match=r"mesh.obj: unknown mesh extension"):
        load_vtk(tmp_path / "mesh.obj")
