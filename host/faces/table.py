"""Face identification numbers (SPEC §2) and the tables that turn a layer's ids into cells.

A `FaceTable` is indexed by face id (row 0 is the background and never valid).  For each id
it holds the face's triangles (SPEC §3: a quad a, b, c, d is drawn as (a, b, c), (a, c, d)),
its two neighbouring cells (`cells[:, 0]`, `cells[:, 1]`, -1 for none) and a normal oriented
toward `cells[:, 1]`, so a ray with direction r leaves the face into `cells[id, dot(n, r) > 0]`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from host import budget
from host.errors import DzsimError
from host.geometry.grid import StructuredGrid, UnstructuredGrid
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
    order, first = equal_rows(sorted_corners(nodes, quads[boundary]))
    return _join_pairs(boundary, order, first, cells, normal)


@njit(cache=True)
def _join_pairs(boundary, order, first, cells, normal):
    """`_join_seams` for the groups of two coincident boundary faces: each gets the other's cell on its open
    side when that cell lies there.  Returns the number of faces joined."""
    joined = 0
    for g in range(first.shape[0] - 1):
        if first[g + 1] - first[g] != 2:
            continue
        a, b = boundary[order[first[g]]], boundary[order[first[g] + 1]]
        if b < a:
            a, b = b, a
        # Each face's missing side lies along +normal when cells[:,1] < 0, else along -normal.
        side_a = 1 if cells[a, 1] < 0 else 0
        side_b = 1 if cells[b, 1] < 0 else 0
        cell_a, cell_b = cells[a, 1 - side_a], cells[b, 1 - side_b]
        if _opposite_sides(normal, cells, a, b):         # b's cell lies on a's open side: one interior face
            cells[a, side_a] = cell_b
            cells[b, side_b] = cell_a
            joined += 2
    return joined


@njit(cache=True, inline="always")
def _opposite_sides(normal, cells, a, b):
    """Whether boundary face b's cell lies on boundary face a's open side: (a's direction to its missing side)
    . (b's direction to its cell) > 0, summed as `dot3` does."""
    sa = 1.0 if cells[a, 1] < 0 else -1.0
    sb = -1.0 if cells[b, 1] < 0 else 1.0
    return ((normal[a, 0] * sa) * (normal[b, 0] * sb) + (normal[a, 1] * sa) * (normal[b, 1] * sb)) \
        + (normal[a, 2] * sa) * (normal[b, 2] * sb) > 0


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
    """FNV-1a over each row's 64-bit words, then murmur3's fmix64, so the low bits (the table slot) depend on
    every bit of the row: keys such as 0.5 or 1.0 have all-zero low mantissa bits."""
    h = np.empty(bits.shape[0], np.uint64)
    for r in range(bits.shape[0]):
        x = np.uint64(14695981039346656037)
        for k in range(bits.shape[1]):
            x = (x ^ bits[r, k]) * np.uint64(1099511628211)
        x ^= x >> np.uint64(33)
        x *= np.uint64(0xff51afd7ed558ccd)
        x ^= x >> np.uint64(33)
        x *= np.uint64(0xc4ceb9fe1a85ec53)
        x ^= x >> np.uint64(33)
        h[r] = x
    return h


@njit(cache=True)
def _group_rows(bits, hashes):
    """Rows of bits (M, K) equal bit for bit, grouped by an open-addressing hash table on `hashes` (M,):
    (order (M,), group starts (G + 1,)), groups in order of their first row, each group's rows increasing.
    Rows of one hash that differ (a collision) take their own groups."""
    m = bits.shape[0]
    cap = 1
    while cap < 2 * m:
        cap *= 2
    mask = np.uint64(cap - 1)
    slot = np.full(cap, -1, np.int64)            # (the hash's top 31 bits << 32) | group, -1 empty
    rep = np.empty(m, np.int64)
    group = np.empty(m, np.int64)
    first = np.zeros(m + 1, np.int64)
    n = 0
    for r in range(m):
        tag = np.int64(hashes[r] >> np.uint64(33))
        s = hashes[r] & mask
        while True:
            e = slot[s]
            if e < 0:
                slot[s] = (tag << 32) | n
                rep[n] = r
                g = n
                n += 1
                break
            if (e >> 32) == tag:
                g = e & 0xFFFFFFFF
                same = True
                for k in range(bits.shape[1]):
                    if bits[rep[g], k] != bits[r, k]:
                        same = False
                        break
                if same:
                    break
            s = (s + np.uint64(1)) & mask
        group[r] = g
        first[g + 1] += 1
    for g in range(n):
        first[g + 1] += first[g]
    at = first[:n].copy()
    order = np.empty(m, np.int64)
    for r in range(m):
        order[at[group[r]]] = r
        at[group[r]] += 1
    return order, first[:n + 1]


def equal_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of keys (M, K) of 64-bit words (float64 compared bit for bit, or int64) equal, grouped: (order (M,),
    group starts (G + 1,)); group g is rows order[first[g] : first[g + 1]], in increasing row order, and the
    groups are in order of their first row.  A hash table, not a sort."""
    bits = np.ascontiguousarray(keys).view(np.uint64)
    return _group_rows(bits, _row_hashes(bits))


COPLANAR_COS = 0.99     # cosine of the largest angle between the two triangles of a seam patch (about 8 degrees)


def _nonconforming_seams(nodes, quads, cells, normal) -> np.ndarray:
    """(P, 2) rows (a, b), sorted, of boundary faces that cover each other across a non-conforming seam.

    A patch is a boundary quadrilateral face or two flat-lying boundary triangles sharing an edge.  Two patches
    with the same four corner coordinates (bit for bit), of different cells on opposite sides, are the two
    sides of one seam quadrilateral split with different diagonals (or a quadrilateral face against two
    triangles): every face of one is paired with every face of the other, both ways.
    """
    boundary = np.flatnonzero((cells[:, 0] < 0) ^ (cells[:, 1] < 0))
    tri = boundary[quads[boundary, 3] < 0]
    quad = boundary[quads[boundary, 3] >= 0]
    edges, owner, opposite = _tri_edges(quads, tri)
    edge_order, edge_first = equal_rows(edges)
    members, corners = _patches(edges, owner, opposite, edge_order, edge_first, quad, quads, cells, normal)
    if len(members) < 2:
        return np.zeros((0, 2), np.int64)
    keyed = sorted_corners(nodes, corners)
    points = keyed.reshape(-1, 4, 3)
    distinct = np.all(np.any(points[:, 1:] != points[:, :-1], axis=2), axis=1)    # no collapsed corner
    keyed, members = keyed[distinct], members[distinct]
    order, first = equal_rows(keyed)
    pairs = _seam_pairs(order, first, members, cells, normal)
    code = np.unique(pairs[:, 0] * len(cells) + pairs[:, 1])
    return np.column_stack([code // len(cells), code % len(cells)])


@njit(cache=True)
def _tri_edges(quads, tri):
    """The 3 edges of each boundary triangle tri (T,): (3T, 2) node pairs (lower first; all first edges, then
    all second, then all third), (3T,) the triangle, (3T,) its corner opposite the edge."""
    n = tri.shape[0]
    edges, owner, opposite = np.empty((3 * n, 2), np.int64), np.empty(3 * n, np.int64), np.empty(3 * n, np.int64)
    for e in range(3):
        for t in range(n):
            p, q, o = quads[tri[t], e], quads[tri[t], (e + 1) % 3], quads[tri[t], (e + 2) % 3]
            edges[e * n + t, 0], edges[e * n + t, 1] = min(p, q), max(p, q)
            owner[e * n + t], opposite[e * n + t] = tri[t], o
    return edges, owner, opposite


@njit(cache=True)
def _outward(normal, cells, f):
    """Face f's normal turned away from its one cell and scaled to unit length (at least 1e-300 long)."""
    s = 1.0 if cells[f, 1] < 0 else -1.0
    x, y, z = normal[f, 0] * s, normal[f, 1] * s, normal[f, 2] * s
    n = max(math.sqrt((x * x + y * y) + z * z), 1e-300)
    return x / n, y / n, z / n


@njit(cache=True)
def _patches(edges, owner, opposite, edge_order, edge_first, quad, quads, cells, normal):
    """Seam patches: (P, 2) member faces (-1 for none) and (P, 4) corner node indices.  First each pair of
    boundary triangles on one edge (up to 4 triangles on it; earlier edge row first) whose outward normals lie
    within COPLANAR_COS, then each boundary quadrilateral quad (Q,) alone."""
    n = 0
    for g in range(edge_first.shape[0] - 1):
        for i in range(edge_first[g], edge_first[g + 1]):
            n += min(3, edge_first[g + 1] - 1 - i)
    members = np.empty((n + quad.shape[0], 2), np.int64)
    corners = np.empty((n + quad.shape[0], 4), np.int64)
    p = 0
    for g in range(edge_first.shape[0] - 1):
        for i in range(edge_first[g], edge_first[g + 1]):
            for j in range(i + 1, min(i + 4, edge_first[g + 1])):
                ei, ej = edge_order[i], edge_order[j]
                ax, ay, az = _outward(normal, cells, owner[ei])
                bx, by, bz = _outward(normal, cells, owner[ej])
                if _einsum3(ax, ay, az, bx, by, bz) > COPLANAR_COS:
                    members[p, 0], members[p, 1] = owner[ei], owner[ej]
                    corners[p, 0], corners[p, 1] = edges[ei, 0], edges[ei, 1]
                    corners[p, 2], corners[p, 3] = opposite[ei], opposite[ej]
                    p += 1
    for q in range(quad.shape[0]):
        members[p, 0], members[p, 1] = quad[q], -1
        for c in range(4):
            corners[p, c] = quads[quad[q], c]
        p += 1
    return members[:p], corners[:p]


@njit(cache=True)
def _seam_pairs(order, first, members, cells, normal):
    """(P, 2) face pairs, both ways, of the patches with equal corners (groups of `equal_rows`) that share no
    face and no cell and lie on opposite sides of one surface: every member of one with every member of the
    other."""
    out = []
    for g in range(first.shape[0] - 1):
        for n in range(first[g], first[g + 1]):
            for m in range(n + 1, first[g + 1]):
                p, q = order[n], order[m]
                shared = False
                for x in members[p]:
                    for y in members[q]:
                        if x >= 0 and y >= 0 and (x == y or _own(cells, x) == _own(cells, y)):
                            shared = True
                if shared or not _opposite_sides(normal, cells, members[p, 0], members[q, 0]):
                    continue
                for x in members[p]:
                    for y in members[q]:
                        if x >= 0 and y >= 0:
                            out.append((x, y))
                            out.append((y, x))
    pairs = np.empty((len(out), 2), np.int64)
    for k in range(len(out)):
        pairs[k, 0], pairs[k, 1] = out[k]
    return pairs


@njit(cache=True, inline="always")
def _own(cells, f):
    """A boundary face's one cell."""
    return cells[f, 0] if cells[f, 0] >= 0 else cells[f, 1]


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


def local_faces(ctype: str) -> np.ndarray:
    """A cell type's faces as (F, 4) local corner indices, -1 padded (VTK_FACES)."""
    return np.array([f + (-1,) * (4 - len(f)) for f in VTK_FACES[ctype]], np.int64)


@parallel_kernel
def _cell_face_rows(nodes, conn, local, cell_off, rows, key, owner, centroid):
    """One block of cells conn (M, n): rows[m F + f] = cell m's local face f as node indices (-1 padded), key[m F + f]
    the same in increasing order, owner[m F + f] = cell_off + m, and centroid[m] = the mean of its n corners,
    summed in corner order.  Parallel over cells."""
    nf = local.shape[0]
    for m in prange(conn.shape[0]):
        for a in range(3):
            t = 0.0
            for c in range(conn.shape[1]):
                t += nodes[conn[m, c], a]
            centroid[m, a] = t / conn.shape[1]
        for f in range(nf):
            r = m * nf + f
            owner[r] = cell_off + m
            for c in range(4):
                v = conn[m, local[f, c]] if local[f, c] >= 0 else -1
                rows[r, c] = v
                i = c
                while i > 0 and key[r, i - 1] > v:
                    key[r, i] = key[r, i - 1]
                    i -= 1
                key[r, i] = v


@njit(cache=True, inline="always")
def _einsum3(x0, x1, x2, y0, y1, y2):
    """x . y summed as numpy's einsum("ij,ij->i") sums rows of 3: (x0 y0 + x2 y2) + x1 y1."""
    return (x0 * y0 + x2 * y2) + x1 * y1


@njit(cache=True, inline="always")
def _corner_mean(nodes, ia, ib, ic, id_, k, a):
    """Coordinate a of the mean of a face's k corners (id_ = -1 for a triangle), summed in corner order."""
    t = nodes[ia, a] + nodes[ib, a]
    t += nodes[ic, a]
    t += nodes[id_, a] if id_ >= 0 else 0.0
    return t / k


@parallel_kernel
def _group_faces(nodes, rows, owner, centroid, order, first, quads, cells, normal):
    """Face g of the groups of equal keys (`equal_rows`, in order of first appearance): its first row's corners,
    that row's cell and the second row's (-1 for none), and its normal (c - a) x (d - b) ((b - a) x (c - a) for a
    triangle) flipped to point away from the first cell's centroid, as seen from the mean of its corners."""
    n = quads.shape[0]
    for blk in prange((n + ITEM_BLOCK - 1) // ITEM_BLOCK):
        for g in range(blk * ITEM_BLOCK, min(n, (blk + 1) * ITEM_BLOCK)):
            r = order[first[g]]
            for c in range(4):
                quads[g, c] = rows[r, c]
            cells[g, 0] = owner[r]
            cells[g, 1] = owner[order[first[g] + 1]] if first[g + 1] - first[g] > 1 else -1
            ia, ib, ic, id_ = rows[r, 0], rows[r, 1], rows[r, 2], rows[r, 3]
            if id_ >= 0:
                ux, uy, uz = nodes[ic, 0] - nodes[ia, 0], nodes[ic, 1] - nodes[ia, 1], nodes[ic, 2] - nodes[ia, 2]
                vx, vy, vz = nodes[id_, 0] - nodes[ib, 0], nodes[id_, 1] - nodes[ib, 1], nodes[id_, 2] - nodes[ib, 2]
            else:
                ux, uy, uz = nodes[ib, 0] - nodes[ia, 0], nodes[ib, 1] - nodes[ia, 1], nodes[ib, 2] - nodes[ia, 2]
                vx, vy, vz = nodes[ic, 0] - nodes[ia, 0], nodes[ic, 1] - nodes[ia, 1], nodes[ic, 2] - nodes[ia, 2]
            nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            k = 4.0 if id_ >= 0 else 3.0
            c = owner[r]
            wx = _corner_mean(nodes, ia, ib, ic, id_, k, 0) - centroid[c, 0]
            wy = _corner_mean(nodes, ia, ib, ic, id_, k, 1) - centroid[c, 1]
            wz = _corner_mean(nodes, ia, ib, ic, id_, k, 2) - centroid[c, 2]
            s = -1.0 if _einsum3(nx, ny, nz, wx, wy, wz) < 0 else 1.0
            normal[g, 0], normal[g, 1], normal[g, 2] = nx * s, ny * s, nz * s


def unstructured_faces(grid: UnstructuredGrid) -> FaceTable:
    """Distinct faces numbered 1, 2, ... in order of first appearance (cells in file order, VTK face order)."""
    nodes = np.ascontiguousarray(grid.points, np.float64)
    n_rows = sum(len(conn) * len(VTK_FACES[ctype]) for ctype, conn in grid.cells)
    n_cells = sum(len(conn) for _, conn in grid.cells)
    rows, key = np.empty((n_rows, 4), np.int64), np.empty((n_rows, 4), np.int64)
    owner, centroid = np.empty(n_rows, np.int64), np.empty((n_cells, 3))
    r = cell_off = 0
    for ctype, conn in grid.cells:
        m, nf = len(conn), len(VTK_FACES[ctype])
        _cell_face_rows(nodes, np.ascontiguousarray(conn, np.int64), local_faces(ctype), cell_off,
                        rows[r:r + m * nf], key[r:r + m * nf], owner[r:r + m * nf], centroid[cell_off:cell_off + m])
        r += m * nf
        cell_off += m
    order, first = equal_rows(key)
    counts = np.diff(first)
    if counts.max(initial=0) > 2:
        over = np.flatnonzero(counts > 2)
        k = key[order[first[over]]]
        bad = over[np.lexsort(k.T[::-1])[0]]           # the smallest key among them
        k = key[order[first[bad]]]
        raise DzsimError(f"{grid.source}: face with nodes {sorted(k[k >= 0].tolist())} "
                         f"is shared by {counts[bad]} cells; expected at most 2 (a non-manifold mesh)")
    n_faces = len(counts)
    quads, cells, normal = np.empty((n_faces, 4), np.int64), np.empty((n_faces, 2), np.int64), np.empty((n_faces, 3))
    _group_faces(nodes, rows, owner, centroid, order, first, quads, cells, normal)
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
