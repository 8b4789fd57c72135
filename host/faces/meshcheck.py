"""Mesh checks (docs/meshes.md, "Mesh checks"), run once per grid on its face table: each finding is one
line for stderr and for the stats' `mesh_warnings`.  They warn; they do not change the image.

A folded cell counts negative in the enclosed volume, so its absolute volume makes the sum of the
cells' volumes exceed it.  Overlapping pieces make the enclosed volume count the overlap twice too,
which the divergence sum cannot see: hence the winding-number test between pieces.  host.faces
joins the non-conforming seams (the ray goes on into the cell on the other side); the warning says
how many.

Units: volumes in world units^3; `VOLUME_REL_TOL` is relative to the sum of the cells' volumes.
"""
from __future__ import annotations

import math
import sys

import numpy as np
from numba import njit, prange

from host.faces.table import local_faces
from host.geometry.grid import StructuredGrid, bounds
from host.geometry.loaders import cell_corner_blocks
from hwsim.kernels import parallel_kernel
from hwsim.setup import ITEM_BLOCK

VOLUME_REL_TOL = 1e-6     # volumes agree to rounding (~1e-12 relative) in a valid mesh
WINDING_WORK = 2e8        # point x triangle evaluations at most per pair of pieces (points are strided past it)
MAX_PIECES = 256          # meshes of more pieces are not tested between pieces (the test is per pair)


@parallel_kernel
def _cell_flux(nodes, conn, centre, local, out):
    """`_face_flux` summed over each cell's local faces -> out (M,): cells conn (M, n) of nodes (N, 3);
    local (F, 4), -1 padded.  Parallel over blocks of cells."""
    for blk in prange((conn.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        p = np.empty((4, 3))
        for m in range(blk * ITEM_BLOCK, min(conn.shape[0], (blk + 1) * ITEM_BLOCK)):
            v = 0.0
            for f in range(local.shape[0]):
                n = 4 if local[f, 3] >= 0 else 3
                for i in range(n):
                    for c in range(3):
                        p[i, c] = nodes[conn[m, local[f, i]], c] - centre[c]
                v += _face_flux(p, n)
            out[m] = v


@parallel_kernel
def _block_flux(x, centre, out):
    """`_cell_flux` of a structured block's hexahedra read straight from its nodes x (nk, nj, ni, 3), corners
    in `host.geometry.loaders.HEX_CORNERS` order, faces in VTK's (`_hex_flux`); cells in i-fastest order,
    the same sums bit for bit.  Parallel over k planes."""
    nk, nj, ni = x.shape[0], x.shape[1], x.shape[2]
    for k in prange(nk - 1):
        for j in range(nj - 1):
            for i in range(ni - 1):
                out[i + (ni - 1) * (j + (nj - 1) * k)] = _hex_flux(
                    _rel(x, k, j, i, centre), _rel(x, k, j, i + 1, centre), _rel(x, k, j + 1, i + 1, centre),
                    _rel(x, k, j + 1, i, centre), _rel(x, k + 1, j, i, centre), _rel(x, k + 1, j, i + 1, centre),
                    _rel(x, k + 1, j + 1, i + 1, centre), _rel(x, k + 1, j + 1, i, centre))


@njit(cache=True, inline="always")
def _rel(x, k, j, i, centre):
    return x[k, j, i, 0] - centre[0], x[k, j, i, 1] - centre[1], x[k, j, i, 2] - centre[2]


@njit(cache=True, inline="always")
def _node_rel(nodes, n, centre):
    return nodes[n, 0] - centre[0], nodes[n, 1] - centre[1], nodes[n, 2] - centre[2]


@njit(cache=True)
def _hex_flux(p0, p1, p2, p3, p4, p5, p6, p7):
    """`_cell_flux` of one hexahedron, corners p0..p7 (relative to the centre): its faces in
    VTK_FACES["hexahedron"] order, each `_face_flux`'s quadrilateral sum."""
    v = 0.0
    v += _quad_flux(p0, p4, p7, p3)
    v += _quad_flux(p1, p2, p6, p5)
    v += _quad_flux(p0, p1, p5, p4)
    v += _quad_flux(p3, p7, p6, p2)
    v += _quad_flux(p0, p3, p2, p1)
    v += _quad_flux(p4, p5, p6, p7)
    return v


@njit(cache=True)
def _quad_flux(a, b, c, d):
    return (_triple(a, b, c) + _triple(a, c, d) + _triple(b, c, d) + _triple(b, d, a)) / 12.0


@njit(cache=True, inline="always")
def _face_flux(p, n):
    """(1/3) of the flux of x through one face, corners p[:n] (n = 3 or 4) in winding order.

    A triangle gives a . (b x c) / 6; a quadrilateral the mean over its two triangulations, so the value
    depends only on the corners' cyclic order and the two cells sharing a face get opposite values."""
    return _triple(p[0], p[1], p[2]) / 6.0 if n == 3 else _quad_flux(p[0], p[1], p[2], p[3])


@njit(cache=True)
def _triple(a, b, c):
    return a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) + a[2] * (b[0] * c[1] - b[1] * c[0])


def cell_volumes_by_faces(grid, faces) -> tuple[np.ndarray, float]:
    """((n_cells,) signed cell volumes, each in its own node order; the volume the boundary faces enclose).

    Both are sums of `_face_flux` over faces (relative to the bounding-box centre): the cells' own
    faces (VTK's local face order) and the table's boundary faces, oriented outward by their normals.
    """
    lo, hi = bounds(faces.nodes)
    centre = 0.5 * (lo + hi)
    volumes = []
    if isinstance(grid, StructuredGrid):        # no (M, 8, 3) corner copy: the kernel reads the nodes
        for b in grid.blocks:
            ni, nj, nk = b.dims
            v = np.empty((ni - 1) * (nj - 1) * (nk - 1))
            _block_flux(np.ascontiguousarray(b.xyz.reshape(nk, nj, ni, 3)), centre, v)
            volumes.append(v)
    else:
        nodes = np.ascontiguousarray(grid.points, np.float64)
        for ctype, conn in grid.cells:
            v = np.empty(len(conn))
            _cell_flux(nodes, np.ascontiguousarray(conn, np.int64), centre, local_faces(ctype), v)
            volumes.append(v)
    flux, boundary = np.empty(faces.n_ids), np.empty(faces.n_ids, np.bool_)
    _boundary_flux(faces.valid, faces.cells, faces.tri_nodes, faces.normal, faces.nodes, centre, flux, boundary)
    return np.concatenate(volumes), float(np.sum(flux[boundary]))


@parallel_kernel
def _boundary_flux(valid, cells, tri_nodes, normal, nodes, centre, flux, boundary):
    """flux[f] = `_face_flux` of each boundary face f (one cell on one side only; corners relative to the
    centre), oriented outward: signed by the side its cell is on and by its triangles' winding against
    its normal.  boundary[f] marks those faces."""
    for blk in prange((valid.shape[0] + ITEM_BLOCK - 1) // ITEM_BLOCK):
        for f in range(blk * ITEM_BLOCK, min(valid.shape[0], (blk + 1) * ITEM_BLOCK)):
            boundary[f] = valid[f] and ((cells[f, 0] < 0) != (cells[f, 1] < 0))
            if not boundary[f]:
                continue
            p0 = _node_rel(nodes, tri_nodes[f, 0, 0], centre)
            p1 = _node_rel(nodes, tri_nodes[f, 0, 1], centre)
            p2 = _node_rel(nodes, tri_nodes[f, 0, 2], centre)
            ux, uy, uz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
            vx, vy, vz = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
            ax, ay, az = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            if tri_nodes[f, 1, 0] >= 0:
                p3 = _node_rel(nodes, tri_nodes[f, 1, 2], centre)
                wx, wy, wz = p3[0] - p0[0], p3[1] - p0[1], p3[2] - p0[2]
                ax += vy * wz - vz * wy
                ay += vz * wx - vx * wz
                az += vx * wy - vy * wx
                v = _quad_flux(p0, p1, p2, p3)
            else:
                v = _triple(p0, p1, p2) / 6.0
            side = 1.0 if cells[f, 0] >= 0 else -1.0
            winding = -1.0 if ax * normal[f, 0] + ay * normal[f, 1] + az * normal[f, 2] < 0 else 1.0
            flux[f] = side * winding * v


@njit(cache=True)
def _find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True)
def _label(n_cells, cells, valid, pairs):
    """Connected components of cells joined by the valid faces with a cell on each side (cells (n_ids, 2)) and
    by (M, 2) cell pairs: (n_cells,) labels 0, 1, ... in order of each component's lowest cell."""
    parent = np.arange(n_cells)
    for f in range(cells.shape[0]):
        if valid[f] and cells[f, 0] >= 0 and cells[f, 1] >= 0:
            _union(parent, cells[f, 0], cells[f, 1])
    for m in range(len(pairs)):
        _union(parent, pairs[m, 0], pairs[m, 1])
    label = np.full(n_cells, -1, np.int64)
    n = 0
    for c in range(n_cells):
        r = _find(parent, c)
        if label[r] < 0:
            label[r] = n
            n += 1
        label[c] = label[r]
    return label


@njit(cache=True, inline="always")
def _union(parent, a, b):
    a, b = _find(parent, a), _find(parent, b)
    if a != b:
        parent[max(a, b)] = min(a, b)


@njit(cache=True)
def _winding(points, tris, nodes, out):
    """Generalized winding number of the closed, outward triangles (T, 3) at each point (P, 3)."""
    for i in range(len(points)):
        w = 0.0
        for t in range(len(tris)):
            ax, ay, az = nodes[tris[t, 0], 0] - points[i, 0], nodes[tris[t, 0], 1] - points[i, 1], \
                nodes[tris[t, 0], 2] - points[i, 2]
            bx, by, bz = nodes[tris[t, 1], 0] - points[i, 0], nodes[tris[t, 1], 1] - points[i, 1], \
                nodes[tris[t, 1], 2] - points[i, 2]
            cx, cy, cz = nodes[tris[t, 2], 0] - points[i, 0], nodes[tris[t, 2], 1] - points[i, 1], \
                nodes[tris[t, 2], 2] - points[i, 2]
            la = math.sqrt(ax * ax + ay * ay + az * az)
            lb = math.sqrt(bx * bx + by * by + bz * bz)
            lc = math.sqrt(cx * cx + cy * cy + cz * cz)
            det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
            den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb \
                + (bx * cx + by * cy + bz * cz) * la
            w += 2.0 * math.atan2(det, den)
        out[i] = w / (4.0 * math.pi)


def _pieces_overlap(grid, faces) -> tuple[int, int, int]:
    """(pieces, ordered pairs (a, b) where b has points inside a, points found inside another piece)."""
    if isinstance(grid, StructuredGrid) and len(grid.blocks) == 1:
        return min(len(faces.cell_active), 1), 0, 0     # one block's cells are one piece (lattice neighbours
                                                        # share faces)
    c = faces.cells
    valid = faces.valid
    ptr, partner = faces.partners()
    pairs = np.zeros((0, 2), np.int64)
    if len(partner):
        face = np.repeat(np.arange(faces.n_ids), np.diff(ptr))
        own = np.where(c[:, 0] >= 0, c[:, 0], c[:, 1])
        pairs = np.column_stack([own[face], own[partner]]).astype(np.int64)
    n_cells = len(faces.cell_active)
    label = _label(n_cells, np.ascontiguousarray(c, np.int64), valid, pairs)
    n_pieces = int(label.max()) + 1 if n_cells else 0
    if not 2 <= n_pieces <= MAX_PIECES:
        return n_pieces, 0, 0
    boundary = np.flatnonzero(valid & ((c[:, 0] < 0) ^ (c[:, 1] < 0)))
    if len(partner):
        boundary = boundary[np.diff(ptr)[boundary] == 0]          # seam faces are inside the piece
    q = faces.tri_nodes[boundary, 0]
    area = np.cross(faces.nodes[q[:, 1]] - faces.nodes[q[:, 0]], faces.nodes[q[:, 2]] - faces.nodes[q[:, 0]])
    sign = np.where(np.einsum("ij,ij->i", area, faces.normal[boundary]) < 0, -1.0, 1.0)
    out = np.where(c[boundary, 0] >= 0, 1.0, -1.0) * sign             # > 0: the triangles wind outward
    piece = label[np.where(c[boundary, 0] >= 0, c[boundary, 0], c[boundary, 1])]
    tris, tri_piece = [], []
    for k in range(2):
        t = faces.tri_nodes[boundary, k]
        ok = t[:, 0] >= 0
        t = np.where((out[ok] < 0)[:, None], t[ok][:, [0, 2, 1]], t[ok])
        tris.append(t)
        tri_piece.append(piece[ok])
    tris, tri_piece = np.concatenate(tris), np.concatenate(tri_piece)
    # Sample points of each piece: the centroids of its cells on the boundary, then its boundary nodes.
    own = np.where(c[boundary, 0] >= 0, c[boundary, 0], c[boundary, 1])
    centroids = np.concatenate([corners.mean(axis=1) for _, corners in cell_corner_blocks(grid)])
    edge = np.zeros(n_cells, bool)
    edge[own] = True
    edge_cells = np.flatnonzero(edge)
    n_nodes = len(faces.nodes)
    code = np.unique((tri_piece[:, None] * n_nodes + tris).ravel())      # (piece, node), by piece then node
    node_piece, piece_node = code // n_nodes, code % n_nodes
    cell_piece = label[edge_cells]
    cell_order = np.argsort(cell_piece, kind="stable")
    tri_order = np.argsort(tri_piece, kind="stable")
    tri_ptr = _ptr(tri_piece, n_pieces)
    node_ptr, cell_ptr = _ptr(node_piece, n_pieces), _ptr(cell_piece, n_pieces)
    return (n_pieces, *_overlaps(np.ascontiguousarray(tris[tri_order]), tri_ptr, centroids[edge_cells[cell_order]],
                                 cell_ptr, faces.nodes[piece_node], node_ptr, faces.nodes))


def _ptr(group: np.ndarray, n: int) -> np.ndarray:
    """CSR starts (n + 1,) of the rows of each group 0 .. n - 1 (group (M,), rows sorted by group)."""
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(group, minlength=n), out=ptr[1:])
    return ptr


@njit(cache=True)
def _overlaps(tris, tri_ptr, centroids, cell_ptr, piece_nodes, node_ptr, nodes):
    """(ordered pairs (a, b) of pieces where b has sample points inside a, points found inside): piece p's
    outward boundary triangles are tris[tri_ptr[p]:tri_ptr[p + 1]], its samples its boundary cells' centroids
    then its boundary nodes (CSR by piece); points strictly inside a's node box are tested by `_winding`,
    every stride-th of them so that points x triangles stays within WINDING_WORK."""
    n = tri_ptr.shape[0] - 1
    lo, hi = np.empty((n, 3)), np.empty((n, 3))
    for p in range(n):
        for k in range(3):
            lo[p, k], hi[p, k] = np.inf, -np.inf
            for i in range(node_ptr[p], node_ptr[p + 1]):
                lo[p, k] = min(lo[p, k], piece_nodes[i, k])
                hi[p, k] = max(hi[p, k], piece_nodes[i, k])
    overlapping, inside = 0, 0
    for a in range(n):
        ta = tris[tri_ptr[a]:tri_ptr[a + 1]]
        for b in range(n):
            if a == b or not _boxes_meet(lo, hi, a, b):
                continue
            m = cell_ptr[b + 1] - cell_ptr[b] + node_ptr[b + 1] - node_ptr[b]
            pts = np.empty((m, 3))
            k = 0
            for i in range(m):
                x = centroids[cell_ptr[b] + i] if i < cell_ptr[b + 1] - cell_ptr[b] else \
                    piece_nodes[node_ptr[b] + i - (cell_ptr[b + 1] - cell_ptr[b])]
                if lo[a, 0] < x[0] < hi[a, 0] and lo[a, 1] < x[1] < hi[a, 1] and lo[a, 2] < x[2] < hi[a, 2]:
                    pts[k] = x
                    k += 1
            if k == 0 or ta.shape[0] == 0:
                continue
            stride = max(1, math.ceil(k * ta.shape[0] / WINDING_WORK))
            pts = np.ascontiguousarray(pts[:k:stride])
            w = np.empty(pts.shape[0])
            _winding(pts, ta, nodes, w)
            found = 0
            for i in range(w.shape[0]):
                found += 1 if abs(w[i]) > 0.75 else 0       # 1 inside, 1/2 on the surface, 0 outside
            if found:
                overlapping += 1
                inside += found * stride
    return overlapping, inside


@njit(cache=True, inline="always")
def _boxes_meet(lo, hi, a, b):
    """Whether the open boxes of pieces a and b overlap."""
    for k in range(3):
        if lo[b, k] >= hi[a, k] or hi[b, k] <= lo[a, k]:
            return False
    return True


def mesh_warnings(grid, faces, where: str) -> list[str]:
    """One-line findings for one grid's face table (its reader's notes first)."""
    notes = list(getattr(grid, "warnings", ()))
    volumes, enclosed = cell_volumes_by_faces(grid, faces)
    total = float(np.abs(volumes).sum())
    if total > 0 and total - abs(enclosed) > VOLUME_REL_TOL * total:
        notes.append(f"{where}: cells overlap (folded or inverted cells): their volumes sum to {total:.6g} but "
                     f"the boundary encloses {abs(enclosed):.6g} "
                     f"({100 * (total / abs(enclosed) - 1) if enclosed else math.inf:.3g}% more); rays composite "
                     f"the overlap twice there")
    n_pieces, overlapping, inside = _pieces_overlap(grid, faces)
    if overlapping:
        notes.append(f"{where}: cells overlap: of the mesh's {n_pieces:,} separate pieces, {overlapping} pair(s) "
                     f"overlap ({inside:,} boundary node(s) or boundary-cell centroid(s) lie inside another piece); "
                     f"rays composite both there")
    if faces.nonconforming_faces:
        notes.append(f"{where}: non-conforming seam: {faces.nonconforming_faces:,} boundary faces cover each "
                     f"other without being the same faces (split with different diagonals, or a quadrilateral "
                     f"against two triangles); joined as one interior surface (results there are within tolerance, "
                     f"not exact)")
    return notes


def check_grids(grids, tables, wheres) -> tuple[str, ...]:
    """`mesh_warnings` of every grid, each printed on stderr as `dzsim: warning: ...`."""
    notes = tuple(line for g, t, w in zip(grids, tables, wheres) for line in mesh_warnings(g, t, w))
    for line in notes:
        print(f"dzsim: warning: {line}", file=sys.stderr)
    return notes
