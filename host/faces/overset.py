"""Overset priority (README "Additional uses" §overset): grid precedence is `priority` (higher wins,
default 0), ties to the grid listed first.  A cell of a grid is *overridden* when all of its nodes lie
inside active cells of a grid of higher precedence; overridden cells count as blanked (like IBLANK 0
nodes).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from host.faces.ids import KIND_GRID, IdTable
from host.faces.table import FaceTable
from host.geometry.grid import bounds


@njit(cache=True)
def _points_in_tets(points, tets, lo, cell_size, dims, start, members, tet_rank, rank):
    """For each point: inside (or on) any tet (T, 4, 3) of rank < `rank`?  Tets are binned on a uniform grid."""
    out = np.zeros(points.shape[0], np.bool_)
    for n in range(points.shape[0]):
        p = points[n]
        b = np.empty(3, np.int64)
        ok = True
        for a in range(3):
            b[a] = int(math.floor((p[a] - lo[a]) / cell_size[a]))
            if b[a] < 0 or b[a] >= dims[a]:
                ok = False
        if not ok:
            continue
        bin_ = b[0] + dims[0] * (b[1] + dims[1] * b[2])
        for m in range(start[bin_], start[bin_ + 1]):
            if tet_rank[members[m]] >= rank:
                continue
            t = tets[members[m]]
            inside = True
            for f in range(4):
                # face opposite vertex f; p must be on the same side as vertex f (or on the face)
                i0, i1, i2 = (f + 1) % 4, (f + 2) % 4, (f + 3) % 4
                ux, uy, uz = t[i1, 0] - t[i0, 0], t[i1, 1] - t[i0, 1], t[i1, 2] - t[i0, 2]
                vx, vy, vz = t[i2, 0] - t[i0, 0], t[i2, 1] - t[i0, 1], t[i2, 2] - t[i0, 2]
                nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
                sv = nx * (t[f, 0] - t[i0, 0]) + ny * (t[f, 1] - t[i0, 1]) + nz * (t[f, 2] - t[i0, 2])
                sp = nx * (p[0] - t[i0, 0]) + ny * (p[1] - t[i0, 1]) + nz * (p[2] - t[i0, 2])
                if sv == 0.0 or sp * sv < -1e-12 * abs(sv):
                    inside = False
                    break
            if inside:
                out[n] = True
                break
    return out


def _cell_tets(table: FaceTable, cells_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tets (centroid of the cell, face triangle) of the cells in `cells_mask`: (T, 4, 3), and each tet's cell."""
    f_ids = np.flatnonzero(table.valid)
    tri = table.tri_nodes[f_ids]                          # (F, 2, 3)
    n_cells = len(table.cell_active)
    sums, counts = np.zeros((n_cells, 3)), np.zeros(n_cells)
    parts = []
    for side in (0, 1):
        c = table.cells[f_ids, side]
        for k in (0, 1):
            ok = (c >= 0) & (tri[:, k, 0] >= 0)
            parts.append((c[ok], tri[ok, k]))
            for v in range(3):
                np.add.at(sums, c[ok], table.nodes[tri[ok, k, v]])
            np.add.at(counts, c[ok], 3)
    centroid = sums / np.maximum(counts, 1)[:, None]
    out, cell = [], []
    for c, t in parts:
        keep = cells_mask[c]
        c, t = c[keep], t[keep]
        out.append(np.concatenate([centroid[c][:, None], table.nodes[t]], axis=1))
        cell.append(c)
    if not out:
        return np.zeros((0, 4, 3)), np.zeros(0, np.int64)
    return np.concatenate(out), np.concatenate(cell)


@njit(cache=True)
def _bin_members(tlo, thi, n):
    """Counting sort of tets into the n^3 bins their boxes touch: (start (n^3 + 1,), members)."""
    count = np.zeros(n ** 3 + 1, np.int64)
    for t in range(tlo.shape[0]):
        for z in range(tlo[t, 2], thi[t, 2] + 1):
            for y in range(tlo[t, 1], thi[t, 1] + 1):
                for x in range(tlo[t, 0], thi[t, 0] + 1):
                    count[1 + x + n * (y + n * z)] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    members = np.empty(start[-1], np.int64)
    for t in range(tlo.shape[0]):
        for z in range(tlo[t, 2], thi[t, 2] + 1):
            for y in range(tlo[t, 1], thi[t, 1] + 1):
                for x in range(tlo[t, 0], thi[t, 0] + 1):
                    b = x + n * (y + n * z)
                    members[fill[b]] = t
                    fill[b] += 1
    return start, members


def _bin(tets):
    lo, hi = bounds(tets)
    n = max(1, int(round(len(tets) ** (1 / 3))))
    dims = np.full(3, n, np.int64)
    size = np.maximum((hi - lo) / n, 1e-300) * (1 + 1e-9)
    tlo = np.floor((tets.min(axis=1) - lo) / size).astype(np.int64).clip(0, n - 1)
    thi = np.floor((tets.max(axis=1) - lo) / size).astype(np.int64).clip(0, n - 1)
    start, members = _bin_members(tlo, thi, n)
    return lo, size, dims, start, members


def apply_priority(mt: IdTable) -> None:
    """Mark cells overridden by a higher-precedence grid as inactive (README "Additional uses" §overset)."""
    t = mt.table
    if len(mt.win_order) < 2:
        return
    f_ids = np.flatnonzero(t.valid & (mt.kind == KIND_GRID))
    overridden = np.zeros(len(t.cell_active), bool)
    rank_of = np.empty(max(mt.win_order) + 1, np.int64)
    rank_of[list(mt.win_order)] = np.arange(len(mt.win_order))
    # all active cells' tets, binned once; grid g is tested against those of rank < rank(g) only
    tets, tet_cell = _cell_tets(t, t.cell_active.copy())
    if not len(tets):
        return
    tet_rank = rank_of[mt.cell_grid[tet_cell]]
    lo, size, dims, start, members = _bin(tets)
    # (cell, node) pairs of the grid cells, by face triangles, grouped by the cell's grid
    pairs_c, pairs_n = [], []
    for side in (0, 1):
        c = t.cells[f_ids, side]
        for k in (0, 1):
            for v in range(3):
                nd = t.tri_nodes[f_ids, k, v]
                ok = (c >= 0) & (nd >= 0)
                pairs_c.append(c[ok])
                pairs_n.append(nd[ok])
    pc_all, pn_all = np.concatenate(pairs_c), np.concatenate(pairs_n)
    order = np.argsort(mt.cell_grid[pc_all], kind="stable")
    pc_all, pn_all = pc_all[order], pn_all[order]
    bounds = np.searchsorted(mt.cell_grid[pc_all], np.arange(len(rank_of) + 1))
    for rank in range(1, len(mt.win_order)):
        g = mt.win_order[rank]
        pc, pn = pc_all[bounds[g]:bounds[g + 1]], pn_all[bounds[g]:bounds[g + 1]]
        nodes_g = np.unique(pn)
        inside = np.zeros(len(t.nodes), bool)
        inside[nodes_g] = _points_in_tets(t.nodes[nodes_g], tets, lo, size, dims, start, members, tet_rank, rank)
        all_in = np.ones(len(t.cell_active), bool)
        np.logical_and.at(all_in, pc, inside[pn])
        cells_g = mt.cell_grid == g
        overridden |= cells_g & all_in & t.cell_active
    mt.overridden_cells = int(overridden.sum())
    t.cell_active[overridden] = False
