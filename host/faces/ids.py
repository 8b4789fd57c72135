"""The scene's one id table (SPEC §1/§2, README "Additional uses" §ids): every face and polygon gets an id.

Grids number their faces as SPEC §1/§2 say ([[grids]] consecutively); every triangle of every
[[surfaces]] table, then of every [[primitives]] table, gets the next id (or the ids from its
`first_id`; ranges that overlap are an error).  One `FaceTable` covers them all: item triangles
have no cells, surfaces and boundaries carry an owner colour, regions an outward normal.  A scene
of one grid is the simplest case: the grid's own table.

A grid face none of whose sides is an active cell (IBLANK, or overridden by a grid of higher
precedence: host.faces.overset) is *irrelevant* and is not streamed (`[render] discard_irrelevant`,
default true, for mixed scenes): fewer triangles, fragments and often passes; the image is the
same (tested).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from host import budget
from host.errors import DzsimError
from host.faces.meshcheck import check_grids
from host.faces.table import FaceTable, check_id_capacity, check_table_size, face_table, merge_tables
from host.geometry.grid import UnstructuredGrid
from host.geometry.loaders import check_coordinates
from host.geometry.primitives import primitive_mesh
from host.geometry.surfaces import surface_mesh

KIND_GRID, KIND_COLOUR, KIND_REGION = 1, 2, 3      # IdTable.kind of an id (0: no face)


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
        check_coordinates([mesh.nodes], spec.where)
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
    check_table_size(n_ids, Path(path).name, budget.BYTES_PER_EMPTY_ID)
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


def relevant_ids(mt: IdTable) -> np.ndarray:
    """(n_ids,) bool: ids worth streaming (items, and grid faces with an active cell on a side)."""
    t = mt.table
    c0, c1 = t.cells[:, 0], t.cells[:, 1]
    act0 = (c0 >= 0) & t.cell_active[np.maximum(c0, 0)] if len(t.cell_active) else np.zeros(len(c0), bool)
    act1 = (c1 >= 0) & t.cell_active[np.maximum(c1, 0)] if len(t.cell_active) else np.zeros(len(c1), bool)
    return t.valid & ((mt.kind != KIND_GRID) | act0 | act1)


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


