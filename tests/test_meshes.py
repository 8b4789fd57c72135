"""Meshes people have (docs/meshes.md): legacy VTK 5.1 and XML files, decoded
array names, cell data, ignored non-volume cells, overlap and non-conforming-seam checks, and the peel
and the ray caster agreeing on them."""
from __future__ import annotations

import sys

import meshio
import numpy as np
import pytest

from conftest import psnr, require_data
from host.errors import DzsimError
from host.faces.table import face_table
from host.geometry.grid import StructuredBlock, StructuredGrid, UnstructuredGrid
from host.faces.meshcheck import mesh_warnings
from host.render.run import run_scene
from host.scene.scene import load_scene
from host.geometry.synthetic import box_nodes, tetrahedralize, warped_box, warped_box_tets
from host.geometry.vtkmesh import load_vtk

HEX = np.array([0, 1, 3, 2, 4, 5, 7, 6])          # box_nodes corner order (i fastest) -> VTK hexahedron order


def hex_block(dims, origin=(0.0, 0.0, 0.0), spacing=(1.0, 1.0, 1.0)):
    """(points, hexahedra) of an axis-aligned block of node dims (ni, nj, nk)."""
    ni, nj, nk = dims
    pts = box_nodes(dims, spacing) + np.asarray(origin, float)
    i, j, k = np.meshgrid(np.arange(ni - 1), np.arange(nj - 1), np.arange(nk - 1), indexing="ij")
    base = (i + ni * (j + nj * k)).ravel()
    corners = np.stack([base + di + ni * (dj + nj * dk) for dk in (0, 1) for dj in (0, 1) for di in (0, 1)], axis=1)
    return pts, corners[:, HEX]


def write_legacy_51(path, points, cell_blocks, point_data=None, cell_data=None, binary=False):
    """A legacy VTK 5.1 file as VTK 9 writes it: OFFSETS / CONNECTIVITY vtktypeint64, names %-encoded."""
    types = {"vertex": 1, "line": 3, "triangle": 5, "tetra": 10, "hexahedron": 12}
    conn = np.concatenate([np.asarray(c, np.int64).ravel() for _, c in cell_blocks])
    sizes = np.concatenate([np.full(len(c), np.asarray(c).shape[1], np.int64) for _, c in cell_blocks])
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    ctypes = np.concatenate([np.full(len(c), types[k], np.int32) for k, c in cell_blocks])
    out = bytearray(f"# vtk DataFile Version 5.1\ntest\n{'BINARY' if binary else 'ASCII'}\n"
                    "DATASET UNSTRUCTURED_GRID\n".encode())

    def block(header, values, dtype):
        out.extend(header.encode() + b"\n")
        values = np.asarray(values).astype(dtype)
        if binary:
            out.extend(values.astype(np.dtype(dtype).newbyteorder(">")).tobytes() + b"\n")
        else:
            out.extend((" ".join(map(str, values.ravel().tolist())) + "\n").encode())
    block(f"POINTS {len(points)} double", points, np.float64)
    out.extend(f"CELLS {len(offsets)} {len(conn)}\n".encode())
    block("OFFSETS vtktypeint64", offsets, np.int64)
    block("CONNECTIVITY vtktypeint64", conn, np.int64)
    block(f"CELL_TYPES {len(ctypes)}", ctypes, np.int32)
    for section, n, data in (("CELL_DATA", len(ctypes), cell_data), ("POINT_DATA", len(points), point_data)):
        if data:
            out.extend(f"{section} {n}\n".encode())
            for name, values in data.items():
                block(f"SCALARS {name.replace(' ', '%20')} int 1\nLOOKUP_TABLE default", values, np.int32)
    path.write_bytes(bytes(out))
    return path


def scene(tmp_path, mesh, scalar, projection="orthographic", size=32, extra="", points=None, rng=None):
    points = points or "[[0.0, 0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.5, 0.0, 6.0]]"
    text = (f'[grid]\nfile = "{mesh}"\nscalar = "{scalar}"\n[camera]\nprojection = "{projection}"\n'
            f"width = {size}\nheight = {size}\nazimuth = 35.0\nelevation = 25.0\n[transfer]\npoints = {points}\n"
            + (f"range = {rng}\n" if rng else "") + '[render]\nz_bits = "float"\n' + extra)
    path = tmp_path / f"{mesh.stem}.toml"
    path.write_text(text)
    return load_scene(path)


def both(sc):
    """(peel image, ray-cast image, peel stats)."""
    a, stats = run_scene(sc, progress=False)
    b, _ = run_scene(sc, method="raycast", progress=False)
    return a, b, stats


def footprint_mismatch(a, b):
    return int(np.count_nonzero((a[..., 3] > 0) != (b[..., 3] > 0)))


def block_vtk(monkeypatch):
    """Make `import vtkmodules...` fail, as without the dzsim[vtk] extra."""
    for name in [m for m in sys.modules if m == "vtkmodules" or m.startswith("vtkmodules.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "vtkmodules", None)


@pytest.fixture
def no_vtk(monkeypatch):
    block_vtk(monkeypatch)


def _box_mesh():
    pts, hexes = hex_block((3, 3, 3))
    lines = np.array([[0, 26]])
    return pts, hexes, lines


# ---------------------------------------------------------------- readers

@pytest.mark.parametrize("binary", [False, True])
def test_legacy_51_without_vtk(tmp_path, no_vtk, binary):
    pts, hexes, _ = _box_mesh()
    path = write_legacy_51(tmp_path / "m.vtk", pts, [("hexahedron", hexes)],
                           {"Spatial Point Data": np.arange(len(pts))}, {"cell id": np.arange(len(hexes))},
                           binary=binary)
    g = load_vtk(path)
    assert g.cells[0][0] == "hexahedron" and g.cells[0][1].shape == (8, 8)
    np.testing.assert_array_equal(g.point_data["Spatial Point Data"], np.arange(27))
    np.testing.assert_array_equal(g.cell_data["cell id"], np.arange(8))


def test_xml_written_by_meshio(tmp_path):
    pts, hexes, _ = _box_mesh()
    for compression in (None, "zlib", "lzma"):
        path = tmp_path / f"m_{compression}.vtu"
        meshio.write(path, meshio.Mesh(pts, [("hexahedron", hexes)], point_data={"Spatial Point Data": pts[:, 0]},
                                       cell_data={"cell value": [np.arange(8.0)]}), compression=compression)
        g = load_vtk(path)
        np.testing.assert_array_equal(g.point_data["Spatial Point Data"], pts[:, 0])
        np.testing.assert_array_equal(g.cell_data["cell value"], np.arange(8.0))


def _vtk_grid(pts, hexes):
    vtk = pytest.importorskip("vtkmodules.all", reason="VTK's readers are the optional extra dzsim[vtk]")
    from vtkmodules.util.numpy_support import numpy_to_vtk
    ug = vtk.vtkUnstructuredGrid()
    p = vtk.vtkPoints()
    p.SetData(numpy_to_vtk(pts))
    ug.SetPoints(p)
    for h in hexes:
        ug.InsertNextCell(12, 8, [int(x) for x in h])
    ug.InsertNextCell(3, 2, [0, 26])                  # a line cell: ignored with a warning
    a = numpy_to_vtk(pts[:, 2].copy())
    a.SetName("Spatial Point Data")
    ug.GetPointData().AddArray(a)
    return vtk, ug


def vtk_write(writer, path, data, *settings):
    """Write `data` with a VTK writer after calling its no-argument `settings` methods."""
    writer.SetFileName(str(path))
    writer.SetInputData(data)
    for name in settings:
        getattr(writer, name)()
    writer.Write()


def test_files_vtk_writes(tmp_path):
    """Legacy 5.1 binary, XML with LZ4 compression (meshio cannot), .pvtu, and structured .vts and .vti."""
    pts, hexes, _ = _box_mesh()
    vtk, ug = _vtk_grid(pts, hexes)
    vtk_write(vtk.vtkUnstructuredGridWriter(), tmp_path / "a.vtk", ug, "SetFileTypeToBinary")
    vtk_write(vtk.vtkXMLUnstructuredGridWriter(), tmp_path / "b.vtu", ug, "SetCompressorTypeToLZ4")
    vtk_write(vtk.vtkXMLPUnstructuredGridWriter(), tmp_path / "c.pvtu", ug)
    from vtkmodules.util.numpy_support import numpy_to_vtk
    sg = vtk.vtkStructuredGrid()
    sg.SetDimensions(3, 3, 3)
    p = vtk.vtkPoints()
    p.SetData(numpy_to_vtk(pts))
    sg.SetPoints(p)
    sg.GetPointData().AddArray(ug.GetPointData().GetArray(0))
    vtk_write(vtk.vtkXMLStructuredGridWriter(), tmp_path / "d.vts", sg)
    im = vtk.vtkImageData()
    im.SetDimensions(3, 3, 3)
    im.GetPointData().AddArray(ug.GetPointData().GetArray(0))
    vtk_write(vtk.vtkXMLImageDataWriter(), tmp_path / "e.vti", im)
    for name in ("a.vtk", "b.vtu", "c.pvtu", "d.vts", "e.vti"):
        g = load_vtk(tmp_path / name)
        assert [k for k, _ in g.cells] == ["hexahedron"] and len(g.cells[0][1]) == 8, name
        np.testing.assert_allclose(np.sort(g.point_data["Spatial Point Data"]), np.sort(pts[:, 2]))
        assert (g.warnings != ()) == (name[0] in "abc"), name
        t = face_table([g])
        assert t.n_faces == 36 and mesh_warnings(g, t, name) == list(g.warnings), name
        img, b, _ = both(scene(tmp_path, tmp_path / name, "Spatial Point Data"))
        assert img[..., 3].max() > 0.1 and psnr(img, b) > 60, name


def test_lz4_without_vtk_names_the_extra(tmp_path, monkeypatch):
    pts, hexes, _ = _box_mesh()
    vtk, ug = _vtk_grid(pts, hexes)
    vtk_write(vtk.vtkXMLUnstructuredGridWriter(), tmp_path / "b.vtu", ug, "SetCompressorTypeToLZ4")
    block_vtk(monkeypatch)
    with pytest.raises(DzsimError, match=r"b\.vtu: meshio cannot read it .*pip install 'dzsim\[vtk\]'"):
        load_vtk(tmp_path / "b.vtu")


def test_vts_without_vtk_names_the_extra(tmp_path, no_vtk):
    (tmp_path / "g.vts").write_text("<VTKFile/>")
    with pytest.raises(DzsimError, match=r"g\.vts: meshio does not read \.vts files; .*dzsim\[vtk\]"):
        load_vtk(tmp_path / "g.vts")


# ---------------------------------------------------------------- cell data, names, ignored cells

def test_cell_data_is_constant_per_cell(tmp_path):
    """One hexahedron per value: the segment value is the cell's, so each half of the image is one colour."""
    pts, hexes = hex_block((3, 2, 2))
    path = tmp_path / "c.vtu"
    meshio.write(path, meshio.Mesh(pts, [("hexahedron", hexes)], point_data={"p": pts[:, 0] * 0.0},
                                   cell_data={"cell value": [np.array([0.0, 1.0])]}))
    text = (f'[grid]\nfile = "{path}"\nscalar = "cell value"\n[camera]\nazimuth = 90.0\nelevation = 0.0\n'
            "width = 16\nheight = 16\n[transfer]\npoints = [[0.0, 1.0, 0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 1.0, 2.0]]\n"
            '[render]\nz_bits = "float"\n')
    (tmp_path / "c.toml").write_text(text)
    sc = load_scene(tmp_path / "c.toml")
    a, b, stats = both(sc)
    # Rays along -y through a unit-thick slab: alpha = 1 - exp(-2 * 1 / D), D = the box diagonal sqrt(6).
    alpha = 1 - np.exp(-2 / np.sqrt(6))
    covered = a[..., 3] > 0
    red, blue = covered & (a[..., 0] > 0), covered & (a[..., 2] > 0)
    assert red.sum() > 10 and blue.sum() > 10 and not np.any(red & blue)
    np.testing.assert_allclose(a[red][:, [0, 3]], alpha, rtol=1e-9)
    np.testing.assert_allclose(a[blue][:, [2, 3]], alpha, rtol=1e-9)
    assert stats["scene"]["transfer"]["range"] == [0.0, 1.0]
    assert psnr(a, b) > 100


def test_missing_scalar_lists_point_and_cell_arrays(tmp_path):
    pts, hexes = hex_block((2, 2, 2))
    path = tmp_path / "m.vtu"
    meshio.write(path, meshio.Mesh(pts, [("hexahedron", hexes)], point_data={"Spatial Point Data": pts[:, 0]},
                                   cell_data={"material": [np.array([3.0])]}))
    with pytest.raises(DzsimError, match=r"scalar = 'nope' is not an array of .*m\.vtu; it has point arrays: "
                                         r"'Spatial Point Data'; cell arrays: 'material'"):
        run_scene(scene(tmp_path, path, "nope"), progress=False)


def test_non_volume_cells_are_ignored_with_a_warning(tmp_path, capsys):
    """A line cell out at z = -3 and its value 100 stretch neither the camera box nor the scalar range."""
    pts, hexes = hex_block((3, 3, 3))
    far = np.vstack([pts, [[0.5, 0.5, -3.0]]])
    values = np.concatenate([pts[:, 2], [100.0]])
    lines = np.array([[0, len(pts)]])
    with_line = write_legacy_51(tmp_path / "l.vtk", far,
                                [("hexahedron", hexes), ("line", lines), ("vertex", [[len(pts)]])], {"v": values})
    clean = write_legacy_51(tmp_path / "c.vtk", pts, [("hexahedron", hexes)], {"v": pts[:, 2]})
    a, sa = run_scene(scene(tmp_path, with_line, "v"), progress=False)
    err = capsys.readouterr().err
    assert "ignored 1 line, 1 vertex cell(s)" in err and err.count("\n") == 1
    b, sb = run_scene(scene(tmp_path, clean, "v"), progress=False)
    assert sa["mesh_warnings"] and not sb["mesh_warnings"]
    assert sa["scene"]["transfer"]["range"] == sb["scene"]["transfer"]["range"] == [0.0, 2.0]
    assert (sa["scene"]["hither"], sa["scene"]["yon"]) == (sb["scene"]["hither"], sb["scene"]["yon"])
    np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------- mesh checks

def _grid(pts, blocks):
    return UnstructuredGrid(np.asarray(pts, float), tuple((k, np.asarray(c, np.int64)) for k, c in blocks))


def test_clean_meshes_do_not_warn():
    corners = np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], float) * 0.01
    pts = (np.random.default_rng(0).random((300, 1, 3)) + corners).reshape(-1, 3)
    soup = UnstructuredGrid(pts, (("tetra", np.arange(len(pts)).reshape(-1, 4)),))    # 300 separate tets
    for g in (warped_box_tets((6, 5, 4)), warped_box((6, 5, 4)), tetrahedralize(warped_box((4, 4, 4))), soup):
        assert mesh_warnings(g, face_table([g]), "g") == []


def test_structured_cell_volumes_read_from_the_nodes_equal_the_corner_copy():
    """meshcheck's structured-block kernel gives `_cell_flux`'s sums over the (M, 8, 3) corners bit for bit."""
    from host.geometry.loaders import cell_corner_blocks
    from host.faces.meshcheck import _cell_flux, cell_volumes_by_faces
    from host.faces.table import local_faces
    for g in (warped_box((6, 5, 4)), warped_box((3, 7, 5), warp=0.25)):
        faces = face_table([g])
        volumes, _ = cell_volumes_by_faces(g, faces)
        centre = 0.5 * (faces.nodes.min(axis=0) + faces.nodes.max(axis=0))
        (ctype, corners), = cell_corner_blocks(g)
        want = np.empty(len(corners))
        conn = np.arange(corners.shape[0] * corners.shape[1]).reshape(corners.shape[:2])
        _cell_flux(np.ascontiguousarray(corners.reshape(-1, 3)), conn, centre, local_faces(ctype), want)
        assert np.array_equal(volumes, want) and np.all(volumes > 0)


def test_overlapping_blocks_warn(tmp_path, capsys):
    """Two unit-cube blocks of hexahedra and tetrahedra overlapping by 0.0005 in x: volumes 2.0005 in a box of 2."""
    pa, ha = hex_block((3, 3, 3), spacing=(1.0005 / 2, 0.5, 0.5))
    pb, hb = hex_block((3, 3, 3), origin=(1.0, 0.0, 0.0), spacing=(0.5, 0.5, 0.5))
    tb = tetrahedralize(warped_box((3, 3, 3), warp=0.0))
    tets = tb.cells[0][1] + len(pa)
    g = _grid(np.vstack([pa, tb.points + [1.0, 0.0, 0.0]]), [("hexahedron", ha), ("tetra", tets)])
    warnings = mesh_warnings(g, face_table([g]), "two.vtu")
    assert len(warnings) == 1 and "2 separate pieces, 2 pair(s) overlap" in warnings[0]
    path = tmp_path / "two.vtu"
    meshio.write(path, meshio.Mesh(g.points, list(g.cells)))
    _, stats = run_scene(scene(tmp_path, path, "x"), progress=False)
    assert len(stats["mesh_warnings"]) == 1 and "cells overlap" in stats["mesh_warnings"][0]
    assert capsys.readouterr().err.startswith("dzsim: warning: two.toml [grid]: cells overlap")
    # Apart by 0.0005 instead: no warning.
    g = _grid(np.vstack([pa * [1.0 / 1.0005, 1, 1], tb.points + [1.0005, 0.0, 0.0]]),
              [("hexahedron", ha), ("tetra", tets)])
    assert mesh_warnings(g, face_table([g]), "apart.vtu") == []
    del pb, hb


def test_folded_cell_warns():
    """A node moved through its neighbours folds the tetrahedra around it: volumes exceed the enclosed volume."""
    g = tetrahedralize(warped_box((4, 4, 4), warp=0.0))            # the unit cube, node spacing 1/3
    pts = g.points.copy()
    node = int(np.argmin(np.linalg.norm(pts - 1 / 3, axis=1)))     # node (1, 1, 1)
    pts[node] += [0.5, 0.05, 0.02]
    folded = UnstructuredGrid(pts, g.cells)
    (w,) = mesh_warnings(folded, face_table([folded]), "folded.vtu")
    assert "cells overlap (folded or inverted cells): their volumes sum to" in w and "the boundary encloses 1 " in w


def _seam_mesh(nonconforming: bool):
    """A 2 x 1 x 1 box of tets in two halves meeting at x = 1, nodes duplicated there; with
    `nonconforming` the right half's tets split the seam's squares by the other diagonal."""
    left = tetrahedralize(StructuredGrid((StructuredBlock((4, 4, 4), box_nodes((4, 4, 4), (1 / 3, 1 / 3, 1 / 3))),)))
    right_pts = left.points + [1.0, 0.0, 0.0]
    right_tets = left.cells[0][1]
    if nonconforming:
        right_pts = right_pts * [1, -1, 1] + [0, 1, 0]      # mirrored in y: the other diagonals (exact: 1 - k/3)
        right_pts[:, 1] = np.round(right_pts[:, 1] * 3) / 3
    pts = np.vstack([left.points, right_pts])
    g = _grid(pts, [("tetra", left.cells[0][1]), ("tetra", right_tets + len(left.points))])
    s = np.sin(3 * pts[:, 0]) + pts[:, 1] * pts[:, 2]
    return UnstructuredGrid(g.points, g.cells, {"s": s})


def test_nonconforming_seam_is_joined(tmp_path):
    g = _seam_mesh(True)
    t = face_table([g])
    assert t.nonconforming_faces == 2 * 2 * 9 and t.seam_faces == 0
    (w,) = mesh_warnings(g, t, "seam.vtu")
    assert "non-conforming seam: 36 boundary faces" in w
    conforming = face_table([_seam_mesh(False)])
    assert conforming.seam_faces == 36 and conforming.nonconforming_faces == 0
    for nc in (True, False):
        path = tmp_path / f"seam_{nc}.vtu"
        g = _seam_mesh(nc)
        meshio.write(path, meshio.Mesh(g.points, list(g.cells), point_data=g.point_data))
        for projection in ("orthographic", "perspective"):
            a, b, stats = both(scene(tmp_path, path, "s", projection, size=48))
            # Across the seam the two sides interpolate s with different diagonals: within tolerance there.
            assert footprint_mismatch(a, b) == 0 and psnr(a, b) > (60 if nc else 90), (nc, projection, psnr(a, b))
            assert stats["nonconforming_seam_faces"] == (36 if nc else 0)


def test_post_vtk_peel_and_raycast_agree(tmp_path):
    """The issue's seam: coplanar boundary faces split by different diagonals (50.6 dB before joining)."""
    path = require_data("oxygen_post/post.vtk")
    for projection in ("orthographic", "perspective"):
        a, b, stats = both(scene(tmp_path, path, "Pressure", projection, size=96))
        assert stats["nonconforming_seam_faces"] == 280
        assert psnr(a, b) >= 60 and footprint_mismatch(a, b) == 0


@pytest.mark.parametrize("projection,azimuth,elevation", [
    ("perspective", 45.0, 0.0),                 # the centre ray runs along a chain of tet edges
    ("perspective", 30.0, 20.0),
    ("orthographic", 45.0, 35.26438968),        # every ray parallel to the hexes' split diagonals
])
def test_large_tet_mesh_has_no_lost_pixel(tmp_path, projection, azimuth, elevation):
    """The ray caster never leaves a pixel empty where the peel is not (the issue's one black pixel).

    A lattice of 24,576 tets seen with an odd image size puts the centre pixel's ray exactly through the
    centre node, along edges: the walk used to circle the cells around an edge until it gave up.
    """
    text = ('[grid]\nsynthetic = "warped_box_tets"\ndims = [17, 17, 17]\nwarp = 0.0\nscalar = "x"\n'
            f'[camera]\nprojection = "{projection}"\nazimuth = {azimuth}\nelevation = {elevation}\n'
            "width = 65\nheight = 65\n[transfer]\npoints = [[0.0, 0.0, 0.0, 0.3, 1.0], [0.5, 0.2, 0.6, 1.0, 3.0], "
            "[1.0, 1.0, 0.8, 0.3, 12.0]]\n")
    (tmp_path / "lattice.toml").write_text(text)
    sc = load_scene(tmp_path / "lattice.toml")
    a, _ = run_scene(sc, progress=False)
    b, stats = run_scene(sc, method="raycast", progress=False)
    assert np.count_nonzero((a[..., 3] > 1e-6) != (b[..., 3] > 1e-6)) == 0
    assert np.abs(a - b).max() < 1e-2 and psnr(a, b) > 80
    assert stats["raycast"]["gave_up"] == 0 and stats["raycast"]["degenerate"] == 0


def test_wedges_and_pyramid_quad_against_triangles(tmp_path):
    """A pyramid on two wedges: its quadrilateral base against their two top triangles is joined, so the
    two methods agree; wedges and pyramids render."""
    pts = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1),
                    (0.5, 0.5, 1.7)], float)
    path = tmp_path / "wp.vtu"
    meshio.write(path, meshio.Mesh(pts, [("wedge", [[0, 1, 2, 4, 5, 6], [0, 2, 3, 4, 6, 7]]),
                                         ("pyramid", [[4, 5, 6, 7, 8]])], point_data={"z": pts[:, 2]}))
    for projection in ("orthographic", "perspective"):
        a, b, stats = both(scene(tmp_path, path, "z", projection, size=32))
        assert stats["nonconforming_seam_faces"] == 3 and "a quadrilateral against two" in stats["mesh_warnings"][0]
        assert a[..., 3].max() > 0.5 and footprint_mismatch(a, b) == 0 and psnr(a, b) > 100
