"""Face ids (SPEC §2): formula, first-appearance numbering, RGB round trip, overflow, seams."""
import numpy as np
import pytest
from conftest import require_data

from host.errors import DzsimError
from host.faces.table import check_id_capacity, decode_rgb, encode_rgb, face_table, structured_id
from host.geometry.grid import StructuredBlock, StructuredGrid, UnstructuredGrid
from host.geometry.plot3d import load_plot3d
from host.geometry.vtkmesh import load_vtk
from host.geometry import synthetic


def _box(dims=(3, 4, 5)):
    ni, nj, nk = dims
    k, j, i = np.meshgrid(np.arange(nk), np.arange(nj), np.arange(ni), indexing="ij")
    xyz = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1).astype(float)
    return StructuredGrid((StructuredBlock(dims, xyz),))


def test_structured_formula_and_neighbours():
    t = face_table([_box()])
    ni, nj, nk = 3, 4, 5
    n_faces = ni * (nj - 1) * (nk - 1) + (ni - 1) * nj * (nk - 1) + (ni - 1) * (nj - 1) * nk
    assert t.n_faces == n_faces
    fid = structured_id(0, 1, 2, 3, (ni, nj, nk))
    assert fid == 1 + 0 + 3 * (1 + 3 * (2 + 4 * 3))
    # o = 0 face at i = 1: cells (0, 2, 3) and (1, 2, 3); the normal points to +x (toward cells[:, 1]).
    assert tuple(t.cells[fid]) == (0 + 2 * (2 + 3 * 3), 1 + 2 * (2 + 3 * 3))
    assert t.normal[fid][0] > 0 and abs(t.normal[fid][1]) < 1e-12
    # boundary face i = 0 has only the + cell; quad corners a, b, c, d in index order (j then k)
    fid0 = structured_id(0, 0, 0, 0, (ni, nj, nk))
    assert t.cells[fid0][0] == -1 and t.cells[fid0][1] == 0
    a, b, c, d = 0, ni, ni + ni * nj, ni * nj
    assert t.tri_nodes[fid0].tolist() == [[a, b, c], [a, c, d]]
    # an o = 0 id with j = nj - 1 does not name a face
    assert not t.valid[structured_id(0, 0, nj - 1, 0, (ni, nj, nk))]


def test_multiblock_offsets():
    g = _box((2, 2, 2))
    two = StructuredGrid(g.blocks + (StructuredBlock((2, 2, 2), g.blocks[0].xyz + [5.0, 0, 0]),))
    t = face_table([two])
    assert t.n_faces == 12
    assert t.valid[1 + 3 * 8] and t.valid[24 + structured_id(2, 0, 0, 1, (2, 2, 2))]
    assert t.max_id == 24 + structured_id(2, 0, 0, 1, (2, 2, 2))


def test_unstructured_first_appearance_and_indirection():
    # two tets sharing the face (1, 2, 3)
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    cells = (("tetra", np.array([[0, 1, 2, 3], [1, 2, 3, 4]])),)
    t = face_table([UnstructuredGrid(pts, cells)])
    assert t.n_faces == 7
    # VTK tetra faces: (0,1,3), (1,2,3), (2,0,3), (0,2,1): the shared face is first cell's 2nd: id 2
    assert sorted(t.tri_nodes[2, 0].tolist()) == [1, 2, 3]
    assert sorted(t.cells[2].tolist()) == [0, 1]
    assert all((t.cells[i] == [0, -1]).all() for i in (1, 3, 4))
    assert all((t.cells[i] == [1, -1]).all() for i in (5, 6, 7))
    # normals of boundary faces point away from their one cell
    centroid0 = pts[[0, 1, 2, 3]].mean(axis=0)
    for i in (1, 3, 4):
        assert np.dot(t.normal[i], pts[t.tri_nodes[i, 0]].mean(axis=0) - centroid0) > 0


def test_rgb_round_trip_and_overflow():
    ids = np.array([0, 1, 255, 256, 65535, 65536, (1 << 24) - 1], np.uint32)
    rgb = encode_rgb(ids)
    assert rgb.dtype == np.uint8 and rgb[-1].tolist() == [255, 255, 255] and rgb[4].tolist() == [0, 255, 255]
    assert (decode_rgb(rgb) == ids).all()
    wide = np.array([1 << 24, (1 << 32) - 1], np.uint32)
    assert (decode_rgb(encode_rgb(wide, 4)) == wide).all()
    check_id_capacity((1 << 24) - 1, 24, "x")
    with pytest.raises(DzsimError, match="24-bit id buffer"):
        check_id_capacity(1 << 24, 24, "scene.toml")


@pytest.mark.parametrize("name", ["bluntfin", "combustor", "oxygen_post", "post_tets", "tetramesh", "tetrahedron"])
def test_every_face_id_of_the_data_round_trips(name):
    files = {"bluntfin": "bluntfin/bluntfinxyz.bin", "combustor": "combustor/combxyz.bin",
             "oxygen_post": "oxygen_post/postxyz.bin", "post_tets": "oxygen_post/post.vtk",
             "tetramesh": "tets/tetraMesh.vtk", "tetrahedron": "tets/Tetrahedron.vtu"}
    path = require_data(files[name])
    grid = load_vtk(path) if path.suffix in (".vtk", ".vtu") else load_plot3d(path)
    t = face_table([grid])
    ids = np.flatnonzero(t.valid).astype(np.uint32)
    assert len(ids) == t.n_faces > 0
    assert (decode_rgb(encode_rgb(ids)) == ids).all()
    assert len(np.unique(encode_rgb(ids).reshape(-1, 3), axis=0)) == len(ids)


def test_oxygen_post_seam_is_one_interior_face():
    grid = load_plot3d(require_data("oxygen_post/postxyz.bin"))
    t = face_table([grid])
    ni, nj, nk = grid.blocks[0].dims
    # every constant-j face on j = 0 and j = 75 is joined to its twin: 2 * 37 * 37 faces
    assert t.seam_faces == 2 * (ni - 1) * (nk - 1)
    f0 = structured_id(1, 3, 0, 4, (ni, nj, nk))
    f75 = structured_id(1, 3, nj - 1, 4, (ni, nj, nk))
    assert sorted(t.cells[f0].tolist()) == sorted([3 + (ni - 1) * (0 + (nj - 1) * 4),
                                                   3 + (ni - 1) * ((nj - 2) + (nj - 1) * 4)])
    assert sorted(t.cells[f0].tolist()) == sorted(t.cells[f75].tolist())


def test_spherical_shell_seam_and_hole():
    t = face_table([synthetic.spherical_shell(dims=(5, 9, 5))])
    assert t.seam_faces == 2 * 4 * 4
    boundary = ((t.cells[:, 0] < 0) ^ (t.cells[:, 1] < 0)) & t.valid
    assert boundary.sum() == 2 * 2 * 8 * 4     # inner and outer spheres, two polar caps


def test_equal_rows_groups_rows_bit_for_bit_even_when_hashes_collide():
    """host.faces.table.equal_rows (face tables, seam joining): groups are the rows equal bit for bit (0.0 and -0.0
    differ, as the corner bytes do), in order of their first row, each group's rows increasing, whatever the hash;
    a forced all-equal hash makes every probe collide."""
    from host.faces.table import _group_rows, equal_rows
    rng = np.random.default_rng(3)
    keys = rng.integers(0, 4, (300, 3)).astype(np.float64)
    keys[7] = [0.0, -0.0, 1.0]
    keys[8] = [0.0, 0.0, 1.0]
    want = {}
    for r, row in enumerate(keys.view(np.uint64)):
        want.setdefault(row.tobytes(), []).append(r)
    bits = np.ascontiguousarray(keys).view(np.uint64)
    for order, first in (equal_rows(keys), _group_rows(bits, np.zeros(300, np.uint64)),
                         equal_rows(keys.view(np.int64))):
        got = [order[first[g]:first[g + 1]].tolist() for g in range(len(first) - 1)]
        assert got == list(want.values())
    order, first = equal_rows(np.zeros((0, 4)))
    assert len(order) == 0 and first.tolist() == [0]

def _hex_family(n=4, seed=0):
    """Meshes of every cell type on one perturbed n^3 lattice: hexahedra, wedges (2 per hex), pyramids (6 per hex
    about its centre node), tetrahedra (synthetic.tetrahedralize), and hexahedra, wedges
    and pyramids mixed, as UnstructuredGrids."""
    g = np.linspace(0.0, 1.0, n + 1)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    pts = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    pts += np.random.default_rng(seed).uniform(-0.2, 0.2, pts.shape) / n
    k, j, i = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    b = (i + (n + 1) * (j + (n + 1) * k)).ravel()
    quad = [b, b + 1, b + 2 + n, b + 1 + n]
    hexes = np.stack(quad + [q + (n + 1) ** 2 for q in quad], axis=1)
    wedges = np.concatenate([hexes[:, [0, 1, 2, 4, 5, 6]], hexes[:, [0, 2, 3, 4, 6, 7]]])
    centre = len(pts) + np.arange(len(hexes))
    sides = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    pyramids = np.concatenate([np.column_stack([hexes[:, list(f)], centre]) for f in sides])
    with_centres = np.vstack([pts, pts[hexes].mean(axis=1)])
    third = len(hexes) // 3
    tets = synthetic.tetrahedralize(StructuredGrid((StructuredBlock((n + 1,) * 3, pts),)))
    return {"hexahedron": UnstructuredGrid(pts, (("hexahedron", hexes),)),
            "wedge": UnstructuredGrid(pts, (("wedge", wedges),)),
            "pyramid": UnstructuredGrid(with_centres, (("pyramid", pyramids),)),
            "tetra": tets,
            "mixed": UnstructuredGrid(with_centres, (
                ("hexahedron", hexes[:third]), ("wedge", wedges.reshape(2, -1, 6)[:, third:2 * third].reshape(-1, 6)),
                ("pyramid", pyramids.reshape(6, -1, 5)[:, 2 * third:].reshape(-1, 5))))}


def _reference_faces(grid):
    """The unstructured face table by its definition, slowly: faces keyed by their node set in order of first
    appearance (cells in file order, VTK_FACES order), corners as first seen, that cell then the other; the normal
    (c - a) x (d - b) ((b - a) x (c - a) for a triangle) in numpy's arithmetic, away from the first cell's centroid."""
    from host.faces.table import VTK_FACES
    nodes = np.asarray(grid.points, np.float64)
    seen, rows, cells, centroids = {}, [], [], []
    cell = 0
    for ctype, conn in grid.cells:
        centroids.append(nodes[conn].mean(axis=1))
        for c in np.asarray(conn).tolist():
            for local in VTK_FACES[ctype]:
                corners = [c[v] for v in local]
                key = tuple(sorted(corners))
                if key in seen:
                    assert cells[seen[key]][1] == -1
                    cells[seen[key]][1] = cell
                else:
                    seen[key] = len(rows)
                    rows.append(corners + [-1] * (4 - len(corners)))
                    cells.append([cell, -1])
            cell += 1
    quads, cells, centroid = np.array(rows, np.int64), np.array(cells, np.int64), np.concatenate(centroids)
    a, b, c = nodes[quads[:, 0]], nodes[quads[:, 1]], nodes[quads[:, 2]]
    d = np.where((quads[:, 3] >= 0)[:, None], nodes[np.maximum(quads[:, 3], 0)], a)
    tri = quads[:, 3] < 0
    normal = np.cross(c - a, d - b)
    normal[tri] = np.cross(b - a, c - a)[tri]
    centre = np.where((quads >= 0)[..., None], nodes[np.maximum(quads, 0)], 0).sum(axis=1) / (quads >= 0).sum(
        axis=1, keepdims=True)
    toward = centre - centroid[cells[:, 0]]
    normal *= np.where(np.einsum("ij,ij->i", normal, toward) < 0, -1.0, 1.0)[:, None]
    return quads, cells, normal


def _data_meshes():
    return {name: load_vtk(require_data(name)) for name in
            ("oxygen_post/post.vtk", "tets/tetraMesh.vtk", "tets/Tetrahedron.vtu")}


@pytest.mark.parametrize("which", ["generated", "data"])
def test_unstructured_table_equals_its_definition_bit_for_bit(which):
    """Face order, ids, corners, cells and normals (bit for bit) of the hashed face table against
    `_reference_faces`, on meshes of every cell type and on the shared data's meshes (no coincident faces)."""
    from host.faces.table import face_corners
    meshes = _hex_family() if which == "generated" else _data_meshes()
    for name, g in meshes.items():
        t = face_table([g])
        quads, cells, normal = _reference_faces(g)
        assert t.n_faces == len(quads) and t.max_id == len(quads) and t.seam_faces == 0, name
        assert np.array_equal(face_corners(t.tri_nodes)[1:], quads), name
        assert np.array_equal(t.cells[1:], cells), name
        assert np.array_equal(t.normal[1:].view(np.uint64), normal.view(np.uint64)), name


def test_non_manifold_face_names_its_nodes():
    """Three cells on one face: the error names the face (the smallest such key) and how many cells share it."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 1], [3, 3, 3], [3, 4, 3],
                    [4, 3, 3], [3, 3, 4], [3, 3, 2]], float)
    tets = np.array([[9, 7, 8, 6], [0, 1, 2, 3], [0, 1, 2, 4], [0, 2, 1, 5], [6, 7, 8, 10], [6, 8, 7, 9]])
    with pytest.raises(DzsimError, match=r"face with nodes \[0, 1, 2\] is shared by 3 cells"):
        face_table([UnstructuredGrid(pts, (("tetra", tets),))])
