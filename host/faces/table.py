"""Face identification numbers (SPEC §2) and the tables that turn a layer's ids into cells.

A `FaceTable` is indexed by face id (row 0 is the background and never valid).  For each id
it holds the face's triangles (SPEC §3: a quad a, b, c, d is drawn as (a, b, c), (a, c, d)),
its two neighbouring cells (`cells[:, 0]`, `cells[:, 1]`, -1 for none) and a normal oriented
toward `cells[:, 1]`, so a ray with direction r leaves the face into `cells[id, dot(n, r) > 0]`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from host import budget
from host.errors import DzsimError
from host.geometry.grid import StructuredGrid, UnstructuredGrid, dot3
from hwsim.kernels import parallel_kernel
from hwsim.memory import decode_rgb, encode_rgb  # noqa: F401  (the id buffer's word layout)
from hwsim.setup import ITEM_BLOCK

# VTK's local face order per cell type (vtkTetra::Faces, vtkHexahedron::Faces, ...).
VTK_FACES = {
    "tetra": ((0, 1, 3), (1, 2, 3), (2, 0, 3), (0, 2, 1)),
    "hexahedron": ((0, 4, 7, 3), (1, 2, 6, 5), (0, 1, 5, 4), (3, 7, 6, 2), (0, 3, 2, 1), (4, 5, 6, 7)),
    "wedge": ((0, 1, 2), (3, 5, 4), (0, 3, 4, 1), (1, 4, 5, 2), (2, 5, 3, 0)),
    "pyramid": ((0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)),
}




def check_table_size(n_ids: int, where: str, per_id: int = budget.BYTES_PER_FACE_ID) -> None:
    """Error, before anything is allocated, when tables indexed by `n_ids` face ids (`per_id` bytes each: a
    grid's face, or an id no face uses) are over the memory budget (host.budget)."""
    budget.check(where, f"{n_ids:,} face ids", n_ids * per_id)


def check_id_capacity(max_id: int, id_bits: int, where: str) -> None:
    """Error when the largest face id does not fit the id buffer (id 0 is the background)."""
    if max_id > (1 << id_bits) - 1:
        raise DzsimError(f"{where}: the scene has face ids up to {max_id:,} but the {id_bits}-bit id buffer "
                         f"holds at most {(1 << id_bits) - 1:,}; set a wider id buffer "
                         f"([hardware] memory.id_bits), use a smaller grid or a lower first_id")


def structured_id(o, i, j, k, dims, offset=0):
    """SPEC §2: id = 1 + o + 3 (i + ni (j + nj k)) + the block offset."""
    ni, nj, _ = dims
    return offset + 1 + o + 3 * (i + ni * (j + nj * k))


@dataclass(frozen=True)
class FaceTable:
    """Everything the host needs to turn face ids into cells and sample points; indexed by id."""

    valid: np.ndarray        # (n_ids,) bool
    tri_nodes: np.ndarray    # (n_ids, 2, 3) int64 global node indices; second triangle -1 for a triangular face
    cells: np.ndarray        # (n_ids, 2) int64 global cell indices, -1 for none (outside every grid)
    normal: np.ndarray       # (n_ids, 3) float64, points toward cells[:, 1]
    nodes: np.ndarray        # (N, 3) float64 world coordinates of all nodes of all grids
    cell_active: np.ndarray  # (n_cells,) bool: False for blanked cells (a node with IBLANK 0)
    seam_faces: int = 0      # boundary faces joined to a coincident partner (SPEC §5)
    # Non-conforming seams (README "Mesh checks"): CSR id -> the faces covering it from the other side,
    # (n_ids + 1,) and (P,) int64; None for none.  Those faces keep -1 on their open side.
    partner_ptr: np.ndarray | None = None
    partner_face: np.ndarray | None = None

    @property
    def nonconforming_faces(self) -> int:
        """Boundary faces joined across a non-conforming seam."""
        return 0 if self.partner_ptr is None else int(np.count_nonzero(np.diff(self.partner_ptr)))

    def partners(self) -> tuple[np.ndarray, np.ndarray]:
        """(partner_ptr, partner_face), empty when the grid has no non-conforming seam."""
        if self.partner_ptr is None:
            return np.zeros(self.n_ids + 1, np.int64), np.zeros(0, np.int64)
        return self.partner_ptr, self.partner_face

    @property
    def n_ids(self) -> int:
        return len(self.valid)

    @property
    def n_faces(self) -> int:
        return int(self.valid.sum())

    @property
    def max_id(self) -> int:
        return int(np.flatnonzero(self.valid)[-1]) if self.valid.any() else 0

    def triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """All drawable triangles in id order: ((T, 3) node indices, (T,) uint32 ids)."""
        ids = np.flatnonzero(self.valid)
        tri = self.tri_nodes[ids]                       # (F, 2, 3)
        tri_ids = np.repeat(ids, 2)
        tri = tri.reshape(-1, 3)
        keep = tri[:, 0] >= 0
        return tri[keep], tri_ids[keep].astype(np.uint32)


def _quad_normal(nodes, quads):
    """(F, 4) corner indices -> (F, 3) normal (c - a) x (d - b); triangles have d = -1 (use a)."""
    a, b, c = nodes[quads[:, 0]], nodes[quads[:, 1]], nodes[quads[:, 2]]
    d = np.where((quads[:, 3] >= 0)[:, None], nodes[np.maximum(quads[:, 3], 0)], a)
    tri = quads[:, 3] < 0
    n = np.cross(c - a, d - b)
    n[tri] = np.cross(b - a, c - a)[tri]
    return n


def _orient(normal, toward):
    """Flip each normal so that dot(normal, toward) >= 0."""
    s = np.where(np.einsum("ij,ij->i", normal, toward) < 0, -1.0, 1.0)
    return normal * s[:, None]


def handedness(dims, xyz) -> float:
    """+1 for a right-handed block (x_i x x_j . x_k > 0 at most cell corners), -1 for left-handed."""
    ni, nj, nk = dims
    pos, neg = _corner_triples(np.ascontiguousarray(xyz, np.float64).reshape(nk, nj, ni, 3))
    return 1.0 if pos >= neg else -1.0


@parallel_kernel
def _corner_triples(x):
    """(positive, negative) counts of (x_i x x_j) . x_k at each cell's first corner of x (nk, nj, ni, 3),
    x_i, x_j, x_k the cell's edges from it along i, j, k."""
    nk, nj, ni = x.shape[0], x.shape[1], x.shape[2]
    pos = 0
    neg = 0
    for k in prange(nk - 1):
        for j in range(nj - 1):
            for i in range(ni - 1):
                o = x[k, j, i]
                a0, a1, a2 = x[k, j, i + 1, 0] - o[0], x[k, j, i + 1, 1] - o[1], x[k, j, i + 1, 2] - o[2]
                b0, b1, b2 = x[k, j + 1, i, 0] - o[0], x[k, j + 1, i, 1] - o[1], x[k, j + 1, i, 2] - o[2]
                c0, c1, c2 = x[k + 1, j, i, 0] - o[0], x[k + 1, j, i, 1] - o[1], x[k + 1, j, i, 2] - o[2]
                t = (a1 * b2 - a2 * b1) * c0 + (a2 * b0 - a0 * b2) * c1 + (a0 * b1 - a1 * b0) * c2
                pos += 1 if t > 0.0 else 0
                neg += 1 if t < 0.0 else 0
    return pos, neg


def _structured_block_faces(dims, xyz_offset, cell_offset, id_offset, nodes):
    """One block's faces: returns (ids, quads (F,4), cells (F,2), normal (F,3)).

    Orientation o = 0, 1, 2 (faces normal to i, j, k) in turn, each k-major then j, then i; quad
    corners a, b, c, d step along the two other axes (lower first); cells[:, 0] is the cell behind
    (index - 1 along o), cells[:, 1] the cell in front.
    """
    ni, nj, nk = dims
    handed = handedness(dims, nodes[xyz_offset:xyz_offset + ni * nj * nk])
    counts = [int(np.prod([n if ax == o else n - 1 for ax, n in enumerate(dims)])) for o in range(3)]
    total = sum(counts)
    ids, quads = np.empty(total, np.int64), np.empty((total, 4), np.int64)
    cells, normal = np.empty((total, 2), np.int64), np.empty((total, 3))
    _block_faces(ni, nj, nk, xyz_offset, cell_offset, id_offset, handed, nodes, ids, quads, cells, normal)
    return [ids, quads, cells, normal]


@parallel_kernel
def _block_faces(ni, nj, nk, node_off, cell_off, id_off, handed, nodes, ids, quads, cells, normal):
    base = 0
    for o in range(3):
        si = ni if o == 0 else ni - 1
        sj = nj if o == 1 else nj - 1
        sk = nk if o == 2 else nk - 1
        u, w = (1, 2) if o == 0 else ((0, 2) if o == 1 else (0, 1))    # the two spanning axes, lower first
        du = (1 if u == 0 else 0, 1 if u == 1 else 0, 1 if u == 2 else 0)
        dw = (1 if w == 0 else 0, 1 if w == 1 else 0, 1 if w == 2 else 0)
        e = (1 if o == 0 else 0, 1 if o == 1 else 0, 1 if o == 2 else 0)
        # (c - a) x (d - b) points along +i, -j, +k for o = 0, 1, 2 in a right-handed block.
        sign = handed * (-1.0 if o == 1 else 1.0)
        for k in prange(sk):
            for j in range(sj):
                for i in range(si):
                    f = base + i + si * (j + sj * k)
                    a = node_off + i + ni * (j + nj * k)
                    b = node_off + (i + du[0]) + ni * ((j + du[1]) + nj * (k + du[2]))
                    c = node_off + (i + du[0] + dw[0]) + ni * ((j + du[1] + dw[1]) + nj * (k + du[2] + dw[2]))
                    d = node_off + (i + dw[0]) + ni * ((j + dw[1]) + nj * (k + dw[2]))
                    quads[f, 0], quads[f, 1], quads[f, 2], quads[f, 3] = a, b, c, d
                    ib, jb, kb = i - e[0], j - e[1], k - e[2]
                    behind = ib >= 0 and jb >= 0 and kb >= 0 and ib < ni - 1 and jb < nj - 1 and kb < nk - 1
                    front = i < ni - 1 and j < nj - 1 and k < nk - 1
                    cells[f, 0] = cell_off + ib + (ni - 1) * (jb + (nj - 1) * kb) if behind else -1
                    cells[f, 1] = cell_off + i + (ni - 1) * (j + (nj - 1) * k) if front else -1
                    ux, uy, uz = nodes[c, 0] - nodes[a, 0], nodes[c, 1] - nodes[a, 1], nodes[c, 2] - nodes[a, 2]
                    vx, vy, vz = nodes[d, 0] - nodes[b, 0], nodes[d, 1] - nodes[b, 1], nodes[d, 2] - nodes[b, 2]
                    normal[f, 0] = (uy * vz - uz * vy) * sign
                    normal[f, 1] = (uz * vx - ux * vz) * sign
                    normal[f, 2] = (ux * vy - uy * vx) * sign
                    ids[f] = id_off + 1 + o + 3 * (i + ni * (j + nj * k))
        base += si * sj * sk


def _join_seams(nodes, quads, cells, normal):
    """Give each boundary face that coincides exactly with another boundary face its partner's cell.

    Returns the number of faces joined.  Coincident means the same set of corner coordinates,
    bit for bit (SPEC §5: O-grid seams, blocks that meet).
    """
    boundary = np.flatnonzero((cells[:, 0] < 0) ^ (cells[:, 1] < 0))
    if len(boundary) == 0:
        return 0
    keyed = sorted_corners(nodes, quads[boundary])
    order, first = equal_rows(keyed)
    joined = 0
    for g in np.flatnonzero(np.diff(first) == 2):
        a, b = np.sort(boundary[order[first[g]:first[g + 1]]])
        # Each face's missing side lies along +normal when cells[:,1] < 0, else along -normal.
        side_a = 1 if cells[a, 1] < 0 else 0
        side_b = 1 if cells[b, 1] < 0 else 0
        cell_a, cell_b = cells[a, 1 - side_a], cells[b, 1 - side_b]
        dir_missing_a = normal[a] * (1 if side_a == 1 else -1)
        dir_cell_b = normal[b] * (-1 if side_b == 1 else 1)
        if dot3(dir_missing_a, dir_cell_b) > 0:     # b's cell lies on a's open side: one interior face
            cells[a, side_a] = cell_b
            cells[b, side_b] = cell_a
            joined += 2
    return joined


@parallel_kernel
def sorted_corners(nodes, quads):
    """(F, 12): each face's corner coordinates (quads (F, 4) node indices, -1 = none: inf), the corners
    in lexicographic (x, y, z) order, so faces with the same corner set get the same row bit for bit."""
    out = np.empty((quads.shape[0], 12))
    for blk in prange((quads.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        p = np.empty((4, 3))
        for f in range(blk * ITEM_BLOCK, min(quads.shape[0], (blk + 1) * ITEM_BLOCK)):
            for c in range(4):
                n = quads[f, c]
                for a in range(3):
                    p[c, a] = nodes[n, a] if n >= 0 else np.inf
            for c in range(1, 4):                # insertion sort of the 4 points
                i = c
                while i > 0 and _point_before(p, i, i - 1):
                    for a in range(3):
                        p[i, a], p[i - 1, a] = p[i - 1, a], p[i, a]
                    i -= 1
            for c in range(4):
                for a in range(3):
                    out[f, 3 * c + a] = p[c, a]
    return out


@njit(cache=True, inline="always")
def _point_before(p, i, j):
    """Whether point p[i] sorts strictly before p[j] in (x, y, z) order."""
    for a in range(3):
        if p[i, a] != p[j, a]:
            return p[i, a] < p[j, a]
    return False


@njit(cache=True)
def _row_hashes(bits):
    """FNV-1a over each row's 64-bit words."""
    h = np.empty(bits.shape[0], np.uint64)
    for r in range(bits.shape[0]):
        x = np.uint64(14695981039346656037)
        for k in range(bits.shape[1]):
            x = (x ^ bits[r, k]) * np.uint64(1099511628211)
        h[r] = x
    return h


@njit(cache=True)
def _group_equal(bits, order, hashes):
    """Reorder `order` (rows sorted by hash) so rows equal bit for bit are contiguous; returns the group starts
    (G + 1,).  Rows of one hash that differ (a collision) are split into their own groups."""
    first = np.empty(order.shape[0] + 1, np.int64)
    g = 0
    i = 0
    while i < order.shape[0]:
        j = i + 1
        while j < order.shape[0] and hashes[order[j]] == hashes[order[i]]:
            j += 1
        while i < j:                         # split the run [i, j) by exact equality, keeping row order
            first[g] = i
            g += 1
            m = i + 1
            for q in range(i + 1, j):
                same = True
                for k in range(bits.shape[1]):
                    if bits[order[q], k] != bits[order[i], k]:
                        same = False
                        break
                if same:
                    order[m], order[q] = order[q], order[m]
                    m += 1
            i = m
    first[g] = order.shape[0]
    return first[:g + 1]


def equal_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of keys (M, K) float64 equal bit for bit, grouped: (order (M,), group starts (G + 1,)); group g
    is rows order[first[g] : first[g + 1]].  A hash sort, not np.unique's byte-string sort."""
    bits = np.ascontiguousarray(keys).view(np.uint64)
    hashes = _row_hashes(bits)
    order = np.argsort(hashes, kind="stable")
    return order, _group_equal(bits, order, hashes)


COPLANAR_COS = 0.99     # cosine of the largest angle between the two triangles of a seam patch (about 8 degrees)


def _nonconforming_seams(nodes, quads, cells, normal) -> np.ndarray:
    """(P, 2) rows (a, b) of boundary faces that cover each other across a non-conforming seam.

    A patch is a boundary quadrilateral face or two flat-lying boundary triangles sharing an edge.  Two patches
    with the same four corner coordinates (bit for bit), of different cells on opposite sides, are the two
    sides of one seam quadrilateral split with different diagonals (or a quadrilateral face against two
    triangles): every face of one is paired with every face of the other, both ways.
    """
    boundary = np.flatnonzero((cells[:, 0] < 0) ^ (cells[:, 1] < 0))
    tri = boundary[quads[boundary, 3] < 0]
    quad = boundary[quads[boundary, 3] >= 0]
    t = quads[tri, :3]
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    owner = np.tile(tri, 3)
    opposite = np.concatenate([t[:, 2], t[:, 0], t[:, 1]])
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    edges, owner, opposite = edges[order], owner[order], opposite[order]
    first, second = [], []
    for d in (1, 2, 3):                      # every pair among up to 4 triangles on one edge
        i = np.flatnonzero(np.all(edges[d:] == edges[:-d], axis=1)) if len(edges) > d else np.zeros(0, np.int64)
        first.append(i)
        second.append(i + d)
    i, j = np.concatenate(first), np.concatenate(second)
    # Two triangles make a patch when they lie flat: their outward normals within COPLANAR_COS.
    sign = np.where(cells[:, 1] < 0, 1.0, -1.0)

    def outward(f):
        out = normal[f] * sign[f][:, None]
        return out / np.maximum(np.linalg.norm(out, axis=1), 1e-300)[:, None]
    flat = np.einsum("ij,ij->i", outward(owner[i]), outward(owner[j])) > COPLANAR_COS
    i, j = i[flat], j[flat]
    members = np.concatenate([np.stack([owner[i], owner[j]], axis=1), np.stack([quad, np.full(len(quad), -1)], 1)])
    corners = np.concatenate([np.column_stack([edges[i], opposite[i], opposite[j]]), quads[quad]])
    if len(members) < 2:
        return np.zeros((0, 2), np.int64)
    keyed = sorted_corners(nodes, corners)
    points = keyed.reshape(-1, 4, 3)
    distinct = np.all(np.any(points[:, 1:] != points[:, :-1], axis=2), axis=1)    # no collapsed corner
    keyed, members = keyed[distinct], members[distinct]
    order, first = equal_rows(keyed)
    pairs = []
    for g in np.flatnonzero(np.diff(first) >= 2):
        patches = np.sort(order[first[g]:first[g + 1]])
        for n, p in enumerate(patches):
            for q in patches[n + 1:]:
                mp, mq = members[p][members[p] >= 0], members[q][members[q] >= 0]
                own_p = np.where(cells[mp, 0] >= 0, cells[mp, 0], cells[mp, 1])
                own_q = np.where(cells[mq, 0] >= 0, cells[mq, 0], cells[mq, 1])
                if np.intersect1d(mp, mq).size or np.intersect1d(own_p, own_q).size:
                    continue
                a, b = mp[0], mq[0]
                dir_missing_a = normal[a] * (1 if cells[a, 1] < 0 else -1)
                dir_cell_b = normal[b] * (-1 if cells[b, 1] < 0 else 1)
                if dot3(dir_missing_a, dir_cell_b) > 0:        # opposite sides of one surface
                    pairs += [(x, y) for x in mp for y in mq] + [(y, x) for x in mp for y in mq]
    return np.unique(np.array(pairs, np.int64).reshape(-1, 2), axis=0)


def _partner_csr(n_ids: int, pairs_by_id: np.ndarray):
    """(P, 2) id pairs sorted by the first -> CSR (ptr (n_ids + 1,), partner ids), or (None, None)."""
    if len(pairs_by_id) == 0:
        return None, None
    pairs_by_id = pairs_by_id[np.lexsort((pairs_by_id[:, 1], pairs_by_id[:, 0]))]
    ptr = np.zeros(n_ids + 1, np.int64)
    np.cumsum(np.bincount(pairs_by_id[:, 0], minlength=n_ids), out=ptr[1:])
    return ptr, np.ascontiguousarray(pairs_by_id[:, 1])


def _table(n_ids, ids, quads, cells, normal, nodes, cell_active):
    valid, tri_nodes = np.empty(n_ids, bool), np.empty((n_ids, 2, 3), np.int64)
    full_cells, full_normal = np.empty((n_ids, 2), np.int64), np.empty((n_ids, 3))
    _fill_table(np.asarray(ids, np.int64), quads, cells, normal, valid, tri_nodes, full_cells, full_normal)
    return full_cells, full_normal, tri_nodes, valid


@parallel_kernel
def _fill_table(ids, quads, cells, normal, valid, tri_nodes, full_cells, full_normal):
    """The id-indexed tables: no face (valid False, corners and cells -1, normal 0) at every id, then row r of
    the face arrays at ids[r] (distinct); quad a, b, c, d -> (a, b, c), (a, c, d).  Parallel over blocks."""
    for blk in prange((valid.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        for f in range(blk * ITEM_BLOCK, min(valid.shape[0], (blk + 1) * ITEM_BLOCK)):
            valid[f] = False
            for k in range(2):
                full_cells[f, k] = -1
                for v in range(3):
                    tri_nodes[f, k, v] = -1
            for a in range(3):
                full_normal[f, a] = 0.0
    for blk in prange((ids.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        for r in range(blk * ITEM_BLOCK, min(ids.shape[0], (blk + 1) * ITEM_BLOCK)):
            f = ids[r]
            valid[f] = True
            tri_nodes[f, 0, 0], tri_nodes[f, 0, 1], tri_nodes[f, 0, 2] = quads[r, 0], quads[r, 1], quads[r, 2]
            if quads[r, 3] >= 0:
                tri_nodes[f, 1, 0], tri_nodes[f, 1, 1], tri_nodes[f, 1, 2] = quads[r, 0], quads[r, 2], quads[r, 3]
            full_cells[f, 0], full_cells[f, 1] = cells[r, 0], cells[r, 1]
            for a in range(3):
                full_normal[f, a] = normal[r, a]


def structured_faces(grid: StructuredGrid) -> FaceTable:
    """Faces of every block, ids per SPEC §2 with blocks offset by 3 ni nj nk each."""
    nodes = np.concatenate([b.xyz for b in grid.blocks]).astype(np.float64)
    parts, active = [], []
    node_off = cell_off = id_off = 0
    for b in grid.blocks:
        ni, nj, nk = b.dims
        parts.append(_structured_block_faces(b.dims, node_off, cell_off, id_off, nodes))
        if b.iblank is None:
            active.append(np.ones((ni - 1) * (nj - 1) * (nk - 1), bool))
        else:
            blank = (b.iblank == 0).reshape(nk, nj, ni)
            any0 = np.zeros((nk - 1, nj - 1, ni - 1), bool)
            for dk in (0, 1):
                for dj in (0, 1):
                    for di in (0, 1):
                        any0 |= blank[dk:nk - 1 + dk, dj:nj - 1 + dj, di:ni - 1 + di]
            active.append(~any0.ravel())
        node_off += b.n_nodes
        cell_off += (ni - 1) * (nj - 1) * (nk - 1)
        id_off += 3 * b.n_nodes
    ids, quads, cells, normal = [p[0] if len(p) == 1 else np.concatenate(p) for p in zip(*parts)]
    seams = _join_seams(nodes, quads, cells, normal)
    ptr, partner = _partner_csr(id_off + 1, ids[_nonconforming_seams(nodes, quads, cells, normal)])
    full_cells, full_normal, tri_nodes, valid = _table(id_off + 1, ids, quads, cells, normal, nodes, None)
    return FaceTable(valid, tri_nodes, full_cells, full_normal, nodes, np.concatenate(active), seams, ptr, partner)


def unstructured_faces(grid: UnstructuredGrid) -> FaceTable:
    """Distinct faces numbered 1, 2, ... in order of first appearance (cells in file order, VTK face order)."""
    nodes = np.asarray(grid.points, np.float64)
    face_rows, face_cell, centroids = [], [], []
    cell_off = 0
    for ctype, conn in grid.cells:
        conn = np.asarray(conn, np.int64)
        m = len(conn)
        centroids.append(nodes[conn].mean(axis=1))
        local = np.full((m, len(VTK_FACES[ctype]), 4), -1, np.int64)
        for f, corners in enumerate(VTK_FACES[ctype]):
            local[:, f, :len(corners)] = conn[:, corners]
        face_rows.append(local.reshape(-1, 4))
        face_cell.append(np.repeat(np.arange(cell_off, cell_off + m), len(VTK_FACES[ctype])))
        cell_off += m
    rows = np.concatenate(face_rows)
    owner_of_row = np.concatenate(face_cell)
    centroid = np.concatenate(centroids)
    key = np.sort(rows, axis=1)
    _, first, inverse, counts = np.unique(key, axis=0, return_index=True, return_inverse=True, return_counts=True)
    if counts.max(initial=0) > 2:
        bad = int(np.argmax(counts > 2))
        raise DzsimError(f"{grid.source}: face with nodes {sorted(key[first[bad]][key[first[bad]] >= 0].tolist())} "
                         f"is shared by {counts[bad]} cells; expected at most 2 (a non-manifold mesh)")
    order = np.argsort(first, kind="stable")           # first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    face_of_row = rank[inverse.ravel()]                 # 0-based face index per (cell, local face)
    n_faces = len(order)
    quads = rows[first[order]]
    cells = np.full((n_faces, 2), -1, np.int64)
    cells[:, 0] = owner_of_row[first[order]]
    second = np.ones(len(rows), bool)
    second[first] = False
    cells[face_of_row[second], 1] = owner_of_row[second]
    centre = np.where((quads >= 0)[..., None], nodes[np.maximum(quads, 0)], 0).sum(axis=1) / (quads >= 0).sum(
        axis=1, keepdims=True)
    normal = _orient(_quad_normal(nodes, quads), centre - centroid[cells[:, 0]])
    seams = _join_seams(nodes, quads, cells, normal)
    ids = np.arange(1, n_faces + 1)
    ptr, partner = _partner_csr(n_faces + 1, ids[_nonconforming_seams(nodes, quads, cells, normal)])
    full_cells, full_normal, tri_nodes, valid = _table(n_faces + 1, ids, quads, cells, normal, nodes, None)
    return FaceTable(valid, tri_nodes, full_cells, full_normal, nodes, np.ones(cell_off, bool), seams, ptr, partner)


def grid_faces(grid) -> FaceTable:
    """One grid's table (structured or unstructured)."""
    return structured_faces(grid) if isinstance(grid, StructuredGrid) else unstructured_faces(grid)


def face_table(grids) -> FaceTable:
    """One table for a list of grids: ids and nodes numbered consecutively across grids (SPEC §1)."""
    check_face_ids(grids)
    return merge_tables([grid_faces(g) for g in grids])


def check_face_ids(grids) -> None:
    """The ids the grids' faces will take (an unstructured mesh's cell faces shared in pairs), checked against
    the memory budget before any table is built."""
    n_ids = sum(3 * b.n_nodes for g in grids if isinstance(g, StructuredGrid) for b in g.blocks) + sum(
        len(conn) * len(VTK_FACES.get(ctype, ())) for g in grids if not isinstance(g, StructuredGrid)
        for ctype, conn in g.cells) // 2
    check_table_size(n_ids, grids[0].source if len(grids) == 1 else "the scene's grids")


def merge_tables(tables: list[FaceTable]) -> FaceTable:
    """Concatenate face tables: ids, nodes and cells of each follow the previous tables'."""
    if len(tables) == 1:
        return tables[0]
    node_off = cell_off = id_off = 0
    valid, tri, cells, normal, active = [np.zeros(1, bool)], [np.full((1, 2, 3), -1)], [np.full((1, 2), -1)], \
        [np.zeros((1, 3))], []
    pairs = []
    for t in tables:
        valid.append(t.valid[1:])
        tri.append(np.where(t.tri_nodes[1:] >= 0, t.tri_nodes[1:] + node_off, -1))
        cells.append(np.where(t.cells[1:] >= 0, t.cells[1:] + cell_off, -1))
        normal.append(t.normal[1:])
        active.append(t.cell_active)
        ptr, partner = t.partners()
        pairs.append(np.column_stack([np.repeat(np.arange(t.n_ids), np.diff(ptr)), partner]) + id_off)
        node_off += len(t.nodes)
        cell_off += len(t.cell_active)
        id_off += t.n_ids - 1
    ptr, partner = _partner_csr(id_off + 1, np.concatenate(pairs))
    return FaceTable(np.concatenate(valid), np.concatenate(tri), np.concatenate(cells), np.concatenate(normal),
                     np.concatenate([t.nodes for t in tables]), np.concatenate(active),
                     sum(t.seam_faces for t in tables), ptr, partner)


def face_corners(tri_nodes: np.ndarray) -> np.ndarray:
    """(n_ids, 4) corner node indices a, b, c, d of each face (d = -1 for a triangle, all -1 for no face)."""
    q = np.full((len(tri_nodes), 4), -1, np.int64)
    q[:, :3] = tri_nodes[:, 0]
    q[:, 3] = tri_nodes[:, 1, 2]
    return q
