"""Mixed scenes (README "Additional uses"): several intersecting grids with priorities and IBLANK,
polygon surfaces and primitives, all given face ids and peeled by the unchanged unit.

What the host does around the unchanged inner loop:

1. Ids.  Grids number their faces as SPEC §1/§2 say ([[grids]] consecutively); every triangle of
   every [[surfaces]] table, then of every [[primitives]] table, gets the next id (or the ids from
   its `first_id`; ranges that overlap are an error).  One `FaceTable` covers them all: item
   triangles have no cells, surfaces and boundaries carry an owner colour, regions an outward normal.
2. Overset priority.  Grid precedence is `priority` (higher wins, default 0), ties to the grid listed
   first.  A cell of a grid is *overridden* when all of its nodes lie inside active cells of a grid
   of higher precedence; overridden cells count as blanked (like IBLANK 0 nodes).  A grid face none
   of whose sides is an active cell is *irrelevant* and is not streamed (`[render]
   discard_irrelevant`, default true): fewer triangles, fragments and often passes; the image is
   the same (tested).
3. Compositing.  The host keeps every layer of the peel (ids and depths) and composites each pixel's
   front-to-back list (a back_to_front peel's list is reversed).  Per pixel it tracks, for every
   grid g, the cell of g the ray is in (the far side of the last face that touched g, -1 outside
   g) and, for every region, whether the ray is inside (by the outward normal of its last face).
   Between two consecutive layers, the piece [d_k, d_k+1] is composited with:
     - the winning grid w: the grid of highest precedence whose current cell is active;
     - w's segment value (s_a + s_b) / 2, s_a at the face through which the ray entered w's current
       cell and s_b at the next face that touches w (SPEC §5's value, unchanged for one grid);
     - the piece's own length, alpha = 1 - exp(-sigma L / D), D the grids' bounding-box diagonal;
     - the transfer function of the first listed region the ray is inside (with its constant
       `value` if given, which then applies even outside every grid), else the scene's.
   A layer on a surface or boundary primitive blends its colour: C += (1 - A) a rgb, A += (1 - A) a.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numba import njit

from host.render.composite import blend, face_hit, far_cell_of_triangle, transfer
from host.errors import DzsimError
from host.faces.table import FaceTable, check_id_capacity, check_table_size, face_table, merge_tables
from host.geometry.grid import StructuredGrid, UnstructuredGrid
from host.faces.meshcheck import check_grids
from host.geometry.surfaces import existing_file, integer, number, vector

KIND_GRID, KIND_COLOUR, KIND_REGION = 1, 2, 3      # IdTable.kind of an id (0: no face)


# ---------------------------------------------------------------- scene keys

def parse_grid_uses_keys(t: dict, where: str, base: Path) -> dict:
    """The [[grids]] keys of the additional uses: priority, iblank, translate, scale."""
    out = {}
    if "priority" in t:
        out["priority"] = integer(t, "priority", 0, where, -(1 << 31), (1 << 31) - 1)
    if "iblank" in t:
        out["iblank"] = existing_file(t, "iblank", where, base, "a .npy or text file")
    if "translate" in t:
        out["translate"] = vector(t, "translate", None, where)
    if "scale" in t:
        out["scale"] = number(t, "scale", None, where, positive=True)
    return out


def check_mixed_scene(scene) -> None:
    """Combinations that are errors before anything is loaded."""
    name = Path(scene.path).name
    if scene.transparency == "optimized":
        if scene.grids or any(p.mode == "region" for p in scene.primitives):
            raise DzsimError(f"{name} [render]: transparency = \"optimized\" is for polygon scenes (surfaces and "
                             f"boundary primitives only); a scene with grids or regions uses \"full\"")
    if scene.is_mixed and any(g.synthetic == "triangle_soup" for g in scene.grids):
        raise DzsimError(f"{name}: synthetic = \"triangle_soup\" cannot be combined with other grids, surfaces "
                         f"or primitives")


# ---------------------------------------------------------------- loading

def load_iblank(path: Path, where: str) -> np.ndarray:
    try:
        arr = np.load(path) if path.suffix.lower() == ".npy" else np.loadtxt(path, dtype=np.float64, ndmin=1)
    except Exception as e:     # numpy raises ValueError, OSError, pickle errors...
        raise DzsimError(f"{where}: iblank = {path.name!r}: cannot read it ({e})") from None
    arr = np.asarray(arr).ravel()
    if arr.dtype.kind == "f" and not np.all(arr == np.round(arr)):
        raise DzsimError(f"{where}: iblank = {path.name!r} should hold integers")
    return arr.astype(np.int32)


def load_grid_uses(spec):
    """A grid with its placement and IBLANK file applied: (grid, node iblank or None for unstructured)."""
    from host.geometry.loaders import load_grid
    grid = load_grid(spec)
    if spec.scale is None and spec.translate is None and spec.iblank is None:
        return grid, None
    s = spec.scale if spec.scale is not None else 1.0
    t = np.asarray(spec.translate if spec.translate is not None else (0.0, 0.0, 0.0))
    moved = spec.scale is not None or spec.translate is not None
    ib = load_iblank(spec.iblank, spec.where) if spec.iblank is not None else None
    if isinstance(grid, StructuredGrid):
        n = sum(b.n_nodes for b in grid.blocks)
        if ib is not None and len(ib) != n:
            raise DzsimError(f"{spec.where}: iblank = {spec.iblank.name!r} has {len(ib):,} values but the grid has "
                             f"{n:,} nodes; expected one IBLANK value per node")
        blocks, off = [], 0
        for b in grid.blocks:
            xyz = b.xyz * s + t if moved else b.xyz
            iblank = b.iblank
            if ib is not None:
                own = ib[off:off + b.n_nodes]
                iblank = own if iblank is None else np.where(own == 0, 0, iblank).astype(np.int32)
            blocks.append(replace(b, xyz=xyz, iblank=iblank))
            off += b.n_nodes
        return StructuredGrid(tuple(blocks), grid.source), None
    n = len(grid.points)
    if ib is not None and len(ib) != n:
        raise DzsimError(f"{spec.where}: iblank = {spec.iblank.name!r} has {len(ib):,} values but the grid has "
                         f"{n:,} nodes; expected one IBLANK value per node")
    if moved:
        grid = replace(grid, points=grid.points * s + t)
    return grid, ib


def _unstructured_active(grid: UnstructuredGrid, ib: np.ndarray) -> np.ndarray:
    return np.concatenate([~np.any(ib[np.asarray(conn)] == 0, axis=1) for _, conn in grid.cells])


# ---------------------------------------------------------------- the mixed face table

@dataclass
class IdTable:
    """A scene's one id space (`host.render.driver.prepare`): grid faces, then surface / primitive triangles.
    A scene of one grid is its simplest case: the grid's face table, every id of kind KIND_GRID."""

    table: FaceTable                 # every id: grid faces, then surface / primitive triangles
    kind: np.ndarray                 # (n_ids,) int8 KIND_*
    owner: np.ndarray                # (n_ids,) int32: grid index, colour index or region index
    cell_grid: np.ndarray            # (n_cells,) int32
    grid_ids: list                   # per grid (first id, last id)
    item_ids: list                   # per surface / primitive: (where, first id, last id)
    colours: np.ndarray              # (C, 4) r, g, b, opacity
    regions: list                    # PrimitiveSpec of each region
    win_order: np.ndarray            # grid indices, highest precedence first
    grid_nodes: int                  # nodes[:grid_nodes] belong to grids
    blanked_cells: int = 0           # IBLANK 0 cells
    overridden_cells: int = 0        # cells overridden by a higher-precedence grid
    streamed: np.ndarray = field(default=None)    # (n_ids,) bool: the ids streamed to the unit
    mesh_warnings: tuple = ()        # host.faces.meshcheck findings per grid (printed on stderr)


def id_table(scene, grids, iblanks, id_bits: int | None = None) -> IdTable:
    """Grids, surfaces and primitives into one id space (SPEC §1, README "Additional uses" §ids)."""
    from host.geometry.primitives import primitive_mesh
    from host.geometry.surfaces import surface_mesh
    name = Path(scene.path).name
    tables, grid_ids, cell_grid, next_id = [], [], [], 1
    for g, (grid, ib) in enumerate(zip(grids, iblanks)):
        t = face_table([grid])
        if ib is not None:
            t = replace(t, cell_active=t.cell_active & _unstructured_active(grid, ib))
        tables.append(t)
        grid_ids.append((next_id, next_id + t.n_ids - 2))
        next_id += t.n_ids - 1
        cell_grid.append(np.full(len(t.cell_active), g, np.int32))
    notes = check_grids(grids, tables, [spec.where for spec in scene.grids])
    base = merge_tables(tables) if tables else FaceTable(np.zeros(1, bool), np.full((1, 2, 3), -1), np.full((1, 2), -1),
                                                   np.zeros((1, 3)), np.zeros((0, 3)), np.zeros(0, bool))
    blanked = int((~base.cell_active).sum())
    # Items: one id per triangle, ranges checked for overlaps.
    ranges = [(lo, hi, f"{name} [[grids]] #{g + 1}" if len(scene.grids) > 1 else f"{name} grid")
              for g, (lo, hi) in enumerate(grid_ids)]
    items, colours, regions = [], [], []
    for spec in scene.surfaces:
        items.append((spec, surface_mesh(spec), KIND_COLOUR, len(colours)))
        colours.append((*spec.color, spec.opacity))
    for spec in scene.primitives:
        if spec.mode == "boundary":
            items.append((spec, primitive_mesh(spec), KIND_COLOUR, len(colours)))
            colours.append((*spec.color, spec.opacity))
        else:
            items.append((spec, primitive_mesh(spec), KIND_REGION, len(regions)))
            regions.append(spec)
    item_ids, placed = [], []
    for spec, mesh, kd, own in items:
        first = spec.first_id if spec.first_id is not None else next_id
        last = first + len(mesh.tris) - 1
        for lo, hi, who in ranges:
            if first <= hi and lo <= last:
                raise DzsimError(f"{spec.where}: its {len(mesh.tris)} triangles take ids {first}..{last}, which "
                                 f"overlap ids {lo}..{hi} of {who}; ids must be unique (choose another first_id)")
        ranges.append((first, last, spec.where))
        item_ids.append((spec.where, first, last))
        placed.append((first, mesh, kd, own))
        next_id = max(next_id, last + 1)
    prio = [g.priority if g.priority is not None else 0 for g in scene.grids]
    win_order = np.array(sorted(range(len(scene.grids)), key=lambda g: (-prio[g], g)), np.int64)
    cg = np.concatenate(cell_grid) if cell_grid else np.zeros(0, np.int32)
    table, kind, owner = _place_items(base, placed, cg, id_bits, scene.path)
    return IdTable(table, kind, owner, cg, grid_ids, item_ids, np.array(colours, np.float64).reshape(-1, 4), regions,
                   win_order, len(base.nodes), blanked, mesh_warnings=notes)


def _place_items(base: FaceTable, placed: list, cell_grid: np.ndarray, id_bits, path: str):
    """The grids' table with the items' triangles placed at their ids: (table, kind, owner).  Without
    items the table is the grids' own (a copy of cell_active, which `apply_priority` changes)."""
    n_ids = max([base.n_ids] + [f + len(m.tris) for f, m, _, _ in placed])
    if id_bits is not None and placed:       # before the id-indexed tables are allocated
        check_id_capacity(n_ids - 1, id_bits, path)
    check_table_size(n_ids, Path(path).name)
    kind = np.zeros(n_ids, np.int8)
    kind[:base.n_ids][base.valid] = KIND_GRID
    owner = np.full(n_ids, -1, np.int32)
    gid = np.flatnonzero(base.valid)
    fc = np.where(base.cells[gid, 0] >= 0, base.cells[gid, 0], base.cells[gid, 1])
    owner[gid] = cell_grid[fc] if len(cell_grid) else 0
    if not placed:
        return replace(base, cell_active=base.cell_active.copy()), kind, owner
    valid = np.zeros(n_ids, bool)
    valid[:base.n_ids] = base.valid
    tri = np.full((n_ids, 2, 3), -1, np.int64)
    tri[:base.n_ids] = base.tri_nodes
    cells = np.full((n_ids, 2), -1, np.int64)
    cells[:base.n_ids] = base.cells
    normal = np.zeros((n_ids, 3))
    normal[:base.n_ids] = base.normal
    nodes = [base.nodes]
    n_nodes = len(base.nodes)
    for first, mesh, kd, own in placed:
        ids = np.arange(first, first + len(mesh.tris))
        valid[ids] = True
        tri[ids, 0] = mesh.tris + n_nodes
        p = mesh.nodes[mesh.tris]
        normal[ids] = mesh.outward if mesh.outward is not None else np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        kind[ids] = kd
        owner[ids] = own
        nodes.append(mesh.nodes)
        n_nodes += len(mesh.nodes)
    table = FaceTable(valid, tri, cells, normal, np.concatenate(nodes), base.cell_active.copy(), base.seam_faces)
    return table, kind, owner


# ---------------------------------------------------------------- overset priority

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
    lo, hi = tets.reshape(-1, 3).min(axis=0), tets.reshape(-1, 3).max(axis=0)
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


def relevant_ids(mt: IdTable) -> np.ndarray:
    """(n_ids,) bool: ids worth streaming (items, and grid faces with an active cell on a side)."""
    t = mt.table
    c0, c1 = t.cells[:, 0], t.cells[:, 1]
    act0 = (c0 >= 0) & t.cell_active[np.maximum(c0, 0)] if len(t.cell_active) else np.zeros(len(c0), bool)
    act1 = (c1 >= 0) & t.cell_active[np.maximum(c1, 0)] if len(t.cell_active) else np.zeros(len(c1), bool)
    return t.valid & ((mt.kind != KIND_GRID) | act0 | act1)


# ---------------------------------------------------------------- compositing

@njit(cache=True)
def _next_touch(m, n, w, faces, kind, cells, cell_grid, svals, fallback):
    for j in range(m, n):
        f = faces[j]
        if kind[f] != KIND_GRID:
            continue
        c0, c1 = cells[f, 0], cells[f, 1]
        if (c0 >= 0 and cell_grid[c0] == w) or (c1 >= 0 and cell_grid[c1] == w):
            return svals[j]
    return fallback


@njit(cache=True)
def composite_stack(ids, depth, reverse, origin, direction, kind, owner, tri_nodes, cells, normal, nodes, scalar,
                    cell_active, cell_grid, win_order, colours, reg_points, reg_npoints, reg_lohi, reg_value,
                    points, lo, hi, diagonal, exact, rgba, counts):
    """Composite every pixel's layer list (ids, depth: (L, H, W)) by the README's mixed-scene rules.

    counts += layers, grid pieces, surface blends, region pieces."""
    L, height, width = ids.shape
    G = win_order.shape[0]
    R = reg_npoints.shape[0]
    faces = np.zeros(L, np.int64)
    dd = np.zeros(L)
    svals = np.zeros(L)
    ks = np.zeros(L, np.int64)
    cur = np.full(max(G, 1), -1, np.int64)
    last_s = np.zeros(max(G, 1))
    inreg = np.zeros(max(R, 1), np.bool_)
    for py in range(height):
        for px in range(width):
            o = origin[py, px]
            dv = direction[py, px]
            norm = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
            n = 0
            for ll in range(L):
                layer = L - 1 - ll if reverse else ll
                f = ids[layer, py, px]
                if f == 0:
                    continue
                t, s, k = face_hit(o, dv, f, tri_nodes, nodes, scalar)
                d = depth[layer, py, px]
                if exact and not np.isnan(t):
                    d = t
                faces[n] = f
                dd[n] = d
                svals[n] = s
                ks[n] = k
                n += 1
            if n == 0:
                continue
            counts[0] += n
            cur[:] = -1
            inreg[:] = False
            for m in range(n):
                if m > 0:
                    length = abs(dd[m] - dd[m - 1]) * norm
                    w = -1
                    for q in range(G):
                        g = win_order[q]
                        if cur[g] >= 0 and cell_active[cur[g]]:
                            w = g
                            break
                    r = -1
                    for q in range(R):
                        if inreg[q]:
                            r = q
                            break
                    if length > 0.0:
                        if r >= 0 and not np.isnan(reg_value[r]):
                            pts = reg_points[r, :reg_npoints[r]]
                            cr, cg, cb, sigma = transfer(reg_value[r], reg_lohi[r, 0], reg_lohi[r, 1], pts)
                            blend(rgba, py, px, cr, cg, cb, 1.0 - math.exp(-sigma * length / diagonal), True)
                            counts[3] += 1
                        elif w >= 0:
                            sv = 0.5 * (last_s[w] + _next_touch(m, n, w, faces, kind, cells, cell_grid, svals,
                                                                last_s[w]))
                            if r >= 0:
                                pts = reg_points[r, :reg_npoints[r]]
                                cr, cg, cb, sigma = transfer(sv, reg_lohi[r, 0], reg_lohi[r, 1], pts)
                                counts[3] += 1
                            else:
                                cr, cg, cb, sigma = transfer(sv, lo, hi, points)
                                counts[1] += 1
                            blend(rgba, py, px, cr, cg, cb, 1.0 - math.exp(-sigma * length / diagonal), True)
                f = faces[m]
                kd = kind[f]
                if kd == KIND_GRID:
                    far = far_cell_of_triangle(f, ks[m], dv, cells, normal, tri_nodes, nodes)
                    for side in range(2):
                        c = cells[f, side]
                        if c >= 0:
                            g = cell_grid[c]
                            cur[g] = far if (far >= 0 and cell_grid[far] == g) else -1
                            last_s[g] = svals[m]
                elif kd == KIND_COLOUR:
                    j = owner[f]
                    blend(rgba, py, px, colours[j, 0], colours[j, 1], colours[j, 2], colours[j, 3], True)
                    counts[2] += 1
                elif kd == KIND_REGION:
                    r = owner[f]
                    dn = normal[f, 0] * dv[0] + normal[f, 1] * dv[1] + normal[f, 2] * dv[2]
                    inreg[r] = dn < 0.0


def region_arrays(regions, default_lo, default_hi):
    R = len(regions)
    P = max([len(r.transfer_points) for r in regions] + [1])
    pts = np.zeros((max(R, 1), P, 5))
    npts = np.zeros(R, np.int64)
    lohi = np.zeros((max(R, 1), 2))
    value = np.full(max(R, 1), np.nan)
    for i, r in enumerate(regions):
        pts[i, :len(r.transfer_points)] = r.transfer_points
        npts[i] = len(r.transfer_points)
        lohi[i] = r.transfer_range if r.transfer_range is not None else (default_lo, default_hi)
        if r.value is not None:
            value[i] = r.value
    return pts, npts, lohi, value


@dataclass
class LayerStack:
    """The mixed-scene compositor (the compositor protocol of `host.render.composite.Compositor`): keeps every
    layer, composites each pixel's list at the end (`finish`)."""

    prepared: object                 # host.render.driver.Prepared of a mixed scene
    depth: object                    # host.render.composite.LayerDepth
    reverse: bool                    # a back_to_front peel: each pixel's list is reversed
    ids: list = field(default_factory=list)
    world: list = field(default_factory=list)
    counts: np.ndarray = field(default_factory=lambda: np.zeros(4, np.int64))
    rgba: np.ndarray | None = None

    def add_layer(self, ids: np.ndarray, stored: np.ndarray) -> None:
        self.ids.append(ids.astype(np.uint32, copy=True))
        self.world.append(np.asarray(self.depth(ids, stored), np.float64).copy())

    def finish(self) -> np.ndarray:
        p = self.prepared
        self.rgba = np.zeros((p.height, p.width, 4))
        if not self.ids:
            return self.rgba
        origin, direction = p.camera.rays()
        t, mt = p.ids.table, p.ids
        pts, npts, lohi, value = region_arrays(mt.regions, p.transfer_lo, p.transfer_hi)
        composite_stack(np.stack(self.ids), np.stack(self.world), self.reverse, origin, direction, mt.kind,
                        mt.owner, t.tri_nodes, t.cells, t.normal, t.nodes, p.scalar, t.cell_active,
                        mt.cell_grid if len(mt.cell_grid) else np.zeros(1, np.int32), mt.win_order,
                        mt.colours if len(mt.colours) else np.zeros((1, 4)), pts, npts, lohi, value,
                        p.transfer_points, p.transfer_lo, p.transfer_hi, p.diagonal,
                        p.scene.render["thickness"] == "exact", self.rgba, self.counts)
        return self.rgba

    def stats(self) -> dict:
        return dict(zip(("layers", "grid_pieces", "surface_blends", "region_pieces"), map(int, self.counts)))
